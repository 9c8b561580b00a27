//! What the window shows: the side panel and the annotations drawn with egui each present, the
//! last good frame beside the panel (enlarged when it was rendered reduced), the window's capture
//! for `screenshot`, and the frame's size as the window and the panel leave it.

use super::controls::Action;
use super::panel::{self, FrameNumbers, PanelState, PanelView};
use super::worker::{Change, Done};
use super::{annotations, App, ViewerError};
use crate::gpu::driver::{Capture, Overlay, PresentRequest, Presented};
use crate::gpu::GpuError;
use winit::dpi::PhysicalSize;
use winit::event_loop::ActiveEventLoop;
use winit::window::Window;

/// The interface's input side: egui's context, its winit glue, and the panel's own state.
pub(super) struct Interface {
    pub(super) ctx: egui::Context,
    pub(super) state: egui_winit::State,
    pub(super) panel: PanelState,
    /// The side panel is shown.
    pub(super) shown: bool,
    /// The bounding box and axes are drawn over the frame.
    pub(super) annotations: bool,
}

impl Interface {
    pub(super) fn new(window: &Window) -> Interface {
        let ctx = egui::Context::default();
        let id = ctx.viewport_id();
        let state = egui_winit::State::new(ctx.clone(), id, window, Some(window.scale_factor() as f32), None, None);
        Interface { ctx, state, panel: PanelState::default(), shown: true, annotations: true }
    }
}

impl App {
    /// The panel's width in pixels (0 while hidden).
    pub(super) fn panel_pixels(&self) -> u32 {
        match (&self.interface, &self.window) {
            (Some(ui), Some(w)) if ui.shown => (panel::WIDTH * w.scale_factor() as f32).round() as u32,
            _ => 0,
        }
    }

    /// The frame's size in a window of this inner size: what the panel leaves.
    pub(super) fn frame_size(&self, (w, h): (u32, u32)) -> (u32, u32) {
        (w.saturating_sub(self.panel_pixels()).max(1), h.max(1))
    }

    pub(super) fn redraw(&self) {
        if let Some(w) = &self.window {
            w.request_redraw();
        }
    }

    /// Draws the panel (when shown) and the last good frame beside it, and writes the window's
    /// capture where a `screenshot` asked.
    pub(super) fn present(&mut self, event_loop: &ActiveEventLoop) {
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
    pub(super) fn draw_interface(&mut self) -> Result<Vec<Action>, GpuError> {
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

    /// The window has a new (non-zero) size: rebuild the swapchain and render at the size the
    /// panel leaves.
    pub(super) fn resized(&mut self, size: PhysicalSize<u32>, event_loop: &ActiveEventLoop) {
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
    pub(super) fn relayout(&mut self) {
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
