//! One frame of each method (`bonvol::render::Method::NAMES`) on neghip and the CT head, τ = 0 and
//! 0.15, at 256² (`BONVOL_BENCH_SIZE` changes it). Reads the shared data folder (`BONVOL_DATA`, else
//! `../shared/data`). The GPU methods run on whatever `BONVOL_DEVICE` picks (lavapipe here) through the
//! same [`Renderers`] as `bonvol render`; each one's first frame (pipelines, tables) is rendered and
//! printed before timing. Methods without error control (`cpu-grid`, `slicing`) run at τ = 0 only.

mod common;

use bonvol::render::{Method, Renderers};
use criterion::{criterion_group, criterion_main, Criterion};

fn prepared(preset: &str, size: u32, tolerance: f32) -> bonvol::scene::Prepared {
    let mut s = common::preset(preset, size);
    s.selection.use_paper_rule(tolerance);
    s.prepare().unwrap_or_else(|e| panic!("{e}"))
}

fn frames(c: &mut Criterion) {
    let size: u32 = std::env::var("BONVOL_BENCH_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(256);
    let mut g = c.benchmark_group(format!("frame_{size}"));
    g.sample_size(10);
    let mut renderers = Renderers::new(bonvol::gpu::ContextOptions::from_env(), None);
    for preset in ["neghip", "cthead"] {
        for tol in [0.0, 0.15] {
            let p = prepared(preset, size, tol);
            for name in Method::NAMES {
                let m = Method::parse(name).expect("a known method");
                if !m.uses_selection() && tol > 0.0 {
                    continue;
                }
                match renderers.render(&p, &m) {
                    Ok(f) => eprintln!(
                        "{name}/{preset}/tol{tol}: first frame {:.3} s, setup {:.3} s",
                        f.seconds, f.setup_seconds
                    ),
                    Err(e) => {
                        eprintln!("{name}/{preset}/tol{tol}: skipped: {e}");
                        continue;
                    }
                }
                g.bench_function(format!("{name}/{preset}/tol{tol}"), |b| b.iter(|| renderers.render(&p, &m).unwrap()));
            }
        }
    }
    g.finish();
}

criterion_group!(benches, frames);
criterion_main!(benches);
