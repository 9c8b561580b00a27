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
//! has the renderers' own.

pub mod annotations;
pub mod controls;
pub mod overlay;
pub mod panel;
pub mod transfer_editor;
pub mod worker;

use crate::compare::Metrics;
use crate::gpu::driver::{
    Capture, Device, DeviceNeeds, Instance, Overlay, PresentRequest, Presented, Surface, Swapchain,
};
use crate::gpu::{ContextOptions, GpuError, VkContext};
use crate::render::Method;
use crate::scene::{ErrorModel, Scene};
use controls::{Action, Step, TransferEdit};
use overlay::EguiOverlay;
use panel::{FrameNumbers, PanelState, PanelView};
use raw_window_handle::{HasDisplayHandle, HasWindowHandle, RawWindowHandle};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};
use transfer_editor::ControlPoints;
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop, EventLoopProxy};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};
use worker::{Change, DataInfo, Done, Job, Reply, Worker};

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

/// The interface's input side: egui's context, its winit glue, and the panel's own state.
struct Interface {
    ctx: egui::Context,
    state: egui_winit::State,
    panel: PanelState,
    /// The side panel is shown.
    shown: bool,
    /// The bounding box and axes are drawn over the frame.
    annotations: bool,
}

impl Interface {
    fn new(window: &Window) -> Interface {
        let ctx = egui::Context::default();
        let id = ctx.viewport_id();
        let state = egui_winit::State::new(ctx.clone(), id, window, Some(window.scale_factor() as f32), None, None);
        Interface { ctx, state, panel: PanelState::default(), shown: true, annotations: true }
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

    /// The panel's settings (also script lines): what they change, and the frame they ask for.
    fn apply_setting(&mut self, action: Action) {
        match action {
            Action::SetClip(clip) => {
                let cells = self.info().map(|i| i.cells.map(|c| c as f32));
                let keeps_some = |c: &[f32; 6]| cells.is_none_or(|n| (0..3).all(|a| c[a] < n[a] && c[a + 3] > 0.0));
                if clip.as_ref().is_some_and(|c| !keeps_some(c)) {
                    println!("clip box {clip:?} leaves nothing of the volume ({cells:?} cells)");
                    return;
                }
                self.scene.selection.clip = clip;
                self.request(Change::Selection, false);
            }
            Action::SetMaxError(e) => {
                self.scene.selection.use_optical_target(e);
                self.request(Change::Selection, false);
            }
            Action::SetTolerance(t) => {
                self.scene.selection.use_paper_rule(t);
                self.request(Change::Selection, false);
            }
            Action::SetTimeStep(t) => {
                let steps = self.last.as_ref().map_or(1, |d| d.time_steps);
                let t = t.min(steps - 1);
                if t != self.scene.data.time_step {
                    self.scene.data.time_step = t;
                    self.request(Change::All, false);
                }
            }
            Action::SetIntegrator(i) => {
                self.scene.render.integrator = i;
                self.request(Change::Optics, false);
            }
            Action::SetTransfer(points) => self.set_transfer(points),
            Action::EditTransfer(edit) => {
                if let Some(points) = self.edited_transfer(&edit) {
                    self.set_transfer(points);
                }
            }
            Action::SetImportance(points) => self.set_importance(points),
            Action::MoveImportance(i, value, weight) => {
                let Some(mut points) = self.info().and_then(|d| d.importance.clone()) else {
                    println!("this scene has no importance function");
                    return;
                };
                if i >= points.len() {
                    println!("no importance point {i}: there are {}", points.len());
                    return;
                }
                points.move_to(i, value, weight);
                self.set_importance(points);
            }
            _ => unreachable!("apply passes only settings"),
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

    /// What the interface shows of the data, from the last frame.
    fn info(&self) -> Option<&DataInfo> {
        self.last.as_ref().and_then(|d| d.info.as_deref())
    }

    /// The transfer function's points after `edit`, or `None` (said why) when it does not apply.
    fn edited_transfer(&self, edit: &TransferEdit) -> Option<Vec<[f32; 5]>> {
        let Some(info) = self.info() else {
            println!("no frame yet: nothing to edit");
            return None;
        };
        let mut points = info.transfer.clone();
        let exists = |i: usize| {
            let ok = i < points.len();
            if !ok {
                println!("no transfer-function point {i}: there are {}", points.len());
            }
            ok
        };
        match edit {
            TransferEdit::Move { index, value, opacity } if exists(*index) => points.move_to(*index, *value, *opacity),
            TransferEdit::Add { value, opacity } => {
                points.add(*value, *opacity);
            }
            TransferEdit::Colour { index, rgb } if exists(*index) => points[*index][1..4].copy_from_slice(rgb),
            TransferEdit::Delete(index) if exists(*index) => {
                if !points.delete(*index) {
                    println!("a transfer function keeps at least two points");
                    return None;
                }
            }
            TransferEdit::Preset(name) => {
                points = transfer_editor::preset(name, info.histogram.range, &info.derived)?;
            }
            _ => return None,
        }
        Some(points)
    }

    /// Draws with these transfer-function points (data units) from now on. The first edit of a
    /// scene without its own function keeps the view: that scene's zoom was multiplied by the
    /// derived function's framing, and a scene with a function is not framed.
    fn set_transfer(&mut self, points: Vec<[f32; 5]>) {
        if let Err(e) = crate::transfer::TransferFunction::new(&points) {
            println!("transfer function: {e}");
            return;
        }
        if self.scene.transfer.is_none() {
            self.scene.camera.zoom *= self.info().map_or(1.0, |i| i.framing);
        }
        self.scene.transfer = Some(crate::scene::TransferSpec { points, normalized: false });
        self.request(Change::Optics, false);
    }

    /// Uses these importance points (data units): the tree's fits are weighted by them, so the
    /// scene is prepared again.
    fn set_importance(&mut self, points: Vec<[f32; 2]>) {
        if let Err(e) = crate::piecewise::PiecewiseLinear::non_negative(points.clone()) {
            println!("importance function: {e}");
            return;
        }
        self.scene.importance = Some(crate::scene::ImportanceSpec { points, normalized: false });
        self.request(Change::All, false);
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

    /// The panel's width in pixels (0 while hidden).
    fn panel_pixels(&self) -> u32 {
        match (&self.interface, &self.window) {
            (Some(ui), Some(w)) if ui.shown => (panel::WIDTH * w.scale_factor() as f32).round() as u32,
            _ => 0,
        }
    }

    /// The frame's size in a window of this inner size: what the panel leaves.
    fn frame_size(&self, (w, h): (u32, u32)) -> (u32, u32) {
        (w.saturating_sub(self.panel_pixels()).max(1), h.max(1))
    }

    fn redraw(&self) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }

    /// Draws the panel (when shown) and the last good frame beside it, and writes the window's
    /// capture where a `screenshot` asked.
    fn present(&mut self, event_loop: &ActiveEventLoop) {
        let actions = match self.draw_interface() {
            Ok(a) => a,
            Err(e) => {
                self.error = Some(e.into());
                event_loop.exit();
                return;
            }
        };
        let offset = [self.panel_pixels(), 0];
        let shown = self.interface.as_ref().is_some_and(|ui| ui.shown || ui.annotations);
        let (Some(p), Some(_)) = (&mut self.presenter, &self.window) else { return };
        let frame = match &self.last {
            Some(Done { image: Ok(fb), .. }) => Some(fb),
            _ => None,
        };
        // A reduced frame fills the frame's place, each pixel a block.
        let enlarged = frame
            .filter(|fb| fb.width < self.scene.image.width)
            .map(|fb| enlarge(fb, self.scene.image.width, self.scene.image.height));
        let frame = enlarged.as_ref().or(frame);
        let mut captured = None;
        for _ in 0..3 {
            let overlay = shown.then_some(&mut p.overlay as &mut dyn Overlay);
            let req = PresentRequest { frame, offset, overlay, capture: self.screenshot.is_some() };
            match p.swapchain.present(req) {
                Ok((Presented::Rebuilt, _)) => continue,
                Ok((_, shot)) => {
                    captured = shot;
                    break;
                }
                Err(e) => {
                    self.error = Some(e.into());
                    event_loop.exit();
                    return;
                }
            }
        }
        if let Some(path) = self.screenshot.take() {
            if let Err(e) = save_capture(captured, &path) {
                self.error = Some(ViewerError::Io(format!("screenshot {}: {e}", path.display())));
                event_loop.exit();
                return;
            }
            println!("screenshot {}", path.display());
        }
        for a in actions {
            self.apply(a, event_loop);
        }
    }

    /// Runs one egui frame of the panel and hands its meshes to the overlay; returns what was
    /// asked for in it.
    fn draw_interface(&mut self) -> Result<Vec<Action>, GpuError> {
        let (Some(ui), Some(w), Some(p)) = (&mut self.interface, &self.window, &mut self.presenter) else {
            return Ok(Vec::new());
        };
        if !ui.shown && !ui.annotations {
            return Ok(Vec::new());
        }
        let last = self.last.as_ref();
        let view = PanelView {
            scene: &self.scene,
            method: self.method,
            info: last.and_then(|d| d.info.as_deref()),
            frame: last.map(|d| FrameNumbers {
                seconds: d.seconds,
                setup_seconds: d.setup_seconds,
                regions: d.regions,
                segments: d.segments,
                predicted_rms: d.predicted_rms,
            }),
            metrics: self.last_metrics.as_ref(),
            error: self.last_error.as_deref(),
            busy: self.busy,
            time_steps: last.map_or(1, |d| d.time_steps),
            probe: self.probe.as_ref().map(|(_, hit)| hit.as_ref()),
        };
        let raw = ui.state.take_egui_input(w);
        let mut actions = Vec::new();
        let (shown, annotate) = (ui.shown, ui.annotations);
        let boxes = last.and_then(|d| Some((d.camera?, d.info.as_deref()?)));
        let clip = self.scene.selection.clip;
        let image = (self.scene.image.width, self.scene.image.height);
        let output = ui.ctx.run_ui(raw, |root| {
            actions = if shown { panel::show(root, &view, &mut ui.panel, annotate) } else { Vec::new() };
            if let (true, Some((camera, info))) = (annotate, boxes) {
                let ppp = root.ctx().pixels_per_point();
                let left = if shown { panel::WIDTH } else { 0.0 };
                // The frame's place on screen; a reduced frame is drawn enlarged to fill it.
                let size = egui::vec2(image.0 as f32, image.1 as f32) / ppp;
                let rect = egui::Rect::from_min_size(egui::pos2(left, 0.0), size);
                let at = annotations::Placement { rect, scale: image.0 as f32 / camera.width as f32 / ppp };
                let layer = egui::LayerId::new(egui::Order::Foreground, egui::Id::new("annotations"));
                annotations::draw(&root.ctx().layer_painter(layer), &at, &camera, &info.world, info.cells, clip);
            }
        });
        let again = output.viewport_output.get(&egui::ViewportId::ROOT).is_some_and(|v| v.repaint_delay.is_zero());
        ui.state.handle_platform_output(w, output.platform_output.clone());
        p.overlay.prepare(&ui.ctx, output)?;
        if again {
            w.request_redraw();
        }
        Ok(actions)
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

impl App {
    /// The window has a new (non-zero) size: rebuild the swapchain and render at the size the
    /// panel leaves.
    fn resized(&mut self, size: PhysicalSize<u32>, event_loop: &ActiveEventLoop) {
        self.window_size = (size.width, size.height);
        if let Some(p) = &mut self.presenter {
            if let Err(e) = p.swapchain.rebuild(size.width, size.height) {
                self.error = Some(e.into());
                event_loop.exit();
                return;
            }
        }
        self.relayout();
    }

    /// Renders at the size the window and the panel leave, if that changed.
    fn relayout(&mut self) {
        let (w, h) = self.frame_size(self.window_size);
        if (w, h) != (self.scene.image.width, self.scene.image.height) {
            self.scene.image.width = w;
            self.scene.image.height = h;
            self.request(Change::Camera, false);
        }
    }
}

/// `fb` scaled up to `width × height` by repeating pixels (nearest neighbour).
fn enlarge(fb: &crate::framebuffer::Framebuffer, width: u32, height: u32) -> crate::framebuffer::Framebuffer {
    let mut out = crate::framebuffer::Framebuffer::new(width, height);
    for y in 0..height {
        let sy = (y as u64 * fb.height as u64 / height as u64) as u32;
        for x in 0..width {
            let sx = (x as u64 * fb.width as u64 / width as u64) as u32;
            out.pixels[(y * width + x) as usize] = fb.pixels[(sy * fb.width + sx) as usize];
        }
    }
    out
}

/// Writes a window capture as PNG.
fn save_capture(shot: Option<Capture>, path: &std::path::Path) -> Result<(), String> {
    let shot = shot.ok_or("this window system's surface cannot be read back")?;
    let bytes: Vec<u8> = shot.rgb.iter().flatten().copied().collect();
    image::save_buffer(path, &bytes, shot.width, shot.height, image::ColorType::Rgb8).map_err(|e| e.to_string())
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reduced_frame_is_enlarged_block_by_block() {
        let mut fb = crate::framebuffer::Framebuffer::new(3, 2);
        for (k, p) in fb.pixels.iter_mut().enumerate() {
            *p = [k as f32, 0.0, 0.0, 1.0];
        }
        let big = enlarge(&fb, 9, 5);
        let at = |x: u32, y: u32| big.pixels[(y * 9 + x) as usize][0];
        assert_eq!((at(0, 0), at(2, 0), at(3, 0), at(8, 0)), (0.0, 0.0, 1.0, 2.0));
        assert_eq!((at(0, 2), at(0, 3), at(8, 4)), (0.0, 3.0, 5.0), "rows: 5 from 2");
    }
}
