//! The paper's own settings and figures, for `bonvol sweep --preset`: Table 2 (seconds on an SGI
//! Reality Engine II, four 150 MHz processors; image size not stated) and Tables 3/4 (RMS and max of
//! ray-cast images against the zero-error ray-cast image). These are facts quoted from the seed paper,
//! printed beside our measurements for reference and labelled as such — never compared in a test.

use super::sweep::Setting;
use bonvol::scene::{ErrorModel, Scene};
use std::fmt::Write as _;

/// One row of the paper's Table 2 (seconds; `None` where the paper has no entry).
pub struct Table2Row {
    pub tolerance: f32,
    pub importance: bool,
    pub projection: f64,
    pub grid: Option<f64>,
    pub hierarchical: f64,
    pub parallel: f64,
    pub texture: Option<f64>,
}

/// One row of the paper's Table 3 or 4.
pub struct ErrorRow {
    pub tolerance: f32,
    pub importance: bool,
    pub rms: f64,
    pub max: f64,
}

/// One dataset of a sweep: its scene, the settings to run, and the paper's rows for it.
pub struct Part {
    pub label: String,
    /// A scene preset to load (`None`: the command line's scene).
    pub scene_spec: Option<&'static str>,
    /// The paper's 128 variant: 2×2 in-plane averaging.
    pub downsample: bool,
    pub settings: Vec<Setting>,
    pub table2: &'static [Table2Row],
    pub errors: &'static [ErrorRow],
    /// Filled by the sweep from the scene spec and the command line.
    pub scene: Option<Scene>,
}

impl Part {
    /// A part run at the paper rule's `tolerances`.
    pub fn new(label: &str, tolerances: Vec<f32>, table2: &'static [Table2Row], errors: &'static [ErrorRow]) -> Part {
        let settings = tolerances.into_iter().map(|value| Setting { model: ErrorModel::Paper, value }).collect();
        Part { label: label.into(), scene_spec: None, downsample: false, settings, table2, errors, scene: None }
    }
}

const fn t2(tolerance: f32, importance: bool, p: f64, g: Option<f64>, h: f64, par: f64, tex: Option<f64>) -> Table2Row {
    Table2Row { tolerance, importance, projection: p, grid: g, hierarchical: h, parallel: par, texture: tex }
}

const fn er(tolerance: f32, importance: bool, rms: f64, max: f64) -> ErrorRow {
    ErrorRow { tolerance, importance, rms, max }
}

const HIPIP: [Table2Row; 5] = [
    t2(0.0, false, 18.9, Some(121.0), 337.0, 97.0, Some(0.0)),
    t2(0.1, false, 0.89, None, 103.0, 27.0, None),
    t2(0.3, false, 0.23, None, 52.0, 13.0, None),
    t2(0.7, false, 0.07, None, 44.0, 11.0, None),
    t2(0.0, true, 5.66, None, 183.0, 49.0, None),
];
const HIPIP_ERRORS: [ErrorRow; 5] = [
    er(0.0, true, 0.0028, 0.015),
    er(0.1, false, 0.0085, 0.078),
    er(0.1, true, 0.0161, 0.122),
    er(0.3, false, 0.0284, 0.341),
    er(0.3, true, 0.0291, 0.341),
];
const CTHEAD_128: [Table2Row; 6] = [
    t2(0.0, false, 54.15, Some(181.0), 409.0, 126.0, Some(1.5)),
    t2(0.01, false, 44.48, None, 360.0, 103.0, None),
    t2(0.15, false, 15.65, None, 199.0, 58.0, None),
    t2(0.0, true, 29.32, None, 255.0, 83.0, None),
    t2(0.01, true, 21.79, None, 216.0, 67.0, None),
    t2(0.15, true, 3.25, None, 174.0, 50.0, None),
];
const CTHEAD_128_ERRORS: [ErrorRow; 5] = [
    er(0.0, true, 0.007, 0.216),
    er(0.01, false, 0.137, 0.078),
    er(0.01, true, 0.133, 0.122),
    er(0.15, false, 0.137, 0.341),
    er(0.15, true, 0.133, 0.341),
];
const CTHEAD_256: [Table2Row; 6] = [
    t2(0.0, false, 247.58, Some(380.0), 704.0, 200.0, Some(2.06)),
    t2(0.01, false, 214.0, None, 608.0, 170.0, None),
    t2(0.15, false, 43.5, None, 269.0, 74.0, None),
    t2(0.0, true, 55.84, None, 205.0, 60.0, None),
    t2(0.01, true, 51.84, None, 201.05, 59.0, None),
    t2(0.15, true, 27.98, None, 175.0, 56.0, None),
];

/// `--preset paper-hipip`.
pub fn hipip() -> Vec<Part> {
    let mut p = Part::new("hipip", vec![0.0, 0.1, 0.3, 0.7], &HIPIP, &HIPIP_ERRORS);
    p.scene_spec = Some("hipip");
    vec![p]
}

/// `--preset paper-cthead`: the 128 variant, then the full head.
pub fn cthead() -> Vec<Part> {
    let mut small = Part::new("cthead-128", vec![0.0, 0.01, 0.15], &CTHEAD_128, &CTHEAD_128_ERRORS);
    small.scene_spec = Some("cthead");
    small.downsample = true;
    let mut full = Part::new("cthead-256", vec![0.0, 0.01, 0.15], &CTHEAD_256, &[]);
    full.scene_spec = Some("cthead");
    vec![small, full]
}

/// A tolerance as the paper prints it.
pub fn percent(t: f32) -> String {
    let p = t * 100.0;
    if (p - p.round()).abs() < 1e-3 {
        format!("{:.0} %", p)
    } else {
        format!("{p:.1} %")
    }
}

/// The paper's rows for this part, as printed in the seed (empty when it has none).
pub fn markdown(part: &Part) -> String {
    let mut out = String::new();
    let opt = |v: Option<f64>| v.map(|v| format!("{v}")).unwrap_or_else(|| "–".into());
    let yes = |b: bool| if b { "yes" } else { "no" };
    if !part.table2.is_empty() {
        let _ = write!(
            out,
            "\n## The paper's Table 2 for {} (1995; quoted from the seed, not measured here)\n\n\
             Seconds on an SGI Reality Engine II, four 150 MHz processors; the image size is not stated.\n\n\
             | tolerance | importance | coherent projection | regular grid ray casting | hierarchical ray casting | \
             parallel hierarchical | 3-D texture |\n|---|---|---|---|---|---|---|\n",
            part.label
        );
        for r in part.table2 {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} |",
                percent(r.tolerance),
                yes(r.importance),
                r.projection,
                opt(r.grid),
                r.hierarchical,
                r.parallel,
                opt(r.texture)
            );
        }
    }
    if !part.errors.is_empty() {
        let _ = write!(
            out,
            "\n## The paper's image errors for {} (Tables 3/4; quoted from the seed)\n\n\
             Ray-cast images against the zero-error ray-cast image.\n\n| tolerance | importance | rms | max |\n|---|---|---|---|\n",
            part.label
        );
        for r in part.errors {
            let _ = writeln!(out, "| {} | {} | {} | {} |", percent(r.tolerance), yes(r.importance), r.rms, r.max);
        }
    }
    out
}
