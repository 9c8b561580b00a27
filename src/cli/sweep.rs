//! `bonvol sweep`: speed against error, laid out like the paper's Tables 2–4. For every method ×
//! setting (the optical model's target RMS, or the paper rule's tolerance) × importance: the median
//! frame time over repeats (the camera turned by half a degree each time: camera-only frames, which
//! reuse what each method keeps between frames and redo the rest), the
//! first frame and its setup apart, the regions drawn, the selection's predicted RMS, and the RMS and
//! max error against the zero-error `cpu` reference (accurate integrator) of the same view.
//! Writes `report.md`, `report.json` and `speed_vs_error.png`; `--matrix` adds every method against
//! every other; `--preset paper-hipip|paper-cthead` runs the paper's own grid with its 1995 figures
//! beside ours ([`super::paper`]).

use super::paper::{self, Part};
use super::render::{SceneArgs, SceneSource};
use super::InputError;
use anyhow::Result;
use bonvol::compare::compare;
use bonvol::framebuffer::Framebuffer;
use bonvol::render::{Method, Renderers};
use bonvol::scene::ErrorModel;
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub source: SceneSource,
    /// The paper's own grid of settings (scenes, tolerances, importance, every method), with its
    /// 1995 figures printed beside ours.
    #[arg(long, value_enum, conflicts_with_all = ["scene", "data", "synthetic"])]
    pub preset: Option<Preset>,
    /// Methods, comma-separated: cpu, cpu-1t (the CPU ray caster on one thread), cpu-grid, gpu,
    /// projection, projection-preint, slicing [default: cpu,cpu-grid; presets: all].
    #[arg(long)]
    pub methods: Option<String>,
    /// The paper's rule: tolerances (fractions of σ), comma-separated [presets: the paper's].
    #[arg(long)]
    pub tolerances: Option<String>,
    /// The optical error model: target image RMS values, comma-separated [default, without
    /// --tolerances or a preset: 0,0.001,0.003,0.01,0.03].
    #[arg(long)]
    pub max_errors: Option<String>,
    /// Importance settings, comma-separated: off, on (on needs a scene with an importance function)
    /// [default: off; presets: off,on].
    #[arg(long)]
    pub importance: Option<String>,
    /// Image size WxH.
    #[arg(long, value_name = "WxH", default_value = "256x256")]
    pub size: String,
    /// Time step of a 4-D volume (0-based).
    #[arg(long, value_name = "T")]
    pub time_step: Option<usize>,
    /// Timed frames after the first, each from a camera turned by another half degree.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Also compare every method with every other (first frames), per setting.
    #[arg(long)]
    pub matrix: bool,
    /// Folder for report.md, report.json and speed_vs_error.png.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Preset {
    /// Table 2's hipip rows: τ ∈ {0, 10, 30, 70 %} ± importance.
    PaperHipip,
    /// Table 2's CT head rows: 128 (2×2 in-plane average) and 256, τ ∈ {0, 1, 15 %} ± importance.
    PaperCthead,
}

/// A method as the sweep runs it: the renderer's method on all threads, or `cpu-1t` on one.
#[derive(Debug, Clone)]
struct SweepMethod {
    method: Method,
    serial: bool,
    label: String,
}

fn parse_method(s: &str) -> Option<SweepMethod> {
    if s == "cpu-1t" {
        return Some(SweepMethod { method: Method::Cpu, serial: true, label: s.into() });
    }
    Method::parse(s).map(|method| SweepMethod { method, serial: false, label: s.into() })
}

/// One selection setting of a sweep: an error model and its parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setting {
    pub model: ErrorModel,
    /// The optical model's target RMS, or the paper rule's tolerance.
    pub value: f32,
}

impl Setting {
    /// As tables and the plot print it: `E 0.003` or `10 %`.
    pub fn label(&self) -> String {
        match self.model {
            ErrorModel::Optical => format!("E {}", self.value),
            ErrorModel::Paper => paper::percent(self.value),
        }
    }

    fn is_exact(&self) -> bool {
        self.value == 0.0
    }
}

/// One row of the report.
#[derive(Debug, Serialize)]
pub struct Row {
    /// Which part of the sweep (the dataset label).
    pub data: String,
    pub method: String,
    /// `optical` or `paper`.
    pub error_model: String,
    /// The optical model's target image RMS (0 under the paper's rule).
    pub max_error: f32,
    /// The paper rule's tolerance (0 under the optical model).
    pub tolerance: f32,
    /// The image RMS the selection predicts.
    pub predicted_rms: f64,
    pub importance: bool,
    /// Median seconds per frame over the repeats.
    pub seconds: f64,
    /// The first frame, without its setup.
    pub first_seconds: f64,
    pub setup_seconds: f64,
    /// Regions the selection draws (methods without error control draw the full data: 0 here).
    pub regions: u64,
    pub tree_seconds: f64,
    pub rms: f64,
    pub max: f64,
}

impl Row {
    pub fn setting(&self) -> Setting {
        match self.error_model.as_str() {
            "optical" => Setting { model: ErrorModel::Optical, value: self.max_error },
            _ => Setting { model: ErrorModel::Paper, value: self.tolerance },
        }
    }
}

fn list<T>(s: &str, what: &str, parse: impl Fn(&str) -> Option<T>) -> Result<Vec<T>> {
    s.split(',')
        .map(|x| parse(x.trim()).ok_or_else(|| InputError(format!("--{what}: '{}' is not valid", x.trim())).into()))
        .collect()
}

pub fn run(a: &SweepArgs) -> Result<()> {
    let all_methods = "cpu,cpu-1t,cpu-grid,gpu,projection,projection-preint,slicing";
    let (default_methods, default_importance) =
        if a.preset.is_some() { (all_methods, "off,on") } else { ("cpu,cpu-grid", "off") };
    let methods = list(a.methods.as_deref().unwrap_or(default_methods), "methods", parse_method)?;
    let importance = list(a.importance.as_deref().unwrap_or(default_importance), "importance", |t| match t {
        "off" => Some(false),
        "on" => Some(true),
        _ => None,
    })?;
    let setting_list = |text: &Option<String>, what: &str, model: ErrorModel, top: f32| -> Result<Vec<Setting>> {
        let Some(t) = text else { return Ok(Vec::new()) };
        let parse = |t: &str| t.parse::<f32>().ok().filter(|t| t.is_finite() && (0.0..=top).contains(t));
        Ok(list(t, what, parse)?.into_iter().map(|value| Setting { model, value }).collect())
    };
    let mut settings = setting_list(&a.max_errors, "max-errors", ErrorModel::Optical, 1.0)?;
    settings.extend(setting_list(&a.tolerances, "tolerances", ErrorModel::Paper, f32::MAX)?);
    let args = SceneArgs {
        source: a.source.clone(),
        size: Some(a.size.clone()),
        time_step: a.time_step,
        ..Default::default()
    };
    let mut parts = match a.preset {
        Some(Preset::PaperHipip) => paper::hipip(),
        Some(Preset::PaperCthead) => paper::cthead(),
        None => vec![Part::new("scene", Vec::new(), &[], &[])],
    };
    if a.preset.is_none() && settings.is_empty() {
        let value = [0.0, 0.001, 0.003, 0.01, 0.03];
        settings = value.map(|value| Setting { model: ErrorModel::Optical, value }).to_vec();
    }
    for part in &mut parts {
        let mut source = a.source.clone();
        if let Some(spec) = part.scene_spec {
            source.scene = Some(spec.into());
        }
        let mut s = SceneArgs { source, ..args.clone() }.scene()?;
        s.data.downsample_xy |= part.downsample;
        if a.preset.is_none() {
            part.label = s.data.dataset.clone().or(s.data.synthetic.clone()).unwrap_or_else(|| "scene".into());
        }
        if !settings.is_empty() {
            part.settings = settings.clone();
        }
        if importance.contains(&true) && s.importance.is_none() {
            return Err(InputError("--importance on: the scene has no importance function".into()).into());
        }
        part.scene = Some(s);
    }
    std::fs::create_dir_all(&a.out)
        .map_err(|e| InputError(format!("--out {}: cannot create it: {e}", a.out.display())))?;

    let per_setting = methods.len() * (1 + a.repeats);
    let total: usize = parts.iter().map(|p| 1 + p.settings.len() * importance.len() * per_setting).sum();
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} frames, eta {eta}: {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    let say = |msg: String| {
        if bar.is_hidden() {
            eprintln!("sweep: {msg}");
        }
        bar.set_message(msg);
    };
    let mut all = Renderers::new(bonvol::gpu::ContextOptions::from_env(), None);
    let mut serial = Renderers::new(bonvol::gpu::ContextOptions::default(), Some(1));
    let mut rows = Vec::new();
    let mut md = format!(
        "# Speed against error ({})\n\nSettings: `E x` is the optical error model's target image RMS, a percentage is \
         the paper rule's tolerance (a fraction of σ). Errors are against the zero-error cpu image of the same view \
         (accurate integrator; values in [−1, 1]); predicted RMS is the selection's own estimate of its error (a `fast` or `paper` integrator adds \
         its own to the measured). Times are seconds per frame, median of {} repeats.\n",
        a.size, a.repeats
    );
    for part in &parts {
        let base = part.scene.as_ref().expect("filled above");
        let reference_scene = base.reference();
        say(format!("{}: reference", part.label));
        let reference = all.render(&reference_scene.prepare()?, &Method::Cpu)?.image;
        bar.inc(1);
        let first_row = rows.len();
        // Methods without error control get one row: at the first exact setting (or the first).
        let uncontrolled = part.settings.iter().copied().find(Setting::is_exact).or(part.settings.first().copied());
        let mut matrices = String::new();
        for &imp in &importance {
            for &setting in &part.settings {
                let mut s = base.clone();
                match setting.model {
                    ErrorModel::Optical => s.selection.use_optical_target(setting.value),
                    ErrorModel::Paper => s.selection.use_paper_rule(setting.value),
                }
                s.selection.use_importance = imp;
                let mut p = s.prepare()?;
                let mut images: Vec<(String, Framebuffer)> = Vec::new();
                for m in &methods {
                    if !m.method.uses_selection() && (Some(setting) != uncontrolled || imp) {
                        bar.inc(1 + a.repeats as u64);
                        continue; // no error control: one row, at the first exact setting without importance
                    }
                    let imp_text = if imp { "on" } else { "off" };
                    say(format!("{}: {} {} importance {imp_text}", part.label, m.label, setting.label()));
                    let renderers = if m.serial { &mut serial } else { &mut all };
                    p.set_camera(s.camera.clone(), s.image.clone());
                    let first = renderers.render(&p, &m.method)?;
                    bar.inc(1);
                    let err = compare(&reference, &first.image).map_err(|e| InputError(e.to_string()))?;
                    let mut times = Vec::with_capacity(a.repeats);
                    for r in 1..=a.repeats {
                        // Turned by another half degree each time: a camera-only frame.
                        let mut camera = s.camera.clone();
                        camera.azimuth += 0.5 * r as f32;
                        p.set_camera(camera, s.image.clone());
                        times.push(renderers.render(&p, &m.method)?.seconds);
                        bar.inc(1);
                    }
                    times.sort_by(f64::total_cmp);
                    let median = if times.is_empty() { first.seconds } else { times[times.len() / 2] };
                    rows.push(Row {
                        data: part.label.clone(),
                        method: m.label.clone(),
                        error_model: setting.model.name().into(),
                        max_error: s.selection.max_error,
                        tolerance: s.selection.tolerance,
                        predicted_rms: p.selection.predicted_rms().unwrap_or(0.0),
                        importance: imp,
                        seconds: median,
                        first_seconds: first.seconds,
                        setup_seconds: first.setup_seconds,
                        regions: if m.method.uses_selection() { p.selection.counts().regions } else { 0 },
                        tree_seconds: p.tree_seconds,
                        rms: err.rms,
                        max: err.max,
                    });
                    if a.matrix && !m.serial {
                        images.push((m.label.clone(), first.image));
                    }
                }
                if a.matrix {
                    let title =
                        format!("{}, {}, importance {}", part.label, setting.label(), if imp { "on" } else { "off" });
                    let table = matrix(&title, &images)?;
                    print!("{table}");
                    matrices.push_str(&table);
                }
            }
        }
        let labels: Vec<String> = methods.iter().map(|m| m.label.clone()).collect();
        md.push_str(&markdown(&part.label, &rows[first_row..], &labels));
        md.push_str(&paper::markdown(part));
        md.push_str(&matrices);
    }
    bar.finish_and_clear();
    let json = serde_json::json!({
        "preset": a.preset.map(|p| format!("{p:?}")),
        "size": a.size,
        "repeats": a.repeats,
        "rows": rows,
    });
    std::fs::write(a.out.join("report.json"), serde_json::to_string_pretty(&json)?)?;
    std::fs::write(a.out.join("report.md"), md)?;
    let labels: Vec<String> = methods.iter().map(|m| m.label.clone()).collect();
    let title = format!(
        "{} at {}: speed against error",
        parts.iter().map(|p| p.label.as_str()).collect::<Vec<_>>().join(", "),
        a.size
    );
    super::plot::speed_vs_error(&rows, &labels, &title, &a.out.join("speed_vs_error.png"))?;
    eprintln!("sweep: wrote {}/report.md, report.json and speed_vs_error.png", a.out.display());
    Ok(())
}

/// Every method's image against every other's: RMS above the diagonal, max below.
fn matrix(title: &str, images: &[(String, Framebuffer)]) -> Result<String> {
    let names: Vec<&str> = images.iter().map(|(n, _)| n.as_str()).collect();
    let mut out = format!(
        "\n### Method against method: {title}\n\nRMS above the diagonal, max below.\n\n| | {} |\n|---|{}\n",
        names.join(" | "),
        "---|".repeat(names.len())
    );
    for (i, (a, fa)) in images.iter().enumerate() {
        let mut cells = Vec::new();
        for (j, (_, fb)) in images.iter().enumerate() {
            let m = compare(fa, fb).map_err(|e| InputError(e.to_string()))?;
            cells.push(match i.cmp(&j) {
                std::cmp::Ordering::Equal => "–".to_string(),
                std::cmp::Ordering::Less => format!("{:.4}", m.rms),
                std::cmp::Ordering::Greater => format!("{:.3}", m.max),
            });
        }
        let _ = writeln!(out, "| {a} | {} |", cells.join(" | "));
    }
    Ok(out)
}

/// Table 2 (seconds) and Tables 3/4 (RMS, max) with a column per method.
fn markdown(label: &str, rows: &[Row], names: &[String]) -> String {
    let mut keys: Vec<(String, bool)> = Vec::new();
    for r in rows {
        let key = (r.setting().label(), r.importance);
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    let cell = |t: &str, i: bool, m: &str, f: &dyn Fn(&Row) -> String| {
        rows.iter()
            .find(|r| r.setting().label() == t && r.importance == i && r.method == m)
            .map(f)
            .unwrap_or_else(|| "–".into())
    };
    let mut out = format!("\n# {label}\n");
    for (title, f) in [
        ("Seconds per frame (median)", &(|r: &Row| format!("{:.3}", r.seconds)) as &dyn Fn(&Row) -> String),
        ("RMS error", &|r: &Row| format!("{:.5}", r.rms)),
        ("Predicted RMS (the selection's estimate, the same for every method)", &|r: &Row| {
            format!("{:.5}", r.predicted_rms)
        }),
        ("Max error", &|r: &Row| format!("{:.3}", r.max)),
        ("Regions drawn", &|r: &Row| r.regions.to_string()),
    ] {
        let _ = write!(
            out,
            "\n## {title}\n\n| setting | importance | {} |\n|---|---|{}\n",
            names.join(" | "),
            "---|".repeat(names.len())
        );
        for (t, i) in &keys {
            let cells: Vec<String> = names.iter().map(|m| cell(t, *i, m, f)).collect();
            let _ = writeln!(out, "| {t} | {} | {} |", if *i { "yes" } else { "no" }, cells.join(" | "));
        }
    }
    out
}
