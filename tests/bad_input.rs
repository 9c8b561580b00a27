//! The hostile-input corpus (`tests/bad-input/`, listed in its `expected.toml`): every malformed
//! volume, scene, transfer function and importance file makes `bonvol` exit with code 2 and one
//! line naming the file and the problem — no panic, no backtrace.

use std::path::PathBuf;
use std::process::Command;

#[derive(serde::Deserialize)]
struct Case {
    file: String,
    kind: String,
    fragment: String,
    /// The file the message must name, when it is not `file` (a missing slice, say).
    names: Option<String>,
}

#[derive(serde::Deserialize)]
struct Corpus {
    case: Vec<Case>,
}

#[test]
fn every_bad_file_exits_2_with_one_line() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/bad-input");
    let corpus: Corpus = toml::from_str(&std::fs::read_to_string(dir.join("expected.toml")).unwrap()).unwrap();
    assert!(corpus.case.len() >= 30, "the corpus should hold at least 30 files");
    let out = tempfile::tempdir().unwrap();
    let png = out.path().join("x.png");
    for c in &corpus.case {
        let path = dir.join(&c.file);
        assert!(path.exists(), "{} listed but missing", c.file);
        let p = path.to_str().unwrap();
        let args: Vec<&str> = match c.kind.as_str() {
            "data" => vec!["info", "--data", p],
            "scene" => vec!["render", p, "--size", "8x8", "--out", png.to_str().unwrap()],
            "tf" => vec!["render", "--tf", p, "--size", "8x8", "--out", png.to_str().unwrap()],
            "importance" => vec!["info", "--importance", p],
            k => panic!("unknown kind {k}"),
        };
        let o = Command::new(env!("CARGO_BIN_EXE_bonvol")).args(&args).env("RUST_BACKTRACE", "1").output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{}: exit {:?}: {err}", c.file, o.status.code());
        assert_eq!(err.trim_end().lines().count(), 1, "{}: not one line: {err}", c.file);
        assert!(!err.contains("panicked") && !err.contains("backtrace"), "{}: {err}", c.file);
        let named = c.names.as_deref().unwrap_or_else(|| c.file.rsplit('/').next().unwrap());
        assert!(err.contains(named), "{}: the message does not name the file: {err}", c.file);
        assert!(err.contains(&c.fragment), "{}: expected '{}' in: {err}", c.file, c.fragment);
    }
}
