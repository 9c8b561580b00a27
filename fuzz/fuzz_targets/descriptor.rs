//! The toml reader on arbitrary bytes (see readers.rs for the shared harness).
#![no_main]

#[path = "common.rs"]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| common::load_as("toml", data));
