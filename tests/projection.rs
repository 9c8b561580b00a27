//! Coherent projection (`projection`, `projection-preint`) against the CPU reference, with the
//! validation layer on (any message fails).
//!
//! Bounds. Alignment: one box's footprint is geometry, not optics, so the lit pixels must be the
//! ray caster's up to a one-pixel rim (the rasteriser's coverage rule against ray hits at pixel
//! centres), and their centroids must agree to 0.25 px. Images: `projection` evaluates colour only at
//! template vertices and interpolates it across each region's footprint, the error the paper's §7.1
//! blames; on these datasets that costs 2–3e−2 RMS (max up to ~0.5 on a few pixels at sharp
//! transfer-function edges), so the bound is 4e−2. `projection-preint` evaluates the model per
//! fragment along the ray, in pieces about the table's thickness, and looks each piece up in a table;
//! what is left is the table's assumption that the value runs linearly over a piece (it is a cubic
//! along the ray), its 1/256 value quantisation, its thickness correction (exact only for pieces of
//! uniform colour) and the missing early termination: 1.0–2.1e−3 RMS measured (2–3.5e−3 with one
//! lookup per region), bound 6e−3, and it must beat `projection` by at least 4× on every case.

mod common;

use common::with_gpu;

use bonvol::camera::Projection;
use bonvol::compare::compare;
use bonvol::cpu::{render, CpuMethod};
use bonvol::framebuffer::Framebuffer;
use bonvol::gpu::projection::Projector;
use bonvol::gpu::Context;
use bonvol::scene::{Prepared, Scene, TransferSpec};

fn project(ctx: &Context, p: &Prepared, preint: bool) -> Framebuffer {
    let (fb, _) = Projector::new(ctx).and_then(|mut r| r.render(p, preint)).unwrap_or_else(|e| panic!("{e}"));
    assert!(fb.all_finite());
    if p.optics.shading.is_none() {
        // Blending's rounding must not leave the physical range (backgrounds are in [0, 1]).
        let out = fb.pixels.iter().flatten().find(|c| !(0.0..=1.0).contains(*c));
        assert!(out.is_none(), "a channel at {out:?}, outside [0, 1]");
    }
    fb
}

/// A constant, nearly opaque box of `n³` samples, seen from an oblique camera.
fn opaque_box(n: usize, projection: Projection, size: u32) -> Scene {
    let mut s = Scene::default();
    s.data.synthetic = Some(format!("constant:{n}"));
    s.transfer = Some(TransferSpec {
        points: vec![
            [0.0, 1.0, 1.0, 1.0, 0.0],
            [0.4, 1.0, 1.0, 1.0, 0.0],
            [0.5, 1.0, 0.8, 0.6, 0.99],
            [1.0, 1.0, 0.8, 0.6, 0.99],
        ],
        normalized: false,
    });
    s.importance = None;
    s.camera.projection = projection;
    s.camera.azimuth = 33.0;
    s.camera.elevation = 21.0;
    s.camera.zoom = 0.8;
    s.image.width = size;
    s.image.height = size;
    s
}

/// Pixels with any opacity, and their centroid.
fn footprint(fb: &Framebuffer) -> (Vec<bool>, [f64; 2]) {
    let mask: Vec<bool> = fb.pixels.iter().map(|p| p[3] > 1e-4).collect();
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
    for (k, &m) in mask.iter().enumerate() {
        if m {
            sx += (k as u32 % fb.width) as f64 + 0.5;
            sy += (k as u32 / fb.width) as f64 + 0.5;
            n += 1.0;
        }
    }
    assert!(n > 0.0, "nothing drawn");
    (mask, [sx / n, sy / n])
}

#[test]
fn one_cell_and_one_region_land_where_the_rays_hit_them() {
    with_gpu(|ctx| {
        for (n, regions) in [(2, 1), (9, 1)] {
            for proj in [Projection::Ortho, Projection::Persp] {
                let p = opaque_box(n, proj, 64).prepare().unwrap();
                assert_eq!(p.selection.counts().regions, regions, "{n}³ box: one region");
                let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
                let (mc, cc) = footprint(&cpu);
                for preint in [false, true] {
                    let fb = project(ctx, &p, preint);
                    let (mp, cp) = footprint(&fb);
                    let d = ((cc[0] - cp[0]).powi(2) + (cc[1] - cp[1]).powi(2)).sqrt();
                    eprintln!("{n}³ {proj:?} preint {preint}: centroid off by {d:.3} px");
                    assert!(d <= 0.25, "{n}³ {proj:?} preint {preint}: centroid {cp:?} vs {cc:?}");
                    // Every pixel lit by one and not the other touches a pixel both light... or the
                    // other's unlit rim: it lies within one pixel of the shared footprint's edge.
                    let w = fb.width as i32;
                    let near_edge = |k: usize| {
                        let (x, y) = (k as i32 % w, k as i32 / w);
                        let (mut lit, mut dark) = (false, false);
                        for (dx, dy) in [(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)] {
                            let (u, v) = (x + dx, y + dy);
                            if u < 0 || v < 0 || u >= w || v >= w {
                                dark = true;
                                continue;
                            }
                            let q = (v * w + u) as usize;
                            lit |= mc[q] && mp[q];
                            dark |= !mc[q] && !mp[q];
                        }
                        lit && dark
                    };
                    let lit = mc.iter().filter(|&&m| m).count();
                    let mismatched: Vec<usize> = (0..mc.len()).filter(|&k| mc[k] != mp[k]).collect();
                    assert!(
                        mismatched.iter().all(|&k| near_edge(k)),
                        "{n}³ {proj:?} preint {preint}: {} of {lit} pixels differ away from the rim",
                        mismatched.iter().filter(|&&k| !near_edge(k)).count()
                    );
                }
            }
        }
    });
}

fn preset(name: &str, proj: Projection) -> Prepared {
    let mut s = Scene::load(name).unwrap();
    s.data.dataset = s.data.dataset.map(|d| common::dataset(&d).display().to_string());
    s.image.width = 128;
    s.image.height = 128;
    s.camera.projection = proj;
    s.prepare().unwrap()
}

#[test]
fn projection_is_blurrier_and_preint_closes_most_of_the_gap() {
    with_gpu(|ctx| {
        for name in ["neghip", "hipip"] {
            for proj in [Projection::Ortho, Projection::Persp] {
                let p = preset(name, proj);
                let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
                let paper = compare(&cpu, &project(ctx, &p, false)).unwrap();
                let preint = compare(&cpu, &project(ctx, &p, true)).unwrap();
                eprintln!(
                    "{name} {proj:?}: projection rms {:.2e} max {:.2e}; projection-preint rms {:.2e} max {:.2e}",
                    paper.rms, paper.max, preint.rms, preint.max
                );
                assert!(paper.rms <= 4e-2, "{name} {proj:?}: projection rms {}", paper.rms);
                assert!(preint.rms <= 6e-3, "{name} {proj:?}: projection-preint rms {}", preint.rms);
                assert!(4.0 * preint.rms <= paper.rms, "{name} {proj:?}: preint {} vs {}", preint.rms, paper.rms);
            }
        }
    });
}

/// One exact trilinear region drawn whole (τ = 0 keeps it one region: its fit is exact): each
/// fragment integrates it in pieces of about the table's thickness, so the cubic the model is along
/// the ray and the table's thickness correction cost little (whole-segment lookups: 1.0e−2 RMS on
/// the trilinear field; in pieces 1.5e−4).
#[test]
fn one_long_region_is_integrated_in_pieces() {
    with_gpu(|ctx| {
        for field in ["trilinear", "linear-ramp"] {
            let mut s = Scene::default();
            s.data.synthetic = Some(field.into());
            s.image.width = 96;
            s.image.height = 96;
            let p = s.prepare().unwrap();
            assert_eq!(p.selection.counts().regions, 1, "{field}: one region");
            let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
            let m = compare(&cpu, &project(ctx, &p, true)).unwrap();
            eprintln!("{field}: projection-preint rms {:.2e} max {:.2e}", m.rms, m.max);
            assert!(m.rms <= 1e-3, "{field}: rms {}", m.rms);
        }
    });
}

#[test]
fn a_clipped_volume_projects_like_the_clipped_rays() {
    with_gpu(|ctx| {
        let mut s = Scene::load("neghip").unwrap();
        s.data.dataset = s.data.dataset.map(|d| common::dataset(&d).display().to_string());
        s.image.width = 96;
        s.image.height = 96;
        s.selection.clip = Some([10.5, 0.0, 0.0, 63.0, 40.25, 63.0]);
        let p = s.prepare().unwrap();
        let (cpu, _, _) = render(&p, CpuMethod::Tree, None);
        let m = compare(&cpu, &project(ctx, &p, true)).unwrap();
        eprintln!("clipped neghip preint: rms {:.2e} max {:.2e}", m.rms, m.max);
        assert!(m.rms <= 6e-3, "rms {}", m.rms);
    });
}

#[test]
fn what_projection_cannot_draw_is_refused() {
    with_gpu(|ctx| {
        let mut s = opaque_box(9, Projection::Persp, 16);
        s.camera.distance = Some(0.1); // the eye inside the volume
        let err = Projector::new(ctx).unwrap().render(&s.prepare().unwrap(), false).unwrap_err().to_string();
        assert!(err.contains("eye outside the volume"), "{err}");
        let mut s = opaque_box(9, Projection::Ortho, 16);
        s.shading.enabled = true;
        let err = Projector::new(ctx).unwrap().render(&s.prepare().unwrap(), true).unwrap_err().to_string();
        assert!(err.contains("does not shade"), "{err}");
    });
}

/// A projector keeps its pipeline, tables, target and chunk buffers: a camera-only frame makes
/// none of them (no setup time) and draws what a new projector draws, in both projections.
#[test]
fn a_camera_only_frame_reuses_everything() {
    with_gpu(|ctx| {
        for projection in [Projection::Ortho, Projection::Persp] {
            let mut s = common::preset("neghip", 48);
            s.camera.projection = projection;
            let mut p = s.prepare().unwrap();
            let mut projector = Projector::new(ctx).unwrap();
            for preint in [false, true] {
                let (_, first) = projector.render(&p, preint).unwrap();
                assert!(first.setup_seconds > 0.0, "{projection:?} preint {preint}: {first:?}");
                for turn in [25.0, 140.0] {
                    let mut camera = s.camera.clone();
                    camera.azimuth += turn;
                    p.set_camera(camera, s.image.clone());
                    let (image, t) = projector.render(&p, preint).unwrap();
                    assert_eq!(t.setup_seconds, 0.0, "{projection:?} preint {preint}, turned {turn}°: {t:?}");
                    assert_eq!(
                        image,
                        project(ctx, &p, preint),
                        "{projection:?} preint {preint}: reuse changed the image"
                    );
                }
                p.set_camera(s.camera.clone(), s.image.clone());
            }
        }
    });
}
