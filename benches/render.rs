//! One frame of each CPU method on neghip and the CT head (bone preset) at 256², τ = 0, accurate
//! integrator. Reads the shared data folder (`BONVOL_DATA`, else `../shared/data`).

use bonvol::cpu::{render, CpuMethod};
use bonvol::scene::Scene;
use criterion::{criterion_group, criterion_main, Criterion};
use std::path::PathBuf;

fn prepared(preset: &str, size: u32) -> bonvol::scene::Prepared {
    let root = std::env::var_os("BONVOL_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    let mut s = Scene::load(preset).unwrap();
    let name = s.data.dataset.clone().unwrap();
    let dir = root.join(&name);
    assert!(dir.is_dir(), "benchmark data {} not found: set BONVOL_DATA to the shared data folder", dir.display());
    s.data.dataset = Some(dir.display().to_string());
    s.image.width = size;
    s.image.height = size;
    s.prepare().unwrap_or_else(|e| panic!("{e}"))
}

fn frames(c: &mut Criterion) {
    let mut g = c.benchmark_group("frame_256");
    g.sample_size(10);
    for preset in ["neghip", "cthead-bone"] {
        let p = prepared(preset, 256);
        for (name, m) in [("cpu", CpuMethod::Tree), ("cpu-grid", CpuMethod::Grid)] {
            g.bench_function(format!("{name}/{preset}"), |b| b.iter(|| render(&p, m, None).unwrap()));
        }
    }
    g.finish();
}

criterion_group!(benches, frames);
criterion_main!(benches);
