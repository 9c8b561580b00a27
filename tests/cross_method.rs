//! Every method against every other on the same scenes (neghip, hipip, the CT head at 128×128×113;
//! 128², orthographic and perspective, τ ∈ {0, 0.1}), validation on. The matrix is printed (run with
//! `--nocapture`; `bonvol sweep --matrix` prints the same for any scene).
//!
//! Bounds. Each method has an RMS bound against the `cpu` image of the same setting, justified where
//! the method is tested alone: `gpu` 5e−4 (the same algorithm in f32 on another compiler;
//! tests/gpu.rs), `projection-preint` 6e−3 and `projection` 4e−2 (tests/projection.rs),
//! `slicing` 5e−3 (tests/slicing.rs). `cpu-grid` and `slicing` have no tolerance, so at τ = 0.1
//! they also differ from `cpu` by the selection's own error, which is allowed 5e−3 (measured ≤ 1e−3
//! on these scenes, whose tolerance barely coarsens the selection). RMS is a norm, so a pair's
//! difference is bounded by the sum of its two methods' bounds; every pair is held to that sum, and
//! each method to its own bound. Max errors are held only where they are meaningful: `gpu` against
//! `cpu` within 4/255 (elsewhere a few pixels on sharp transfer-function edges dominate).

mod common;

use bonvol::camera::Projection;
use bonvol::compare::compare;
use bonvol::framebuffer::Framebuffer;
use bonvol::gpu::ContextOptions;
use bonvol::render::{Method, Renderers};
use bonvol::scene::Scene;

/// RMS bound of a method against `cpu` at the same setting.
fn bound(method: &str, tolerance: f32) -> f64 {
    let selection = if tolerance > 0.0 { 5e-3 } else { 0.0 };
    match method {
        "cpu" => 0.0,
        "cpu-grid" => 1e-4 + selection,
        "gpu" => 5e-4,
        "projection" => 4e-2,
        "projection-preint" => 6e-3,
        "slicing" => 5e-3 + selection,
        _ => unreachable!(),
    }
}

fn scene(name: &str, projection: Projection, tolerance: f32) -> Scene {
    let mut s = Scene::load(name).unwrap();
    s.data.dataset = s.data.dataset.map(|d| common::dataset(&d).display().to_string());
    s.data.downsample_xy = name == "cthead";
    s.image.width = 128;
    s.image.height = 128;
    s.camera.projection = projection;
    s.selection.tolerance = tolerance;
    s
}

#[test]
fn every_pair_of_methods_agrees_within_its_bound() {
    let mut renderers = Renderers::new(ContextOptions { validation: true, ..Default::default() }, None);
    let mut failures = Vec::new();
    for name in ["neghip", "hipip", "cthead"] {
        for projection in [Projection::Ortho, Projection::Persp] {
            for tolerance in [0.0, 0.1] {
                let p = scene(name, projection, tolerance).prepare().unwrap();
                let images: Vec<(&str, Framebuffer)> = Method::NAMES
                    .iter()
                    .map(|&m| {
                        let frame =
                            renderers.render(&p, &Method::parse(m).unwrap()).unwrap_or_else(|e| panic!("{m}: {e}"));
                        assert!(frame.image.all_finite(), "{name} {m}: NaN or Inf");
                        (m, frame.image)
                    })
                    .collect();
                let what = format!("{name} {projection:?} τ = {tolerance}");
                let mut table = format!("{what}: RMS (max)\n{:>18}", "");
                for (m, _) in &images {
                    table += &format!("{m:>18}");
                }
                for (a, fa) in &images {
                    table += &format!("\n{a:>18}");
                    for (b, fb) in &images {
                        let m = compare(fa, fb).unwrap();
                        table += &format!("{:>18}", format!("{:.1e} ({:.2})", m.rms, m.max));
                        let limit = bound(a, tolerance) + bound(b, tolerance);
                        if m.rms > limit {
                            failures.push(format!("{what}: {a} vs {b}: rms {:.2e} > {limit:.1e}", m.rms));
                        }
                        if (*a, *b) == ("cpu", "gpu") && m.max > 4.0 / 255.0 {
                            failures.push(format!("{what}: gpu max {:.3} > 4/255", m.max));
                        }
                    }
                }
                eprintln!("{table}\n");
            }
        }
    }
    let messages = renderers.validation_messages();
    assert!(messages.is_empty(), "validation messages: {messages:#?}");
    assert!(failures.is_empty(), "{failures:#?}");
}
