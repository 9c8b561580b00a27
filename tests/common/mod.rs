//! Shared helpers for the integration tests: where the real datasets are, and their metadata.
#![allow(dead_code)]

use sha2::{Digest, Sha256};
use std::path::PathBuf;

/// The shared dataset folder: `BONVOL_DATA`, else `../shared/data` beside the crate. Panics with a
/// clear message when it is missing — these tests must not pass silently without their data.
pub fn data_dir() -> PathBuf {
    let dir = std::env::var_os("BONVOL_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    assert!(
        dir.join("README.md").is_file(),
        "dataset folder {} not found: these tests read the real volumes; set BONVOL_DATA to the folder \
         holding neghip/, cthead/, ... (see shared/data/README.md)",
        dir.display()
    );
    dir
}

/// A dataset folder by name.
pub fn dataset(name: &str) -> PathBuf {
    let p = data_dir().join(name);
    assert!(p.is_dir(), "dataset {} missing from {}", name, data_dir().display());
    p
}

/// A preset scene with its dataset found in the shared folder, at `size`².
pub fn preset(name: &str, size: u32) -> bonvol::scene::Scene {
    let mut s = bonvol::scene::Scene::load(name).unwrap();
    s.data.dataset = s.data.dataset.map(|d| dataset(&d).display().to_string());
    s.image.width = size;
    s.image.height = size;
    s
}

/// What a dataset's toml says its volume decodes to.
pub struct Expected {
    pub dims: Vec<usize>,
    pub voxel_type: String,
    pub sha256: String,
}

pub fn expected(name: &str) -> Expected {
    let text = std::fs::read_to_string(dataset(name).join(format!("{name}.toml"))).unwrap();
    let t: toml::Table = text.parse().unwrap();
    Expected {
        dims: t["dims"].as_array().unwrap().iter().map(|v| v.as_integer().unwrap() as usize).collect(),
        voxel_type: t["voxel_type"].as_str().unwrap().to_string(),
        sha256: t["decoded_sha256"].as_str().unwrap().to_string(),
    }
}

pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

/// Runs `f` with a GPU context that has the validation layer on, then fails on any message it
/// counted (including leaks reported when the context is destroyed).
pub fn with_gpu(f: impl FnOnce(&bonvol::gpu::Context)) {
    let opts = bonvol::gpu::ContextOptions { validation: true, ..Default::default() };
    let ctx = bonvol::gpu::Context::new(&opts).unwrap_or_else(|e| panic!("{e}"));
    let messages = ctx.messages();
    f(&ctx);
    drop(ctx);
    assert_eq!(messages.count(), 0, "validation messages: {:#?}", messages.texts());
}
