//! `bonvol sweep`: speed against error, laid out like the paper's Tables 2–4. For every method ×
//! tolerance × importance: the median frame time over repeats (the camera turned by half a degree
//! each time so nothing is reused), the first frame and its setup apart, the regions drawn, and the
//! RMS and max error against the zero-error `cpu` reference (accurate integrator) of the same view.

use super::render::{SceneArgs, SceneSource};
use super::InputError;
use anyhow::{Context as _, Result};
use bonvol::camera::{Camera, CameraParams};
use bonvol::compare::compare;
use bonvol::optics::Integrator;
use bonvol::render::{Method, Renderers};
use clap::Args;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub source: SceneSource,
    /// Methods, comma-separated: cpu, cpu-grid, gpu, projection, projection-preint, slicing.
    #[arg(long, default_value = "cpu,cpu-grid")]
    pub methods: String,
    /// Tolerances (fractions of σ), comma-separated.
    #[arg(long, default_value = "0,0.1,0.3,0.7")]
    pub tolerances: String,
    /// Importance settings, comma-separated: off, on (on needs a scene with an importance function).
    #[arg(long, default_value = "off")]
    pub importance: String,
    /// Image size WxH.
    #[arg(long, value_name = "WxH", default_value = "256x256")]
    pub size: String,
    /// Timed frames after the first, each from a camera turned by another half degree.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Folder for report.md and report.json.
    #[arg(long, default_value = "sweep")]
    pub out: PathBuf,
}

/// One row of the report.
#[derive(Debug, Serialize)]
pub struct Row {
    pub method: String,
    pub tolerance: f32,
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

fn list<T>(s: &str, what: &str, parse: impl Fn(&str) -> Option<T>) -> Result<Vec<T>> {
    s.split(',')
        .map(|x| parse(x.trim()).ok_or_else(|| InputError(format!("--{what}: '{}' is not valid", x.trim())).into()))
        .collect()
}

pub fn run(a: &SweepArgs) -> Result<()> {
    let methods = list(&a.methods, "methods", Method::parse)?;
    let tolerances =
        list(&a.tolerances, "tolerances", |t| t.parse::<f32>().ok().filter(|t| t.is_finite() && *t >= 0.0))?;
    let importance = list(&a.importance, "importance", |t| match t {
        "off" => Some(false),
        "on" => Some(true),
        _ => None,
    })?;
    let args = SceneArgs { source: a.source.clone(), size: Some(a.size.clone()), ..Default::default() };
    let base = args.scene()?;
    if importance.contains(&true) && base.importance.is_none() {
        return Err(InputError("--importance on: the scene has no importance function".into()).into());
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;

    // The zero-error reference: cpu, accurate integrator, τ = 0, no importance.
    let mut reference_scene = base.clone();
    reference_scene.selection.tolerance = 0.0;
    reference_scene.selection.use_importance = false;
    reference_scene.render.integrator = Integrator::Accurate;
    let mut renderers = Renderers::new(bonvol::gpu::ContextOptions::from_env(), None);
    let reference = renderers.render(&reference_scene.prepare()?, &Method::Cpu)?.image;

    let mut rows = Vec::new();
    for &imp in &importance {
        for &tol in &tolerances {
            let mut s = base.clone();
            s.selection.tolerance = tol;
            s.selection.use_importance = imp;
            let mut p = s.prepare()?;
            let base_camera = p.camera;
            for m in &methods {
                if !m.uses_selection() && (tol > 0.0 || imp) {
                    continue; // no error control: one row, at τ = 0 without importance
                }
                eprintln!("sweep: {} τ = {tol} importance {}", m.name(), if imp { "on" } else { "off" });
                p.camera = base_camera;
                let first = renderers.render(&p, m)?;
                let err = compare(&reference, &first.image).map_err(|e| InputError(e.to_string()))?;
                let mut times = Vec::with_capacity(a.repeats);
                for r in 1..=a.repeats {
                    let c = &s.camera;
                    let params = CameraParams {
                        projection: c.projection,
                        azimuth_deg: c.azimuth + 0.5 * r as f32,
                        elevation_deg: c.elevation,
                        zoom: c.zoom,
                        fov_y_deg: c.fov,
                        roll_deg: c.roll,
                        distance: c.distance,
                    };
                    p.camera = Camera::orbit(&params, p.world.radius(), base_camera.width, base_camera.height);
                    times.push(renderers.render(&p, m)?.seconds);
                }
                times.sort_by(f64::total_cmp);
                let median = if times.is_empty() { first.seconds } else { times[times.len() / 2] };
                rows.push(Row {
                    method: m.name().to_string(),
                    tolerance: tol,
                    importance: imp,
                    seconds: median,
                    first_seconds: first.seconds,
                    setup_seconds: first.setup_seconds,
                    regions: if m.uses_selection() { p.selection.counts().regions } else { 0 },
                    tree_seconds: p.tree_seconds,
                    rms: err.rms,
                    max: err.max,
                });
            }
        }
    }
    let json = serde_json::json!({ "scene": a.source.scene, "data": base.data.dataset.clone().or(base.data.synthetic.clone()), "size": a.size, "repeats": a.repeats, "rows": rows });
    std::fs::write(a.out.join("report.json"), serde_json::to_string_pretty(&json)?)?;
    std::fs::write(a.out.join("report.md"), markdown(&rows, &methods, &a.size))?;
    eprintln!("sweep: wrote {}/report.md and report.json", a.out.display());
    Ok(())
}

/// Table 2 (seconds) and Tables 3/4 (RMS, max) with a column per method.
fn markdown(rows: &[Row], methods: &[Method], size: &str) -> String {
    let names: Vec<&str> = methods.iter().map(|m| m.name()).collect();
    let mut keys: Vec<(f32, bool)> = Vec::new();
    for r in rows {
        if !keys.contains(&(r.tolerance, r.importance)) {
            keys.push((r.tolerance, r.importance));
        }
    }
    let cell = |t: f32, i: bool, m: &str, f: &dyn Fn(&Row) -> String| {
        rows.iter()
            .find(|r| r.tolerance == t && r.importance == i && r.method == m)
            .map(f)
            .unwrap_or_else(|| "–".into())
    };
    let mut out = format!("# Speed against error ({size})\n\nTolerance is a fraction of σ; errors are against the zero-error cpu image (values in [−1, 1]).\n");
    for (title, f) in [
        ("Seconds per frame (median)", &(|r: &Row| format!("{:.3}", r.seconds)) as &dyn Fn(&Row) -> String),
        ("RMS error", &|r: &Row| format!("{:.4}", r.rms)),
        ("Max error", &|r: &Row| format!("{:.3}", r.max)),
        ("Regions drawn", &|r: &Row| r.regions.to_string()),
    ] {
        let _ = write!(
            out,
            "\n## {title}\n\n| tolerance | importance | {} |\n|---|---|{}\n",
            names.join(" | "),
            "---|".repeat(names.len())
        );
        for &(t, i) in &keys {
            let cells: Vec<String> = names.iter().map(|m| cell(t, i, m, f)).collect();
            let _ = writeln!(out, "| {:.0} % | {} | {} |", t * 100.0, if i { "yes" } else { "no" }, cells.join(" | "));
        }
    }
    out
}
