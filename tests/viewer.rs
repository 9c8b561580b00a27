//! `bonvol view` under Xvfb on lavapipe, driven by a script: it switches through every method,
//! changes tolerance, importance, projection and the view, resizes the window (the swapchain is
//! rebuilt and frames follow the new size), asks for the reference, and saves. The
//! saved framebuffer must equal `bonvol render` of the saved scene with the same method (1e−5 RMS:
//! the same renderer on the same inputs), and an X screenshot of the window (xwd) must equal the
//! saved PNG within 8-bit rounding (the viewer copies the PNG's bytes to the swapchain). Validation
//! is on; any message, including leaked objects at exit, makes the viewer exit non-zero.
//!
//! A second session drives the side panel's script commands: the window's `screenshot` shows the
//! panel with the histogram beside the frame and the orientation axes over it (until `B`), equals
//! what xwd reads from the screen, a scripted
//! transfer-function edit changes the frame, and the scene saved after the edit renders to the
//! same PNG bytes with `bonvol render`.
//!
//! Each test starts its own Xvfb on a free display; `./run` installs xvfb and x11-apps (xwd).

mod common;

use bonvol::compare::compare;
use bonvol::framebuffer::Framebuffer;
use bonvol::viewer::panel::WIDTH as PANEL_WIDTH;
use bonvol::viewer::transfer_editor::HISTOGRAM_COLOUR;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// One X server per test, one test at a time: two servers started at once can both see a display
/// free and one viewer end up on the other's server (windows overlapping in xwd's dump).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    /// Starts Xvfb on the first display whose lock no live server holds (Xvfb clears a stale
    /// lock itself; a display taken by a test running beside this one makes it exit, and the
    /// next is tried).
    fn start() -> Xvfb {
        for n in 90..140 {
            let lock = format!("/tmp/.X{n}-lock");
            let held = std::fs::read_to_string(&lock)
                .ok()
                .and_then(|pid| pid.trim().parse::<i32>().ok())
                .is_some_and(|pid| Path::new(&format!("/proc/{pid}")).exists());
            if held {
                continue;
            }
            let mut child = Command::new("Xvfb")
                .args([&format!(":{n}"), "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap_or_else(|e| panic!("cannot start Xvfb ({e}): install xvfb (./run does)"));
            let socket = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
            let start = Instant::now();
            while start.elapsed() < Duration::from_secs(10) {
                if child.try_wait().ok().flatten().is_some() {
                    break;
                }
                if socket.exists() {
                    return Xvfb { child, display: format!(":{n}") };
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        panic!("no free X display in :90..:140");
    }
}

impl Drop for Xvfb {
    /// SIGTERM, so the server removes its lock and socket.
    fn drop(&mut self) {
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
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

/// What a scripted viewer session left: its folder, stderr, and xwd's dump of the window taken
/// when the script reached `touch READY`.
struct Session {
    dir: tempfile::TempDir,
    screen: (u32, u32, Vec<[u8; 3]>),
}

/// Runs `bonvol view ARGS --script` with `script` (where `READY` is replaced by the file to
/// touch), takes an xwd dump of the window at that point, and waits for a clean exit.
fn run_session(args: &[&str], script: &str) -> Session {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let x = Xvfb::start();
    let dir = tempfile::tempdir().unwrap();
    let ready = dir.path().join("ready");
    let script_file = dir.path().join("script.txt");
    let text = script.replace("READY", ready.to_str().unwrap()).replace("DIR", dir.path().to_str().unwrap());
    std::fs::write(&script_file, text).unwrap();
    let viewer = Command::new(env!("CARGO_BIN_EXE_bonvol"))
        .arg("view")
        .args(args)
        .arg("--script")
        .arg(&script_file)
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
    Session { dir, screen: read_xwd(&shot.stdout) }
}

/// The largest difference, in 8-bit levels, between the window's pixels right of the panel and
/// a frame.
fn frame_area_difference((w, _, screen): &(u32, u32, Vec<[u8; 3]>), frame: &Framebuffer) -> f32 {
    let left = PANEL_WIDTH as u32;
    let mut worst = 0.0f32;
    for y in 0..frame.height {
        for x in 0..frame.width {
            let (s, p) = (screen[(y * w + left + x) as usize], frame.pixels[(y * frame.width + x) as usize]);
            worst = (0..3).map(|c| (s[c] as f32 - p[c] * 255.0).abs()).fold(worst, f32::max);
        }
    }
    worst
}

#[test]
fn scripted_session_saves_what_render_makes_and_shows_what_it_saves() {
    // The window is the frame plus the panel: 412 × 84 leaves a 112 × 84 frame.
    let width = 112 + PANEL_WIDTH as u32;
    let session = run_session(
        &["neghip", "--size", "96x72"],
        &format!(
            "key b\nkey 1\nkey 2\nkey 3\nkey 4\nkey 5\nkey 6\nkey ]\nkey ]\nkey [\nkey i\nkey p\ndrag 30 10\nwheel 1\n\
             resize {width} 84\nkey 5\nkey r\nkey s\ntouch READY\nwait 2500\nkey esc\n"
        ),
    );
    let dir = &session.dir;
    let exe = env!("CARGO_BIN_EXE_bonvol");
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

    // The window shows the saved PNG beside the panel.
    let png = Framebuffer::load(&stem.with_extension("png")).unwrap().0;
    assert_eq!((png.width, png.height), (112, 84), "the frame is rendered at the size the resized window leaves");
    assert_eq!((session.screen.0, session.screen.1), (width, 84), "window size");
    let worst = frame_area_difference(&session.screen, &png);
    assert!(worst <= 1.0, "window differs from the saved PNG by {worst} levels");
}

#[test]
fn the_panel_shows_the_histogram_and_its_edits_render_as_saved() {
    let session = run_session(
        &["neghip", "--size", "160x560"],
        "screenshot DIR/annotated.png\nkey b\nscreenshot DIR/before.png\ntf-preset viridis\ntf-point 1 50 0.2\ntf-colour 1 1 0.2 0\nkey s\n\
         screenshot DIR/after.png\ntouch READY\nwait 2500\nkey esc\n",
    );
    let dir = session.dir.path();
    let load = |name: &str| image::open(dir.join(name)).unwrap().to_rgb8();
    let (annotated, before, after) = (load("annotated.png"), load("before.png"), load("after.png"));
    let window = (160 + PANEL_WIDTH as u32, 560);
    assert_eq!(before.dimensions(), window, "the screenshot is the whole window");

    // The panel is drawn left of the frame, with the histogram's bars in it.
    let bars = before
        .enumerate_pixels()
        .filter(|(x, _, p)| (*x as f32) < PANEL_WIDTH && (0..3).all(|c| p[c].abs_diff(HISTOGRAM_COLOUR[c]) <= 2))
        .count();
    assert!(bars > 2000, "{bars} pixels of histogram bars in the panel");
    let panel_lit = before.enumerate_pixels().filter(|(x, _, p)| (*x as f32) < PANEL_WIDTH && p[0] > 150).count();
    assert!(panel_lit > 500, "{panel_lit} bright pixels (text, controls) in the panel");

    // Orientation axes (x red) are drawn over the frame until `B` hides them.
    let red = |img: &image::RgbImage| {
        img.enumerate_pixels()
            .filter(|(x, _, p)| *x >= PANEL_WIDTH as u32 && p[0] > 180 && p[1] < 90 && p[2] < 90)
            .count()
    };
    assert!(
        red(&annotated) > 20 && red(&before) == 0,
        "x axis pixels: {} shown, {} hidden",
        red(&annotated),
        red(&before)
    );

    // The screenshot is what the screen shows (xwd, taken after it).
    let (w, h, screen) = &session.screen;
    assert_eq!((*w, *h), window);
    let off = screen.iter().zip(after.pixels()).filter(|(s, p)| **s != p.0).count();
    assert_eq!(off, 0, "{off} pixels differ between `screenshot` and xwd");

    // The edit changed the frame, and the frame shown is the one saved.
    let left = PANEL_WIDTH as u32;
    let (mut sum, mut n) = (0.0f64, 0u32);
    for ((x, _, a), b) in before.enumerate_pixels().zip(after.pixels()) {
        if x >= left {
            sum += (0..3).map(|c| ((a[c] as f64 - b[c] as f64) / 255.0).powi(2)).sum::<f64>();
            n += 3;
        }
    }
    let changed = (sum / n as f64).sqrt();
    assert!(changed > 0.01, "the transfer-function edit changed the frame by only {changed} RMS");
    let stem = dir.join("bonvol-view-000");
    let saved = Framebuffer::load(&stem.with_extension("png")).unwrap().0;
    let worst = frame_area_difference(&session.screen, &saved);
    assert!(worst <= 1.0, "window differs from the saved PNG by {worst} levels");

    // The saved scene names the edited function and renders to the same PNG bytes.
    let toml = std::fs::read_to_string(stem.with_extension("toml")).unwrap();
    assert!(toml.contains("[transfer]") && toml.contains("[50.0, 1.0, 0.2, 0.0, 0.2]"), "{toml}");
    assert!(renders_to_its_png(&stem), "render of the saved scene differs from the saved PNG");
}

/// Whether `bonvol render STEM.toml` writes exactly the bytes of the viewer's `STEM.png`.
fn renders_to_its_png(stem: &Path) -> bool {
    let rendered = stem.with_extension("render.png");
    let r = Command::new(env!("CARGO_BIN_EXE_bonvol"))
        .args(["render", stem.with_extension("toml").to_str().unwrap(), "--out"])
        .arg(&rendered)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    std::fs::read(&rendered).unwrap() == std::fs::read(stem.with_extension("png")).unwrap()
}

/// The time-step slider of a 4-D volume: the step's frame is what `bonvol render` makes of the
/// saved scene (the volume in memory is used again, not read again), and differs from step 0's.
#[test]
fn a_time_step_set_from_the_panel_renders_as_saved() {
    let data = common::dataset("fmri_example4d");
    let session = run_session(
        &["--data", data.to_str().unwrap(), "--size", "96x96"],
        "key b\nkey s\nset time-step 1\nkey s\ntouch READY\nwait 2500\nkey esc\n",
    );
    let dir = session.dir.path();
    let mut frames = Vec::new();
    for k in 0..2 {
        let stem = dir.join(format!("bonvol-view-00{k}"));
        let toml = std::fs::read_to_string(stem.with_extension("toml")).unwrap();
        assert!(toml.contains(&format!("time_step = {k}")), "{toml}");
        assert!(renders_to_its_png(&stem), "step {k}: render of the saved scene differs");
        frames.push(Framebuffer::load(&stem.with_extension("png")).unwrap().0);
    }
    let m = compare(&frames[0], &frames[1]).unwrap();
    assert!(m.max > 0.01, "the two time steps drew the same frame (max {})", m.max);
    let (w, h, _) = &session.screen;
    assert_eq!((*w, *h), (96 + PANEL_WIDTH as u32, 96));
    assert!(frame_area_difference(&session.screen, &frames[1]) <= 1.0, "the window shows step 1");
}
