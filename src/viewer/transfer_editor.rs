//! The transfer-function and importance editors: control points drawn over the data's histogram
//! (log counts), dragged, added and deleted with the mouse, and the presets. The edits themselves
//! ([`ControlPoints`], [`preset`]) are plain functions on the points, so the keyboard, the script
//! and the tests make exactly the edits the mouse makes.

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};

/// The data's histogram over its range (the rendered time step).
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    pub range: (f32, f32),
    pub counts: Vec<u64>,
}

impl Histogram {
    pub const BINS: usize = 256;

    pub fn of(samples: crate::volume::SampleSlice, (lo, hi): (f32, f32)) -> Histogram {
        let mut counts = vec![0u64; Self::BINS];
        let scale = if hi > lo { Self::BINS as f32 / (hi - lo) } else { 0.0 };
        samples.for_each(|v| counts[(((v - lo) * scale) as usize).min(Self::BINS - 1)] += 1);
        Histogram { range: (lo, hi), counts }
    }
}

/// The colour the histogram's bars are drawn in (the viewer's test finds them by it).
pub const HISTOGRAM_COLOUR: Color32 = Color32::from_rgb(70, 90, 130);

/// Points `(value, y)` sorted by value, as an editor sees them: opacity per unit length of a
/// transfer function (`[value, r, g, b, opacity]`), or an importance weight (`[value, weight]`).
pub trait ControlPoints {
    fn count(&self) -> usize;
    fn at(&self, i: usize) -> (f32, f32);
    fn put(&mut self, i: usize, value: f32, y: f32);
    /// Adds a point (its other channels interpolated from its neighbours); returns its index.
    fn add(&mut self, value: f32, y: f32) -> usize;
    fn cut(&mut self, i: usize);
    /// The largest `y` allowed.
    fn y_max(&self) -> f32;

    /// Moves point `i` to `(value, y)`, kept strictly between its neighbours and `y` in range.
    fn move_to(&mut self, i: usize, value: f32, y: f32) {
        let n = self.count();
        let gap = |a: f32| a.abs().max(1.0) * 1e-4;
        let lo = if i > 0 { self.at(i - 1).0 + gap(self.at(i - 1).0) } else { f32::NEG_INFINITY };
        let hi = if i + 1 < n { self.at(i + 1).0 - gap(self.at(i + 1).0) } else { f32::INFINITY };
        let value = if lo <= hi { value.clamp(lo, hi) } else { self.at(i).0 };
        self.put(i, value, y.clamp(0.0, self.y_max()));
    }

    /// Deletes point `i` unless it is one of the last two.
    fn delete(&mut self, i: usize) -> bool {
        let ok = self.count() > 2 && i < self.count();
        if ok {
            self.cut(i);
        }
        ok
    }
}

/// Where `value` would go among sorted `xs`, and its weight between the neighbours.
fn between(xs: impl Fn(usize) -> f32, n: usize, value: f32) -> (usize, usize, f32, usize) {
    let at = (0..n).position(|k| xs(k) > value).unwrap_or(n);
    let (a, b) = (at.saturating_sub(1), at.min(n - 1));
    let t = if b > a { ((value - xs(a)) / (xs(b) - xs(a))).clamp(0.0, 1.0) } else { 0.0 };
    (a, b, t, at)
}

impl ControlPoints for Vec<[f32; 5]> {
    fn count(&self) -> usize {
        self.len()
    }
    fn at(&self, i: usize) -> (f32, f32) {
        (self[i][0], self[i][4])
    }
    fn put(&mut self, i: usize, value: f32, y: f32) {
        self[i][0] = value;
        self[i][4] = y;
    }
    fn add(&mut self, value: f32, y: f32) -> usize {
        let (a, b, t, at) = between(|k| self[k][0], self.len(), value);
        let rgb = [1, 2, 3].map(|c| self[a][c] + t * (self[b][c] - self[a][c]));
        self.insert(at, [value, rgb[0], rgb[1], rgb[2], y.clamp(0.0, 1.0)]);
        at
    }
    fn cut(&mut self, i: usize) {
        self.remove(i);
    }
    fn y_max(&self) -> f32 {
        1.0
    }
}

impl ControlPoints for Vec<[f32; 2]> {
    fn count(&self) -> usize {
        self.len()
    }
    fn at(&self, i: usize) -> (f32, f32) {
        (self[i][0], self[i][1])
    }
    fn put(&mut self, i: usize, value: f32, y: f32) {
        self[i] = [value, y];
    }
    fn add(&mut self, value: f32, y: f32) -> usize {
        let (_, _, _, at) = between(|k| self[k][0], self.len(), value);
        self.insert(at, [value, y.max(0.0)]);
        at
    }
    fn cut(&mut self, i: usize) {
        self.remove(i);
    }
    fn y_max(&self) -> f32 {
        // Weights are relative: the editor's scale grows with the largest.
        self.iter().map(|p| p[1]).fold(1.0, f32::max) * 1.25
    }
}

/// The transfer-function presets.
pub const PRESETS: [&str; 3] = ["default", "grey", "viridis"];

/// Viridis (matplotlib's perceptually uniform map) at eight evenly spaced stops.
const VIRIDIS: [[f32; 3]; 8] = [
    [0.267, 0.005, 0.329],
    [0.275, 0.194, 0.496],
    [0.213, 0.359, 0.552],
    [0.153, 0.498, 0.558],
    [0.122, 0.632, 0.531],
    [0.288, 0.758, 0.428],
    [0.626, 0.854, 0.223],
    [0.993, 0.906, 0.144],
];

/// Preset `name` over the data range: `default` is the histogram-derived function (`derived`); `grey`
/// a grey ramp and `viridis` the viridis map, both with opacity rising linearly from 0 at the
/// minimum to the derived function's largest opacity at the maximum (so the view stays about as
/// dense as the default).
pub fn preset(name: &str, (lo, hi): (f32, f32), derived: &[[f32; 5]]) -> Option<Vec<[f32; 5]>> {
    let peak = derived.iter().map(|p| p[4]).fold(0.0f32, f32::max).max(1e-3);
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    let at = |f: f32| lo + f * span;
    Some(match name {
        "default" => derived.to_vec(),
        "grey" => vec![[lo, 0.0, 0.0, 0.0, 0.0], [at(1.0), 1.0, 1.0, 1.0, peak]],
        "viridis" => (0..VIRIDIS.len())
            .map(|k| {
                let f = k as f32 / (VIRIDIS.len() - 1) as f32;
                let [r, g, b] = VIRIDIS[k];
                [at(f), r, g, b, peak * f]
            })
            .collect(),
        _ => return None,
    })
}

/// A key the focused editor takes: select the previous or next point, move the selected one
/// (a hundredth of the range or of the `y` scale per press; `big`: a tenth), add a point halfway
/// to the next one, or delete the selected one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EditorKey {
    Previous,
    Next,
    Left { big: bool },
    Right { big: bool },
    Up { big: bool },
    Down { big: bool },
    Add,
    Delete,
}

/// Applies `key` to the points over data range `range`; returns whether they changed.
pub fn key_edit(
    points: &mut dyn ControlPoints,
    selected: &mut Option<usize>,
    key: EditorKey,
    (lo, hi): (f32, f32),
) -> bool {
    let n = points.count();
    let step = |big: bool| if big { 0.1 } else { 0.01 };
    let Some(i) = selected.filter(|&i| i < n) else {
        // Nothing selected: the first key that needs a point selects the first.
        *selected = Some(0);
        return false;
    };
    let (v, y) = points.at(i);
    let (dv, dy) = ((hi - lo).max(f32::MIN_POSITIVE), points.y_max());
    match key {
        EditorKey::Previous => *selected = Some(i.saturating_sub(1)),
        EditorKey::Next => *selected = Some((i + 1).min(n - 1)),
        EditorKey::Left { big } => points.move_to(i, v - step(big) * dv, y),
        EditorKey::Right { big } => points.move_to(i, v + step(big) * dv, y),
        EditorKey::Up { big } => points.move_to(i, v, y + step(big) * dy),
        EditorKey::Down { big } => points.move_to(i, v, y - step(big) * dy),
        EditorKey::Add => {
            let (nv, ny) = if i + 1 < n { points.at(i + 1) } else { (v + 0.1 * dv, y) };
            *selected = Some(points.add(0.5 * (v + nv), 0.5 * (y + ny)));
        }
        EditorKey::Delete => {
            if !points.delete(i) {
                return false;
            }
            *selected = Some(i.min(points.count() - 1));
        }
    }
    !matches!(key, EditorKey::Previous | EditorKey::Next)
}

/// The editor key an egui key press means.
fn editor_key(key: egui::Key, shift: bool) -> Option<EditorKey> {
    use egui::Key as K;
    Some(match key {
        K::Comma => EditorKey::Previous,
        K::Period => EditorKey::Next,
        K::ArrowLeft => EditorKey::Left { big: shift },
        K::ArrowRight => EditorKey::Right { big: shift },
        K::ArrowUp => EditorKey::Up { big: shift },
        K::ArrowDown => EditorKey::Down { big: shift },
        K::Insert | K::Plus | K::Equals => EditorKey::Add,
        K::Delete | K::Backspace => EditorKey::Delete,
        _ => return None,
    })
}

/// The importance presets.
pub const IMPORTANCE_PRESETS: [&str; 2] = ["flat", "opacity"];

/// Importance preset `name` over the data range: `flat` weighs every value alike (as no importance
/// function does); `opacity` follows the transfer function's opacity, plus a tenth of its peak so
/// no value is ignored — the error counts most where the image shows the data.
pub fn importance_preset(name: &str, (lo, hi): (f32, f32), transfer: &[[f32; 5]]) -> Option<Vec<[f32; 2]>> {
    Some(match name {
        "flat" => vec![[lo, 1.0], [hi.max(lo + f32::MIN_POSITIVE), 1.0]],
        "opacity" => {
            let peak = transfer.iter().map(|p| p[4]).fold(0.0f32, f32::max).max(1e-6);
            let mut points: Vec<[f32; 2]> = transfer.iter().map(|p| [p[0], p[4] / peak + 0.1]).collect();
            points.dedup_by(|b, a| a[0] == b[0]);
            points
        }
        _ => return None,
    })
}

/// What the editor's drawing needs to map values and `y` to the plot.
struct Plot {
    rect: Rect,
    range: (f32, f32),
    y_max: f32,
}

impl Plot {
    fn x(&self, v: f32) -> f32 {
        let (lo, hi) = self.range;
        self.rect.left() + self.rect.width() * ((v - lo) / (hi - lo).max(f32::MIN_POSITIVE)).clamp(0.0, 1.0)
    }
    fn y(&self, y: f32) -> f32 {
        self.rect.bottom() - self.rect.height() * (y / self.y_max).clamp(0.0, 1.0)
    }
    fn point(&self, (v, y): (f32, f32)) -> Pos2 {
        Pos2::new(self.x(v), self.y(y))
    }
    fn value_at(&self, p: Pos2) -> (f32, f32) {
        let (lo, hi) = self.range;
        let fx = ((p.x - self.rect.left()) / self.rect.width()).clamp(0.0, 1.0);
        let fy = ((self.rect.bottom() - p.y) / self.rect.height()).clamp(0.0, 1.0);
        (lo + fx * (hi - lo), fy * self.y_max)
    }
}

/// Draws the histogram and the points' polyline, and applies the mouse's edits: drag a point,
/// click empty space to add one, right-click a point to delete it; once clicked, the keys of
/// [`EditorKey`] (`,` `.` arrows, Shift, Insert or `+`, Delete). `colours` gives each point's
/// fill (the transfer function's colours) or none. Returns whether the points changed.
pub fn edit(
    ui: &mut egui::Ui,
    points: &mut dyn ControlPoints,
    colours: &dyn Fn(usize) -> Option<Color32>,
    selected: &mut Option<usize>,
    hist: &Histogram,
) -> bool {
    let width = ui.available_width();
    let (response, painter) = ui.allocate_painter(Vec2::new(width, 120.0), Sense::click_and_drag());
    let plot = Plot { rect: response.rect, range: hist.range, y_max: points.y_max() };
    painter.rect_filled(plot.rect, 2.0, Color32::from_gray(24));
    draw_histogram(&painter, &plot, hist);
    let line: Vec<Pos2> = (0..points.count()).map(|i| plot.point(points.at(i))).collect();
    painter.add(egui::Shape::line(line.clone(), Stroke::new(1.5, Color32::WHITE)));
    let near = |p: Pos2| (0..line.len()).find(|&i| line[i].distance(p) <= 6.0);
    let mut changed = false;
    // Clicked, it takes the keyboard (arrows included) until Esc or a click elsewhere.
    if response.clicked() || response.drag_started() {
        response.request_focus();
    }
    if response.has_focus() {
        let filter = egui::EventFilter { horizontal_arrows: true, vertical_arrows: true, ..Default::default() };
        ui.memory_mut(|m| m.set_focus_lock_filter(response.id, filter));
        let keys: Vec<EditorKey> = ui.input(|i| {
            i.events
                .iter()
                .filter_map(|e| match e {
                    egui::Event::Key { key, pressed: true, modifiers, .. } => editor_key(*key, modifiers.shift),
                    _ => None,
                })
                .collect()
        });
        for k in keys {
            changed |= key_edit(points, selected, k, hist.range);
        }
        painter.rect_stroke(plot.rect, 2.0, Stroke::new(1.0, Color32::YELLOW), egui::StrokeKind::Inside);
    }
    if let Some(p) = response.interact_pointer_pos() {
        if response.drag_started() || response.clicked() {
            *selected = near(p);
        }
        if response.secondary_clicked() {
            if let Some(i) = near(p) {
                changed |= points.delete(i);
                *selected = None;
            }
        } else if response.clicked() && selected.is_none() {
            let (v, y) = plot.value_at(p);
            *selected = Some(points.add(v, y));
            changed = true;
        } else if response.dragged() {
            if let Some(i) = selected.filter(|&i| i < points.count()) {
                let (v, y) = plot.value_at(p);
                points.move_to(i, v, y);
                changed = true;
            }
        }
    }
    for (i, &p) in line.iter().enumerate() {
        let fill = colours(i).unwrap_or(Color32::LIGHT_GRAY);
        let ring = if *selected == Some(i) { Color32::YELLOW } else { Color32::BLACK };
        painter.circle(p, 4.5, fill, Stroke::new(1.5, ring));
    }
    changed
}

/// A colour bar: the transfer function's colour across the data range, with the range's ends and
/// middle labelled in data units.
pub fn colour_bar(ui: &mut egui::Ui, points: &[[f32; 5]], (lo, hi): (f32, f32)) {
    let Ok(tf) = crate::transfer::TransferFunction::new(points) else { return };
    let (response, painter) = ui.allocate_painter(Vec2::new(ui.available_width(), 14.0), Sense::hover());
    let r = response.rect;
    const STEPS: usize = 128;
    let mut mesh = egui::Mesh::default();
    for k in 0..STEPS {
        let v = lo + (hi - lo) * (k as f32 + 0.5) / STEPS as f32;
        let [cr, cg, cb, _] = tf.eval(v);
        let byte = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
        let x0 = r.left() + r.width() * k as f32 / STEPS as f32;
        let x1 = r.left() + r.width() * (k + 1) as f32 / STEPS as f32;
        let quad = Rect::from_min_max(Pos2::new(x0, r.top()), Pos2::new(x1, r.bottom()));
        mesh.add_colored_rect(quad, Color32::from_rgb(byte(cr), byte(cg), byte(cb)));
    }
    painter.add(mesh);
    ui.horizontal(|ui| {
        let label = |v: f32| format!("{v:.4}");
        ui.label(label(lo));
        ui.add_space((ui.available_width() / 2.0 - 40.0).max(0.0));
        ui.label(label(0.5 * (lo + hi)));
        ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| ui.label(label(hi)));
    });
}

/// The histogram as bars, log-scaled (`ln(1 + count)`) so thin features show beside the background.
/// One mesh of quads: bars about a pixel wide would be all anti-aliased edge as separate shapes.
fn draw_histogram(painter: &egui::Painter, plot: &Plot, hist: &Histogram) {
    let top = hist.counts.iter().map(|&c| ((1 + c) as f32).ln()).fold(0.0f32, f32::max).max(1e-6);
    let n = hist.counts.len() as f32;
    let r = plot.rect;
    let mut mesh = egui::Mesh::default();
    for (i, &c) in hist.counts.iter().enumerate() {
        let h = ((1 + c) as f32).ln() / top * r.height();
        let x0 = r.left() + r.width() * i as f32 / n;
        let x1 = r.left() + r.width() * (i + 1) as f32 / n;
        mesh.add_colored_rect(
            Rect::from_min_max(Pos2::new(x0, r.bottom() - h), Pos2::new(x1, r.bottom())),
            HISTOGRAM_COLOUR,
        );
    }
    painter.add(mesh);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf() -> Vec<[f32; 5]> {
        vec![[0.0, 0.0, 0.0, 0.0, 0.0], [100.0, 1.0, 0.5, 0.0, 0.2], [200.0, 1.0, 1.0, 1.0, 0.6]]
    }

    #[test]
    fn a_point_moves_only_between_its_neighbours() {
        let mut p = tf();
        p.move_to(1, 250.0, 2.0);
        assert!(p[1][0] < 200.0 && p[1][0] > 199.9, "{:?}", p[1]);
        assert_eq!(p[1][4], 1.0, "opacity clamped to 1");
        p.move_to(1, -5.0, -1.0);
        assert!(p[1][0] > 0.0 && p[1][0] < 0.01 && p[1][4] == 0.0, "{:?}", p[1]);
        p.move_to(0, -40.0, 0.1);
        assert_eq!((p[0][0], p[0][4]), (-40.0, 0.1), "the ends move freely outward");
        crate::transfer::TransferFunction::new(&p).expect("still a valid transfer function");
    }

    #[test]
    fn an_added_point_takes_its_neighbours_colour_and_keeps_the_order() {
        let mut p = tf();
        let i = p.add(150.0, 0.4);
        assert_eq!(i, 2);
        assert_eq!(p[2], [150.0, 1.0, 0.75, 0.5, 0.4]);
        assert_eq!(p.add(-10.0, 0.0), 0);
        assert_eq!(p.add(500.0, 0.3), p.len() - 1);
        let xs: Vec<f32> = p.iter().map(|q| q[0]).collect();
        assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
        let tf = crate::transfer::TransferFunction::new(&p).unwrap();
        assert_eq!(tf.eval(150.0), [1.0, 0.75, 0.5, 0.4]);
    }

    #[test]
    fn the_last_two_points_cannot_be_deleted() {
        let mut p = tf();
        assert!(p.delete(1));
        assert!(!p.delete(0) && !p.delete(1) && p.len() == 2);
        let mut w: Vec<[f32; 2]> = vec![[0.0, 1.0], [10.0, 4.0]];
        assert_eq!(w.add(5.0, 2.0), 1);
        assert_eq!(w.y_max(), 5.0);
        assert!(w.delete(1) && !w.delete(0));
    }

    #[test]
    fn keys_select_move_add_and_delete_points() {
        let mut p = tf();
        let mut sel = None;
        assert!(!key_edit(&mut p, &mut sel, EditorKey::Right { big: false }, (0.0, 200.0)));
        assert_eq!(sel, Some(0), "the first key selects the first point");
        key_edit(&mut p, &mut sel, EditorKey::Next, (0.0, 200.0));
        assert!(key_edit(&mut p, &mut sel, EditorKey::Right { big: true }, (0.0, 200.0)));
        assert!(key_edit(&mut p, &mut sel, EditorKey::Up { big: false }, (0.0, 200.0)));
        assert!((p[1][0] - 120.0).abs() < 1e-4 && (p[1][4] - 0.21).abs() < 1e-6, "{:?}", p[1]);
        assert!(key_edit(&mut p, &mut sel, EditorKey::Add, (0.0, 200.0)));
        assert_eq!((sel, p.len()), (Some(2), 4));
        assert!((p[2][0] - 160.0).abs() < 1e-4 && (p[2][4] - 0.405).abs() < 1e-6, "halfway to the next: {:?}", p[2]);
        assert!(key_edit(&mut p, &mut sel, EditorKey::Delete, (0.0, 200.0)));
        assert_eq!((sel, p.len(), p[2][0]), (Some(2), 3, 200.0));
        key_edit(&mut p, &mut sel, EditorKey::Delete, (0.0, 200.0));
        assert!(!key_edit(&mut p, &mut sel, EditorKey::Delete, (0.0, 200.0)), "two points stay");
        assert_eq!(editor_key(egui::Key::ArrowDown, true), Some(EditorKey::Down { big: true }));
    }

    #[test]
    fn importance_presets_are_valid_weights() {
        let flat = importance_preset("flat", (-1.0, 3.0), &tf()).unwrap();
        assert_eq!(flat, vec![[-1.0, 1.0], [3.0, 1.0]]);
        let w = importance_preset("opacity", (0.0, 200.0), &tf()).unwrap();
        assert_eq!(w, vec![[0.0, 0.1], [100.0, 0.2 / 0.6 + 0.1], [200.0, 1.1]]);
        for p in [flat, w] {
            crate::piecewise::PiecewiseLinear::non_negative(p).unwrap();
        }
        assert!(importance_preset("steep", (0.0, 1.0), &tf()).is_none());
    }

    #[test]
    fn presets_span_the_range_and_are_valid() {
        let derived = tf();
        for name in PRESETS {
            let p = preset(name, (-50.0, 250.0), &derived).unwrap();
            let f = crate::transfer::TransferFunction::new(&p).unwrap();
            if name != "default" {
                assert_eq!((p[0][0], p.last().unwrap()[0]), (-50.0, 250.0), "{name}");
                assert_eq!((f.eval(-50.0)[3], f.eval(250.0)[3]), (0.0, 0.6), "{name}: opacity 0 → the default's peak");
            }
        }
        assert_eq!(preset("default", (0.0, 1.0), &derived).unwrap(), derived);
        assert!(preset("jet", (0.0, 1.0), &derived).is_none());
    }

    #[test]
    fn the_histogram_counts_every_sample_in_its_bin() {
        let s: Vec<f32> = (0..1000).map(|i| i as f32 / 999.0 * 10.0).collect();
        let h = Histogram::of((&s).into(), (0.0, 10.0));
        assert_eq!(h.counts.iter().sum::<u64>(), 1000);
        // Bin k holds i with ⌊256·i/999⌋ = k: i = 0–3 in the first; 996–999 in the last, the
        // maximum included.
        assert_eq!((h.counts[0], h.counts[255]), (4, 4));
        assert_eq!(Histogram::of((&[3.0f32, 3.0][..]).into(), (3.0, 3.0)).counts[0], 2, "a constant volume");
    }
}
