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
    assert_eq!(j["nodes"].as_u64().unwrap(), tree.nodes().len() as u64);
    assert_eq!(j["bytes"].as_u64().unwrap(), tree.bytes() as u64);
    assert!(j["build_seconds"].as_f64().unwrap() > 0.0);
    let levels: u64 = j["levels"].as_array().unwrap().iter().map(|l| l["nodes"].as_u64().unwrap()).sum();
    assert_eq!(levels, tree.nodes().len() as u64);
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
