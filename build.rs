//! Compiles every GLSL shader under `shaders/` (`.comp`, `.vert`, `.frag`; `shaders/include/` holds
//! shared `#include` files) to SPIR-V in `OUT_DIR` with glslangValidator, so the binary can embed it.
//! `GLSLANG_VALIDATOR` names another binary. glslang reports compile errors on stdout, so both streams
//! are shown when it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=shaders");
    println!("cargo:rerun-if-env-changed=GLSLANG_VALIDATOR");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let mut shaders: Vec<PathBuf> = std::fs::read_dir("shaders")
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| is_stage(p)).collect())
        .unwrap_or_default();
    shaders.sort();
    if shaders.is_empty() {
        return;
    }
    let glslang = std::env::var("GLSLANG_VALIDATOR").unwrap_or_else(|_| "glslangValidator".into());
    for src in &shaders {
        println!("cargo:rerun-if-changed={}", src.display());
        let name = src.file_name().expect("a shader file has a name").to_string_lossy();
        let spv = out.join(format!("{name}.spv"));
        let result = Command::new(&glslang)
            .args(["-V", "--target-env", "vulkan1.2", "-Ishaders/include", "-o"])
            .arg(&spv)
            .arg(src)
            .output();
        match result {
            Err(e) => panic!("cannot run {glslang} ({e}): install glslang-tools (Debian/Ubuntu: apt-get install glslang-tools) or set GLSLANG_VALIDATOR"),
            Ok(o) if !o.status.success() => panic!(
                "{glslang} failed on {}:\n{}\n{}",
                src.display(),
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            ),
            Ok(_) => {}
        }
    }
}

fn is_stage(p: &Path) -> bool {
    matches!(p.extension().and_then(|e| e.to_str()), Some("comp" | "vert" | "frag"))
}
