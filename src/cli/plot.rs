//! The sweep's `speed_vs_error.png`: one curve per method, x = RMS error against the reference (log),
//! y = seconds per frame (log), a line per error model, each point labelled with its setting (`E 0.003`
//! for the optical target, a percentage for the paper rule). Text needs a TrueType font:
//! `BONVOL_FONT`, else DejaVu Sans where Debian's fonts-dejavu-core puts it (`./run` installs it).

use super::sweep::Row;
use anyhow::{anyhow, Context as _, Result};
use plotters::prelude::*;
use std::path::Path;

const FONT_PATHS: [&str; 2] =
    ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf"];

/// RMS values of exactly 0 (the reference itself) are drawn at this floor of the log axis.
pub const RMS_FLOOR: f64 = 1e-6;

fn register_font() -> Result<()> {
    let path = std::env::var("BONVOL_FONT")
        .ok()
        .or_else(|| FONT_PATHS.iter().find(|p| Path::new(p).is_file()).map(|p| p.to_string()));
    let path = path.ok_or_else(|| {
        anyhow!("no font for the plot's labels: install fonts-dejavu-core or set BONVOL_FONT to a .ttf file")
    })?;
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read font {path}"))?;
    // plotters keeps the font for the life of the process.
    let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
        .map_err(|_| anyhow!("{path} is not a TrueType font"))
}

/// Writes the plot of `rows` (one curve per method, in `methods` order) to `path`.
pub fn speed_vs_error(rows: &[Row], methods: &[String], title: &str, path: &Path) -> Result<()> {
    register_font()?;
    let x = |r: &Row| r.rms.max(RMS_FLOOR);
    let y = |r: &Row| r.seconds.max(1e-4);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for r in rows {
        x0 = x0.min(x(r));
        x1 = x1.max(x(r));
        y0 = y0.min(y(r));
        y1 = y1.max(y(r));
    }
    if rows.is_empty() {
        (x0, x1, y0, y1) = (RMS_FLOOR, 1.0, 1e-3, 1.0);
    }
    let (w, h) = (960u32, 640u32);
    let mut pixels = vec![0u8; (w * h * 3) as usize];
    let mut draw = || -> Result<(), Box<dyn std::error::Error>> {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d((x0 / 2.0..x1 * 2.0).log_scale(), (y0 / 1.5..y1 * 1.5).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(format!("RMS error against the zero-error cpu image (0 drawn at {RMS_FLOOR:.0e})"))
            .y_desc("seconds per frame (median)")
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.2}"))
            .draw()?;
        for (k, m) in methods.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            let mut pts: Vec<&Row> = rows.iter().filter(|r| &r.method == m).collect();
            let key = |r: &Row| (r.importance, r.error_model.clone(), r.max_error + r.tolerance);
            pts.sort_by(|a, b| key(a).partial_cmp(&key(b)).expect("finite settings"));
            let mut legend = [true, true];
            for imp in [false, true] {
                for (k, model) in ["optical", "paper"].into_iter().enumerate() {
                    let line: Vec<(f64, f64)> = pts
                        .iter()
                        .filter(|r| r.importance == imp && r.error_model == model)
                        .map(|r| (x(r), y(r)))
                        .collect();
                    if line.is_empty() {
                        continue;
                    }
                    // The paper's rule in a paler line than the optical model's.
                    let shade = if model == "paper" { colour.mix(0.4) } else { colour };
                    let style = if imp { shade.stroke_width(1) } else { shade.stroke_width(2) };
                    let series = chart.draw_series(LineSeries::new(line, style))?;
                    if legend[k] {
                        let name = if model == "paper" { format!("{m} (paper rule)") } else { m.clone() };
                        series.label(name).legend(move |(a, b)| PathElement::new([(a, b), (a + 20, b)], shade));
                        legend[k] = false;
                    }
                }
            }
            chart.draw_series(pts.iter().map(|r| {
                let label = format!("{}{}", r.setting().label(), if r.importance { "+i" } else { "" });
                EmptyElement::at((x(r), y(r)))
                    + Circle::new((0, 0), 4, colour.filled())
                    + Text::new(label, (6, -12), ("sans-serif", 13))
            }))?;
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
        root.present()?;
        Ok(())
    };
    draw().map_err(|e| anyhow!("cannot draw {}: {e}", path.display()))?;
    let img = image::RgbImage::from_raw(w, h, pixels).expect("buffer sized for the image");
    img.save(path).with_context(|| format!("cannot write {}", path.display()))
}
