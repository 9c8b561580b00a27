//! The one renderer seam: every method takes the same [`Prepared`] scene and returns a
//! [`Framebuffer`] with its timing, so `render`, `sweep` and the tests compare methods without
//! extraneous differences. [`Renderers`] opens the GPU only when a GPU method is first asked for and
//! keeps its context and pipelines for later frames (the first frame's setup is reported apart).

use crate::cpu::{self, Counts, CpuMethod};
use crate::framebuffer::Framebuffer;
use crate::gpu::projection::Projector;
use crate::gpu::raycast::GpuRaycaster;
use crate::gpu::slicing::{SliceOptions, Slicer};
use crate::gpu::{Context, ContextOptions, GpuError};
use crate::scene::Prepared;
use thiserror::Error;

/// A rendering method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// The hierarchical CPU ray caster (the reference).
    Cpu,
    /// The CPU ray caster over every cell.
    CpuGrid,
    /// The Vulkan compute ray caster.
    Gpu,
    /// Vulkan coherent projection: colour integrated at template vertices (`preint: false`, the
    /// paper's method) or looked up per fragment in a pre-integrated table (`projection-preint`).
    Projection { preint: bool },
    /// Vulkan 3-D texture slicing.
    Slicing(SliceOptions),
}

impl Method {
    pub fn name(&self) -> &'static str {
        match self {
            Method::Cpu => "cpu",
            Method::CpuGrid => "cpu-grid",
            Method::Gpu => "gpu",
            Method::Projection { preint: false } => "projection",
            Method::Projection { preint: true } => "projection-preint",
            Method::Slicing(_) => "slicing",
        }
    }

    /// Every method, in the order the viewer's number keys and reports list them.
    pub const NAMES: [&'static str; 6] = ["cpu", "cpu-grid", "gpu", "projection", "projection-preint", "slicing"];

    /// Parses one of [`Method::NAMES`] (slicing with default options).
    pub fn parse(name: &str) -> Option<Method> {
        Some(match name {
            "cpu" => Method::Cpu,
            "cpu-grid" => Method::CpuGrid,
            "gpu" => Method::Gpu,
            "projection" => Method::Projection { preint: false },
            "projection-preint" => Method::Projection { preint: true },
            "slicing" => Method::Slicing(SliceOptions::default()),
            _ => return None,
        })
    }

    /// Whether the method draws the selection (and so has error control).
    pub fn uses_selection(&self) -> bool {
        matches!(self, Method::Cpu | Method::Gpu | Method::Projection { .. })
    }
}

/// One rendered frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub image: Framebuffer,
    /// Seconds for the frame: everything that recurs per frame (for projection, walking the
    /// selection in view order, its templates and their upload too).
    pub seconds: f64,
    /// Seconds of one-off work this frame needed first and later frames reuse (the GPU context, the
    /// methods' pipelines, slicing's textures, the tables, the CPU thread pool).
    pub setup_seconds: f64,
    /// CPU work counters (zero for the GPU methods).
    pub counts: Counts,
}

#[derive(Debug, Error)]
pub enum RenderError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("cannot start the CPU thread pool: {0}")]
    Threads(#[from] rayon::ThreadPoolBuildError),
}

/// Renders with any method, holding the GPU state between frames.
pub struct Renderers {
    gpu_options: ContextOptions,
    threads: Option<usize>,
    /// The CPU methods' pool when `threads` asks for one, made by the first CPU frame.
    pool: Option<rayon::ThreadPool>,
    // Field order is drop order: the methods' device state before the context that made it.
    caster: Option<GpuRaycaster>,
    projector: Option<Projector>,
    slicer: Option<Slicer>,
    context: Option<Context>,
}

impl Renderers {
    pub fn new(gpu_options: ContextOptions, threads: Option<usize>) -> Renderers {
        Renderers { gpu_options, threads, pool: None, caster: None, projector: None, slicer: None, context: None }
    }

    /// The GPU context, and the seconds spent opening it now (0 when it was open).
    fn context(&mut self) -> Result<(&Context, f64), GpuError> {
        let mut opened = 0.0;
        if self.context.is_none() {
            let start = std::time::Instant::now();
            self.context = Some(Context::new(&self.gpu_options)?);
            opened = start.elapsed().as_secs_f64();
        }
        Ok((self.context.as_ref().expect("just opened"), opened))
    }

    /// The validation message counter of the open GPU context; it stays readable after the
    /// renderers are dropped, when leaks are reported.
    pub fn messages(&self) -> Option<std::sync::Arc<crate::gpu::driver::Messages>> {
        self.context.as_ref().map(|c| c.messages())
    }

    /// The validation messages seen so far, when a GPU context is open.
    pub fn validation_messages(&self) -> Vec<String> {
        self.context.as_ref().map(|c| c.messages().texts()).unwrap_or_default()
    }

    pub fn render(&mut self, p: &Prepared, method: &Method) -> Result<Frame, RenderError> {
        let gpu_counts = |fb: &Framebuffer| Counts { rays: fb.width as u64 * fb.height as u64, ..Default::default() };
        match method {
            Method::Cpu | Method::CpuGrid => {
                let m = if *method == Method::Cpu { CpuMethod::Tree } else { CpuMethod::Grid };
                let mut setup_seconds = 0.0;
                if let (Some(n), None) = (self.threads, &self.pool) {
                    let start = std::time::Instant::now();
                    self.pool = Some(rayon::ThreadPoolBuilder::new().num_threads(n.max(1)).build()?);
                    setup_seconds = start.elapsed().as_secs_f64();
                }
                let (image, counts, seconds) = cpu::render(p, m, self.pool.as_ref());
                Ok(Frame { image, seconds, setup_seconds, counts })
            }
            Method::Gpu => {
                let mut setup_seconds = 0.0;
                if self.caster.is_none() {
                    let (ctx, opened) = self.context()?;
                    setup_seconds = opened;
                    self.caster = Some(GpuRaycaster::new(ctx));
                }
                let caster = self.caster.as_ref().expect("just made");
                let (image, seconds) = caster.render(p)?;
                setup_seconds += caster.take_setup_seconds();
                Ok(Frame { counts: gpu_counts(&image), image, seconds, setup_seconds })
            }
            Method::Projection { preint } => {
                let mut opened = 0.0;
                if self.projector.is_none() {
                    let (ctx, seconds) = self.context()?;
                    opened = seconds;
                    self.projector = Some(Projector::new(ctx)?);
                }
                let (image, t) = self.projector.as_mut().expect("just made").render(p, *preint)?;
                Ok(Frame {
                    counts: Counts { segments: t.regions, ..gpu_counts(&image) },
                    image,
                    seconds: t.regions_seconds + t.template_seconds + t.draw_seconds,
                    setup_seconds: opened + t.setup_seconds,
                })
            }
            Method::Slicing(opts) => {
                let mut opened = 0.0;
                if self.slicer.is_none() {
                    let (ctx, seconds) = self.context()?;
                    opened = seconds;
                    self.slicer = Some(Slicer::new(ctx)?);
                }
                let (image, t) = self.slicer.as_mut().expect("just made").render(p, opts)?;
                Ok(Frame {
                    counts: gpu_counts(&image),
                    image,
                    seconds: t.draw_seconds,
                    setup_seconds: opened + t.setup_seconds,
                })
            }
        }
    }
}
