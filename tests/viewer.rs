//! `bonvol view` under Xvfb on lavapipe, driven by a script: it switches through every method,
//! changes tolerance, importance, projection and the view, resizes the window (the swapchain is
//! rebuilt and frames follow the new size), asks for the reference, and saves. The
//! saved framebuffer must equal `bonvol render` of the saved scene with the same method (1e−5 RMS:
//! the same renderer on the same inputs), and an X screenshot of the window (xwd) must equal the
//! saved PNG within 8-bit rounding (the viewer copies the PNG's bytes to the swapchain). Validation
//! is on; any message, including leaked objects at exit, makes the viewer exit non-zero.
//!
//! The test starts its own Xvfb on a free display; `./run` installs xvfb and x11-apps (xwd).

use bonvol::compare::compare;
use bonvol::framebuffer::Framebuffer;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        for n in 90..140 {
            if Path::new(&format!("/tmp/.X{n}-lock")).exists() {
                continue;
            }
            let child = Command::new("Xvfb")
                .args([&format!(":{n}"), "-screen", "0", "320x240x24", "-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start Xvfb ({e}): install xvfb (./run does)"));
            let socket = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
            let start = Instant::now();
            while !socket.exists() && start.elapsed() < Duration::from_secs(10) {
                std::thread::sleep(Duration::from_millis(50));
            }
            assert!(socket.exists(), "Xvfb :{n} did not come up");
            return Xvfb { child, display: format!(":{n}") };
        }
        panic!("no free X display in :90..:140");
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Reads an xwd dump (ZPixmap, 24/32 bits per pixel) as 8-bit RGB.
fn read_xwd(bytes: &[u8]) -> (u32, u32, Vec<[u8; 3]>) {
    let word = |i: usize| u32::from_be_bytes(bytes[4 * i..4 * i + 4].try_into().unwrap());
    let (header, format, w, h, order, bpp, bpl, ncolors) =
        (word(0), word(2), word(4), word(5), word(7), word(11), word(12), word(19));
    assert_eq!((format, bpp), (2, 32), "expected a 32-bit ZPixmap");
    let (rmask, gmask, bmask) = (word(14), word(15), word(16));
    let data = &bytes[(header + 12 * ncolors) as usize..];
    let mut px = Vec::with_capacity((w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let o = (y * bpl + 4 * x) as usize;
            let b: [u8; 4] = data[o..o + 4].try_into().unwrap();
            let v = if order == 0 { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) };
            let ch = |m: u32| ((v & m) >> m.trailing_zeros()) as u8;
            px.push([ch(rmask), ch(gmask), ch(bmask)]);
        }
    }
    (w, h, px)
}

#[test]
fn scripted_session_saves_what_render_makes_and_shows_what_it_saves() {
    let x = Xvfb::start();
    let dir = tempfile::tempdir().unwrap();
    let ready = dir.path().join("ready");
    let script = dir.path().join("script.txt");
    std::fs::write(
        &script,
        format!(
            "key 1\nkey 2\nkey 3\nkey 4\nkey 5\nkey 6\nkey ]\nkey ]\nkey [\nkey i\nkey p\ndrag 30 10\nwheel 1\nresize 112 84\n\
             key 5\nkey r\nkey s\ntouch {}\nwait 2500\nkey esc\n",
            ready.display()
        ),
    )
    .unwrap();
    let exe = env!("CARGO_BIN_EXE_bonvol");
    let viewer = Command::new(exe)
        .args(["view", "neghip", "--size", "96x72", "--script"])
        .arg(&script)
        .arg("--save-dir")
        .arg(dir.path())
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("BONVOL_VALIDATION", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !ready.exists() && start.elapsed() < Duration::from_secs(300) {
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(ready.exists(), "the viewer never reached the end of its script");
    std::thread::sleep(Duration::from_millis(200)); // the file is written, then closed
    let id = std::fs::read_to_string(&ready).unwrap();
    assert_ne!(id.trim(), "0", "no X11 window id");
    let shot = Command::new("xwd")
        .args(["-silent", "-id", id.trim()])
        .env("DISPLAY", &x.display)
        .output()
        .unwrap_or_else(|e| panic!("cannot run xwd ({e}): install x11-apps (./run does)"));
    assert!(shot.status.success(), "xwd: {}", String::from_utf8_lossy(&shot.stderr));
    let out = viewer.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "viewer failed: {stderr}");
    assert!(!stderr.contains("alidation"), "validation messages: {stderr}");

    // The saved framebuffer is `bonvol render` of the saved scene.
    let stem = dir.path().join("bonvol-view-000");
    let toml = std::fs::read_to_string(stem.with_extension("toml")).unwrap();
    assert!(toml.starts_with("# bonvol view: method projection-preint"), "{toml}");
    assert!(toml.contains("projection = \"persp\"") && toml.contains("use_importance = true"), "{toml}");
    let rendered = dir.path().join("render.exr");
    let r = Command::new(exe)
        .args(["render", stem.with_extension("toml").to_str().unwrap(), "--method", "projection-preint", "--out"])
        .arg(&rendered)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let saved = Framebuffer::load(&stem.with_extension("exr")).unwrap().0;
    let m = compare(&saved, &Framebuffer::load(&rendered).unwrap().0).unwrap();
    assert!(m.rms <= 1e-5, "saved vs render: rms {}", m.rms);
    assert!(saved.pixels.iter().any(|p| p[3] > 0.1), "the saved frame is empty");

    // The window shows the saved PNG.
    let (w, h, screen) = read_xwd(&shot.stdout);
    let png = Framebuffer::load(&stem.with_extension("png")).unwrap().0;
    assert_eq!((png.width, png.height), (112, 84), "the frame is rendered at the resized window's size");
    assert_eq!((w, h), (png.width, png.height), "window size");
    let worst = screen
        .iter()
        .zip(&png.pixels)
        .map(|(s, p)| (0..3).map(|c| (s[c] as f32 - p[c] * 255.0).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(worst <= 1.0, "window differs from the saved PNG by {worst} levels");
}
