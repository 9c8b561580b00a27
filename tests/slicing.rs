//! 3-D texture slicing against the CPU reference, with validation on.
//!
//! Bounds: slicing integrates the same optical model as the ray caster but samples it on slabs
//! half a voxel thick (by default, whatever the view), so post-classification
//! carries the midpoint rule's O(Δ²) error plus 12-bit quantisation, and pre-integration the error
//! of treating the field as linear across one slab; both stay within a few 1e−3 RMS of the
//! reference on these datasets. Pre-classification interpolates colour, the error the paper's §7.1
//! blames, and is an order of magnitude worse.

mod common;

use common::with_gpu;

use bonvol::camera::Projection;
use bonvol::compare::{compare, Metrics};
use bonvol::cpu::{render, CpuMethod};
use bonvol::framebuffer::Framebuffer;
use bonvol::gpu::slicing::{Classify, SliceOptions, SliceTimes, Slicer, TextureFormat};
use bonvol::gpu::Context;
use bonvol::scene::{Prepared, Scene, TransferSpec};

/// One frame of a new slicer.
fn slicing(ctx: &Context, p: &Prepared, opts: &SliceOptions) -> (Framebuffer, SliceTimes) {
    Slicer::new(ctx).unwrap().render(p, opts).unwrap_or_else(|e| panic!("{e}"))
}

fn slice(ctx: &Context, p: &Prepared, texture: TextureFormat, classify: Classify) -> Framebuffer {
    let (fb, _) = slicing(ctx, p, &SliceOptions { texture, classify, ..Default::default() });
    assert!(fb.all_finite());
    fb
}

fn against_cpu(ctx: &Context, p: &Prepared, texture: TextureFormat, classify: Classify) -> Metrics {
    let (cpu, _, _) = render(p, CpuMethod::Tree, None);
    compare(&cpu, &slice(ctx, p, texture, classify)).unwrap()
}

/// A generated dataset under transfer-function `points` (data units), at 64².
fn synthetic(spec: &str, points: Vec<[f32; 5]>) -> Scene {
    let mut s = Scene::default();
    s.data.synthetic = Some(spec.into());
    s.transfer = Some(TransferSpec { points, normalized: false });
    s.image.width = 64;
    s.image.height = 64;
    s
}

/// RMS against `exact` of slicing with an `f32` texture and `slices` slices.
fn float_slices_rms(ctx: &Context, exact: &Framebuffer, p: &Prepared, classify: Classify, slices: u32) -> f64 {
    let opts = SliceOptions { texture: TextureFormat::R32F, classify, slices: Some(slices), ..Default::default() };
    compare(exact, &slicing(ctx, p, &opts).0).unwrap().rms
}

#[test]
fn post_and_preint_track_the_reference() {
    with_gpu(|ctx| {
        for name in ["neghip", "hipip", "cthead-bone"] {
            for projection in [Projection::Ortho, Projection::Persp] {
                let mut s = common::preset(name, 128);
                s.camera.projection = projection;
                let p = s.prepare().unwrap();
                for classify in [Classify::Post, Classify::Preint] {
                    let m = against_cpu(ctx, &p, TextureFormat::R12, classify);
                    eprintln!("slicing {name} {projection:?} {classify:?}: rms {:.2e} max {:.2e}", m.rms, m.max);
                    assert!(m.rms < 5e-3, "{name} {projection:?} {classify:?}: rms {}", m.rms);
                }
            }
        }
    });
}

#[test]
fn preint_beats_post_beats_pre_on_hipip() {
    with_gpu(|ctx| {
        let p = common::preset("hipip", 128).prepare().unwrap();
        let rms = |c| against_cpu(ctx, &p, TextureFormat::R12, c).rms;
        let (pre, post, preint) = (rms(Classify::Pre), rms(Classify::Post), rms(Classify::Preint));
        eprintln!("hipip rms: pre {pre:.2e} post {post:.2e} preint {preint:.2e}");
        assert!(preint <= post && post <= pre, "pre {pre} post {post} preint {preint}");
    });
}

/// Pre-integration through the quadratic of three samples per slab (its faces and its middle)
/// against post-classification's midpoint sample, at the same slice counts, against the exact image:
/// at 32 slices at most half post's error, and below it at 64 and 128 (measured at 192², hipip:
/// 0.40, 0.26, 0.20 of post; cthead-bone: 0.37, 0.31, 0.53).
#[test]
fn preint_beats_post_at_a_given_slice_count() {
    with_gpu(|ctx| {
        for name in ["hipip", "cthead-bone"] {
            let s = common::preset(name, 96);
            let (exact, _, _) = render(&s.reference().prepare().unwrap(), CpuMethod::Tree, None);
            let p = s.prepare().unwrap();
            for (slices, ratio) in [(32, 0.5), (64, 1.0), (128, 1.0)] {
                let rms = |classify| float_slices_rms(ctx, &exact, &p, classify, slices);
                let (post, preint) = (rms(Classify::Post), rms(Classify::Preint));
                eprintln!("{name} {slices} slices: post {post:.2e} preint {preint:.2e}");
                assert!(preint <= ratio * post, "{name}, {slices} slices: preint {preint} against post {post}");
            }
        }
    });
}

/// A sphere's shell under a sharp opacity step (0 to 0.9 over 2 % of the range): pre-integration
/// converges as slices grow (a 256² table stopped at 6e−4 RMS from 128 slices on; 1024²: 5e−5) and
/// stays below post-classification at every count.
#[test]
fn preint_converges_on_a_sharp_step() {
    with_gpu(|ctx| {
        let step = vec![
            [0.0, 0.2, 0.4, 1.0, 0.0],
            [0.48, 0.2, 0.4, 1.0, 0.0],
            [0.5, 1.0, 0.6, 0.2, 0.9],
            [1.0, 1.0, 0.9, 0.2, 0.9],
        ];
        let s = synthetic("sphere", step);
        let (exact, _, _) = render(&s.reference().prepare().unwrap(), CpuMethod::Tree, None);
        let p = s.prepare().unwrap();
        let rms = |classify, slices| float_slices_rms(ctx, &exact, &p, classify, slices);
        let mut last = f64::INFINITY;
        for slices in [32, 128, 512] {
            let (post, preint) = (rms(Classify::Post, slices), rms(Classify::Preint, slices));
            eprintln!("sharp sphere, {slices} slices: post {post:.2e} preint {preint:.2e}");
            assert!(preint <= post && preint <= last, "{slices} slices: preint {preint}, post {post}, before {last}");
            last = preint;
        }
        assert!(last <= 2e-4, "512 slices: preint {last}");
    });
}

#[test]
fn eight_bits_band_where_twelve_do_not() {
    with_gpu(|ctx| {
        let p = common::preset("cthead-bone", 96).prepare().unwrap();
        let r8 = against_cpu(ctx, &p, TextureFormat::R8, Classify::Post).rms;
        let r12 = against_cpu(ctx, &p, TextureFormat::R12, Classify::Post).rms;
        let r32 = against_cpu(ctx, &p, TextureFormat::R32F, Classify::Post).rms;
        eprintln!("cthead rms: r8 {r8:.2e} r12 {r12:.2e} r32f {r32:.2e}");
        assert!(r8 > r12, "r8 {r8} should be worse than r12 {r12}");
        assert!((r12 - r32).abs() < 0.5 * r12.max(r32), "12 bits are as good as float here: r12 {r12} r32f {r32}");
    });
}

#[test]
fn opacity_correction_is_independent_of_slice_count() {
    with_gpu(|ctx| {
        let s = synthetic("constant:20x20x20", vec![[0.0, 0.3, 0.6, 0.9, 0.08], [1.0, 0.3, 0.6, 0.9, 0.08]]);
        let p = s.prepare().unwrap();
        let draw = |n| slicing(ctx, &p, &SliceOptions { slices: Some(n), ..Default::default() }).0;
        let m = compare(&draw(100), &draw(200)).unwrap();
        assert!(m.rms < 1e-3, "doubling the slices changed a homogeneous slab by rms {}", m.rms);
        let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
        assert!(compare(&cpu, &draw(200)).unwrap().rms < 5e-3);
    });
}

#[test]
fn bricks_leave_no_seams() {
    with_gpu(|ctx| {
        for classify in [Classify::Post, Classify::Preint] {
            let p = common::preset("neghip", 64).prepare().unwrap();
            let whole = slicing(ctx, &p, &SliceOptions { classify, ..Default::default() });
            let bricked = slicing(ctx, &p, &SliceOptions { classify, budget_mib: Some(0.02), ..Default::default() });
            assert_eq!(whole.1.bricks, 1);
            assert!(
                bricked.1.bricks + bricked.1.bricks_skipped >= 8,
                "the budget should force bricks: {:?}",
                bricked.1
            );
            let m = compare(&whole.0, &bricked.0).unwrap();
            assert!(m.rms < 1e-4, "{classify:?}: seams, rms {}", m.rms);
        }
        // Few slices: a slab reaches several samples past a brick's cells, and its border covers it.
        let p = common::preset("neghip", 64).prepare().unwrap();
        let opts = |budget_mib| SliceOptions {
            classify: Classify::Preint,
            slices: Some(32),
            budget_mib,
            ..Default::default()
        };
        let (whole, bricked) = (slicing(ctx, &p, &opts(None)), slicing(ctx, &p, &opts(Some(0.02))));
        assert!(bricked.1.bricks + bricked.1.bricks_skipped >= 8, "{:?}", bricked.1);
        let m = compare(&whole.0, &bricked.0).unwrap();
        assert!(m.rms <= 1e-5, "preint at 32 slices: seams, rms {} max {}", m.rms, m.max);
        // Transparent bricks are skipped.
        let p = common::preset("cthead-bone", 32).prepare().unwrap();
        let t = slicing(ctx, &p, &SliceOptions { budget_mib: Some(0.5), ..Default::default() }).1;
        assert!(t.bricks_skipped > 0, "{t:?}");
    });
}

/// One bright voxel lands on the same pixels as in the ray caster: centroids within half a pixel.
#[test]
fn aligned_with_the_cpu_framebuffer() {
    with_gpu(|ctx| {
        let dir = tempfile::tempdir().unwrap();
        let mut raw = vec![0u8; 9 * 9 * 9];
        raw[3 + 9 * (5 + 9 * 4)] = 255; // off centre, so a flip or shift would show
        std::fs::write(dir.path().join("dot_9x9x9_uint8.raw"), &raw).unwrap();
        for projection in [Projection::Ortho, Projection::Persp] {
            let mut s = Scene::default();
            s.data.dataset = Some(dir.path().join("dot_9x9x9_uint8.raw").display().to_string());
            s.transfer = Some(TransferSpec {
                points: vec![[0.0, 1.0, 1.0, 1.0, 0.0], [255.0, 1.0, 1.0, 1.0, 0.9]],
                normalized: false,
            });
            s.camera.projection = projection;
            s.image.width = 64;
            s.image.height = 64;
            let p = s.prepare().unwrap();
            let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
            let gpu = slice(ctx, &p, TextureFormat::R32F, Classify::Post);
            let centroid = |fb: &Framebuffer| {
                let (mut sx, mut sy, mut sw) = (0.0f64, 0.0f64, 0.0f64);
                for j in 0..fb.height {
                    for i in 0..fb.width {
                        let a = fb.get(i, j)[3] as f64;
                        sx += a * (i as f64 + 0.5);
                        sy += a * (j as f64 + 0.5);
                        sw += a;
                    }
                }
                (sx / sw, sy / sw)
            };
            let (a, b) = (centroid(&cpu), centroid(&gpu));
            assert!((a.0 - b.0).abs() < 0.5 && (a.1 - b.1).abs() < 0.5, "{projection:?}: cpu {a:?} slicing {b:?}");
        }
    });
}

#[test]
fn shading_is_refused_clearly() {
    with_gpu(|ctx| {
        let mut s = common::preset("neghip", 16);
        s.shading.enabled = true;
        let e =
            Slicer::new(ctx).unwrap().render(&s.prepare().unwrap(), &SliceOptions::default()).unwrap_err().to_string();
        assert!(e.contains("does not shade"), "{e}");
    });
}

/// A slicer keeps its textures, tables and pipeline: a camera-only frame makes none of them (no
/// setup time) and draws what a new slicer draws; other options remake what they change.
#[test]
fn a_camera_only_frame_reuses_everything() {
    with_gpu(|ctx| {
        let s = common::preset("neghip", 48);
        let mut p = s.prepare().unwrap();
        let mut slicer = Slicer::new(ctx).unwrap();
        for classify in [Classify::Post, Classify::Preint] {
            let opts = SliceOptions { classify, ..Default::default() };
            let (_, first) = slicer.render(&p, &opts).unwrap();
            assert!(first.setup_seconds > 0.0 && first.table_seconds > 0.0, "{classify:?}: {first:?}");
            for turn in [25.0, 140.0] {
                let mut camera = s.camera.clone();
                camera.azimuth += turn;
                camera.elevation += 0.3 * turn;
                p.set_camera(camera, s.image.clone());
                let (image, t) = slicer.render(&p, &opts).unwrap();
                assert_eq!(t.setup_seconds, 0.0, "{classify:?}, turned {turn}°: {t:?}");
                assert!(t.blocks_skipped > 0, "neghip has empty blocks: {t:?}");
                assert_eq!(image, slicing(ctx, &p, &opts).0, "{classify:?}, turned {turn}°: reuse changed the image");
            }
        }
        let opts = SliceOptions { texture: TextureFormat::R8, ..Default::default() };
        let (image, t) = slicer.render(&p, &opts).unwrap();
        assert!(t.upload_seconds > 0.0, "a new texture format uploads: {t:?}");
        assert_eq!(image, slicing(ctx, &p, &opts).0);
    });
}
