//! The fast integrator alone: every segment one frame of the CT head and neghip presets hands the
//! optics' table (`bonvol::cpu::table_segments`; τ = 0, unshaded, 512² unless `BONVOL_BENCH_SIZE`),
//! replayed ray by ray as the frame integrated them. A frame's time moves by
//! up to ±25 % from run to run on a shared 2-core machine, and the integrator is about half of it;
//! replayed on one thread with nothing else in between it is far steadier, so a change to the
//! integrator can be judged here before it is judged in a frame. Reads the shared data folder
//! (`BONVOL_DATA`, else `../shared/data`).

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn prepared(preset: &str, size: u32) -> bonvol::scene::Prepared {
    let mut s = common::preset(preset, size);
    s.selection.use_paper_rule(0.0);
    s.render.integrator = bonvol::optics::Integrator::Fast;
    s.shading.enabled = false;
    s.prepare().unwrap_or_else(|e| panic!("{e}"))
}

fn replays(c: &mut Criterion) {
    let size: u32 = std::env::var("BONVOL_BENCH_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(512);
    let mut g = c.benchmark_group(format!("integration_{size}"));
    g.sample_size(10);
    for preset in ["cthead", "neghip"] {
        let p = prepared(preset, size);
        let rays = bonvol::cpu::table_segments(&p);
        let segments: usize = rays.iter().map(|(_, c)| c.len()).sum();
        eprintln!("{preset}: {} rays, {segments} segments", rays.len());
        g.throughput(Throughput::Elements(segments as u64));
        g.bench_function(preset, |b| {
            b.iter(|| rays.iter().map(|(_, segments)| bonvol::cpu::replay(&p.optics, segments).alpha).sum::<f32>())
        });
    }
    g.finish();
}

criterion_group!(benches, replays);
criterion_main!(benches);
