//! The viewer's side panel, drawn with egui each frame: the method and what it renders with (error
//! model and target, importance, integrator, shading, projection, time step), the last frame's
//! numbers, and the transfer-function and importance editors. It changes nothing itself: it reads
//! a [`PanelView`] and returns [`Action`]s, which the viewer applies exactly as it applies keys
//! and script lines.

use super::controls::{Action, TransferEdit};
use super::transfer_editor::{self, PRESETS};
use super::worker::DataInfo;
use crate::camera::Projection;
use crate::compare::Metrics;
use crate::optics::Integrator;
use crate::probe::Probe;
use crate::render::Method;
use crate::scene::{ErrorModel, Scene};
use crate::selection::Decision;
use egui::{Color32, RichText};

/// The panel's width in points.
pub const WIDTH: f32 = 300.0;

/// What the panel shows.
pub struct PanelView<'a> {
    pub scene: &'a Scene,
    pub method: usize,
    pub info: Option<&'a DataInfo>,
    pub frame: Option<FrameNumbers>,
    pub metrics: Option<&'a Metrics>,
    pub error: Option<&'a str>,
    pub busy: bool,
    pub time_steps: usize,
    /// What lies under the cursor (`Some(None)`: nothing drawn there).
    pub probe: Option<Option<&'a Probe>>,
}

/// The last frame's numbers.
#[derive(Debug, Clone, Copy)]
pub struct FrameNumbers {
    pub seconds: f64,
    pub setup_seconds: f64,
    pub regions: u64,
    pub segments: u64,
    pub predicted_rms: f64,
}

/// What the panel remembers between frames: the editors' selected points.
#[derive(Debug, Default)]
pub struct PanelState {
    transfer_point: Option<usize>,
    importance_point: Option<usize>,
}

/// Draws the panel; returns what the user asked for.
pub fn show(root: &mut egui::Ui, view: &PanelView, state: &mut PanelState, annotations: bool) -> Vec<Action> {
    let mut actions = Vec::new();
    egui::Panel::left("bonvol-panel").exact_size(WIDTH).resizable(false).show(root, |ui| {
        egui::ScrollArea::vertical().show(ui, |ui| {
            ui.heading("bonvol");
            method_and_model(ui, view, &mut actions);
            ui.separator();
            numbers(ui, view, &mut actions);
            ui.separator();
            if let Some(info) = view.info {
                transfer(ui, info, state, &mut actions);
                ui.separator();
                clip_box(ui, view.scene.selection.clip, info.cells, &mut actions);
                if let Some(points) = &info.importance {
                    ui.separator();
                    importance(ui, view, info, points, state, &mut actions);
                }
            }
            ui.separator();
            let mut boxes = annotations;
            if ui.checkbox(&mut boxes, "bounding box and axes (B)").changed() {
                actions.push(Action::ToggleAnnotations);
            }
            ui.horizontal(|ui| {
                if ui.button("Save (S)").clicked() {
                    actions.push(Action::Save);
                }
                if ui.button("Hide panel (U)").clicked() {
                    actions.push(Action::TogglePanel);
                }
            });
        });
    });
    actions
}

fn method_and_model(ui: &mut egui::Ui, view: &PanelView, actions: &mut Vec<Action>) {
    let s = view.scene;
    let mut method = view.method;
    egui::ComboBox::from_label("method").selected_text(Method::NAMES[method]).show_ui(ui, |ui| {
        for (i, name) in Method::NAMES.iter().enumerate() {
            ui.selectable_value(&mut method, i, *name);
        }
    });
    if method != view.method {
        actions.push(Action::Method(method));
    }
    let sel = &s.selection;
    ui.horizontal(|ui| {
        ui.label("error model");
        let optical = sel.error_model == ErrorModel::Optical;
        // Both drawn every frame; a click on the one not chosen switches.
        let (to_optical, to_paper) = (ui.radio(optical, "optical").clicked(), ui.radio(!optical, "paper").clicked());
        if to_optical && !optical || to_paper && optical {
            actions.push(Action::ToggleErrorModel);
        }
    });
    match sel.error_model {
        ErrorModel::Optical => {
            let mut e = sel.max_error;
            let slider = egui::Slider::new(&mut e, 0.0..=0.3).logarithmic(true).smallest_positive(1e-4);
            if ui.add(slider.text("target RMS")).changed() {
                actions.push(Action::SetMaxError(e));
            }
        }
        ErrorModel::Paper => {
            let mut t = sel.tolerance;
            if ui.add(egui::Slider::new(&mut t, 0.0..=1.0).text("tolerance (σ)")).changed() {
                actions.push(Action::SetTolerance(t));
            }
        }
    }
    let mut integrator = s.render.integrator;
    egui::ComboBox::from_label("integrator").selected_text(integrator.name()).show_ui(ui, |ui| {
        for i in [Integrator::Fast, Integrator::Accurate, Integrator::Paper] {
            ui.selectable_value(&mut integrator, i, i.name());
        }
    });
    if integrator != s.render.integrator {
        actions.push(Action::SetIntegrator(integrator));
    }
    ui.horizontal(|ui| {
        let mut importance = sel.use_importance;
        let has = s.importance.is_some();
        if ui.add_enabled(has, egui::Checkbox::new(&mut importance, "importance (I)")).changed() {
            actions.push(Action::ToggleImportance);
        }
        let mut shading = s.shading.enabled;
        if ui.checkbox(&mut shading, "shading (L)").changed() {
            actions.push(Action::ToggleShading);
        }
    });
    let mut persp = s.camera.projection == Projection::Persp;
    if ui.checkbox(&mut persp, "perspective (P)").changed() {
        actions.push(Action::TogglePerspective);
    }
    if view.time_steps > 1 {
        let mut t = s.data.time_step;
        if ui.add(egui::Slider::new(&mut t, 0..=view.time_steps - 1).text("time step")).changed() {
            actions.push(Action::SetTimeStep(t));
        }
    }
}

fn numbers(ui: &mut egui::Ui, view: &PanelView, actions: &mut Vec<Action>) {
    if let Some(e) = view.error {
        ui.label(RichText::new(e).color(Color32::from_rgb(255, 120, 100)));
    }
    match &view.frame {
        Some(f) => {
            let setup = if f.setup_seconds > 0.0 {
                format!(" (+{:.0} ms setup)", f.setup_seconds * 1e3)
            } else {
                String::new()
            };
            ui.label(format!("frame {:.1} ms{setup}", f.seconds * 1e3));
            let segments = if f.segments > 0 { format!(", {} segments", f.segments) } else { String::new() };
            ui.label(format!("{} regions{segments}", f.regions));
            ui.label(format!("predicted RMS {:.5}", f.predicted_rms));
        }
        None => {
            ui.label("no frame yet");
        }
    }
    ui.horizontal(|ui| {
        match view.metrics {
            Some(m) => ui.label(format!("measured RMS {:.5} (max {:.3})", m.rms, m.max)),
            None => ui.label("measured RMS: —"),
        };
        if ui.button("Reference (R)").clicked() {
            actions.push(Action::Reference);
        }
    });
    if let Some(hit) = view.probe {
        ui.label(format!("probe: {}", probe_text(hit)));
    }
    if view.busy {
        ui.label("rendering…");
    }
}

/// A probe in words: the data value and position, the region and its model.
pub fn probe_text(hit: Option<&Probe>) -> String {
    let Some(h) = hit else { return "nothing drawn under the cursor".into() };
    let [x, y, z] = h.position;
    let model = match h.decision {
        Decision::Constant => format!("constant {:.4}", h.model_value),
        Decision::Trilinear => format!("trilinear {:.4}", h.model_value),
        _ => "cell (exact)".into(),
    };
    let region = h.node.map_or("a cell".to_string(), |n| format!("node {n}"));
    format!("value {:.4} at ({x:.1}, {y:.1}, {z:.1}); {region}, level {}, {model}", h.value, h.level)
}

fn rgb32(c: [f32; 3]) -> Color32 {
    let b = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    Color32::from_rgb(b(c[0]), b(c[1]), b(c[2]))
}

fn transfer(ui: &mut egui::Ui, info: &DataInfo, state: &mut PanelState, actions: &mut Vec<Action>) {
    ui.label("transfer function (opacity over the log histogram)");
    ui.label(RichText::new("drag a point · click to add · right-click to delete").small());
    let mut points = info.transfer.clone();
    let colours = |i: usize| info.transfer.get(i).map(|p| rgb32([p[1], p[2], p[3]]));
    let selected = &mut state.transfer_point;
    if transfer_editor::edit(ui, &mut points, &colours, selected, &info.histogram) {
        actions.push(Action::SetTransfer(points));
    }
    transfer_editor::colour_bar(ui, &info.transfer, info.histogram.range);
    if let Some(i) = selected.filter(|&i| i < info.transfer.len()) {
        let p = info.transfer[i];
        ui.horizontal(|ui| {
            ui.label(format!("point {i}: value {:.4}, opacity {:.3}", p[0], p[4]));
            let mut rgb = [p[1], p[2], p[3]];
            if ui.color_edit_button_rgb(&mut rgb).changed() {
                actions.push(Action::EditTransfer(TransferEdit::Colour { index: i, rgb }));
            }
            if ui.button("delete").clicked() {
                actions.push(Action::EditTransfer(TransferEdit::Delete(i)));
                *selected = None;
            }
        });
    }
    ui.horizontal(|ui| {
        ui.label("presets");
        for name in PRESETS {
            if ui.button(name).clicked() {
                actions.push(Action::EditTransfer(TransferEdit::Preset(name.to_string())));
            }
        }
    });
}

/// The clip box: on or off, and its faces along each axis (sample-index units).
fn clip_box(ui: &mut egui::Ui, clip: Option<[f32; 6]>, cells: [u32; 3], actions: &mut Vec<Action>) {
    let whole = [0.0, 0.0, 0.0, cells[0] as f32, cells[1] as f32, cells[2] as f32];
    let mut on = clip.is_some();
    if ui.checkbox(&mut on, "clip box").changed() {
        actions.push(Action::SetClip(on.then_some(whole)));
    }
    let Some(mut c) = clip else { return };
    let mut changed = false;
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        let n = cells[a] as f32;
        ui.horizontal(|ui| {
            ui.label(*name);
            let (lo, hi) = (c[a], c[a + 3]);
            changed |= ui.add(egui::Slider::new(&mut c[a], 0.0..=(hi - 1.0).max(0.0)).step_by(1.0)).changed();
            changed |= ui.add(egui::Slider::new(&mut c[a + 3], (lo + 1.0).min(n)..=n).step_by(1.0)).changed();
        });
    }
    if changed {
        actions.push(Action::SetClip(Some(c)));
    }
}

fn importance(
    ui: &mut egui::Ui,
    view: &PanelView,
    info: &DataInfo,
    points: &[[f32; 2]],
    state: &mut PanelState,
    actions: &mut Vec<Action>,
) {
    let on = if view.scene.selection.use_importance { "" } else { " — off (I)" };
    ui.label(format!("importance function{on}"));
    let mut edited = points.to_vec();
    if transfer_editor::edit(ui, &mut edited, &|_| None, &mut state.importance_point, &info.histogram) {
        actions.push(Action::SetImportance(edited));
    }
    if let Some(i) = state.importance_point.filter(|&i| i < points.len()) {
        ui.label(format!("point {i}: value {:.4}, weight {:.3}", points[i][0], points[i][1]));
    }
    ui.horizontal(|ui| {
        ui.label("presets");
        for name in transfer_editor::IMPORTANCE_PRESETS {
            if ui.button(name).clicked() {
                if let Some(p) = transfer_editor::importance_preset(name, info.histogram.range, &info.transfer) {
                    actions.push(Action::SetImportance(p));
                }
            }
        }
    });
}
