//! Command-line front end: argument parsing, the data-source flags every command shares, and the
//! mapping from errors to exit codes (2 for bad input: files, flags, scenes; 1 for anything else).

mod compare;
mod distributed;
mod export;
mod info;
mod paper;
mod plot;
mod render;
mod sweep;
mod view;

use anyhow::{Context, Result};
use bonvol::io::LoadError;
use bonvol::piecewise::{PiecewiseError, PiecewiseLinear};
use bonvol::volume::synthetic::{Synthetic, SyntheticError};
use bonvol::volume::{Volume, VolumeError};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "bonvol",
    version,
    about = "Volume rendering with controlled error (Van Gelder, Kim & Wilhelms 1995)",
    after_help = "Exit codes: 0 done; 1 an unexpected failure (a bug); 2 bad input (a file, flag, scene or \
                  BONVOL_DEVICE); 3 the environment lacks something (a display, a Vulkan driver or device, device memory)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Describe a volume and its BON tree; with --tolerance, the regions a selection draws.
    Info(info::InfoArgs),
    /// Render a scene to PNG or EXR.
    Render(render::RenderArgs),
    /// Compare two framebuffers: RMS, max, PSNR (and a difference image).
    Compare(compare::CompareArgs),
    /// Speed against error: every method × tolerance × importance, as the paper's Tables 2–4.
    Sweep(sweep::SweepArgs),
    /// Open a window on a scene: every method one key away, live tolerance and importance.
    View(view::ViewArgs),
    /// Write a volume as raw samples and a descriptor toml (read in place when large).
    Export(export::ExportArgs),
    /// List the Vulkan devices (BONVOL_DEVICE=<index|name> picks one).
    Devices {
        #[arg(long)]
        json: bool,
    },
}

/// Where the volume comes from: a file or dataset, or a generated one.
#[derive(Args, Debug, Clone)]
pub struct SourceArgs {
    /// A volume file, a dataset folder, a descriptor toml, or a dataset folder name looked up in
    /// BONVOL_DATA and ../shared/data.
    #[arg(long, value_name = "PATH", conflicts_with = "synthetic")]
    pub data: Option<String>,
    /// The DICOM series to read where the data folder holds several (`info --data` lists them).
    #[arg(long, value_name = "UID", requires = "data")]
    pub series: Option<String>,
    /// A generated dataset NAME[:DIMS][:u8] (hipip-like, marschner-lobb, sphere, linear-ramp, trilinear,
    /// constant, slab, odd, step; u8: quantised to bytes); the default when no --data is given is
    /// hipip-like.
    #[arg(long, value_name = "NAME[:DIMS][:u8]")]
    pub synthetic: Option<String>,
    /// Time step of a 4-D volume.
    #[arg(long, default_value_t = 0)]
    pub time_step: usize,
}

impl SourceArgs {
    /// The DICOM series under `--data`, when it is a DICOM folder, file or DICOMDIR.
    pub fn dicom_series(&self) -> Result<Option<Vec<bonvol::io::SeriesSummary>>> {
        let Some(spec) = &self.data else { return Ok(None) };
        Ok(bonvol::io::dicom_series(&bonvol::io::resolve(spec)?).transpose()?)
    }

    /// Loads or generates the volume; returns it with a label for reports.
    pub fn load(&self) -> Result<(Volume, String)> {
        if let Some(spec) = &self.data {
            let path = bonvol::io::resolve(spec)?;
            let v = bonvol::io::load_series(&path, self.series.as_deref())?;
            return Ok((v, path.display().to_string()));
        }
        let s = Synthetic::parse(self.synthetic.as_deref().unwrap_or("hipip-like"))?;
        Ok((s.generate()?, s.to_string()))
    }
}

/// Reads an importance function file (`points = [[value, weight], ...]`).
pub fn load_importance(path: &Option<PathBuf>) -> Result<Option<PiecewiseLinear>> {
    path.as_ref().map(|p| PiecewiseLinear::from_toml_file(p).context("importance function")).transpose()
}

/// The exit-code policy (the README's table): 2 when the error is about what the user gave (files,
/// flags, scenes, a method that cannot draw the scene as asked, `BONVOL_DEVICE`), 3 when the
/// environment lacks something (no display, no Vulkan driver or device, host or device memory, a
/// lost device), 1 otherwise (a bug or an unexpected failure).
fn exit_code(err: &anyhow::Error) -> u8 {
    use bonvol::gpu::GpuError as G;
    use bonvol::viewer::ViewerError;
    // A GPU error, also where a transparent wrapper hides it from the error chain.
    fn gpu<'a>(e: &'a (dyn std::error::Error + 'static)) -> Option<&'a G> {
        e.downcast_ref::<G>()
            .or(match e.downcast_ref::<bonvol::render::RenderError>() {
                Some(bonvol::render::RenderError::Gpu(g)) => Some(g),
                _ => None,
            })
            .or(match e.downcast_ref::<ViewerError>() {
                Some(ViewerError::Gpu(g)) => Some(g),
                _ => None,
            })
    }
    let input = |e: &(dyn std::error::Error + 'static)| {
        e.is::<LoadError>()
            || e.is::<SyntheticError>()
            || e.is::<PiecewiseError>()
            || e.is::<VolumeError>()
            || e.is::<InputError>()
            || e.is::<bonvol::scene::SceneError>()
            || e.is::<bonvol::distributed::DistributedError>()
            || e.is::<bonvol::framebuffer::ImageError>()
            || e.is::<bonvol::transfer::TransferError>()
            || matches!(gpu(e), Some(G::NoSuchDevice(..) | G::Refused(_)))
    };
    // Host memory first: the volume too big for it is wrapped in the reader's or the scene's error.
    let host_memory = |e: &(dyn std::error::Error + 'static)| {
        matches!(e.downcast_ref::<VolumeError>(), Some(VolumeError::OutOfMemory { .. }))
    };
    let environment = |e: &(dyn std::error::Error + 'static)| {
        matches!(e.downcast_ref::<ViewerError>(), Some(ViewerError::Window(_)))
            || matches!(
                gpu(e),
                Some(
                    G::NoLoader(_)
                        | G::NoDevice
                        | G::NoValidationLayer
                        | G::Memory(_)
                        | G::Budget { .. }
                        | G::DeviceLost(_)
                        | G::Unsupported(_)
                )
            )
    };
    if err.chain().any(host_memory) {
        3
    } else if err.chain().any(input) {
        2
    } else if err.chain().any(environment) {
        3
    } else {
        1
    }
}

/// The error and its causes on one line, leaving out a cause whose text the message already holds.
fn one_line(err: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if !msg.contains(&text) {
            if !msg.is_empty() {
                msg.push_str(": ");
            }
            msg.push_str(&text);
        }
    }
    msg.replace('\n', " ")
}

/// A problem with flags or their combination.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct InputError(pub String);

fn devices(json: bool) -> Result<()> {
    let list = bonvol::gpu::Context::list()?;
    if json {
        println!("{}", serde_json::to_string(&list)?);
    } else if list.is_empty() {
        println!("no Vulkan devices: install mesa-vulkan-drivers (lavapipe) or a GPU driver");
    } else {
        for d in &list {
            println!(
                "{}: {} ({}, Vulkan {}, 3-D images up to {}){}",
                d.index,
                d.name,
                d.kind,
                d.api,
                d.max_image_dimension_3d,
                if d.has_compute { "" } else { ", no compute queue" }
            );
        }
    }
    Ok(())
}

/// Where large allocations may go when a volume outgrows memory: `BONVOL_SCRATCH` = a folder
/// (from the start), `off` (never), or unset (the temporary folder, once memory runs short).
fn scratch_from_env() -> Result<()> {
    use bonvol::scratch_heap;
    match std::env::var_os("BONVOL_SCRATCH") {
        None => scratch_heap::set_fallback(std::env::temp_dir()),
        Some(v) if v == "off" => {}
        Some(dir) => {
            let dir = std::path::PathBuf::from(dir);
            scratch_heap::enable(&dir).map_err(|e| {
                InputError(format!("BONVOL_SCRATCH = {}: cannot hold scratch files: {e}", dir.display()))
            })?;
        }
    }
    Ok(())
}

/// Draws a bar on stderr while a long step of preparing a frame — the octree build, the exact
/// selection's sweep — runs for more than a second (a gigavoxel's take a minute, more out of core),
/// and nothing when stderr is not a terminal.
fn show_progress() {
    use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
    let style = ProgressStyle::with_template("{msg} [{bar:30}] {percent:>3}% in {elapsed}").expect("a valid template");
    std::thread::spawn(move || {
        let mut shown: Option<(bonvol::progress::Step, std::time::Instant, Option<ProgressBar>)> = None;
        loop {
            std::thread::sleep(std::time::Duration::from_millis(100));
            let now = bonvol::progress::current();
            if shown.as_ref().map(|s| s.0) != now.map(|n| n.0) {
                if let Some((_, _, Some(bar))) = shown.take() {
                    bar.finish_and_clear();
                }
            }
            let Some((step, done, total)) = now else { continue };
            let (_, since, bar) = shown.get_or_insert_with(|| (step, std::time::Instant::now(), None));
            if since.elapsed() < std::time::Duration::from_secs(1) {
                continue;
            }
            let bar = bar.get_or_insert_with(|| {
                let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
                bar.with_style(style.clone()).with_message(step.label())
            });
            bar.set_length(total);
            bar.set_position(done);
        }
    });
}

pub fn run() -> ExitCode {
    let cli = Cli::parse();
    show_progress();
    let result = scratch_from_env().and_then(|()| match cli.command {
        Command::Info(a) => info::run(&a),
        Command::Render(a) => render::run(&a),
        Command::Compare(a) => compare::run(&a),
        Command::Sweep(a) => sweep::run(&a),
        Command::View(a) => view::run(&a),
        Command::Export(a) => export::run(&a),
        Command::Devices { json } => devices(json),
    });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bonvol: error: {}", one_line(&e));
            ExitCode::from(exit_code(&e))
        }
    }
}
