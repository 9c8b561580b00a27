//! Tree build and selection on the paper's datasets (cthead 256×256×113, neghip 64³): the paper's
//! rule from the tree alone, and the optical rule as the viewer re-runs it on a transfer-function
//! edit (the preset scene's, at E = 0).
//! Reads the shared data folder (`BONVOL_DATA`, else `../shared/data`); run with `cargo bench`.

mod common;

use bonvol::scene::Scene;
use bonvol::selection::{Selection, SelectionParams};
use bonvol::tree::BonTree;
use common::data_root;
use criterion::{criterion_group, criterion_main, Criterion};

fn dataset(name: &str) -> bonvol::volume::Volume {
    let p = data_root().join(name);
    assert!(p.is_dir(), "benchmark data {} not found: set BONVOL_DATA to the shared data folder", p.display());
    bonvol::io::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn tree(c: &mut Criterion) {
    let mut g = c.benchmark_group("tree");
    g.sample_size(10);
    for name in ["neghip", "cthead"] {
        let v = dataset(name);
        g.bench_function(format!("build/{name}"), |b| b.iter(|| BonTree::build(&v, 0, None).unwrap()));
        let t = BonTree::build(&v, 0, None).unwrap();
        let frame = v.frame(0).unwrap();
        g.bench_function(format!("select_0.15/{name}"), |b| {
            b.iter(|| Selection::new(&t, frame, v.dims(), SelectionParams { tolerance: 0.15, ..Default::default() }))
        });
        let mut scene = Scene::load(name).unwrap();
        scene.data.dataset = Some(data_root().join(name).display().to_string());
        scene.selection.use_optical_target(0.0);
        let mut p = scene.prepare().unwrap_or_else(|e| panic!("{e}"));
        let spec = scene.selection.clone();
        g.bench_function(format!("select_optical/{name}"), |b| b.iter(|| p.set_selection(spec.clone())));
    }
    g.finish();
}

criterion_group!(benches, tree);
criterion_main!(benches);
