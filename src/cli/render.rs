//! `bonvol render`: a scene (preset, file, or the default) with command-line overrides, rendered by
//! one method, saved as PNG or EXR.

use super::InputError;
use anyhow::Result;
use bonvol::camera::Projection;
use bonvol::optics::Integrator;
use bonvol::render::{Frame, Renderers};
use bonvol::scene::{ImportanceSpec, Scene, TransferSpec};
use clap::{Args, ValueEnum};
use serde_json::json;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// Hierarchical CPU ray caster over the selection (the reference).
    Cpu,
    /// CPU ray caster over every cell of the regular grid, no tree.
    CpuGrid,
    /// Vulkan compute ray caster over the same selection.
    Gpu,
    /// Vulkan coherent projection of the same selection (colour at template vertices, paper §6).
    Projection,
    /// Coherent projection with a pre-integrated table looked up per fragment.
    ProjectionPreint,
    /// Vulkan 3-D texture slicing (no error control, no shading).
    Slicing,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Cpu => "cpu",
            Method::CpuGrid => "cpu-grid",
            Method::Gpu => "gpu",
            Method::Projection => "projection",
            Method::ProjectionPreint => "projection-preint",
            Method::Slicing => "slicing",
        }
    }
}

/// Which scene and data a rendering command starts from (shared by render and sweep).
#[derive(Args, Debug, Clone, Default)]
pub struct SceneSource {
    /// A scene file, or a preset: default, hipip, neghip, cthead, cthead-bone.
    pub scene: Option<String>,
    /// A dataset (file, folder, descriptor, or folder name on the data path); without a scene it gets
    /// the default transfer function derived from its histogram.
    #[arg(long, value_name = "PATH", conflicts_with = "synthetic")]
    pub data: Option<String>,
    /// The DICOM series to read where the data folder holds several (`info --data` lists them)
    /// [scene key data.series].
    #[arg(long, value_name = "UID")]
    pub series: Option<String>,
    /// A generated dataset NAME[:DIMS][:u8].
    #[arg(long, value_name = "NAME[:DIMS][:u8]")]
    pub synthetic: Option<String>,
}

/// Scene overrides shared by the commands that render.
#[derive(Args, Debug, Clone, Default)]
pub struct SceneArgs {
    #[command(flatten)]
    pub source: SceneSource,
    /// Time step of a 4-D volume (0-based; `info` shows how many there are).
    #[arg(long, value_name = "T")]
    pub time_step: Option<usize>,
    /// The paper's selection rule: a tolerance as a fraction of σ (implies --error-model paper).
    #[arg(long, allow_negative_numbers = true, conflicts_with = "max_error")]
    pub tolerance: Option<f32>,
    /// The optical error model's target: the largest predicted image RMS, channels in [0, 1]
    /// (implies --error-model optical).
    #[arg(long, value_name = "E", allow_negative_numbers = true)]
    pub max_error: Option<f32>,
    /// How regions are judged: optical (data error as the transfer function shows it, against
    /// --max-error; the default) or paper (RMS data error against --tolerance · σ · √f).
    #[arg(long, value_enum)]
    pub error_model: Option<ErrorModelArg>,
    /// Importance function file (TOML points = [[value, weight], ...]), or `off`.
    #[arg(long, value_name = "FILE|off")]
    pub importance: Option<String>,
    /// Transfer function file (TOML points = [[value, r, g, b, opacity], ...], normalized = bool).
    #[arg(long, value_name = "FILE")]
    pub tf: Option<PathBuf>,
    /// Segment integrator [default: fast; the reference is accurate].
    #[arg(long, value_enum)]
    pub integrator: Option<IntegratorArg>,
    /// Image size WxH.
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// Orthographic or perspective camera [scene key camera.projection].
    #[arg(long, value_enum)]
    pub projection: Option<ProjectionArg>,
    /// Camera orbit about the world's +z axis, degrees (counter-clockwise from above); at 0 the
    /// camera sits on −y looking toward +y.
    #[arg(long, allow_negative_numbers = true)]
    pub azimuth: Option<f32>,
    /// Camera lift toward +z, degrees (90 looks straight down the z axis).
    #[arg(long, allow_negative_numbers = true)]
    pub elevation: Option<f32>,
    /// Magnification: 1 frames the volume's bounding sphere, 2 shows half the width.
    #[arg(long)]
    pub zoom: Option<f32>,
    /// Clip box in sample indices X0,Y0,Z0,X1,Y1,Z1.
    #[arg(long, value_name = "X0,Y0,Z0,X1,Y1,Z1", allow_negative_numbers = true)]
    pub clip: Option<String>,
    /// Blinn–Phong shading on or off [scene section [shading]].
    #[arg(long, value_enum)]
    pub shading: Option<OnOff>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TextureArg {
    R8,
    R12,
    R16,
    R32f,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ClassifyArg {
    Pre,
    Post,
    Preint,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ErrorModelArg {
    Optical,
    Paper,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum IntegratorArg {
    /// The default: `accurate`'s pieces looked up in the transfer function's running integrals
    /// (within ~1e−4 of `accurate`; shaded segments by `accurate`'s bisection at a looser tolerance, within ~3e−4).
    Fast,
    /// The reference: each piece bisected until it converges.
    Accurate,
    /// The paper's: colour and opacity of entry and exit averaged (2e−3 to 2e−2 off).
    Paper,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ProjectionArg {
    Ortho,
    Persp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    On,
    Off,
}

impl SceneArgs {
    /// The scene with every override applied.
    pub fn scene(&self) -> Result<Scene> {
        let src = &self.source;
        let mut s = match (&src.scene, src.data.is_some() || src.synthetic.is_some()) {
            (Some(spec), _) => Scene::load(spec)?,
            (None, true) => Scene::default(),
            (None, false) => Scene::load("default")?,
        };
        if let Some(d) = &src.data {
            s.data.dataset = Some(d.clone());
            s.data.synthetic = None;
            s.data.series = None;
        }
        if let Some(uid) = &src.series {
            s.data.series = Some(uid.clone());
        }
        if let Some(d) = &src.synthetic {
            s.data.synthetic = Some(d.clone());
            s.data.dataset = None;
        }
        if let Some(t) = self.time_step {
            s.data.time_step = t;
        }
        match (self.error_model, self.tolerance, self.max_error) {
            (Some(ErrorModelArg::Optical), Some(_), _) => {
                return Err(
                    InputError("--tolerance is the paper rule's: the optical model takes --max-error".into()).into()
                )
            }
            (Some(ErrorModelArg::Paper), _, Some(_)) => {
                return Err(
                    InputError("--max-error is the optical model's: the paper rule takes --tolerance".into()).into()
                )
            }
            (_, Some(t), _) => s.selection.use_paper_rule(t),
            (_, _, Some(e)) => s.selection.use_optical_target(e),
            (Some(ErrorModelArg::Paper), None, None) => s.selection.use_paper_rule(s.selection.tolerance),
            (Some(ErrorModelArg::Optical), None, None) => s.selection.use_optical_target(s.selection.max_error),
            (None, None, None) => {}
        }
        match self.importance.as_deref() {
            None => {}
            Some("off") => s.selection.use_importance = false,
            Some(file) => {
                let text =
                    std::fs::read_to_string(file).map_err(|e| InputError(format!("importance file {file}: {e}")))?;
                let spec: ImportanceSpec =
                    toml::from_str(&text).map_err(|e| InputError(format!("{file}: {}", e.message())))?;
                s.importance = Some(spec);
                s.selection.use_importance = true;
            }
        }
        if let Some(file) = &self.tf {
            let text = std::fs::read_to_string(file).map_err(|e| InputError(format!("{}: {e}", file.display())))?;
            let spec: TransferSpec =
                toml::from_str(&text).map_err(|e| InputError(format!("{}: {}", file.display(), e.message())))?;
            bonvol::transfer::TransferFunction::new(&spec.points)
                .map_err(|e| InputError(format!("{}: {e}", file.display())))?;
            s.transfer = Some(spec);
        }
        if let Some(i) = self.integrator {
            s.render.integrator = match i {
                IntegratorArg::Accurate => Integrator::Accurate,
                IntegratorArg::Fast => Integrator::Fast,
                IntegratorArg::Paper => Integrator::Paper,
            };
        }
        if let Some(size) = &self.size {
            let (w, h) = size
                .split_once(['x', 'X'])
                .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                .ok_or_else(|| InputError(format!("--size '{size}': expected WxH, e.g. 256x256")))?;
            s.image.width = w;
            s.image.height = h;
        }
        if let Some(p) = self.projection {
            s.camera.projection = match p {
                ProjectionArg::Ortho => Projection::Ortho,
                ProjectionArg::Persp => Projection::Persp,
            };
        }
        s.camera.azimuth = self.azimuth.unwrap_or(s.camera.azimuth);
        s.camera.elevation = self.elevation.unwrap_or(s.camera.elevation);
        s.camera.zoom = self.zoom.unwrap_or(s.camera.zoom);
        if let Some(c) = &self.clip {
            let v: Vec<f32> = c.split(',').map(|x| x.trim().parse().ok()).collect::<Option<_>>().unwrap_or_default();
            let arr: [f32; 6] = v
                .try_into()
                .map_err(|_| InputError(format!("--clip '{c}': expected six numbers X0,Y0,Z0,X1,Y1,Z1")))?;
            s.selection.clip = Some(arr);
        }
        if let Some(sh) = self.shading {
            s.shading.enabled = sh == OnOff::On;
        }
        Ok(s)
    }
}

/// Most slices `--slices` takes: far past where more slices change the image (the default is one
/// every half voxel along the view), and short of a frame that runs for minutes.
const MAX_SLICES: u32 = 16384;

#[derive(Args, Debug)]
pub struct RenderArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[arg(long, value_enum, default_value = "cpu")]
    pub method: Method,
    /// CPU threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Slicing: texture format.
    #[arg(long, value_enum, default_value = "r12")]
    pub texture: TextureArg,
    /// Slicing: classification — pre-classified RGBA, post-classification LUT, or pre-integrated table.
    #[arg(long, value_enum, default_value = "post")]
    pub classify: ClassifyArg,
    /// Slicing: number of slices across the volume's depth, 1..=16384 (default: one every half voxel along the view, whatever its direction).
    #[arg(long)]
    pub slices: Option<u32>,
    /// Slicing: largest texture per brick, MiB (bricks the volume above it).
    #[arg(long, value_name = "MiB")]
    pub texture_budget: Option<f64>,
    /// GPU methods: most device memory to allocate, MiB (for testing how a full device is reported).
    #[arg(long, value_name = "MiB")]
    pub gpu_budget: Option<f64>,
    /// Output image (.png 8-bit, .exr float).
    #[arg(long, default_value = "bonvol.png")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Render distributed over MPI: start under `mpirun -np N`; each process renders its part of
    /// the volume with --method and rank 0 writes the composited image (needs the `mpi` build).
    #[arg(long)]
    pub distributed: bool,
}

impl RenderArgs {
    /// The method with its slicing options.
    pub fn method(&self) -> Result<bonvol::render::Method> {
        use bonvol::gpu::slicing::{Classify, SliceOptions, TextureFormat};
        use bonvol::render::Method as M;
        Ok(match self.method {
            Method::Cpu => M::Cpu,
            Method::CpuGrid => M::CpuGrid,
            Method::Gpu => M::Gpu,
            Method::Projection => M::Projection { preint: false },
            Method::ProjectionPreint => M::Projection { preint: true },
            Method::Slicing => {
                if self.slices == Some(0) || self.texture_budget.is_some_and(|b| b.is_nan() || b <= 0.0) {
                    return Err(InputError("--slices and --texture-budget must be positive".into()).into());
                }
                if let Some(n) = self.slices.filter(|&n| n > MAX_SLICES) {
                    return Err(InputError(format!("--slices {n}: at most {MAX_SLICES}")).into());
                }
                M::Slicing(SliceOptions {
                    texture: match self.texture {
                        TextureArg::R8 => TextureFormat::R8,
                        TextureArg::R12 => TextureFormat::R12,
                        TextureArg::R16 => TextureFormat::R16,
                        TextureArg::R32f => TextureFormat::R32F,
                    },
                    classify: match self.classify {
                        ClassifyArg::Pre => Classify::Pre,
                        ClassifyArg::Post => Classify::Post,
                        ClassifyArg::Preint => Classify::Preint,
                    },
                    slices: self.slices,
                    budget_mib: self.texture_budget,
                })
            }
        })
    }
}

pub(super) fn gpu_options(a: &RenderArgs) -> Result<bonvol::gpu::ContextOptions> {
    if a.gpu_budget.is_some_and(|b| b.is_nan() || b <= 0.0) {
        return Err(InputError("--gpu-budget must be positive".into()).into());
    }
    Ok(bonvol::gpu::ContextOptions { budget_mib: a.gpu_budget, ..bonvol::gpu::ContextOptions::from_env() })
}

/// The most CPU threads `--threads` accepts: more only costs thread starts.
const MAX_THREADS: usize = 256;

pub fn run(a: &RenderArgs) -> Result<()> {
    if a.threads.is_some_and(|n| n == 0 || n > MAX_THREADS) {
        return Err(InputError(format!("--threads must be in 1..={MAX_THREADS}")).into());
    }
    let ext = a.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !matches!(ext.as_deref(), Some("png" | "exr")) {
        return Err(InputError(format!("--out {}: use a .png or .exr file", a.out.display())).into());
    }
    if a.distributed {
        return super::distributed::run(a);
    }
    let scene = a.scene.scene()?;
    let prepared = scene.prepare()?;
    let method = a.method()?;
    let mut renderers = Renderers::new(gpu_options(a)?, a.threads);
    let frame = renderers.render(&prepared, &method);
    for m in renderers.validation_messages() {
        eprintln!("bonvol: validation: {m}");
    }
    let Frame { image: fb, seconds, setup_seconds: setup, counts } = frame?;
    fb.save(&a.out)?;
    let sel = prepared.selection.counts();
    let out = json!({
        "method": a.method.name(),
        "integrator": prepared.optics.integrator.name(),
        "width": fb.width,
        "height": fb.height,
        "error_model": prepared.scene.selection.error_model.name(),
        "max_error": prepared.scene.selection.max_error,
        "tolerance": prepared.selection.params().tolerance,
        "predicted_rms": prepared.selection.predicted_rms(),
        "importance": prepared.selection.params().use_importance,
        "regions": sel.regions,
        "drawn_cells": sel.drawn_cells,
        "coarse_cells": sel.coarse_cells,
        "segments": counts.segments,
        "cells_visited": counts.cells,
        "regions_visited": counts.regions,
        "rays": counts.rays,
        "seconds": seconds,
        "setup_seconds": setup,
        "tree_seconds": prepared.tree_seconds,
        "samples_mapped": prepared.volume.is_mapped(),
        "scratch_peak_bytes": bonvol::scratch_heap::mapped_bytes().1,
        "peak_rss_bytes": bonvol::memory::peak_rss(),
        "out": a.out.display().to_string(),
        "data": prepared.label,
    });
    if a.json {
        println!("{out}");
    } else {
        eprintln!(
            "{}: {}x{} {} ({} integrator, {}, predicted RMS {:.5}, importance {}) in {:.3} s (+{:.3} s tree), {} regions, {} segments -> {}",
            prepared.label,
            fb.width,
            fb.height,
            a.method.name(),
            prepared.optics.integrator.name(),
            prepared.scene.selection.label(),
            prepared.selection.predicted_rms().unwrap_or(0.0),
            if prepared.selection.params().use_importance { "on" } else { "off" },
            seconds,
            prepared.tree_seconds,
            sel.regions,
            counts.segments,
            a.out.display()
        );
    }
    Ok(())
}
