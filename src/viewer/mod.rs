//! `bonvol view`: a winit window with a Vulkan swapchain showing any method's framebuffer beside
//! a side panel ([`panel`], egui) with the method, the error model and its target, importance,
//! integrator, shading, projection, time step, the frame's numbers and the transfer-function and
//! importance editors ([`transfer_editor`]); everything is on keys too ([`controls`] lists them)
//! and scriptable.
//!
//! Frames come from the render thread ([`worker`]), which runs exactly the renderers `bonvol render`
//! and the tests use, at the window's size; the window thread only puts the framebuffer on screen
//! ([`crate::gpu::driver::Swapchain`]: the PNG's bytes, copied), so what is saved with `S` is what
//! is shown. The window has its own Vulkan instance and device for presenting; the render thread
//! has the renderers' own. This file holds the event loop, the actions and the script; what a
//! present draws is in `display.rs`, what the panel's settings change in `settings.rs`.

pub mod annotations;
pub mod controls;
mod display;
pub mod overlay;
pub mod panel;
mod settings;
pub mod transfer_editor;
pub mod worker;

use crate::compare::Metrics;
use crate::gpu::driver::{Device, DeviceNeeds, Instance, Surface, Swapchain};
use crate::gpu::{ContextOptions, GpuError, VkContext};
use crate::render::Method;
use crate::scene::{ErrorModel, Scene};
use controls::{Action, Step};
use display::Interface;
use overlay::EguiOverlay;
use raw_window_handle::{HasDisplayHandle, HasWindowHandle, RawWindowHandle};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop, EventLoopProxy};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};
use worker::{Change, Done, Job, Reply, Worker};

/// What `bonvol view` was asked for.
pub struct ViewerOptions {
    pub scene: Scene,
    /// Index into [`Method::NAMES`].
    pub method: usize,
    pub script: Vec<Step>,
    /// Where `S` writes.
    pub save_dir: PathBuf,
    pub gpu: ContextOptions,
}

/// Why the viewer stopped early.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    #[error("cannot open a window: {0} (no display? set DISPLAY or WAYLAND_DISPLAY, or run under Xvfb)")]
    Window(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("{0}")]
    Io(String),
    #[error("validation messages:\n{}", .0.join("\n"))]
    Validation(Vec<String>),
}

/// A frame time that keeps an orbit interactive.
const INTERACTIVE_SECONDS: f64 = 1.0 / 30.0;

/// How long the mouse must stand still, mid-drag, before the full-size frame is drawn.
const STILL: Duration = Duration::from_millis(250);

/// Opens the window and runs until Esc, the window closing, or the script's `quit`.
pub fn run(opts: ViewerOptions) -> Result<(), ViewerError> {
    let event_loop = EventLoop::<()>::with_user_event().build().map_err(|e| ViewerError::Window(e.to_string()))?;
    let proxy = event_loop.create_proxy();
    let mut app = App::new(opts, proxy);
    event_loop.run_app(&mut app).map_err(|e| ViewerError::Window(e.to_string()))?;
    app.finish()
}

/// The window's side of Vulkan. Field order is drop order: overlay, swapchain, surface, device,
/// instance.
struct Presenter {
    overlay: EguiOverlay,
    swapchain: Swapchain,
    _surface: Arc<Surface>,
    _device: Arc<Device>,
    instance: Arc<Instance>,
}

impl Presenter {
    fn new(window: &Window, validation: bool) -> Result<Presenter, ViewerError> {
        let wrap = |e: raw_window_handle::HandleError| ViewerError::Window(e.to_string());
        let display = window.display_handle().map_err(wrap)?.as_raw();
        let handle = window.window_handle().map_err(wrap)?.as_raw();
        let extensions = ash_window::enumerate_required_extensions(display).vk("enumerate_required_extensions")?;
        let instance = Arc::new(Instance::with_extensions(validation, extensions)?);
        let raw = unsafe { ash_window::create_surface(&instance.entry, &instance.raw, display, handle, None) }
            .vk("vkCreateSurfaceKHR")?;
        let surface = Arc::new(Surface::new(&instance, raw));
        let presents = |pd, family| surface.supports(pd, family);
        // It makes no pipelines, so it keeps no pipeline cache.
        let needs = DeviceNeeds {
            presents: Some(&presents),
            extensions: &[ash::khr::swapchain::NAME.as_ptr()],
            ..Default::default()
        };
        let device = Arc::new(Device::with_needs(instance.clone(), None, None, &needs)?);
        let size = window.inner_size();
        let swapchain = Swapchain::new(&device, &surface, size.width, size.height)?;
        let overlay = EguiOverlay::new(&device, swapchain.format)?;
        Ok(Presenter { overlay, swapchain, _surface: surface, _device: device, instance })
    }
}

struct App {
    opts: ViewerOptions,
    scene: Scene,
    method: usize,
    proxy: EventLoopProxy<()>,
    // Drop order: the interface, the presenter (and its surface) before the window.
    interface: Option<Interface>,
    presenter: Option<Presenter>,
    window: Option<Window>,
    /// The window's inner size last seen.
    window_size: (u32, u32),
    /// Where the next present's capture of the whole window goes (`screenshot`).
    screenshot: Option<PathBuf>,
    /// The last probe answered (its pixel and what is there); a probe asked and not answered
    /// yet, the pixel to ask next, and whether a script waits to print the answer.
    probe: Option<([u32; 2], Option<crate::probe::Probe>)>,
    probing: bool,
    probe_next: Option<[u32; 2]>,
    script_probe: bool,
    /// The factor frames are reduced by while a drag orbits (1: full size), and when the mouse
    /// last moved the view.
    reduced: u32,
    last_orbit: Instant,
    worker: Option<Worker>,
    busy: bool,
    pending: Option<(Change, bool)>,
    /// The last good frame.
    last: Option<Done>,
    last_error: Option<String>,
    last_metrics: Option<Metrics>,
    script: VecDeque<Step>,
    wait_until: Option<Instant>,
    /// A scripted resize not yet seen by the window.
    resizing: Option<(u32, u32)>,
    drag: Option<(f64, f64)>,
    cursor: (f64, f64),
    saved: u32,
    error: Option<ViewerError>,
    presenter_messages: Vec<String>,
}

impl App {
    fn new(opts: ViewerOptions, proxy: EventLoopProxy<()>) -> App {
        App {
            scene: opts.scene.clone(),
            method: opts.method,
            script: opts.script.iter().cloned().collect(),
            opts,
            proxy,
            interface: None,
            presenter: None,
            window: None,
            window_size: (0, 0),
            screenshot: None,
            probe: None,
            probing: false,
            probe_next: None,
            script_probe: false,
            reduced: 1,
            last_orbit: Instant::now(),
            worker: None,
            busy: false,
            pending: None,
            last: None,
            last_error: None,
            last_metrics: None,
            wait_until: None,
            resizing: None,
            drag: None,
            cursor: (0.0, 0.0),
            saved: 0,
            error: None,
            presenter_messages: Vec::new(),
        }
    }

    fn finish(mut self) -> Result<(), ViewerError> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let mut messages = std::mem::take(&mut self.presenter_messages);
        if let Some(w) = self.worker.take() {
            messages.extend(w.finish());
        }
        if messages.is_empty() {
            Ok(())
        } else {
            Err(ViewerError::Validation(messages))
        }
    }

    /// Asks the render thread for a frame (or remembers to, when it is busy).
    fn request(&mut self, change: Change, reference: bool) {
        let (c, r) = self.pending.take().unwrap_or((Change::Nothing, false));
        self.pending = Some((c.max(change), r || reference));
        if !self.busy {
            self.send_pending();
        }
    }

    fn send_pending(&mut self) {
        if let (Some((change, reference)), Some(w)) = (self.pending.take(), &self.worker) {
            let mut scene = self.scene.clone();
            // While the mouse orbits, a frame this many times smaller each way (same view).
            scene.image.width = scene.image.width.div_ceil(self.reduced);
            scene.image.height = scene.image.height.div_ceil(self.reduced);
            w.submit(Job { scene, change, method: self.method, reference });
            self.busy = true;
            self.set_title();
        }
    }

    fn apply(&mut self, action: Action, event_loop: &ActiveEventLoop) {
        let c = &mut self.scene.camera;
        match action {
            Action::Method(i) => {
                self.method = i.min(Method::NAMES.len() - 1);
                self.last_metrics = None;
                self.request(Change::Nothing, false);
            }
            Action::Tolerance(up) => {
                let sel = &mut self.scene.selection;
                match sel.error_model {
                    ErrorModel::Optical => {
                        sel.max_error = controls::step_ladder(&controls::MAX_ERRORS, sel.max_error, up)
                    }
                    ErrorModel::Paper => {
                        sel.tolerance = controls::step_ladder(&controls::TOLERANCES, sel.tolerance, up)
                    }
                }
                self.request(Change::Selection, false);
            }
            Action::ToggleErrorModel => {
                let sel = &mut self.scene.selection;
                match sel.error_model {
                    ErrorModel::Optical => sel.use_paper_rule(0.0),
                    ErrorModel::Paper => sel.use_optical_target(0.0),
                }
                self.request(Change::Selection, false);
            }
            Action::TimeStep(next) => {
                let steps = self.last.as_ref().map_or(1, |d| d.time_steps);
                let t = &mut self.scene.data.time_step;
                let want = if next { (*t + 1).min(steps - 1) } else { t.saturating_sub(1) };
                if want != *t {
                    *t = want;
                    self.request(Change::All, false);
                }
            }
            Action::ToggleImportance => {
                if self.scene.importance.is_none() {
                    println!("this scene has no importance function");
                    return;
                }
                self.scene.selection.use_importance ^= true;
                self.request(Change::Selection, false);
            }
            Action::ToggleShading => {
                self.scene.shading.enabled ^= true;
                self.request(Change::Optics, false);
            }
            Action::TogglePerspective => {
                use crate::camera::Projection::*;
                c.projection = if c.projection == Ortho { Persp } else { Ortho };
                self.request(Change::Camera, false);
            }
            Action::Orbit(dx, dy) => {
                c.azimuth -= 0.4 * dx;
                c.elevation = (c.elevation + 0.4 * dy).clamp(-89.0, 89.0);
                self.request(Change::Camera, false);
            }
            Action::Zoom(n) => {
                c.zoom = (c.zoom * 1.1f32.powf(n)).clamp(0.05, 50.0);
                self.request(Change::Camera, false);
            }
            Action::TogglePanel => {
                if let Some(ui) = &mut self.interface {
                    ui.shown ^= true;
                }
                self.relayout();
                self.redraw();
            }
            Action::ToggleAnnotations => {
                if let Some(ui) = &mut self.interface {
                    ui.annotations ^= true;
                }
                self.redraw();
            }
            Action::SetClip(_)
            | Action::SetMaxError(_)
            | Action::SetTolerance(_)
            | Action::SetTimeStep(_)
            | Action::SetIntegrator(_)
            | Action::SetTransfer(_)
            | Action::EditTransfer(_)
            | Action::SetImportance(_)
            | Action::MoveImportance(..) => self.apply_setting(action),
            Action::Save => self.save(),
            Action::Reference => self.request(Change::Nothing, true),
            Action::Help => println!("{}", controls::help()),
            Action::Quit => event_loop.exit(),
        }
    }
    /// How much to reduce frames while orbiting: enough that the last full frame's time, shrunk
    /// by the factor squared, fits a 30 Hz frame (at most 4; 1 when frames are already quick).
    fn interactive_reduction(&self) -> u32 {
        if self.reduced > 1 {
            return self.reduced;
        }
        let full = self.last.as_ref().map_or(0.0, |d| d.seconds + d.setup_seconds.min(d.seconds));
        ((full / INTERACTIVE_SECONDS).sqrt().ceil() as u32).clamp(1, 4)
    }

    /// The mouse let go or stood still: draw the view at full size again.
    fn refine(&mut self) {
        if self.reduced > 1 {
            self.reduced = 1;
            self.request(Change::Camera, false);
        }
    }

    /// Asks the render thread what lies under frame pixel `px` (one probe in flight at a time:
    /// the newest pixel waits for the answer).
    fn ask_probe(&mut self, px: [u32; 2]) {
        if self.probing {
            self.probe_next = Some(px);
        } else if let Some(w) = &self.worker {
            w.probe(px);
            self.probing = true;
        }
    }

    fn probed(&mut self, (px, hit): ([u32; 2], Option<crate::probe::Probe>)) {
        self.probing = false;
        if self.script_probe {
            self.script_probe = false;
            println!("probe {} {}: {}", px[0], px[1], panel::probe_text(hit.as_ref()));
        }
        self.probe = Some((px, hit));
        if let Some(next) = self.probe_next.take() {
            self.ask_probe(next);
        }
        self.redraw();
    }
    /// Writes the frame on screen as PNG and EXR, with the scene that made it.
    fn save(&mut self) {
        let Some(Done { image: Ok(fb), scene, method, .. }) = &self.last else {
            println!("nothing to save yet");
            return;
        };
        if fb.width < self.scene.image.width {
            println!("the full-size frame is still rendering: save again once it is shown");
            return;
        }
        let stem = self.opts.save_dir.join(format!("bonvol-view-{:03}", self.saved));
        let toml = format!("# bonvol view: method {}\n{}", Method::NAMES[*method], scene.to_toml());
        let result = fb
            .save(&stem.with_extension("png"))
            .and_then(|_| fb.save(&stem.with_extension("exr")))
            .map_err(|e| e.to_string())
            .and_then(|_| std::fs::write(stem.with_extension("toml"), toml).map_err(|e| e.to_string()));
        match result {
            Ok(()) => {
                println!("saved {} (.png, .exr, .toml)", stem.display());
                self.saved += 1;
            }
            Err(e) => eprintln!("bonvol: cannot save: {e}"),
        }
    }

    /// Shows the state in the title bar; returns it.
    fn set_title(&self) -> String {
        let s = &self.scene;
        let mut t = format!(
            "bonvol — {} — {}{} — importance {} — ",
            Method::NAMES[self.method],
            s.selection.label(),
            match self.last.as_ref().map_or(1, |d| d.time_steps) {
                1 => String::new(),
                n => format!(" — t {}/{n}", s.data.time_step + 1),
            },
            // As the selection uses it: only where the scene has an importance function.
            if s.selection.use_importance && s.importance.is_some() { "on" } else { "off" }
        );
        if let Some(e) = &self.last_error {
            t += &format!("error: {e}");
        } else if let Some(d) = &self.last {
            t += &format!("{} regions — {:.0} ms", d.regions, d.seconds * 1000.0);
            if d.setup_seconds > 0.0 {
                t += &format!(" (+{:.0} ms setup)", d.setup_seconds * 1000.0);
            }
        }
        if let Some(m) = &self.last_metrics {
            t += &format!(" — rms {:.4} max {:.3}", m.rms, m.max);
        }
        if self.busy {
            t += " — rendering…";
        }
        if let Some(w) = &self.window {
            w.set_title(&t);
        }
        t
    }
    /// Runs script steps while nothing is rendering (and no asked-for resize is outstanding).
    fn run_script(&mut self, event_loop: &ActiveEventLoop) {
        while !self.busy && self.pending.is_none() && self.screenshot.is_none() && !self.script_probe {
            if let Some(size) = self.resizing {
                if self.window_size != size {
                    return; // the Resized event comes later
                }
                self.resizing = None;
            }
            if let Some(t) = self.wait_until {
                if Instant::now() < t {
                    event_loop.set_control_flow(ControlFlow::WaitUntil(t));
                    return;
                }
                self.wait_until = None;
            }
            let Some(step) = self.script.pop_front() else { return };
            match step {
                Step::Do(a) => self.apply(a, event_loop),
                Step::Wait(ms) => self.wait_until = Some(Instant::now() + Duration::from_millis(ms)),
                Step::Resize(w, h) => {
                    self.resizing = Some((w, h));
                    if let Some(win) = &self.window {
                        if let Some(now) = win.request_inner_size(PhysicalSize::new(w, h)) {
                            self.resized(now, event_loop);
                        }
                    }
                }
                Step::Screenshot(path) => {
                    self.screenshot = Some(path);
                    self.redraw();
                }
                Step::Probe(x, y) => {
                    self.script_probe = true;
                    self.probe_next = None;
                    self.ask_probe([x, y]);
                }
                Step::Touch(path) => {
                    let id = self.window.as_ref().map(window_id).unwrap_or(0);
                    if let Err(e) = std::fs::write(&path, id.to_string()) {
                        self.error = Some(ViewerError::Io(format!("{}: {e}", path.display())));
                        event_loop.exit();
                    }
                }
            }
        }
    }
}

/// The X11 window id (for `xwd -id`), or 0 on other window systems.
fn window_id(w: &Window) -> u64 {
    match w.window_handle().map(|h| h.as_raw()) {
        Ok(RawWindowHandle::Xlib(h)) => h.window,
        Ok(RawWindowHandle::Xcb(h)) => h.window.get() as u64,
        _ => 0,
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_some() {
            return;
        }
        // The frame keeps the size asked for; the panel is beside it (at one pixel per point
        // until the window says otherwise).
        let size = PhysicalSize::new(self.scene.image.width + panel::WIDTH as u32, self.scene.image.height);
        let attrs = Window::default_attributes().with_title("bonvol").with_inner_size(size);
        let window = match event_loop.create_window(attrs) {
            Ok(w) => w,
            Err(e) => {
                self.error = Some(ViewerError::Window(e.to_string()));
                event_loop.exit();
                return;
            }
        };
        match Presenter::new(&window, self.opts.gpu.validation) {
            Ok(p) => self.presenter = Some(p),
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
                return;
            }
        }
        self.interface = Some(Interface::new(&window));
        let inner = window.inner_size();
        self.window_size = (inner.width, inner.height);
        self.window = Some(window);
        // Now the scale is known: ask for the frame's size beside a panel of that many pixels
        // (the window system may refuse; Resized says what it gave).
        let (image, panel) = ((self.scene.image.width, self.scene.image.height), self.panel_pixels());
        if self.window_size != (image.0 + panel, image.1) {
            if let Some(w) = &self.window {
                if let Some(now) = w.request_inner_size(PhysicalSize::new(image.0 + panel, image.1)) {
                    self.window_size = (now.width, now.height);
                }
            }
        }
        self.relayout();
        let proxy = self.proxy.clone();
        self.worker = Some(Worker::spawn(self.opts.gpu.clone(), move || {
            let _ = proxy.send_event(());
        }));
        self.request(Change::All, false);
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, _: ()) {
        let Some(w) = &self.worker else { return };
        let mut newest = None;
        let mut probed = None;
        while let Ok(reply) = w.done.try_recv() {
            match reply {
                Reply::Frame(d) => newest = Some(d),
                Reply::Probe(px, hit) => probed = Some((px, hit)),
            }
        }
        if let Some(probed) = probed {
            self.probed(probed);
        }
        let Some(done) = newest else {
            self.run_script(event_loop);
            return;
        };
        self.busy = false;
        if done.against_reference.is_some() {
            self.last_metrics = done.against_reference;
        }
        if let Err(e) = &done.image {
            // The last good frame stays on screen (and is what `S` saves); the title says why.
            eprintln!("bonvol: {}: {e}", Method::NAMES[done.method]);
            self.last_error = Some(format!("{}: {e}", Method::NAMES[done.method]));
        } else {
            self.last_error = None;
            self.last = Some(*done);
            self.present(event_loop);
        }
        let title = self.set_title();
        if !self.opts.script.is_empty() {
            println!("{title}"); // a scripted session logs each frame's state
        }
        self.send_pending();
        self.run_script(event_loop);
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        if let (Some(ui), Some(w)) = (&mut self.interface, &self.window) {
            if ui.shown {
                let r = ui.state.on_window_event(w, &event);
                if r.repaint {
                    w.request_redraw();
                }
                if r.consumed {
                    return;
                }
            }
        }
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            // Minimised windows are zero-sized: keep the last size until one comes back.
            WindowEvent::Resized(size) if size.width > 0 && size.height > 0 => self.resized(size, event_loop),
            WindowEvent::RedrawRequested => {
                self.present(event_loop);
                self.run_script(event_loop);
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                let k = match &event.logical_key {
                    Key::Character(s) => s.to_string(),
                    Key::Named(NamedKey::Escape) => "esc".into(),
                    _ => return,
                };
                if let Some(a) = controls::key(&k) {
                    self.apply(a, event_loop);
                }
            }
            WindowEvent::MouseInput { state, button: MouseButton::Left, .. } => {
                self.drag = (state == ElementState::Pressed).then_some(self.cursor);
                if self.drag.is_none() {
                    self.refine();
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                self.cursor = (position.x, position.y);
                if let Some((x, y)) = self.drag {
                    self.drag = Some(self.cursor);
                    self.reduced = self.interactive_reduction();
                    self.last_orbit = Instant::now();
                    self.apply(Action::Orbit((position.x - x) as f32, (position.y - y) as f32), event_loop);
                } else if position.x >= self.panel_pixels() as f64 && position.y >= 0.0 {
                    self.ask_probe([position.x as u32 - self.panel_pixels(), position.y as u32]);
                }
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let n = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.apply(Action::Zoom(n), event_loop);
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if self.reduced > 1 {
            let still = self.last_orbit + STILL;
            if Instant::now() >= still {
                self.refine();
            } else {
                event_loop.set_control_flow(ControlFlow::WaitUntil(still));
            }
        }
        self.run_script(event_loop);
    }

    fn exiting(&mut self, _: &ActiveEventLoop) {
        self.interface = None;
        if let Some(p) = self.presenter.take() {
            let messages = p.instance.messages();
            drop(p);
            self.presenter_messages = messages.texts();
        }
    }
}
