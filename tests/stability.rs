//! Numerical hard cases across every method that exists (cpu, cpu-grid, gpu, projection, projection-preint, slicing), each compared
//! with the CPU reference or with a version of itself that must give the same image.
//!
//! Bounds, per method against `cpu`: `cpu-grid` 1e−4 RMS (the same integrator over the same cells);
//! `gpu` 5e−4 RMS and 4/255 max (f32 on another compiler); `slicing` 2e−2 RMS (slabs half a voxel
//! thick sample what the ray caster integrates exactly: a sharp transfer function across few voxels
//! makes that error large, and these cases are chosen to be hard). Every framebuffer must be finite.

mod common;

use bonvol::camera::Projection;
use bonvol::compare::compare;
use bonvol::cpu::{render, CpuMethod};
use bonvol::framebuffer::Framebuffer;
use bonvol::gpu::projection::Projector;
use bonvol::gpu::raycast::GpuRaycaster;
use bonvol::gpu::slicing::{SliceOptions, Slicer};
use bonvol::gpu::{Context, ContextOptions};
use bonvol::scene::{Prepared, Scene, TransferSpec};
use std::path::Path;

struct Gpu {
    ctx: Context,
}

impl Gpu {
    fn new() -> Gpu {
        Gpu {
            ctx: Context::new(&ContextOptions { validation: true, ..Default::default() })
                .unwrap_or_else(|e| panic!("{e}")),
        }
    }

    /// Renders `p` with every method and checks each against the CPU reference; returns the reference.
    fn check(&self, p: &Prepared, what: &str) -> Framebuffer {
        let (cpu, _, _) = render(p, CpuMethod::Tree, None);
        assert!(cpu.all_finite(), "{what}: cpu NaN/Inf");
        let (grid, _, _) = render(p, CpuMethod::Grid, None);
        assert!(grid.all_finite(), "{what}: cpu-grid NaN/Inf");
        if p.selection.predicted_rms() == Some(0.0) {
            // The grid has no error control: it equals the hierarchy only where the selection is exact.
            let m = compare(&cpu, &grid).unwrap();
            eprintln!("stability {what}: cpu-grid rms {:.1e}", m.rms);
            assert!(m.rms <= 1e-4, "{what}: cpu-grid rms {}", m.rms);
        }
        let caster = GpuRaycaster::new(&self.ctx);
        let (gpu, _) = caster.render(p).unwrap_or_else(|e| panic!("{what}: gpu: {e}"));
        let m = compare(&cpu, &gpu).unwrap();
        eprintln!("stability {what}: gpu rms {:.1e} max {:.1e}", m.rms, m.max);
        assert!(gpu.all_finite() && m.rms <= 5e-4 && m.max <= 4.0 / 255.0, "{what}: gpu rms {} max {}", m.rms, m.max);
        // Slicing has neither shading nor error control: it is held to the reference where the selection is exact.
        if p.optics.shading.is_none() && p.selection.predicted_rms() == Some(0.0) {
            let (sl, _) = Slicer::new(&self.ctx)
                .and_then(|mut s| s.render(p, &SliceOptions::default()))
                .unwrap_or_else(|e| panic!("{what}: slicing: {e}"));
            let m = compare(&cpu, &sl).unwrap();
            eprintln!("stability {what}: slicing rms {:.1e}", m.rms);
            assert!(sl.all_finite() && m.rms <= 2e-2, "{what}: slicing rms {}", m.rms);
        }
        // Projection: the paper's variant interpolates colour across each footprint and is only
        // held to finite images; the pre-integrated one, unshaded, is held like slicing.
        for preint in [false, true] {
            if preint && p.optics.shading.is_some() {
                continue; // refused with a clear error (tests/projection.rs)
            }
            let pr = match Projector::new(&self.ctx).and_then(|mut r| r.render(p, preint)) {
                Ok((pr, _)) => pr,
                // An eye inside the volume is refused, not drawn wrong.
                Err(e) if e.to_string().contains("eye outside the volume") => continue,
                Err(e) => panic!("{what}: projection: {e}"),
            };
            let m = compare(&cpu, &pr).unwrap();
            eprintln!("stability {what}: projection (preint {preint}) rms {:.1e} max {:.1e}", m.rms, m.max);
            assert!(pr.all_finite(), "{what}: projection NaN/Inf");
            if preint && p.selection.predicted_rms() == Some(0.0) {
                assert!(m.rms <= 2e-2, "{what}: projection-preint rms {}", m.rms);
            }
        }
        cpu
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        let messages = self.ctx.messages();
        // The context is dropped right after this; leaks would be reported to a messenger that is gone,
        // so the count here covers the frames, and the gpu tests cover teardown.
        if !std::thread::panicking() {
            assert_eq!(messages.count(), 0, "validation: {:#?}", messages.texts());
        }
    }
}

/// A generated volume's scene, selected exactly (the paper's rule at τ = 0, as the reference is: the
/// optical model at E = 0 also draws flat-transfer-function regions coarse, which moves where early
/// ray termination falls).
fn synthetic(spec: &str, size: u32) -> Scene {
    let mut s = Scene::default();
    s.selection.use_paper_rule(0.0);
    s.data.synthetic = Some(spec.into());
    s.image.width = size;
    s.image.height = size;
    s
}

/// A raw volume written to `dir` with a descriptor: `f(x, y, z)` on `dims`, spacing `sp`.
fn raw_scene(
    dir: &Path,
    name: &str,
    dims: [usize; 3],
    sp: [f64; 3],
    f: impl Fn(usize, usize, usize) -> f32,
    size: u32,
) -> Scene {
    let mut bytes = Vec::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                bytes.extend(f(x, y, z).to_le_bytes());
            }
        }
    }
    std::fs::write(dir.join(format!("{name}.raw")), bytes).unwrap();
    let toml = format!(
        "[volume]\nformat = \"raw\"\nfile = \"{name}.raw\"\ndims = [{}, {}, {}]\ntype = \"f32\"\nendian = \"little\"\nspacing = [{:e}, {:e}, {:e}]\n",
        dims[0], dims[1], dims[2], sp[0], sp[1], sp[2]
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, toml).unwrap();
    let mut s = Scene::default();
    s.selection.use_paper_rule(0.0);
    s.data.dataset = Some(path.display().to_string());
    s.transfer = Some(TransferSpec {
        points: vec![[0.0, 0.1, 0.4, 1.0, 0.0], [0.3, 0.9, 0.9, 0.9, 0.05], [1.0, 1.0, 0.2, 0.1, 0.4]],
        normalized: true,
    });
    s.image.width = size;
    s.image.height = size;
    s
}

fn blob(dims: [usize; 3]) -> impl Fn(usize, usize, usize) -> f32 {
    move |x, y, z| {
        let c = |i: usize, n: usize| 2.0 * i as f32 / (n - 1) as f32 - 1.0;
        let (u, v, w) = (c(x, dims[0]), c(y, dims[1]), c(z, dims[2]));
        (1.0 - (u * u + v * v + w * w).sqrt()).max(0.0) + 0.1 * (3.0 * u).sin() * w
    }
}

#[test]
fn spacing_extremes_and_anisotropy() {
    let gpu = Gpu::new();
    let dir = tempfile::tempdir().unwrap();
    let d = [12, 10, 9];
    let unit = gpu.check(&raw_scene(dir.path(), "unit", d, [1.0; 3], blob(d), 24).prepare().unwrap(), "spacing 1");
    // World space is index × spacing ÷ the smallest spacing: a uniform spacing of any size is the same image.
    for s in [1e-6, 1e6] {
        let img =
            gpu.check(&raw_scene(dir.path(), "s", d, [s; 3], blob(d), 24).prepare().unwrap(), &format!("spacing {s}"));
        let m = compare(&unit, &img).unwrap();
        assert!(m.max < 1e-5, "uniform spacing {s} changed the image: max {}", m.max);
    }
    gpu.check(&raw_scene(dir.path(), "aniso", d, [1.0, 1.0, 20.0], blob(d), 24).prepare().unwrap(), "spacing 1:1:20");
    gpu.check(
        &raw_scene(dir.path(), "aniso2", d, [1e-6, 1e-6, 2e-5], blob(d), 24).prepare().unwrap(),
        "spacing 1e-6:1e-6:2e-5",
    );
}

#[test]
fn thin_and_odd_dims() {
    let gpu = Gpu::new();
    for spec in ["slab:24x20x2", "odd:17x5x129", "odd:256x2x4", "sphere:2x2x2", "step:3x9x2"] {
        let mut s = synthetic(spec, 20);
        s.camera.elevation = 30.0;
        gpu.check(&s.prepare().unwrap(), spec);
    }
    // One sample along an axis has no cell: a clear error.
    let e = synthetic("sphere:1x8x8", 8).prepare().unwrap_err().to_string();
    assert!(e.contains("at least 2 samples"), "{e}");
}

#[test]
fn value_ranges_from_1e_minus_30_to_1e30_and_negative() {
    let gpu = Gpu::new();
    let dir = tempfile::tempdir().unwrap();
    let d = [11, 9, 10];
    let f = blob(d);
    let base = gpu.check(&raw_scene(dir.path(), "base", d, [1.0; 3], &f, 20).prepare().unwrap(), "range ~1");
    // A normalised transfer function makes the image independent of the data's scale and sign.
    for (name, scale, offset) in [("tiny", 1e-30f32, 0.0f32), ("huge", 1e30, 0.0), ("negative", 1.0, -5.0)] {
        let g = |x, y, z| f(x, y, z) * scale + offset;
        let img = gpu.check(&raw_scene(dir.path(), name, d, [1.0; 3], g, 20).prepare().unwrap(), name);
        let m = compare(&base, &img).unwrap();
        assert!(m.rms < 1e-4, "{name}: scaling the data changed the image by rms {}", m.rms);
    }
}

#[test]
fn opacity_zero_one_and_steps() {
    let gpu = Gpu::new();
    let mut s = synthetic("marschner-lobb:21", 24);
    s.transfer =
        Some(TransferSpec { points: vec![[0.0, 1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0, 0.0]], normalized: true });
    let empty = gpu.check(&s.prepare().unwrap(), "opacity 0");
    assert!(empty.pixels.iter().all(|p| p[3] == 0.0), "a transparent transfer function draws nothing");
    s.transfer =
        Some(TransferSpec { points: vec![[0.0, 0.5, 0.5, 0.5, 1.0], [1.0, 0.5, 0.5, 0.5, 1.0]], normalized: true });
    let solid = gpu.check(&s.prepare().unwrap(), "opacity 1");
    // Opacity 1 is clamped to a finite extinction; the ray stops at the termination threshold.
    let centre = solid.get(12, 12);
    assert!(centre[3] >= 0.999 && centre[3] <= 1.0 && (centre[0] - 0.5 * centre[3]).abs() < 1e-5, "opaque: {centre:?}");
    s.transfer = Some(TransferSpec {
        points: vec![
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [0.5, 0.0, 0.0, 1.0, 0.0],
            [0.5, 1.0, 0.5, 0.0, 0.6],
            [1.0, 1.0, 0.5, 0.0, 0.6],
        ],
        normalized: true,
    });
    gpu.check(&s.prepare().unwrap(), "step transfer function");
}

#[test]
fn marschner_lobb_at_every_tolerance() {
    let gpu = Gpu::new();
    let mut last = 0.0;
    let mut s = synthetic("marschner-lobb", 32);
    // The derived default transfer function makes the lobes' tops opaque: there the GPU (which
    // integrates `fast` as `accurate`) stops inside a piece at the termination threshold and the CPU
    // at the piece's end, up to 1 − termination apart; without termination both integrate it all.
    s.render.termination = 1.0;
    let reference = render(&s.prepare().unwrap(), CpuMethod::Tree, None).0;
    for t in [0.0, 0.01, 0.1, 0.3, 0.7, 1.0, 5.0] {
        s.selection.use_paper_rule(t);
        let img = gpu.check(&s.prepare().unwrap(), &format!("Marschner-Lobb τ = {t}"));
        let rms = compare(&reference, &img).unwrap().rms;
        assert!(rms >= last - 1e-7, "error fell from {last} to {rms} at τ = {t}");
        last = rms;
    }
}

#[test]
fn cameras_inside_on_a_face_and_far_away() {
    let gpu = Gpu::new();
    for (name, projection, az, el, distance, zoom) in [
        ("inside", Projection::Persp, 20.0, 10.0, Some(0.2), 1.0),
        ("centre", Projection::Persp, 0.0, 0.0, Some(1e-4), 1.0),
        // The bounding sphere's radius is half the diagonal: a face of this 21³ cube is at 1/√3 of it.
        ("on a face", Projection::Persp, 0.0, 0.0, Some(1.0 / 3f32.sqrt()), 1.0),
        ("far", Projection::Persp, 35.0, 25.0, Some(1e4), 1e4 / 4.0),
        ("far ortho", Projection::Ortho, 35.0, 25.0, None, 1.0),
        ("axis", Projection::Ortho, 90.0, 0.0, None, 1.0),
        ("face diagonal", Projection::Ortho, 45.0, 0.0, None, 1.0),
        ("vertex diagonal", Projection::Ortho, 45.0, 35.264_39, None, 1.0),
    ] {
        let mut s = synthetic("hipip-like:21", 24);
        s.camera.projection = projection;
        s.camera.azimuth = az;
        s.camera.elevation = el;
        s.camera.distance = distance;
        s.camera.zoom = zoom;
        let img = gpu.check(&s.prepare().unwrap(), name);
        assert!(img.pixels.iter().any(|p| p[3] > 0.01), "{name}: nothing visible");
    }
}

#[test]
fn one_pixel_and_very_wide_images() {
    let gpu = Gpu::new();
    for (w, h) in [(1, 1), (4096, 16)] {
        let mut s = synthetic("sphere:16", 1);
        s.image.width = w;
        s.image.height = h;
        let img = gpu.check(&s.prepare().unwrap(), &format!("{w}x{h}"));
        assert_eq!((img.width, img.height), (w, h));
    }
}
