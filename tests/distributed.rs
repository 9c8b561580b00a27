//! Distributed rendering against one process: the ranks (threads here, over the same
//! [`bonvol::distributed::comm::Communicator`] MPI implements) composite the image one process
//! draws, and their selections add up to its selection.

mod common;

use bonvol::cpu::CpuMethod;
use bonvol::distributed::comm::run_threads;
use bonvol::distributed::{render, DistributedFrame};
use bonvol::framebuffer::Framebuffer;
use bonvol::scene::Scene;
use bonvol::selection::SelectionCounts;

fn one_process(scene: &Scene) -> (Framebuffer, SelectionCounts, Option<f64>) {
    let p = scene.prepare().unwrap();
    let (fb, _, _) = bonvol::cpu::render(&p, CpuMethod::Tree, None);
    (fb, p.selection.counts().clone(), p.selection.predicted_rms())
}

fn ranks(scene: &Scene, n: usize) -> DistributedFrame {
    let mut frames =
        run_threads(n, |c| render(scene, c, &mut |p| Ok(bonvol::cpu::render(p, CpuMethod::Tree, None))).unwrap());
    frames.swap_remove(0)
}

fn rms(a: &Framebuffer, b: &Framebuffer) -> f64 {
    let sq: f64 =
        a.pixels.iter().zip(&b.pixels).flat_map(|(p, q)| (0..4).map(|c| ((p[c] - q[c]) as f64).powi(2))).sum();
    (sq / (4 * a.pixels.len()) as f64).sqrt()
}

/// Renders `scene` on `n` ranks and holds image and counts to one process's.
fn matches_one_process(scene: &Scene, n: usize, what: &str) -> SelectionCounts {
    let (want, counts, predicted) = one_process(scene);
    let got = ranks(scene, n);
    let image = got.image.as_ref().expect("rank 0 holds the image");
    let e = rms(image, &want);
    assert!(e <= 1e-5, "{what}, {n} ranks: RMS {e:.2e} against one process");
    assert_eq!(got.counts, counts, "{what}, {n} ranks: the selections differ");
    // The predicted image RMS too: the ranks' bounds add up to the one process's.
    let (a, b) = (got.predicted_rms.unwrap(), predicted.unwrap());
    assert!((a - b).abs() <= 1e-9 + 1e-6 * b, "{what}, {n} ranks: predicted RMS {a} against {b}");
    assert!(want.pixels.iter().any(|p| p[3] > 0.1), "{what}: the view shows something");
    counts
}

#[test]
fn four_ranks_draw_the_exact_image_of_one_process() {
    for name in ["neghip", "cthead", "hipip"] {
        let scene = common::preset(name, 96).reference();
        matches_one_process(&scene, 4, name);
    }
    // A clip box that cuts through the parts: the ranks clip their rays and nodes alike.
    let mut scene = common::preset("cthead", 96).reference();
    scene.selection.clip = Some([20.0, 70.5, 10.0, 200.0, 180.0, 90.0]);
    let clipped = matches_one_process(&scene, 4, "cthead, clipped");
    assert!(clipped.skipped > 0 && clipped.regions > 0, "{clipped:?}");
    // The default rule (optical, zero target) and integrator; early termination off, since each
    // rank would stop its rays on its own opacity.
    let mut scene = common::preset("cthead", 96);
    scene.render.termination = 1.0;
    matches_one_process(&scene, 4, "cthead, default rule");
}

#[test]
fn at_a_tolerance_the_ranks_select_what_one_process_selects() {
    // The paper's rule with importance: weighted errors of the shared nodes come from all ranks.
    let mut scene = common::preset("hipip", 64).reference();
    scene.selection.use_paper_rule(0.9);
    scene.selection.use_importance = true;
    let coarse = matches_one_process(&scene, 4, "hipip τ = 0.9");
    let exact = one_process(&common::preset("hipip", 64).reference()).1;
    assert!(one_process(&scene).2.unwrap() > 0.0, "a coarse selection predicts an error");
    assert!(
        coarse.coarse_cells > 10 * exact.coarse_cells && coarse.regions < exact.regions,
        "the tolerance is exercised: {} of {} cells coarse, {} at τ = 0",
        coarse.coarse_cells,
        coarse.drawn_cells,
        exact.coarse_cells
    );
    // Direct send (3 ranks), binary swap over three levels (8), and an uneven split (5).
    for n in [3, 5, 8] {
        matches_one_process(&scene, n, "hipip τ = 0.9");
    }
}

#[test]
fn shared_nodes_drawn_whole_are_drawn_in_parts() {
    // An exact linear function: the root's trilinear fit is exact, so the whole volume is one
    // region, which every rank draws its part of, and one rank counts.
    let mut scene = Scene::default().reference();
    scene.data.synthetic = Some("linear-ramp:33x20x17".into());
    scene.transfer = Some(bonvol::scene::TransferSpec {
        points: vec![[0.0, 1.0, 0.5, 0.2, 0.0], [1.0, 0.2, 0.5, 1.0, 0.08]],
        normalized: true,
    });
    scene.image.width = 48;
    scene.image.height = 48;
    let counts = matches_one_process(&scene, 4, "linear ramp");
    assert_eq!((counts.regions, counts.trilinear), (1, 1), "{counts:?}");
    // A smooth field at a large tolerance: nodes above the parts drawn by their constant or
    // trilinear fits, on non-power-of-two dims, perspective.
    scene.data.synthetic = Some("odd:40x23x65".into());
    scene.selection.use_paper_rule(0.6);
    scene.camera.projection = bonvol::camera::Projection::Persp;
    for n in [2, 3, 4] {
        matches_one_process(&scene, n, "odd τ = 0.6");
    }
}

#[test]
fn the_derived_transfer_function_and_framing_are_the_whole_volumes() {
    // Made from histograms and sums over every rank's samples: the same function, the same zoom.
    for (name, n) in [("cthead", 4), ("hipip", 3)] {
        let mut scene = common::preset(name, 96).reference();
        scene.transfer = None;
        matches_one_process(&scene, n, &format!("{name}, derived transfer function"));
    }
}

#[test]
fn scenes_the_ranks_cannot_render_alike_are_refused() {
    let mut scene = common::preset("neghip", 32);
    scene.shading.enabled = true;
    assert!(bonvol::distributed::check_scene(&scene).unwrap_err().to_string().contains("shad"));
    let mut scene = common::preset("neghip", 32);
    scene.selection.use_optical_target(0.01);
    assert!(bonvol::distributed::check_scene(&scene).unwrap_err().to_string().contains("optical"));
}

/// `mpirun -np 4 bonvol render SCENE --distributed`: the MPI processes composite the image one
/// process renders, and a rank that cannot go on ends them all with the input error's exit code.
#[cfg(feature = "mpi")]
#[test]
fn mpirun_four_processes_write_the_one_process_image() {
    use std::process::Command;
    let dir = tempfile::tempdir().unwrap();
    let bonvol = env!("CARGO_BIN_EXE_bonvol");
    let run = |c: &mut Command| {
        let o = c.output().unwrap();
        assert!(o.status.success(), "{c:?}: {}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice::<serde_json::Value>(&o.stdout).unwrap()
    };
    let mpirun = || {
        let mut c = Command::new("mpirun");
        // Root in CI containers; more ranks than the machine's cores.
        c.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
            .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
            .args(["--oversubscribe", "-np"]);
        c
    };
    let load = |p: &std::path::Path| Framebuffer::load(p).unwrap().0;
    let mut tolerant = common::preset("hipip", 96).reference();
    tolerant.selection.use_paper_rule(0.9);
    tolerant.selection.use_importance = true;
    let scenes = ["neghip", "cthead", "hipip"].map(|name| (name, common::preset(name, 128).reference()));
    for (name, mut s) in scenes.into_iter().chain([("hipip τ = 0.9", tolerant)]) {
        s.camera.azimuth = 120.0;
        let scene = dir.path().join("scene.toml");
        std::fs::write(&scene, s.to_toml()).unwrap();
        let (one, four) = (dir.path().join("one.exr"), dir.path().join("four.exr"));
        let scene = scene.to_str().unwrap();
        let a = run(Command::new(bonvol).args(["render", scene, "--json", "--out", one.to_str().unwrap()]));
        let b = run(mpirun()
            .args(["4", bonvol, "render", scene, "--distributed", "--threads", "1", "--json"])
            .args(["--out", four.to_str().unwrap()]));
        assert_eq!(b["ranks"], 4);
        for key in ["regions", "drawn_cells", "coarse_cells"] {
            assert_eq!(a[key], b[key], "{name}: {key} differs");
        }
        let e = rms(&load(&one), &load(&four));
        assert!(e <= 1e-5, "{name}: RMS {e:.2e} between one process and four");
    }
    // The GPU ray caster (lavapipe without a GPU), validation on: each rank draws its part on its
    // own device, the composite is the one-process image.
    let mut s = common::preset("neghip", 96).reference();
    s.camera.elevation = -35.0;
    let scene = dir.path().join("gpu.toml");
    std::fs::write(&scene, s.to_toml()).unwrap();
    let (one, two) = (dir.path().join("one.exr"), dir.path().join("two.exr"));
    let gpu = |c: &mut Command| {
        let o = c.env("BONVOL_VALIDATION", "1").output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert!(o.status.success() && !err.contains("validation"), "{c:?}: {err}");
    };
    let scene = scene.to_str().unwrap();
    gpu(Command::new(bonvol).args(["render", scene, "--method", "gpu", "--out", one.to_str().unwrap()]));
    gpu(mpirun().args([
        "2",
        bonvol,
        "render",
        scene,
        "--distributed",
        "--method",
        "gpu",
        "--out",
        two.to_str().unwrap(),
    ]));
    let e = rms(&load(&one), &load(&two));
    assert!(e <= 1e-5, "gpu: RMS {e:.2e} between one process and two");
    // A shaded scene cannot be split: every process ends, with the input error's code.
    let out = dir.path().join("x.png");
    let o = mpirun()
        .args(["2", bonvol, "render", "neghip", "--distributed", "--shading", "on", "--out"])
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("shaded scenes are not rendered distributed"), "{err}");
}
