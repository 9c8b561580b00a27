//! One frame of each method on neghip and the CT head (bone preset), τ = 0 and 0.15, accurate
//! integrator, at 256² (`BONVOL_BENCH_SIZE` changes it). Reads the shared data folder (`BONVOL_DATA`,
//! else `../shared/data`). The GPU method runs on whatever `BONVOL_DEVICE` picks (lavapipe here); its
//! pipeline is created once, outside the timing, and its first frame is printed apart.

use bonvol::cpu::{render, CpuMethod};
use bonvol::scene::Scene;
use criterion::{criterion_group, criterion_main, Criterion};
use std::path::PathBuf;

fn prepared(preset: &str, size: u32, tolerance: f32) -> bonvol::scene::Prepared {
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
    s.selection.tolerance = tolerance;
    s.prepare().unwrap_or_else(|e| panic!("{e}"))
}

fn frames(c: &mut Criterion) {
    let size: u32 = std::env::var("BONVOL_BENCH_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(256);
    let mut g = c.benchmark_group(format!("frame_{size}"));
    g.sample_size(10);
    let gpu = bonvol::gpu::Context::new(&bonvol::gpu::ContextOptions::from_env());
    if let Err(e) = &gpu {
        eprintln!("no GPU method in this run: {e}");
    }
    let caster = gpu.as_ref().ok().map(|ctx| bonvol::gpu::raycast::GpuRaycaster::new(ctx).unwrap());
    for preset in ["neghip", "cthead-bone"] {
        for tol in [0.0, 0.15] {
            let p = prepared(preset, size, tol);
            for (name, m) in [("cpu", CpuMethod::Tree), ("cpu-grid", CpuMethod::Grid)] {
                if m == CpuMethod::Grid && tol > 0.0 {
                    continue; // the grid has no tolerance
                }
                g.bench_function(format!("{name}/{preset}/tol{tol}"), |b| b.iter(|| render(&p, m, None).unwrap()));
            }
            if let Some(caster) = &caster {
                let first = caster.render(&p).unwrap().1;
                eprintln!("gpu/{preset}/tol{tol}: first frame {first:.3} s (pipeline {:.3} s)", caster.setup_seconds);
                g.bench_function(format!("gpu/{preset}/tol{tol}"), |b| b.iter(|| caster.render(&p).unwrap()));
            }
        }
    }
    g.finish();
}

criterion_group!(benches, frames);
criterion_main!(benches);
