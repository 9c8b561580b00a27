//! The `bonvol` binary: `info --json` carries the numbers the library computes, and bad input exits
//! with code 2 and a one-line message.

mod common;

use bonvol::selection::{Selection, SelectionParams};
use bonvol::tree::BonTree;
use std::process::Command;

fn bonvol(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_bonvol")).args(args).output().unwrap()
}

fn json(args: &[&str]) -> serde_json::Value {
    let o = bonvol(args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn info_json_on_cthead_matches_the_library() {
    let dir = common::dataset("cthead");
    let j = json(&["info", "--data", dir.to_str().unwrap(), "--tolerance", "0.15", "--json"]);
    let v = bonvol::io::load(&dir).unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    let s = tree.stats();
    assert_eq!(j["dims"], serde_json::json!([256, 256, 113]));
    assert_eq!(j["spacing"], serde_json::json!([1.0, 1.0, 2.0]));
    assert_eq!((j["min"].as_f64().unwrap(), j["max"].as_f64().unwrap()), (0.0, 3272.0));
    assert!((j["mean"].as_f64().unwrap() - s.mean).abs() < 1e-9);
    assert!((j["std"].as_f64().unwrap() - s.std).abs() < 1e-9);
    assert_eq!(j["nodes"].as_u64().unwrap(), tree.node_count() as u64);
    assert_eq!(j["bytes"].as_u64().unwrap(), tree.bytes() as u64);
    // The 12-bit CT is held as i16: with the tree, within issue #14's 8 bytes a sample.
    let n = v.frame(0).unwrap().len();
    assert_eq!(j["sample_bytes"].as_u64(), Some(2));
    let total = (2 * n + tree.bytes()) as f64 / n as f64;
    assert!((j["total_bytes_per_sample"].as_f64().unwrap() - total).abs() < 1e-9, "{}", j["total_bytes_per_sample"]);
    assert!(total <= 8.0, "{total} bytes a sample");
    assert!(j["build_seconds"].as_f64().unwrap() > 0.0);
    // The memory check's estimate covers the peak of loading (f32 samples beside the 2-byte file)
    // and the tree.
    let held = (6 * n + tree.bytes()) as u64;
    let estimate = j["memory_estimate_bytes"].as_u64().unwrap();
    assert!(estimate >= held && estimate <= held + held / 2, "{estimate} vs {held}");
    let levels: u64 = j["levels"].as_array().unwrap().iter().map(|l| l["nodes"].as_u64().unwrap()).sum();
    assert_eq!(levels, tree.node_count() as u64);
    let sel =
        Selection::new(&tree, v.frame(0).unwrap(), v.dims(), SelectionParams { tolerance: 0.15, ..Default::default() });
    let c = sel.counts();
    let js = &j["selection"];
    assert_eq!(js["tolerance"].as_f64().unwrap() as f32, 0.15);
    for (k, n) in [
        ("regions", c.regions),
        ("constant", c.constant),
        ("trilinear", c.trilinear),
        ("cells", c.cells),
        ("skipped", c.skipped),
    ] {
        assert_eq!(js[k].as_u64().unwrap(), n, "selection.{k}");
    }
    assert_eq!(c.regions, c.constant + c.trilinear + c.cells);
}

#[test]
fn info_on_a_synthetic_default_and_a_folder_name() {
    let j = json(&["info", "--json"]);
    assert_eq!(j["dims"], serde_json::json!([64, 64, 64]));
    assert!(j["selection"].is_null());
    let j = json(&["info", "--synthetic", "trilinear:9x10x11", "--tolerance", "0", "--json"]);
    assert_eq!(j["selection"]["regions"].as_u64().unwrap(), 1, "exact data is drawn as the root");
    // A dataset named by folder, found through BONVOL_DATA.
    let o = Command::new(env!("CARGO_BIN_EXE_bonvol"))
        .args(["info", "--data", "neghip", "--json"])
        .env("BONVOL_DATA", common::data_dir())
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad_4x4x4_uint8.raw");
    std::fs::write(&bad, [0u8; 10]).unwrap();
    let imp = dir.path().join("imp.toml");
    std::fs::write(&imp, "points = [[1.0, 0.5], [0.0, 1.0]]\n").unwrap();
    for (args, fragment) in [
        (vec!["info", "--data", bad.to_str().unwrap()], "truncated"),
        (vec!["info", "--data", "/no/such/dataset"], "no such file"),
        (vec!["info", "--synthetic", "bogus"], "unknown synthetic"),
        (vec!["info", "--synthetic", "sphere:1x4x4"], "at least 2 samples"),
        (vec!["info", "--tolerance", "-1"], "tolerance"),
        (vec!["info", "--importance", imp.to_str().unwrap()], "increasing"),
        (vec!["info", "--frobnicate"], "unexpected argument"),
        (vec!["info", "--data", "x", "--synthetic", "sphere"], "cannot be used with"),
    ] {
        let o = bonvol(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(fragment), "{args:?}: expected '{fragment}' in {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    let o = bonvol(&["info", "--data", bad.to_str().unwrap()]);
    assert_eq!(String::from_utf8_lossy(&o.stderr).trim().lines().count(), 1);
}

#[test]
fn render_and_compare_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.exr");
    let b = dir.path().join("b.exr");
    let j = json(&["render", "--size", "40x30", "--out", a.to_str().unwrap(), "--json"]);
    for k in [
        "method",
        "integrator",
        "width",
        "height",
        "error_model",
        "max_error",
        "tolerance",
        "predicted_rms",
        "importance",
        "regions",
        "drawn_cells",
        "coarse_cells",
        "segments",
        "cells_visited",
        "seconds",
        "tree_seconds",
        "out",
    ] {
        assert!(!j[k].is_null(), "render --json lacks {k}");
    }
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(40), Some(30)));
    assert_eq!(j["method"], "cpu");
    let j2 = json(&["render", "--size", "40x30", "--method", "cpu-grid", "--out", b.to_str().unwrap(), "--json"]);
    assert_eq!(j2["method"], "cpu-grid");
    let m = json(&["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--json"]);
    assert!(m["rms"].as_f64().unwrap() < 1e-4, "cpu vs cpu-grid on the default scene: {m}");
    // Against a different view the images differ, and the diff image is written.
    let c = dir.path().join("c.exr");
    json(&["render", "--size", "40x30", "--azimuth", "100", "--out", c.to_str().unwrap(), "--json"]);
    let diff = dir.path().join("d.png");
    let m = json(&["compare", a.to_str().unwrap(), c.to_str().unwrap(), "--diff", diff.to_str().unwrap(), "--json"]);
    assert!(m["rms"].as_f64().unwrap() > 1e-3 && m["psnr"].as_f64().unwrap().is_finite());
    assert_eq!(bonvol::framebuffer::Framebuffer::load(&diff).unwrap().0.width, 40);
    // The EXR holds exactly what the library renders, alpha included.
    let (saved, has_alpha) = bonvol::framebuffer::Framebuffer::load(&a).unwrap();
    assert!(has_alpha);
    let mut s = bonvol::scene::Scene::load("default").unwrap();
    s.image.width = 40;
    s.image.height = 30;
    let (fb, _, _) = bonvol::cpu::render(&s.prepare().unwrap(), bonvol::cpu::CpuMethod::Tree, None);
    assert_eq!(saved, fb);
    // A PNG has no alpha: against the EXR of the same render only colour is compared, and said so.
    let png = dir.path().join("a.png");
    json(&["render", "--size", "40x30", "--out", png.to_str().unwrap(), "--json"]);
    let m = json(&["compare", a.to_str().unwrap(), png.to_str().unwrap(), "--json"]);
    assert_eq!(m["channels"], "rgb");
    assert!(m["rms"].as_f64().unwrap() < 0.5 / 255.0 * 1.01, "8-bit rounding only: {m}");
}

#[test]
fn render_rejects_bad_flags_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let tf = dir.path().join("tf.toml");
    std::fs::write(&tf, "points = [[0.0, 0.5, 0.5, 0.5, 1.5]]\n").unwrap();
    let scene = dir.path().join("s.toml");
    std::fs::write(&scene, "[camera]\nzoom = 1\nazimth = 3\n").unwrap();
    let bad_script = dir.path().join("script.txt");
    std::fs::write(&bad_script, "press 4\n").unwrap();
    for (args, fragment) in [
        (vec!["render", "--size", "0x10"], "image size"),
        (vec!["render", "--size", "big"], "--size"),
        (vec!["render", "--out", "x.jpg"], ".png or .exr"),
        (vec!["render", "--tf", tf.to_str().unwrap()], "outside [0, 1]"),
        (vec!["render", scene.to_str().unwrap()], "unknown field"),
        (vec!["render", "nosuchpreset"], "preset"),
        (vec!["render", "--clip", "1,2,3"], "--clip"),
        (vec!["render", "--zoom", "0"], "zoom"),
        (vec!["render", "--threads", "0"], "threads"),
        (vec!["render", "--threads", "100000"], "threads"),
        (vec!["render", "--method", "slicing", "--slices", "10000000"], "at most 16384"),
        (vec!["render", "--clip", "100,100,100,200,200,200"], "leaves nothing"),
        (vec!["compare", "/no/a.exr", "/no/b.exr"], "/no/a.exr"),
        (vec!["view", "--script", "/no/script.txt"], "/no/script.txt"),
        (vec!["view", "--script", bad_script.to_str().unwrap()], "script line 1"),
        (vec!["view", "--size", "0x10"], "image size"),
        (vec!["sweep", "--preset", "paper-hipip", "--methods", "cpu,warp"], "warp"),
    ] {
        let o = bonvol(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(fragment), "{args:?}: expected '{fragment}' in {err}");
    }
}

/// A scene file that only asks for the accurate integrator (the reference's), so a sweep's errors
/// are the selection's alone.
fn accurate_scene(dir: &std::path::Path) -> String {
    let path = dir.join("accurate.toml");
    std::fs::write(&path, "[render]\nintegrator = \"accurate\"\n").unwrap();
    path.display().to_string()
}

/// A tiny sweep writes its three files; the zero-error cpu row has zero error, error never falls as
/// the tolerance rises, and the plot is a real image.
#[test]
fn tiny_sweep_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let scene = accurate_scene(dir.path());
    let o = bonvol(&[
        "sweep",
        &scene,
        "--synthetic",
        "hipip-like:32",
        "--size",
        "32x32",
        "--methods",
        "cpu,projection,cpu-grid",
        "--tolerances",
        "0,0.3,0.7",
        "--repeats",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = j["rows"].as_array().unwrap();
    for k in ["method", "tolerance", "importance", "seconds", "first_seconds", "regions", "rms", "max"] {
        assert!(rows.iter().all(|r| !r[k].is_null()), "rows lack {k}");
    }
    let rms = |m: &str, t: f64| {
        rows.iter()
            .find(|r| r["method"] == m && (r["tolerance"].as_f64().unwrap() - t).abs() < 1e-6)
            .map(|r| r["rms"].as_f64().unwrap())
    };
    assert_eq!(rms("cpu", 0.0), Some(0.0));
    for m in ["cpu", "projection"] {
        let r: Vec<f64> = [0.0, 0.3, 0.7].iter().map(|&t| rms(m, t).unwrap()).collect();
        assert!(r[0] <= r[1] && r[1] <= r[2], "{m}: rms {r:?} falls as τ rises");
    }
    assert!(rms("cpu-grid", 0.0).unwrap() < 1e-4);
    assert_eq!(rms("cpu-grid", 0.3), None, "the grid has no tolerance");
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| 30 % | no |") && md.contains("RMS error"));
    let png = image::open(out.join("speed_vs_error.png")).unwrap().to_rgb8();
    let first = png.get_pixel(0, 0);
    let differing = png.pixels().filter(|p| *p != first).count();
    assert!(differing > 1000, "the plot is blank ({differing} pixels differ from the background)");
    // Bad lists are input errors.
    let o = bonvol(&["sweep", "--methods", "cpu,warp", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let o = bonvol(&["sweep", "--max-errors", "0,2", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "a target RMS above 1");
}

/// `--max-errors` sweeps the optical target: each row's measured RMS is within its prediction, which
/// is within the target, and the report shows predicted beside measured.
#[test]
fn sweep_over_optical_targets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let scene = accurate_scene(dir.path());
    let args =
        ["sweep", &scene, "--synthetic", "hipip-like:32", "--size", "32x32", "--methods", "cpu", "--repeats", "1"];
    let o = bonvol(&[&args[..], &["--max-errors", "0,0.003,0.03", "--out", out.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 3);
    for r in rows {
        let (e, p, m) =
            (r["max_error"].as_f64().unwrap(), r["predicted_rms"].as_f64().unwrap(), r["rms"].as_f64().unwrap());
        assert_eq!(r["error_model"], "optical");
        assert!(m <= p && p <= e * (1.0 + 1e-6), "{r}");
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| E 0.003 | no |") && md.contains("Predicted RMS"), "{md}");
}

/// `--max-error` selects by the optical model and reports its prediction; the two rules' parameters
/// cannot be mixed.
#[test]
fn render_with_an_optical_target() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.png");
    let o = out.to_str().unwrap();
    let exact = json(&["render", "--size", "48x48", "--tolerance", "0", "--out", o, "--json"]);
    assert_eq!(exact["error_model"], "paper");
    assert_eq!(exact["predicted_rms"].as_f64(), Some(0.0));
    let j = json(&["render", "--size", "48x48", "--max-error", "0.01", "--out", o, "--json"]);
    assert_eq!(j["error_model"], "optical");
    let predicted = j["predicted_rms"].as_f64().unwrap();
    assert!(predicted > 0.0 && predicted <= 0.01 * (1.0 + 1e-6), "{j}");
    assert!(j["regions"].as_u64() < exact["regions"].as_u64(), "E = 0.01 draws fewer regions: {j}");
    assert!(j["coarse_cells"].as_u64() > exact["coarse_cells"].as_u64(), "{j}");
    let scene = dir.path().join("s.toml");
    std::fs::write(&scene, "[selection]\ntolerance = 0.1\n").unwrap();
    for (args, fragment) in [
        (vec!["render", "--tolerance", "0.1", "--max-error", "0.01"], "cannot be used with"),
        (vec!["render", "--error-model", "optical", "--tolerance", "0.1"], "paper rule"),
        (vec!["render", "--error-model", "paper", "--max-error", "0.1"], "optical model"),
        (vec!["render", "--max-error", "1.5"], "max_error"),
        (vec!["render", scene.to_str().unwrap()], "error_model"),
    ] {
        let r = bonvol(&[&args[..], &["--out", o]].concat());
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(fragment), "{args:?}: expected '{fragment}' in {err}");
        // clap prints its usage after a conflict; every error of bonvol's own is one line.
        assert!(fragment == "cannot be used with" || err.trim().lines().count() == 1, "{args:?}: {err}");
    }
}

/// A device behind any reader's extension is refused at once by what it is, never read.
#[test]
fn special_files_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    for ext in ["nrrd", "nhdr", "nii", "mha", "mhd", "vtk", "vti", "slc", "toml"] {
        let link = dir.path().join(format!("zero.{ext}"));
        std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
        let start = std::time::Instant::now();
        let o = bonvol(&["info", "--data", link.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{ext}: {err}");
        assert!(err.contains("not a regular file") && err.trim().lines().count() == 1, "{ext}: {err}");
        assert!(start.elapsed().as_secs_f64() < 5.0, "{ext}: took {:?}", start.elapsed());
    }
}

/// Output piped into a reader that stops early (`info | head -1`) ends the process quietly: no panic.
#[test]
fn a_closed_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    let mut child = Command::new(env!("CARGO_BIN_EXE_bonvol"))
        .args(["info", "--synthetic", "sphere:8"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert!(o.status.success() || o.status.signal() == Some(13), "{:?}: {err}", o.status);
}

/// The exit-code policy: 2 for what the user gave, 3 for what the environment lacks.
#[test]
fn exit_codes_follow_the_policy() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.png");
    let o = out.to_str().unwrap();
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let nosuch = dir.path().join("nosuch.toml");
    let n = nosuch.to_str().unwrap();
    for (args, code) in [
        (vec!["render", "--importance", n, "--out", o], 2),
        (vec!["render", "--tf", n, "--out", o], 2),
        (
            vec![
                "sweep",
                "--synthetic",
                "sphere:8",
                "--size",
                "8x8",
                "--methods",
                "cpu",
                "--out",
                file.to_str().unwrap(),
            ],
            2,
        ),
        (vec!["render", "--method", "gpu", "--gpu-budget", "0.01", "--size", "64x64", "--out", o], 3),
        (vec!["render", "--method", "slicing", "--shading", "on", "--size", "8x8", "--out", o], 2),
    ] {
        let r = bonvol(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(code), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
    let r = Command::new(env!("CARGO_BIN_EXE_bonvol"))
        .args(["view", "--size", "16x16"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(3), "view without a display: {}", String::from_utf8_lossy(&r.stderr));
}

/// A volume the machine cannot hold is refused before its samples are allocated, saying how much it
/// needs (exit 3: the environment); a bad `BONVOL_MEMORY` is bad input (exit 2).
#[test]
fn a_volume_too_big_for_memory_is_refused_up_front() {
    let neghip = common::dataset("neghip");
    let data = neghip.to_str().unwrap();
    for (limit, code, says) in [("1M", 3, "need about"), ("1Q", 2, "BONVOL_MEMORY"), ("1G", 0, "")] {
        for args in [vec!["info", "--data", data], vec!["info", "--synthetic", "sphere:64"]] {
            // Scratch files off: the refusal, not the out-of-core path (tested below).
            let r = Command::new(env!("CARGO_BIN_EXE_bonvol"))
                .args(&args)
                .env("BONVOL_MEMORY", limit)
                .env("BONVOL_SCRATCH", "off")
                .output()
                .unwrap();
            let err = String::from_utf8_lossy(&r.stderr);
            assert_eq!(r.status.code(), Some(code), "{limit} {args:?}: {err}");
            assert!(err.contains(says) && err.trim().lines().count() == usize::from(code != 0), "{err}");
        }
    }
}

/// Out of core — the samples read in place from the file, the tree's and the selection's large
/// arrays in scratch files — a render makes the image it makes in memory, bit for bit. A memory
/// limit the volume does not fit turns both on by itself and says so on one line; a scratch folder
/// that cannot hold files is bad input.
#[test]
fn out_of_core_renders_the_in_memory_image() {
    let dir = tempfile::tempdir().unwrap();
    // 256³ bytes, a smooth blob and a shell: the tree's arrays pass the scratch heap's 16 MiB.
    let n = 256usize;
    let value = |i: usize| {
        let p = [i % n, i / n % n, i / (n * n)].map(|c| c as f32 / n as f32 - 0.5);
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        (200.0 * (-(p[0] - 0.1).powi(2) * 20.0 - p[1] * p[1] * 30.0 - p[2] * p[2] * 25.0).exp()
            + 120.0 * (-((r - 0.4) / 0.03).powi(2)).exp()) as u8
    };
    let raw = dir.path().join("blob_256x256x256_uint8.raw");
    std::fs::write(&raw, (0..n * n * n).map(value).collect::<Vec<u8>>()).unwrap();
    let scratch = dir.path().join("scratch");
    std::fs::create_dir(&scratch).unwrap();
    let render = |out: &str, env: &[(&str, &std::path::Path)]| {
        let out = dir.path().join(out);
        let mut c = Command::new(env!("CARGO_BIN_EXE_bonvol"));
        c.args(["render", "--data", raw.to_str().unwrap(), "--size", "64x64", "--azimuth", "30", "--elevation", "20"]);
        c.args(["--out", out.to_str().unwrap(), "--json"]);
        let r = c.envs(env.iter().copied()).output().unwrap();
        let err = String::from_utf8_lossy(&r.stderr).into_owned();
        assert!(r.status.success(), "{env:?}: {err}");
        let j: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
        (bonvol::framebuffer::Framebuffer::load(&out).unwrap().0, j, err)
    };
    let path = std::path::Path::new;
    let (in_memory, j, _) = render("a.exr", &[("BONVOL_MAP", path("never")), ("BONVOL_SCRATCH", path("off"))]);
    assert_eq!((j["samples_mapped"].as_bool(), j["scratch_peak_bytes"].as_u64()), (Some(false), Some(0)));
    let (out_of_core, j, _) = render("b.exr", &[("BONVOL_MAP", path("always")), ("BONVOL_SCRATCH", &scratch)]);
    assert_eq!(j["samples_mapped"].as_bool(), Some(true));
    let peak = j["scratch_peak_bytes"].as_u64().unwrap();
    assert!(peak >= 2 * bonvol::scratch_heap::LARGE as u64, "{peak} bytes in scratch files");
    assert_eq!(out_of_core, in_memory);
    // 16 MB of samples against a 64 MB limit: over the 64 MB a copy and the tree would need.
    let (by_itself, j, err) = render("c.exr", &[("BONVOL_MEMORY", path("64M")), ("TMPDIR", &scratch)]);
    assert!(err.contains("out of core") && err.trim().lines().count() == 1, "{err}");
    assert_eq!(j["samples_mapped"].as_bool(), Some(true));
    assert!(j["scratch_peak_bytes"].as_u64().unwrap() > 0);
    assert_eq!(by_itself, in_memory);
    let r = Command::new(env!("CARGO_BIN_EXE_bonvol"))
        .args(["info", "--synthetic", "sphere:8"])
        .env("BONVOL_SCRATCH", dir.path().join("no-such-folder"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    assert!(err.contains("BONVOL_SCRATCH") && err.trim().lines().count() == 1, "{err}");
}

/// `export` writes raw samples and a descriptor that read back, copied or in place, as the volume
/// itself: the CT head's slices and a 4-D NIfTI, value for value; `--out` must name a toml.
#[test]
fn export_round_trips() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["cthead", "fmri_example4d"] {
        let source = common::dataset(name);
        let toml = dir.path().join(format!("{name}.toml"));
        let r = bonvol(&["export", "--data", source.to_str().unwrap(), "--out", toml.to_str().unwrap()]);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let want = bonvol::io::load(&source).unwrap();
        let got = bonvol::io::load(&toml).unwrap();
        assert_eq!((got.dims(), got.time_steps(), got.spacing()), (want.dims(), want.time_steps(), want.spacing()));
        assert_eq!(got.data().to_vec(), want.data().to_vec(), "{name}");
        let j = Command::new(env!("CARGO_BIN_EXE_bonvol"))
            .args(["info", "--data", toml.to_str().unwrap(), "--json"])
            .env("BONVOL_MAP", "always")
            .output()
            .unwrap();
        let j: serde_json::Value = serde_json::from_slice(&j.stdout).unwrap();
        assert_eq!(j["samples_mapped"].as_bool(), Some(true), "{name}");
        assert!((j["mean"].as_f64().unwrap() - want.stats(0).unwrap().mean).abs() < 1e-9, "{name}");
    }
    let r = bonvol(&["export", "--synthetic", "sphere:8", "--out", dir.path().join("x.raw").to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(2));
}

/// `--time-step` picks a step of a 4-D volume; one past the last is bad input.
#[test]
fn render_a_time_step() {
    let dir = tempfile::tempdir().unwrap();
    let data = common::dataset("fmri_example4d");
    let d = data.to_str().unwrap();
    let paths: Vec<String> = (0..2).map(|t| dir.path().join(format!("t{t}.exr")).display().to_string()).collect();
    for (t, p) in paths.iter().enumerate() {
        json(&["render", "--data", d, "--time-step", &t.to_string(), "--size", "32x32", "--out", p, "--json"]);
    }
    let m = json(&["compare", &paths[0], &paths[1], "--json"]);
    assert!(m["rms"].as_f64().unwrap() > 1e-4, "steps 0 and 1 look the same: {m}");
    let o = bonvol(&["render", "--data", d, "--time-step", "2", "--out", &paths[0]]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
}

/// DICOM from the command line: `info` lists a folder's series and reads one by `--series`; what is
/// not a volume exits 2 with one line; `render --series` reads the chosen series.
#[test]
fn dicom_series_from_the_command_line() {
    let root = common::dataset("dicom_pcir");
    let r = root.to_str().unwrap();
    let listing = json(&["info", "--data", r, "--json"]);
    let uids: Vec<&str> = listing["series"].as_array().unwrap().iter().map(|s| s["uid"].as_str().unwrap()).collect();
    assert_eq!(uids.len(), 2, "{listing}");
    let dose = json(&["info", "--data", r, "--series", uids[0], "--json"]);
    assert_eq!(dose["dims"], serde_json::json!([10, 10, 15]));
    assert_eq!(dose["series"][0]["modality"], "RTDOSE");
    for p in [root.join("MR700"), root.join("MR_small.dcm")] {
        let o = bonvol(&["info", "--data", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: {err}", p.display());
        assert!(err.contains("not a regular volume") && err.trim_end().lines().count() == 1, "{err}");
    }
    let out = tempfile::tempdir().unwrap();
    let png = out.path().join("dose.png");
    let o = bonvol(&["render", "--data", r, "--series", uids[0], "--size", "16x16", "--out", png.to_str().unwrap()]);
    assert!(o.status.success() && png.is_file(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = bonvol(&["render", "--data", r, "--size", "16x16", "--out", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The default picture of a CT and an MR head (`--data` only, 256², the derived transfer function
/// and its framing): the head covers at least a quarter of the frame, the frame's mean brightness
/// is at least 40/255, and what is covered is not one flat colour (skin over bone, folds).
#[test]
fn default_pictures_show_the_head() {
    let out = tempfile::tempdir().unwrap();
    for name in ["cthead", "head_mr"] {
        let exr = out.path().join(format!("{name}.exr"));
        let data = common::dataset(name);
        json(&["render", "--data", data.to_str().unwrap(), "--out", exr.to_str().unwrap(), "--json"]);
        let (fb, _) = bonvol::framebuffer::Framebuffer::load(&exr).unwrap();
        // What `bonvol render` writes as PNG: colour over the black background, 8 bits.
        let bytes: Vec<[f32; 3]> =
            fb.pixels.iter().map(|p| [0, 1, 2].map(|c| (p[c].clamp(0.0, 1.0) * 255.0).round())).collect();
        let covered: Vec<f32> = bytes
            .iter()
            .filter(|c| c.iter().cloned().fold(0.0, f32::max) > 8.0)
            .map(|c| (c[0] + c[1] + c[2]) / 3.0)
            .collect();
        let coverage = covered.len() as f32 / bytes.len() as f32;
        let mean = bytes.iter().map(|c| (c[0] + c[1] + c[2]) / 3.0).sum::<f32>() / bytes.len() as f32;
        let m = covered.iter().sum::<f32>() / covered.len().max(1) as f32;
        let spread = (covered.iter().map(|v| (v - m).powi(2)).sum::<f32>() / covered.len().max(1) as f32).sqrt();
        assert!(
            coverage >= 0.25 && mean >= 40.0 && spread >= 20.0,
            "{name}: coverage {coverage:.2}, mean {mean:.1}, spread {spread:.1}"
        );
    }
}
