//! The CPU reference ray caster: closed-form cases, the chord invariant, `cpu` against `cpu-grid`,
//! error control, convergence of the accurate integrator, and determinism.

mod common;

use bonvol::camera::{Projection, Ray};
use bonvol::compare::compare;
use bonvol::cpu::{render, replay, segment_lengths, table_segments, CpuMethod};
use bonvol::framebuffer::Framebuffer;
use bonvol::optics::Integrator;
use bonvol::scene::{Prepared, Scene, TransferSpec};
use glam::Vec3;

fn scene(data: &str, size: u32) -> Scene {
    let mut s = Scene::default();
    if data.contains(':') || bonvol::volume::synthetic::Synthetic::parse(data).is_ok() {
        s.data.synthetic = Some(data.into());
    } else {
        s.data.dataset = Some(common::dataset(data).display().to_string());
    }
    s.image.width = size;
    s.image.height = size;
    s
}

fn draw(s: &Scene, method: CpuMethod) -> Framebuffer {
    let p = s.prepare().unwrap();
    let (fb, counts, _) = render(&p, method, None);
    assert!(fb.all_finite(), "NaN or Inf in the framebuffer");
    assert_eq!(counts.rays, (fb.width * fb.height) as u64);
    fb
}

/// A constant volume seen along an axis: every ray through it crosses the same slab.
#[test]
fn constant_slab_closed_form() {
    let mut s = scene("constant:9x9x9", 32);
    s.transfer =
        Some(TransferSpec { points: vec![[0.0, 0.2, 0.6, 0.4, 0.25], [1.0, 0.2, 0.6, 0.4, 0.25]], normalized: false });
    s.camera.azimuth = 0.0;
    s.camera.elevation = 0.0;
    s.image.background = [0.1, 0.1, 0.1];
    for integrator in [Integrator::Accurate, Integrator::Fast, Integrator::Paper] {
        s.render.integrator = integrator;
        let fb = draw(&s, CpuMethod::Tree);
        let alpha = 1.0 - 0.75f64.powi(8); // 8 cells of unit spacing
        let p = fb.get(16, 16);
        assert!((p[3] as f64 - alpha).abs() < 1e-6, "{integrator:?}: alpha {} vs {alpha}", p[3]);
        for (c, k) in [0.2, 0.6, 0.4].iter().enumerate() {
            let want = k * alpha + (1.0 - alpha) * 0.1;
            assert!((p[c] as f64 - want).abs() < 1e-6, "channel {c}: {} vs {want}", p[c]);
        }
        assert_eq!(fb.get(0, 0)[3], 0.0, "outside the volume: background only");
    }
}

/// The sum of segment lengths along a ray equals its chord through the box.
#[test]
fn segments_tile_the_chord() {
    for spec in ["odd:17x5x129", "sphere:33", "slab:12x9x2", "hipip-like:20x21x22"] {
        let mut s = scene(spec, 8);
        s.selection.use_paper_rule(0.05);
        // A faint transfer function, so no ray terminates early (the derived default makes a
        // sphere's core opaque), with the lowest tenth transparent so regions are skipped too.
        let points = vec![[0.0, 1.0, 1.0, 1.0, 0.0], [0.1, 1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0, 0.02]];
        s.transfer = Some(bonvol::scene::TransferSpec { points, normalized: true });
        let p = s.prepare().unwrap();
        let lo = p.world.to_world(Vec3::ZERO);
        let hi = p.world.to_world(Vec3::from(p.tree.cells().map(|c| c as f32)));
        let mid = 0.5 * (lo + hi);
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let rays = [
            // Axis-parallel, through cell vertices and edges.
            Ray { origin: v(lo.x + 1.0, lo.y - 5.0, lo.z + (hi.z - lo.z).min(2.0) * 0.5), dir: Vec3::Y },
            Ray { origin: v(lo.x - 3.0, mid.y, mid.z), dir: Vec3::X },
            Ray { origin: v(lo.x + 2.0, lo.y + 1.0, hi.z + 4.0), dir: -Vec3::Z },
            // Diagonal through vertices.
            Ray { origin: lo - Vec3::ONE, dir: Vec3::ONE.normalize() },
            Ray { origin: hi + Vec3::ONE, dir: -Vec3::ONE.normalize() },
            // Grazing a face, and along a face.
            Ray { origin: v(lo.x - 1.0, lo.y, mid.z), dir: v(1.0, 0.0, 0.3).normalize() },
            Ray { origin: v(mid.x, lo.y, lo.z - 1.0), dir: v(0.2, 0.0, 1.0).normalize() },
            // Starting exactly on a face, ±0.0 components.
            Ray { origin: v(lo.x, mid.y + 0.3, mid.z + 0.1), dir: v(1.0, -0.0, 0.0) },
            Ray { origin: v(mid.x + 0.25, hi.y, mid.z), dir: v(-0.0, -1.0, 0.0) },
            // From inside the volume (a perspective camera inside).
            Ray { origin: mid + v(0.3, 0.1, 0.2), dir: v(0.3, -0.5, 0.8).normalize() },
            Ray { origin: mid, dir: v(-0.7, 0.1, -0.2).normalize() },
        ];
        for (k, r) in rays.iter().enumerate() {
            for m in [CpuMethod::Tree, CpuMethod::Descent, CpuMethod::Grid] {
                let (sum, chord) = segment_lengths(&p, m, r);
                assert!(sum.is_finite() && chord.is_finite());
                assert!(
                    (sum - chord).abs() <= 1e-5 * chord.max(1.0),
                    "{spec} ray {k} {m:?}: segments {sum} vs chord {chord}"
                );
                assert!(chord > 0.0, "{spec} ray {k} misses the volume");
            }
        }
    }
}

/// At τ = 0 only exact fits replace cells, so the hierarchy draws what the grid draws.
#[test]
fn tree_equals_grid_at_zero_tolerance() {
    for (name, size) in [("neghip", 96), ("hipip", 96), ("cthead", 64)] {
        for projection in [Projection::Ortho, Projection::Persp] {
            let mut s = common::preset(name, size);
            s.camera.projection = projection;
            let a = draw(&s, CpuMethod::Tree);
            let b = draw(&s, CpuMethod::Grid);
            let m = compare(&a, &b).unwrap();
            assert!(m.rms < 1e-4, "{name} {projection:?}: rms {}", m.rms);
            assert!(a.pixels.iter().any(|p| p[3] > 0.1), "{name}: an empty image proves nothing");
        }
    }
}

/// The brick walk is the descent from the root, segment for segment: the same image bit for bit
/// and the same cells integrated, with coarse regions (τ > 0) spanning bricks, a clip box cutting
/// through them, and rays straight on, oblique and in perspective.
#[test]
fn brick_walk_is_the_descent() {
    for (name, size) in [("neghip", 64), ("cthead", 48), ("hipip", 48)] {
        let cells = common::preset(name, size).prepare().unwrap().tree.cells().map(|c| c as f32);
        // A box off the centre, its faces through cells.
        let at = [0.17, 0.31, 0.23, 0.83, 0.71, 0.87];
        let clip: [f32; 6] = std::array::from_fn(|k| at[k] * cells[k % 3]);
        for (tolerance, clip) in [(0.0, None), (0.1, None), (0.3, Some(clip))] {
            for (projection, azimuth, elevation) in
                [(Projection::Ortho, 0.0, 0.0), (Projection::Ortho, 33.0, -21.0), (Projection::Persp, 15.0, 40.0)]
            {
                let mut s = common::preset(name, size);
                s.selection.use_paper_rule(tolerance);
                s.selection.clip = clip;
                (s.camera.projection, s.camera.azimuth, s.camera.elevation) = (projection, azimuth, elevation);
                let p = s.prepare().unwrap();
                let (bricks, a, _) = render(&p, CpuMethod::Tree, None);
                let (descent, b, _) = render(&p, CpuMethod::Descent, None);
                let case = format!("{name} τ {tolerance} {projection:?} {azimuth} {elevation}");
                assert!(bricks.pixels == descent.pixels, "{case}: the images differ");
                assert_eq!((a.segments, a.cells), (b.segments, b.cells), "{case}: different work");
                // Bricks and nodes entered against nodes: the brick walk ran, not the descent.
                assert_ne!(a.regions, b.regions, "{case}: the same visits");
                assert!(bricks.pixels.iter().any(|p| p[3] > 0.1), "{case}: an empty image proves nothing");
            }
        }
    }
}

/// Image error against τ = 0 does not decrease as τ rises.
#[test]
fn error_grows_with_tolerance() {
    for name in ["neghip", "cthead"] {
        let mut s = common::preset(name, 64);
        let reference = draw(&s, CpuMethod::Tree);
        let mut last = 0.0;
        for t in [0.01, 0.1, 0.3, 0.7] {
            s.selection.use_paper_rule(t);
            let rms = compare(&reference, &draw(&s, CpuMethod::Tree)).unwrap().rms;
            assert!(rms >= last - 1e-7, "{name}: rms {rms} at τ = {t} below {last}");
            last = rms;
        }
        assert!(last > 1e-4, "{name}: τ = 0.7 should change the image (rms {last})");
    }
}

/// Halving the accurate integrator's tolerance changes a neghip image by < 1e−4 RMS.
#[test]
fn accurate_integrator_converges() {
    let mut s = common::preset("neghip", 96);
    s.render.integrator = Integrator::Accurate;
    let a = draw(&s, CpuMethod::Tree);
    s.render.tolerance *= 0.5;
    let b = draw(&s, CpuMethod::Tree);
    let m = compare(&a, &b).unwrap();
    assert!(m.rms < 1e-4, "rms {} when halving the tolerance", m.rms);
    // And the paper's integrator is measurably different from the reference.
    s.render.integrator = Integrator::Paper;
    assert!(compare(&a, &draw(&s, CpuMethod::Tree)).unwrap().rms > 1e-3);
}

/// The fast integrator stays within 2e−4 RMS of the accurate one and is not the accurate one:
/// table lookups per piece unshaded; shaded, accurate's bisection at the fast integrator's
/// tolerance for halves — exactly `accurate` run at that tolerance.
#[test]
fn fast_integrator_is_close_to_accurate() {
    for (name, shaded) in [("neghip", false), ("hipip", true), ("neghip", true), ("cthead-bone", false)] {
        let mut s = common::preset(name, 96);
        s.shading.enabled = shaded;
        s.render.integrator = Integrator::Accurate;
        let exact = draw(&s, CpuMethod::Tree);
        s.render.integrator = Integrator::Fast;
        let fast = draw(&s, CpuMethod::Tree);
        let m = compare(&exact, &fast).unwrap();
        eprintln!("{name} shaded {shaded}: fast vs accurate rms {:.1e} max {:.1e}", m.rms, m.max);
        assert!(m.rms > 0.0 && m.rms < 2e-4, "{name} shaded {shaded}: rms {}", m.rms);
        if shaded {
            let tolerance = s.prepare().unwrap().optics.bisection_tolerance();
            assert!(tolerance > s.render.tolerance, "{name}: fast bisects looser than accurate");
            s.render.integrator = Integrator::Accurate;
            s.render.tolerance = tolerance;
            assert_eq!(
                compare(&draw(&s, CpuMethod::Tree), &fast).unwrap().max,
                0.0,
                "{name}: shaded fast is accurate at {tolerance}"
            );
        }
    }
}

/// The segments a frame hands the optics' table are what its rays integrate: replayed, every
/// recorded ray gives its pixel's opacity and colour bit for bit, and every pixel left out is
/// transparent — on an oblique view, where cells have turning points and segments of every length,
/// with early termination on, so a ray's recording ends where the ray stopped.
#[test]
fn replayed_table_segments_give_the_frame() {
    for name in ["neghip", "cthead-bone"] {
        let mut s = common::preset(name, 64);
        s.camera.azimuth = 30.0;
        s.camera.elevation = 25.0;
        s.render.integrator = Integrator::Fast;
        s.shading.enabled = false;
        let p = s.prepare().unwrap();
        let (fb, counts, _) = render(&p, CpuMethod::Tree, None);
        let rays = table_segments(&p);
        let recorded: usize = rays.iter().map(|(_, c)| c.len()).sum();
        assert_eq!(recorded as u64, counts.segments, "{name}: every segment of the frame goes through the table");
        assert!(rays.iter().flat_map(|(_, c)| c).any(|c| !c.continues), "{name}: some segments start afresh");
        assert!(rays.iter().flat_map(|(_, c)| c).any(|c| c.field.extrema().1 > 0), "{name}: some fields turn");
        let mut drawn = vec![false; fb.pixels.len()];
        for (k, segments) in &rays {
            drawn[*k] = true;
            let a = replay(&p.optics, segments);
            let bg = p.background;
            let px = fb.pixels[*k];
            assert_eq!(px[3], a.alpha, "{name}: pixel {k} opacity");
            for c in 0..3 {
                assert_eq!(px[c], a.rgb[c] + (1.0 - a.alpha) * bg[c], "{name}: pixel {k} channel {c}");
            }
        }
        assert!(fb.pixels.iter().zip(&drawn).all(|(px, &d)| d || px[3] == 0.0), "{name}: a pixel drawn unrecorded");
        assert!(rays.len() > fb.pixels.len() / 10, "{name}: the view draws a good part of the image");
    }
}

/// The reference has no early termination; the default's (0.999) changes a pixel by at most its
/// documented bound, 1 − termination per channel, and does change some (it is not a no-op here).
#[test]
fn early_termination_error_is_bounded() {
    let mut moved = 0.0f32;
    for name in ["cthead-bone", "neghip"] {
        let s = common::preset(name, 96).reference();
        assert_eq!(s.render.termination, 1.0);
        let exact = draw(&s, CpuMethod::Tree);
        let mut t = s.clone();
        t.render.termination = 0.999;
        let cut = draw(&t, CpuMethod::Tree);
        let worst = exact
            .pixels
            .iter()
            .zip(&cut.pixels)
            .flat_map(|(a, b)| (0..4).map(|c| (a[c] - b[c]).abs()))
            .fold(0.0, f32::max);
        eprintln!("{name}: termination 0.999 moves a channel by {worst:.2e}");
        assert!(worst <= 1e-3 + 1e-6, "{name}: {worst}");
        moved = moved.max(worst);
    }
    assert!(moved > 0.0, "no ray terminated early: the bound was not exercised");
}

/// Odd dims and one-cell slabs, orthographic and perspective, shaded and unshaded.
#[test]
fn odd_dims_slabs_shading_and_perspective() {
    for spec in ["odd:17x5x129", "slab:40x33x2"] {
        for projection in [Projection::Ortho, Projection::Persp] {
            for shaded in [false, true] {
                let mut s = scene(spec, 48);
                s.camera.projection = projection;
                s.camera.elevation = 35.0;
                s.shading.enabled = shaded;
                let a = draw(&s, CpuMethod::Tree);
                let b = draw(&s, CpuMethod::Grid);
                let m = compare(&a, &b).unwrap();
                assert!(m.rms < 1e-4, "{spec} {projection:?} shaded {shaded}: rms {}", m.rms);
                assert!(a.pixels.iter().filter(|p| p[3] > 0.02).count() > 100, "{spec}: nearly empty image");
            }
        }
    }
}

#[test]
fn shading_changes_the_image() {
    let mut s = common::preset("neghip", 48);
    // The same bisection with and without shading (the fast integrator bisects only shaded pieces).
    s.render.integrator = Integrator::Accurate;
    let plain = draw(&s, CpuMethod::Tree);
    s.shading.enabled = true;
    let lit = draw(&s, CpuMethod::Tree);
    assert!(compare(&plain, &lit).unwrap().rms > 1e-3);
    // Same opacity: shading changes colour only.
    let da: f32 = plain.pixels.iter().zip(&lit.pixels).map(|(a, b)| (a[3] - b[3]).abs()).fold(0.0, f32::max);
    assert!(da < 1e-6, "alpha changed by {da}");
}

#[test]
fn same_image_for_any_thread_count() {
    let p: Prepared = common::preset("hipip", 40).prepare().unwrap();
    let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().unwrap();
    let one = render(&p, CpuMethod::Tree, Some(&pool(1))).0;
    for n in [2, 7] {
        assert_eq!(render(&p, CpuMethod::Tree, Some(&pool(n))).0, one, "{n} threads");
    }
    let two = pool(2);
    for run in 0..2 {
        assert_eq!(render(&p, CpuMethod::Tree, Some(&two)).0, one, "run {run} on one pool");
    }
}

/// Central-difference gradients equal the model's on linear data (both are the exact gradient), and
/// depth attenuation darkens colour without touching opacity.
#[test]
fn gradient_sources_and_depth_cue() {
    use bonvol::optics::GradientSource;
    let mut s = scene("linear-ramp:12x10x9", 32);
    s.shading.enabled = true;
    let model = draw(&s, CpuMethod::Tree);
    s.shading.gradient = GradientSource::CentralDifference;
    let cd = draw(&s, CpuMethod::Tree);
    assert!(compare(&model, &cd).unwrap().max < 1e-5, "rms {}", compare(&model, &cd).unwrap().rms);
    s.shading.enabled = false;
    let plain = draw(&s, CpuMethod::Tree);
    s.render.depth_cue = 0.8;
    let cued = draw(&s, CpuMethod::Tree);
    let lit: Vec<usize> = (0..plain.pixels.len()).filter(|&k| plain.pixels[k][3] > 0.05).collect();
    assert!(!lit.is_empty());
    for &k in &lit {
        let (a, b) = (plain.pixels[k], cued.pixels[k]);
        assert!((a[3] - b[3]).abs() < 1e-6 && b[0] < a[0] && b[1] <= a[1], "pixel {k}: {a:?} vs {b:?}");
    }
}

/// A new camera on a prepared scene draws what a scene prepared with that camera draws, shading
/// included: the light is given in camera space and turns with it.
#[test]
fn a_turned_camera_draws_what_a_fresh_scene_draws() {
    let mut s = common::preset("hipip", 48);
    s.shading.enabled = true;
    let mut p = s.prepare().unwrap();
    let mut turned = s.clone();
    turned.camera.azimuth += 70.0;
    turned.camera.elevation -= 30.0;
    p.set_camera(turned.camera.clone(), turned.image.clone());
    let (moved, _, _) = render(&p, CpuMethod::Tree, None);
    let (fresh, _, _) = render(&turned.prepare().unwrap(), CpuMethod::Tree, None);
    let m = compare(&fresh, &moved).unwrap();
    assert!(m.max == 0.0, "turning a prepared scene's camera: rms {} max {}", m.rms, m.max);
}
