//! Shared by the per-reader fuzz targets: write the input to a file with the reader's extension and
//! load it. Any result is fine; a panic, a hang or an allocation the input cannot back is a bug.

use std::sync::OnceLock;

fn dir() -> &'static std::path::Path {
    static DIR: OnceLock<std::path::PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("bonvol-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    })
}

pub fn load_as(ext: &str, data: &[u8]) {
    let name = if ext == "raw" { "v_4x4x4_uint8.raw".to_string() } else { format!("v.{ext}") };
    let path = dir().join(name);
    std::fs::write(&path, data).expect("temp file");
    let _ = bonvol::io::load(&path);
}
