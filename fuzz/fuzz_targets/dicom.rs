//! The DICOM reader on arbitrary bytes (a lone file; see readers.rs for the shared harness).
#![no_main]

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| common::load_as("dcm", data));
