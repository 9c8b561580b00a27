//! What the benchmarks share: the shared data folder (`BONVOL_DATA`, else `../shared/data`) and a
//! preset scene pointed at it.
#![allow(dead_code)]

use bonvol::scene::Scene;
use std::path::PathBuf;

/// The shared data folder.
pub fn data_root() -> PathBuf {
    std::env::var_os("BONVOL_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"))
}

/// Preset `preset` at `size`², its dataset read from the shared data folder.
pub fn preset(preset: &str, size: u32) -> Scene {
    let mut s = Scene::load(preset).unwrap();
    let name = s.data.dataset.clone().unwrap();
    let dir = data_root().join(&name);
    assert!(dir.is_dir(), "benchmark data {} not found: set BONVOL_DATA to the shared data folder", dir.display());
    s.data.dataset = Some(dir.display().to_string());
    s.image.width = size;
    s.image.height = size;
    s
}
