//! Every method against every other on the same scenes (neghip, hipip, the CT head at 128×128×113;
//! 128², orthographic and perspective), validation on, at two settings: the exact selection (the
//! paper's rule at τ = 0) and an optical target of E = 0.1 image RMS, where at least half of the
//! drawn volume is coarse, so the constant and trilinear paths of every renderer that draws the
//! selection are compared too. The matrix is printed (run with `--nocapture`; `bonvol sweep --matrix`
//! prints the same for any scene).
//!
//! Bounds. Each method has an RMS bound against the `cpu` image of the same setting, justified where
//! the method is tested alone: `gpu` 5e−4 (the same algorithm in f32 on another compiler;
//! tests/gpu.rs), `projection-preint` 6e−3 and `projection` 4e−2 (tests/projection.rs),
//! `slicing` 5e−3 (tests/slicing.rs), `cpu-grid` 1e−4. `cpu-grid` and `slicing` have no error control
//! and are compared at the exact setting only; at the coarse one `cpu` is held to the exact `cpu` image
//! within the target. RMS is a norm, so a pair's difference is bounded by the sum of its two methods'
//! bounds; every pair is held to that sum. Max errors are held only where they are meaningful: `gpu`
//! against `cpu` within 4/255 (elsewhere a few pixels on sharp transfer-function edges dominate).

mod common;

use bonvol::camera::Projection;
use bonvol::compare::compare;
use bonvol::framebuffer::Framebuffer;
use bonvol::gpu::ContextOptions;
use bonvol::render::{Method, Renderers};
use bonvol::scene::Scene;

/// RMS bound of a method against `cpu` at the same setting.
fn bound(method: &str) -> f64 {
    match method {
        "cpu" => 0.0,
        "cpu-grid" => 1e-4,
        "gpu" => 5e-4,
        "projection" => 4e-2,
        "projection-preint" => 6e-3,
        "slicing" => 5e-3,
        _ => unreachable!(),
    }
}

/// The coarse setting's target image RMS.
const TARGET: f32 = 0.1;

fn scene(name: &str, projection: Projection, coarse: bool) -> Scene {
    let mut s = Scene::load(name).unwrap();
    s.data.dataset = s.data.dataset.map(|d| common::dataset(&d).display().to_string());
    s.data.downsample_xy = name == "cthead";
    s.image.width = 128;
    s.image.height = 128;
    s.camera.projection = projection;
    if coarse {
        s.selection.use_optical_target(TARGET);
    } else {
        s.selection.use_paper_rule(0.0);
    }
    s
}

#[test]
fn every_pair_of_methods_agrees_within_its_bound() {
    let mut renderers = Renderers::new(ContextOptions { validation: true, ..Default::default() }, None);
    let mut failures = Vec::new();
    for name in ["neghip", "hipip", "cthead"] {
        for projection in [Projection::Ortho, Projection::Persp] {
            let mut exact_cpu = None;
            for coarse in [false, true] {
                let p = scene(name, projection, coarse).prepare().unwrap();
                let what = format!("{name} {projection:?} {}", p.scene.selection.label());
                let images: Vec<(&str, Framebuffer)> = Method::NAMES
                    .iter()
                    .filter(|&&m| !coarse || Method::parse(m).unwrap().uses_selection())
                    .map(|&m| {
                        let frame =
                            renderers.render(&p, &Method::parse(m).unwrap()).unwrap_or_else(|e| panic!("{m}: {e}"));
                        assert!(frame.image.all_finite(), "{name} {m}: NaN or Inf");
                        (m, frame.image)
                    })
                    .collect();
                if coarse {
                    let c = p.selection.counts();
                    let fraction = c.coarse_cells as f64 / c.drawn_cells as f64;
                    assert!(fraction >= 0.5, "{what}: only {fraction:.2} of the drawn volume is coarse");
                    let m = compare(exact_cpu.as_ref().unwrap(), &images[0].1).unwrap();
                    assert!(m.rms > 0.0 && m.rms <= TARGET as f64, "{what}: rms {} against exact", m.rms);
                } else {
                    exact_cpu = Some(images[0].1.clone());
                }
                let mut table = format!("{what}: RMS (max)\n{:>18}", "");
                for (m, _) in &images {
                    table += &format!("{m:>18}");
                }
                for (a, fa) in &images {
                    table += &format!("\n{a:>18}");
                    for (b, fb) in &images {
                        let m = compare(fa, fb).unwrap();
                        table += &format!("{:>18}", format!("{:.1e} ({:.2})", m.rms, m.max));
                        let limit = bound(a) + bound(b);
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
