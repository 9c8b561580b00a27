//! The panel's settings, also reached by keys and script lines: the selection's target and clip
//! box, time step, integrator, and the transfer and importance functions' edits — what each changes
//! in the scene and which frame it asks the render thread for.

use super::controls::{Action, TransferEdit};
use super::transfer_editor::{self, ControlPoints};
use super::worker::{Change, DataInfo};
use super::App;

impl App {
    /// The panel's settings (also script lines): what they change, and the frame they ask for.
    pub(super) fn apply_setting(&mut self, action: Action) {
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

    /// What the interface shows of the data, from the last frame.
    pub(super) fn info(&self) -> Option<&DataInfo> {
        self.last.as_ref().and_then(|d| d.info.as_deref())
    }

    /// The transfer function's points after `edit`, or `None` (said why) when it does not apply.
    pub(super) fn edited_transfer(&self, edit: &TransferEdit) -> Option<Vec<[f32; 5]>> {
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
    pub(super) fn set_transfer(&mut self, points: Vec<[f32; 5]>) {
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
    pub(super) fn set_importance(&mut self, points: Vec<[f32; 2]>) {
        if let Err(e) = crate::piecewise::PiecewiseLinear::non_negative(points.clone()) {
            println!("importance function: {e}");
            return;
        }
        self.scene.importance = Some(crate::scene::ImportanceSpec { points, normalized: false });
        self.request(Change::All, false);
    }
}
