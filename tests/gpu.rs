//! The Vulkan compute ray caster against the CPU reference, on lavapipe (or whatever device is
//! there), with the Khronos validation layer forced on: any warning or error — counted after the device
//! and instance are destroyed, when leaks are reported — fails the test. A machine without a Vulkan
//! device or without the layer fails here rather than skipping: CI installs both.

mod common;

use bonvol::camera::Projection;
use bonvol::compare::compare;
use bonvol::cpu::{render, CpuMethod};
use bonvol::gpu::raycast::GpuRaycaster;
use bonvol::gpu::{Context, ContextOptions};
use bonvol::optics::Integrator;
use bonvol::scene::{ImportanceSpec, Scene, TransferSpec};

/// Runs `f` with a validated context, then checks that validation stayed silent.
fn with_gpu(f: impl FnOnce(&GpuRaycaster)) {
    let ctx =
        Context::new(&ContextOptions { validation: true, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let messages = ctx.messages();
    {
        let caster = GpuRaycaster::new(&ctx);
        f(&caster);
    }
    drop(ctx);
    assert_eq!(messages.count(), 0, "validation messages: {:#?}", messages.texts());
}

fn scene(data: &str, size: u32) -> Scene {
    let mut s = match data {
        "hipip" | "neghip" | "cthead" => Scene::load(data).unwrap(),
        _ => Scene::default(),
    };
    match data {
        "hipip" | "neghip" | "cthead" => s.data.dataset = Some(common::dataset(data).display().to_string()),
        _ => s.data.synthetic = Some(data.to_string()),
    }
    if data == "cthead" {
        s.data.downsample_xy = true; // the paper's 128×128×113 head keeps the suite quick
    }
    if s.importance.is_none() {
        s.importance = Some(ImportanceSpec { points: vec![[0.0, 0.2], [0.5, 1.0], [1.0, 0.4]], normalized: true });
    }
    s.image.width = size;
    s.image.height = size;
    s
}

/// GPU and CPU images of one scene agree: RMS ≤ 5e−4 and max ≤ 4/255.
fn agree(g: &GpuRaycaster, s: &Scene, what: &str) {
    let p = s.prepare().unwrap();
    let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
    let (gpu, _) = g.render(&p).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(gpu.all_finite(), "{what}: NaN or Inf from the GPU");
    let m = compare(&cpu, &gpu).unwrap();
    eprintln!("gpu vs cpu: {what}: rms {:.2e} max {:.2e}", m.rms, m.max);
    assert!(m.rms <= 5e-4 && m.max <= 4.0 / 255.0, "{what}: rms {} max {}", m.rms, m.max);
}

#[test]
fn gpu_matches_cpu_across_datasets_error_settings_and_options() {
    with_gpu(|g| {
        for data in ["neghip", "hipip", "cthead", "odd:17x5x129", "slab:40x33x2", "step:16", "marschner-lobb"] {
            // The paper's rule exactly and coarse, and an optical target that draws coarse regions.
            for (paper, value) in [(true, 0.0), (true, 0.3), (false, 0.1)] {
                for imp in [false, true] {
                    let mut s = scene(data, 32);
                    if paper {
                        s.selection.use_paper_rule(value);
                    } else {
                        s.selection.use_optical_target(value);
                    }
                    s.selection.use_importance = imp;
                    agree(g, &s, &format!("{data} {} importance={imp}", s.selection.label()));
                }
            }
            for (projection, shaded, integrator) in [
                (Projection::Persp, false, Integrator::Accurate),
                (Projection::Ortho, false, Integrator::Fast),
                (Projection::Persp, true, Integrator::Fast),
                (Projection::Ortho, true, Integrator::Accurate),
                (Projection::Persp, true, Integrator::Accurate),
                (Projection::Ortho, false, Integrator::Paper),
                (Projection::Persp, true, Integrator::Paper),
            ] {
                let mut s = scene(data, 32);
                s.selection.use_optical_target(0.1);
                s.camera.projection = projection;
                s.shading.enabled = shaded;
                s.render.integrator = integrator;
                agree(g, &s, &format!("{data} {projection:?} shaded={shaded} {integrator:?}"));
            }
        }
    });
}

#[test]
fn ray_hard_cases_match_cpu() {
    with_gpu(|g| {
        for data in ["odd:17x5x129", "neghip"] {
            // Axis-parallel, face-diagonal and through-the-vertices views; straight down; inside.
            for (az, el, persp, distance) in [
                (0.0, 0.0, false, None),
                (90.0, 0.0, false, None),
                (45.0, 0.0, false, None),
                (45.0, 35.264_39, false, None),
                (0.0, 90.0, false, None),
                (0.0, 0.0, true, None),
                (30.0, 20.0, true, Some(0.3)),
                (200.0, -40.0, true, Some(0.05)),
            ] {
                let mut s = scene(data, 24);
                s.camera.azimuth = az;
                s.camera.elevation = el;
                s.camera.projection = if persp { Projection::Persp } else { Projection::Ortho };
                s.camera.distance = distance;
                agree(g, &s, &format!("{data} az {az} el {el} persp {persp} distance {distance:?}"));
            }
        }
        // Clip boxes cutting cells and coarse regions at fractional planes, and one whose cells
        // are all outside the drawn bricks but one slab.
        for clip in [[5.5, 0.0, 10.25, 50.0, 40.0, 63.0], [0.0, 30.0, 0.0, 64.0, 31.5, 64.0]] {
            let mut s = scene("neghip", 32);
            s.selection.use_optical_target(0.05);
            s.selection.clip = Some(clip);
            s.camera.azimuth = 35.0;
            s.camera.elevation = 25.0;
            s.camera.projection = Projection::Persp;
            agree(g, &s, &format!("neghip clip {clip:?}"));
        }
    });
}

/// A known pattern: each pixel (i, j) holds (i, j) — alignment and y orientation match the CPU
/// framebuffer's (row 0 at the top) exactly.
#[test]
fn readback_is_aligned_and_upright() {
    with_gpu(|g| {
        let p = scene("sphere:8", 13).prepare().unwrap();
        let mut s = scene("sphere:8", 13);
        s.image.height = 7;
        let p2 = s.prepare().unwrap();
        for p in [p, p2] {
            let fb = g.test_pattern(&p).unwrap();
            for j in 0..fb.height {
                for i in 0..fb.width {
                    assert_eq!(fb.get(i, j), [i as f32, j as f32, 0.0, 1.0]);
                }
            }
        }
        // And a real image is upright and unmirrored: a ramp opaque only where x + 2y + 3z is high
        // shows at the top right (high z up, high x right).
        let mut s = scene("linear-ramp:16", 16);
        s.camera.azimuth = 0.0;
        s.camera.elevation = 0.0;
        s.transfer = Some(bonvol::scene::TransferSpec {
            points: vec![[0.0, 1.0, 1.0, 1.0, 0.0], [0.8, 1.0, 1.0, 1.0, 0.0], [0.8, 1.0, 1.0, 1.0, 0.5]],
            normalized: true,
        });
        let p = s.prepare().unwrap();
        let (gpu, _) = g.render(&p).unwrap();
        let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
        assert!(gpu.get(11, 4)[3] > 0.1 && gpu.get(11, 9)[3] == 0.0 && gpu.get(4, 4)[3] == 0.0, "image is flipped");
        assert!(compare(&cpu, &gpu).unwrap().max <= 4.0 / 255.0);
    });
}

/// Many renders in one process, and contexts from several threads at once, stay validation-clean.
#[test]
fn many_renders_and_threads_stay_clean() {
    with_gpu(|g| {
        let p = scene("hipip-like:20", 16).prepare().unwrap();
        let first = g.render(&p).unwrap().0;
        for _ in 0..10 {
            assert_eq!(g.render(&p).unwrap().0, first, "deterministic run to run");
        }
    });
    let handles: Vec<_> = (0..3)
        .map(|k| {
            std::thread::spawn(move || {
                with_gpu(|g| {
                    let p = scene(&format!("sphere:{}", 9 + k), 12).prepare().unwrap();
                    for _ in 0..3 {
                        g.render(&p).unwrap();
                    }
                })
            })
        })
        .collect();
    for h in handles {
        h.join().expect("a thread's GPU work failed");
    }
}

/// The constants the GLSL mirrors of the optical model hard-code are the Rust ones.
#[test]
fn shader_constants_mirror_the_rust() {
    let read = |f: &str| std::fs::read_to_string(format!("{}/shaders/{f}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let opacity = read("include/opacity.glsl");
    assert!(opacity.contains("const float ALPHA_MAX = 1.0 - 1.0 / 1048576.0;"));
    assert_eq!(bonvol::transfer::ALPHA_MAX, 1.0 - 1.0 / 1_048_576.0);
    assert!(opacity.contains("if (a < 1.0 / 64.0)") && opacity.contains("if (tau < 1.0 / 64.0)"));
    assert!(read("include/optics.glsl").contains("const uint MAX_DEPTH = 12u;"));
    // Projection: indices are region × MAX_VERTICES + template vertex; template vertices are 2 vec4.
    let max_vertices = format!("const uint MAX_VERTICES = {}u;", bonvol::template::MAX_VERTICES);
    assert!(read("projection.vert").contains(&max_vertices), "projection.vert MAX_VERTICES differs");
    assert_eq!(std::mem::size_of::<bonvol::template::TemplateVertex>(), 32);
    let comp = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/raycast.comp")).unwrap();
    use bonvol::gpu::raycast::{BRICK, EXACT_CELL, FIRST_REGION, UNDRAWN};
    let grid = format!("const uint UNDRAWN = {UNDRAWN}u, EXACT_CELL = {EXACT_CELL}u, FIRST_REGION = {FIRST_REGION}u;");
    assert!(comp.contains(&grid), "raycast.comp region ids differ from src/gpu/raycast.rs");
    assert!(comp.contains(&format!("const uint BRICK = {BRICK}u;")), "raycast.comp BRICK differs");
    // The mode bits of the parameter block.
    use bonvol::gpu::modes::*;
    let modes = format!(
        "const uint MODE_PERSP = {PERSP}u, MODE_ACCURATE = {ACCURATE}u, MODE_SHADING = {SHADING}u, MODE_CENTRAL = {CENTRAL}u, MODE_PATTERN = {PATTERN}u, MODE_PREINT = {PREINT}u;"
    );
    assert!(read("include/params.glsl").contains(&modes), "params.glsl mode bits differ from gpu::modes");
    // The transfer function's uniform blocks.
    use bonvol::gpu::{TF_POINTS_MAX, TF_SPLITS_MAX};
    let tf = read("include/tf_block.glsl");
    assert!(
        tf.contains(&format!("const uint TF_POINTS_MAX = {TF_POINTS_MAX}u;")),
        "tf_block.glsl TF_POINTS_MAX differs"
    );
    assert!(
        tf.contains(&format!("const uint TF_SPLITS_MAX = {TF_SPLITS_MAX}u;")),
        "tf_block.glsl TF_SPLITS_MAX differs"
    );
}

/// A device that is not there is a clear error, and the CPU method still renders.
#[test]
fn missing_devices_are_clear_errors() {
    let bin = env!("CARGO_BIN_EXE_bonvol");
    let run = |envs: &[(&str, &str)], method: &str| {
        let mut c = std::process::Command::new(bin);
        c.args(["render", "--size", "8x8", "--method", method, "--out"])
            .arg(std::env::temp_dir().join(format!("bonvol-dev-{method}.png")));
        for (k, v) in envs {
            c.env(k, v);
        }
        c.output().unwrap()
    };
    let o = run(&[("BONVOL_DEVICE", "no-such-gpu")], "gpu");
    let err = String::from_utf8_lossy(&o.stderr);
    // A device the user named wrongly is their input (2); a machine without one is the environment (3).
    assert!(o.status.code() == Some(2) && err.contains("matches none") && err.contains("llvmpipe"), "{err}");
    let o = run(&[("VK_DRIVER_FILES", "/nonexistent/icd.json"), ("VK_ICD_FILENAMES", "/nonexistent/icd.json")], "gpu");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.code() == Some(3) && err.contains("mesa-vulkan-drivers") && err.contains("--method cpu"), "{err}");
    let o = run(&[("VK_DRIVER_FILES", "/nonexistent/icd.json"), ("VK_ICD_FILENAMES", "/nonexistent/icd.json")], "cpu");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A full device (forced with a tiny budget) is a clear error that suggests the CPU method, and the
/// half-built frame is torn down without validation messages or leaks.
#[test]
fn exhausted_memory_is_a_clear_error() {
    let ctx = Context::new(&ContextOptions { validation: true, budget_mib: Some(0.05), ..Default::default() }).unwrap();
    let messages = ctx.messages();
    {
        let p = scene("neghip", 16).prepare().unwrap();
        let caster = GpuRaycaster::new(&ctx);
        let e = caster.render(&p).unwrap_err().to_string();
        assert!(e.contains("budget") && e.contains("--method cpu"), "{e}");
        let e = bonvol::gpu::slicing::Slicer::new(&ctx)
            .and_then(|mut s| s.render(&p, &Default::default()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("budget") && e.contains("--method cpu"), "{e}");
        // Small work still fits after the failures: nothing was left allocated.
        let small = scene("sphere:4", 4).prepare().unwrap();
        caster.render(&small).unwrap();
    }
    drop(ctx);
    assert_eq!(messages.count(), 0, "{:#?}", messages.texts());
}

/// A transfer function with more points than the shaders' uniform blocks hold is a clear error
/// that suggests the CPU method, and the caster still renders the next scene.
#[test]
fn too_many_transfer_function_points_are_a_clear_error() {
    with_gpu(|g| {
        let mut s = scene("sphere:8", 8);
        let n = bonvol::gpu::TF_POINTS_MAX + 1;
        let points = (0..n).map(|i| {
            let x = i as f32 / (n - 1) as f32;
            [x, x, 0.5, 1.0 - x, 0.2 * x]
        });
        s.transfer = Some(TransferSpec { points: points.collect(), normalized: true });
        let e = g.render(&s.prepare().unwrap()).unwrap_err().to_string();
        assert!(e.contains(&format!("{n} points")) && e.contains("--method cpu"), "{e}");
        g.render(&scene("sphere:8", 8).prepare().unwrap()).unwrap();
    });
}

/// The GLSL optical model against the Rust one, segment by segment: 10 000 random trilinear patches
/// (turning points, breakpoint crossings), lengths from 1e−3 to 64 voxels, through random transfer
/// functions with steps, for the accurate, the fast (on the device: `accurate` at
/// [`bonvol::optics::Optics::bisection_tolerance`]) and the paper integrator, to 2e−6 per channel —
/// where image bounds (5e−4 RMS) would average a wrong term away.
#[test]
fn each_segment_matches_the_cpu_integrator() {
    use bonvol::gpu::segment_pin::{PinSegment, SegmentPin};
    use bonvol::optics::Patch;
    use bonvol::scene::TransferSpec;
    use glam::Vec3;
    let ctx =
        Context::new(&ContextOptions { validation: true, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"));
    let messages = ctx.messages();
    {
        let pin = SegmentPin::new(&ctx).unwrap();
        let mut state = 99u64;
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let cases =
            [(0, Integrator::Accurate), (1, Integrator::Accurate), (1, Integrator::Fast), (2, Integrator::Paper)];
        for (case, integrator) in cases {
            // A transfer function over [0, 1] with a step and ramps of random colour and opacity.
            let mut points = vec![[0.0, rnd(), rnd(), rnd(), 0.0]];
            let step = 0.3 + 0.4 * rnd();
            for x in [0.15, step, step, 0.85, 1.0] {
                points.push([x, rnd(), rnd(), rnd(), rnd() * [0.3, 0.9, 0.6][case]]);
            }
            let mut s = Scene::default();
            s.data.synthetic = Some("sphere:9".into());
            s.transfer = Some(TransferSpec { points, normalized: false });
            s.render.integrator = integrator;
            s.render.termination = 1.0;
            let p = s.prepare().unwrap();
            let segments: Vec<PinSegment> = (0..10_000)
                .map(|_| {
                    let corners = std::array::from_fn(|_| rnd() * 1.2 - 0.1);
                    let u0 = [rnd(), rnd(), rnd()];
                    let u1 = [rnd(), rnd(), rnd()];
                    let length = 10f32.powf(rnd() * 4.8 - 3.0);
                    PinSegment {
                        corners,
                        u0_length: [u0[0], u0[1], u0[2], length],
                        du: [u1[0] - u0[0], u1[1] - u0[1], u1[2] - u0[2], 0.0],
                        inv_extent: [1.0, 1.0, 1.0, 0.0],
                    }
                })
                .collect();
            let gpu = pin.integrate(&p, &segments).unwrap();
            // What the device computes for `fast`: the bisection at the device's tolerance.
            let mut cpu = p.optics.clone();
            if integrator == Integrator::Fast {
                (cpu.integrator, cpu.tolerance) = (Integrator::Accurate, p.optics.bisection_tolerance());
                assert!(cpu.tolerance > p.optics.tolerance, "fast on the device is accurate's bisection, looser");
            }
            let mut worst = (0.0f32, 0usize);
            for (k, (seg, g)) in segments.iter().zip(&gpu).enumerate() {
                let u0 = Vec3::new(seg.u0_length[0], seg.u0_length[1], seg.u0_length[2]);
                let du = Vec3::new(seg.du[0], seg.du[1], seg.du[2]);
                let c = cpu.integrate(&Patch::new(seg.corners, u0, du, Vec3::ONE), seg.u0_length[3], Vec3::Z);
                let d = (0..3).map(|i| (c.rgb[i] - g.rgb[i]).abs()).fold((c.alpha - g.alpha).abs(), f32::max);
                if d > worst.0 {
                    worst = (d, k);
                }
            }
            eprintln!("{integrator:?} case {case}: worst per-channel difference {:.2e} (segment {})", worst.0, worst.1);
            // 2e−6: f32 rounding of the two implementations' exp and log (Vulkan allows exp 3 + 2|x|
            // ulp); dropping the Richardson step in the shader moves it to 1e−3.
            assert!(worst.0 <= 2e-6, "{integrator:?} case {case}: {:.2e} at segment {}", worst.0, worst.1);
        }
    }
    drop(ctx);
    assert_eq!(messages.count(), 0, "validation messages: {:#?}", messages.texts());
}

/// A camera-only frame reuses the scene's buffers and draws exactly what a fresh caster draws; a
/// new selection or another size uploads again.
#[test]
fn a_camera_only_frame_reuses_the_upload() {
    with_gpu(|g| {
        let ctx = Context::new(&ContextOptions::default()).unwrap();
        let fresh = || GpuRaycaster::new(&ctx);
        let s = scene("neghip", 24);
        let mut p = s.prepare().unwrap();
        g.render(&p).unwrap();
        assert!(!g.reused_scene(), "the first frame uploads");
        let mut camera = s.camera.clone();
        camera.azimuth += 20.0;
        p.set_camera(camera, s.image.clone());
        let (turned, _) = g.render(&p).unwrap();
        assert!(g.reused_scene(), "a camera-only frame uploads nothing but its parameters");
        assert_eq!(turned, fresh().render(&p).unwrap().0, "reuse changed the image");
        let mut spec = p.scene.selection.clone();
        spec.use_optical_target(0.1);
        p.set_selection(spec);
        let (coarse, _) = g.render(&p).unwrap();
        assert!(!g.reused_scene(), "a new selection uploads again");
        assert_eq!(coarse, fresh().render(&p).unwrap().0);
    });
}
