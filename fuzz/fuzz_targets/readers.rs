//! Every volume reader on arbitrary bytes in one target: the first byte picks the format (file
//! extension), the rest is the file. `BONVOL_FUZZ_FORMAT=<index>` pins one format. The per-reader
//! targets (nrrd.rs, nifti.rs, ...) run the same harness on one format each.
#![no_main]

#[path = "common.rs"]
mod common;

const EXTENSIONS: [&str; 11] = ["nrrd", "nhdr", "nii", "nii.gz", "mha", "vtk", "vti", "slc", "toml", "raw", "dcm"];

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&pick, body)) = data.split_first() else { return };
    let k = std::env::var("BONVOL_FUZZ_FORMAT").ok().and_then(|v| v.parse().ok()).unwrap_or(pick as usize);
    common::load_as(EXTENSIONS[k % EXTENSIONS.len()], body);
});
