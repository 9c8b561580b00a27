//! `--method gpu`: the compute ray caster (`shaders/raycast.comp`).
//!
//! Uploads, once per selection and transfer function and into device-local memory, what the
//! selection draws: a record per coarse region (its model's corners — a constant region's all its
//! mean — and its box), the block of samples the drawn cells need (plus a one-sample border for
//! central differences) as a 3-D image, and the selection flattened for a GPU to step through, as
//! two more 3-D images: per cell, the region that draws it (0 where nothing does, 1 for an exact
//! cell, 2 + record for a coarse region), and per brick of [`BRICK`]³ cells whether any cell in it
//! is drawn. A ray walks cells front to back (a 3-D DDA, its plane crossings computed from integer
//! planes as the CPU's are), crosses undrawn bricks in one step, integrates each exact cell, and
//! integrates a coarse region once, from the cell where it enters it to the cell where it leaves —
//! the CPU traversal's segments, with no stack: nothing can overflow. The image is an RGBA32F
//! storage image read back into a [`Framebuffer`].
//!
//! The shader is written for a CPU rasteriser as much as for a GPU: lavapipe runs every branch of
//! a loop's body on every turn for all its lanes, so both kinds of segment build one patch from
//! selected inputs, and the transfer function sits in uniform blocks, which it loads at per-lane
//! indices with one gather where a storage buffer costs a loop over the lanes.

use super::driver::{
    as_bytes, Binding, Buffer, Commands, ComputePipeline, Context, DescriptorSet, Device, Image, Readback, Sampler,
};
use super::optics_data::modes::PATTERN;
use super::optics_data::{Params, TfBuffers};
use super::GpuError;
use crate::framebuffer::Framebuffer;
use crate::scene::Prepared;
use crate::selection::{cell_skipped, Decision};
use crate::transfer::TransferFunction;
use ash::vk;
use std::cell::{Cell, RefCell};
use std::sync::Arc;
use std::time::Instant;

/// Cells per brick edge: `BRICK` of `shaders/raycast.comp` (pinned by the shader-constants test).
pub const BRICK: u32 = 8;

/// Region ids of the flattened selection: undrawn, an exact cell; a coarse region is
/// `FIRST_REGION` + its packed node index.
pub const UNDRAWN: u32 = 0;
pub const EXACT_CELL: u32 = 1;
pub const FIRST_REGION: u32 = 2;

const BINDINGS: [vk::DescriptorType; 9] = [
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // coarse regions
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // samples
    vk::DescriptorType::UNIFORM_BUFFER,         // params
    vk::DescriptorType::UNIFORM_BUFFER,         // tf x
    vk::DescriptorType::UNIFORM_BUFFER,         // tf rgba
    vk::DescriptorType::UNIFORM_BUFFER,         // splits
    vk::DescriptorType::STORAGE_IMAGE,          // output
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // region per cell
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // drawn bricks
];

/// The compute ray caster: its pipelines, made once per context and combination of modes, and what
/// the last frame uploaded. A frame whose scene (selection, transfer function), size and modes are
/// those of the frame before reuses every buffer, image and the descriptor set, and writes only its
/// parameter block.
pub struct GpuRaycaster {
    // Field order is drop order: the set that refers to the buffers and a pipeline's layout first.
    /// The descriptor set, for the pipeline of the modes it was made for.
    set: RefCell<Option<(u32, DescriptorSet)>>,
    scene: RefCell<Option<SceneBuffers>>,
    reused: Cell<bool>,
    target: RefCell<Option<Target>>,
    /// One pipeline per combination of mode bits (`Params::counts[3]`) drawn so far, each with the
    /// bits compiled in as a specialization constant (`shaders/include/params.glsl`): on a CPU
    /// rasteriser the integrator and shading branches otherwise all run (2× the neghip frame on
    /// lavapipe).
    pipelines: RefCell<Vec<(u32, ComputePipeline)>>,
    /// The frame's command buffer, recorded again each frame.
    commands: RefCell<Option<Commands>>,
    device: Arc<Device>,
    /// Seconds spent creating pipelines, not yet reported ([`GpuRaycaster::take_setup_seconds`]).
    setup: Cell<f64>,
}

/// What identifies an upload: the selection (a new one for any change of data, tree or cut) and
/// the transfer function with the integrator's split points.
struct SceneKey {
    selection: u64,
    tf: TransferFunction,
    splits: Vec<f32>,
}

impl SceneKey {
    fn of(p: &Prepared) -> SceneKey {
        SceneKey { selection: p.selection.id(), tf: p.optics.tf.clone(), splits: p.optics.splits().to_vec() }
    }

    /// Whether `p` draws what this key uploaded (compared in place: a reused frame allocates nothing).
    fn matches(&self, p: &Prepared) -> bool {
        self.selection == p.selection.id() && self.tf == p.optics.tf && self.splits == p.optics.splits()
    }
}

/// The scene's device buffers.
struct SceneBuffers {
    key: SceneKey,
    /// The coarse regions' records.
    coarse: Image,
    /// Samples, region per cell, drawn flag per brick: 3-D images the shader fetches texels of.
    samples: Image,
    grid: [Image; 2],
    /// Nearest filtering; the shader only fetches texels by integer coordinates.
    sampler: Sampler,
    tf: TfBuffers,
    /// Coarse regions per row of their image.
    regions_per_row: u32,
    /// The uploaded sample block.
    sample_lo: [u32; 3],
    sample_dims: [u32; 3],
}

/// The frame's image, readback and parameter block, for one image size.
struct Target {
    size: (u32, u32),
    image: Image,
    readback: Readback,
    params: Buffer,
}

/// The most coarse regions a row of their image holds (the shader reads the count in `counts.z`).
const MAX_REGIONS_PER_ROW: usize = 1024;

/// A coarse region as the shader fetches it: three RGBA32UI texels, the bits of its model's eight
/// corners (a constant region's all its mean: the same cubic along any ray, with no branch for the
/// shader to take), then its box in cells as six 16-bit numbers (lo x, y, z, hi x, y, z: the tree's
/// boxes are `u16` already).
#[derive(Clone, Copy, Default)]
#[repr(C)]
struct RegionRecord([u32; 12]);

impl RegionRecord {
    fn new(corners: [f32; 8], lo: [u32; 3], hi: [u32; 3]) -> RegionRecord {
        let mut r = [0u32; 12];
        for (slot, c) in r.iter_mut().zip(corners) {
            *slot = c.to_bits();
        }
        let b = [lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]];
        for k in 0..3 {
            r[8 + k] = b[2 * k] | (b[2 * k + 1] << 16);
        }
        RegionRecord(r)
    }
}

/// The selection, packed for upload.
struct Packed {
    /// Indexed by region id − `FIRST_REGION`; never empty (the shader fetches one for every
    /// segment); a whole number of rows of `regions_per_row`.
    coarse: Vec<RegionRecord>,
    regions_per_row: u32,
    samples: Vec<f32>,
    sample_lo: [u32; 3],
    sample_dims: [u32; 3],
    /// Region id per cell (x fastest) and drawn flag per brick.
    regions: Vec<u32>,
    bricks: Vec<u8>,
}

impl GpuRaycaster {
    pub fn new(ctx: &Context) -> GpuRaycaster {
        GpuRaycaster {
            set: RefCell::new(None),
            scene: RefCell::new(None),
            reused: Cell::new(false),
            target: RefCell::new(None),
            pipelines: RefCell::new(Vec::new()),
            commands: RefCell::new(None),
            device: ctx.device.clone(),
            setup: Cell::new(0.0),
        }
    }

    /// Seconds spent creating pipelines since the last call (the first frame of each combination of
    /// modes pays one; frame times leave it out).
    pub fn take_setup_seconds(&self) -> f64 {
        self.setup.replace(0.0)
    }

    /// The index of the pipeline for `modes` in `self.pipelines`, made if there is none.
    fn pipeline_for(&self, modes: u32) -> Result<usize, GpuError> {
        let mut pipelines = self.pipelines.borrow_mut();
        if let Some(i) = pipelines.iter().position(|(m, _)| *m == modes) {
            return Ok(i);
        }
        let start = Instant::now();
        let pipeline =
            ComputePipeline::new(&self.device, super::shaders::RAYCAST_COMP, &BINDINGS, &[modes], "raycast.comp")?;
        pipelines.push((modes, pipeline));
        self.setup.set(self.setup.get() + start.elapsed().as_secs_f64());
        Ok(pipelines.len() - 1)
    }

    /// Renders the scene; returns the image and the seconds from upload (when the scene changed) to
    /// readback.
    pub fn render(&self, p: &Prepared) -> Result<(Framebuffer, f64), GpuError> {
        self.run(p, 0)
    }

    /// Writes each pixel's own coordinates `(i, j, 0, 1)`: proves alignment and orientation.
    pub fn test_pattern(&self, p: &Prepared) -> Result<Framebuffer, GpuError> {
        Ok(self.run(p, PATTERN)?.0)
    }

    /// Whether the last frame reused the scene's buffers (tests: a camera-only frame uploads none).
    pub fn reused_scene(&self) -> bool {
        self.reused.get()
    }

    fn run(&self, p: &Prepared, extra_flags: u32) -> Result<(Framebuffer, f64), GpuError> {
        let start = Instant::now();
        let dev = &self.device;
        let (w, h) = (p.camera.width, p.camera.height);
        let max2d = dev.limits.max_image_dimension2_d;
        if w > max2d || h > max2d {
            return Err(GpuError::Unsupported(format!(
                "image {w}x{h} exceeds the device's 2-D limit {max2d}; use --method cpu"
            )));
        }
        let mut scene = self.scene.borrow_mut();
        let reuse = scene.as_ref().is_some_and(|s| s.key.matches(p));
        self.reused.set(reuse);
        if !reuse {
            self.set.replace(None);
            *scene = Some(SceneBuffers::new(dev, p, SceneKey::of(p))?);
        }
        let scene = scene.as_ref().expect("just made");
        let mut target = self.target.borrow_mut();
        if target.as_ref().is_none_or(|t| t.size != (w, h)) {
            self.set.replace(None);
            *target = Some(Target::new(dev, w, h)?);
        }
        let target = target.as_mut().expect("just made");

        let mut params = Params::new(p, &scene.tf);
        params.sample_lo = [scene.sample_lo[0], scene.sample_lo[1], scene.sample_lo[2], 0];
        params.sample_dims = [scene.sample_dims[0], scene.sample_dims[1], scene.sample_dims[2], 0];
        params.counts[2] = scene.regions_per_row;
        params.counts[3] |= extra_flags;
        target.params.write(as_bytes(std::slice::from_ref(&params)))?;

        let modes = params.counts[3];
        let made = Instant::now();
        let index = self.pipeline_for(modes)?;
        // Pipeline creation is setup, reported apart (take_setup_seconds), not the frame's time.
        let start = start + made.elapsed();
        let pipelines = self.pipelines.borrow();
        let pipeline = &pipelines[index].1;
        let mut set = self.set.borrow_mut();
        if set.as_ref().is_none_or(|(m, _)| *m != modes) {
            let mut bindings =
                vec![Binding::Sampled(&scene.coarse, &scene.sampler), Binding::Sampled(&scene.samples, &scene.sampler)];
            bindings.push(Binding::Uniform(&target.params));
            bindings.extend(scene.tf.bindings());
            bindings.push(Binding::StorageImage(&target.image));
            bindings.extend(scene.grid.iter().map(|g| Binding::Sampled(g, &scene.sampler)));
            *set = Some((modes, DescriptorSet::new(dev, pipeline.set_layout, &bindings)?));
        }
        let set = &set.as_ref().expect("just made").1;

        let mut commands = self.commands.borrow_mut();
        match commands.as_mut() {
            Some(c) => c.restart()?,
            None => *commands = Some(Commands::new(dev)?),
        }
        let cmds = commands.as_mut().expect("just made");
        use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
        let image = &target.image;
        image.barrier(
            cmds.cmd,
            (L::UNDEFINED, L::GENERAL),
            (A::empty(), A::SHADER_WRITE),
            (S::TOP_OF_PIPE, S::COMPUTE_SHADER),
        );
        pipeline.record_dispatch(cmds.cmd, set, [w.div_ceil(8), h.div_ceil(8), 1]);
        image.barrier(
            cmds.cmd,
            (L::GENERAL, L::TRANSFER_SRC_OPTIMAL),
            (A::SHADER_WRITE, A::TRANSFER_READ),
            (S::COMPUTE_SHADER, S::TRANSFER),
        );
        target.readback.record(dev, cmds.cmd, image);
        cmds.submit_and_wait()?;
        Ok((target.readback.framebuffer()?, start.elapsed().as_secs_f64()))
    }
}

impl SceneBuffers {
    fn new(dev: &Arc<Device>, p: &Prepared, key: SceneKey) -> Result<SceneBuffers, GpuError> {
        let packed = pack(p);
        let (per_row, rows) = (packed.regions_per_row, packed.coarse.len() as u32 / packed.regions_per_row);
        let coarse = Image::texels(
            dev,
            vk::ImageType::TYPE_2D,
            [3 * per_row, rows, 1],
            vk::Format::R32G32B32A32_UINT,
            "coarse regions",
        )?;
        let cells = p.tree.cells();
        let brick_dims = cells.map(|c| c.div_ceil(BRICK));
        let samples =
            Image::texels(dev, vk::ImageType::TYPE_3D, packed.sample_dims, vk::Format::R32_SFLOAT, "samples")?;
        let regions = Image::texels(dev, vk::ImageType::TYPE_3D, cells, vk::Format::R32_UINT, "region per cell")?;
        let bricks = Image::texels(dev, vk::ImageType::TYPE_3D, brick_dims, vk::Format::R8_UINT, "drawn bricks")?;
        Image::upload_all(
            dev,
            &[
                (&coarse, as_bytes(&packed.coarse)),
                (&samples, as_bytes(&packed.samples)),
                (&regions, as_bytes(&packed.regions)),
                (&bricks, &packed.bricks),
            ],
        )?;
        Ok(SceneBuffers {
            key,
            coarse,
            samples,
            grid: [regions, bricks],
            sampler: Sampler::new(dev, vk::Filter::NEAREST, "raycast texels")?,
            tf: TfBuffers::new(dev, p)?,
            regions_per_row: packed.regions_per_row,
            sample_lo: packed.sample_lo,
            sample_dims: packed.sample_dims,
        })
    }
}

impl Target {
    fn new(dev: &Arc<Device>, w: u32, h: u32) -> Result<Target, GpuError> {
        use vk::FormatFeatureFlags as F;
        dev.require_format(
            vk::Format::R32G32B32A32_SFLOAT,
            F::STORAGE_IMAGE | F::TRANSFER_SRC,
            "the ray caster's image",
        )?;
        let image = Image::new(
            dev,
            vk::ImageType::TYPE_2D,
            vk::Extent3D { width: w, height: h, depth: 1 },
            vk::Format::R32G32B32A32_SFLOAT,
            vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC,
            "raycast image",
        )?;
        let params = Buffer::uniform(dev, &Params::default(), "params")?;
        Ok(Target { size: (w, h), image, readback: Readback::new(dev, w, h)?, params })
    }
}

/// The coarse regions (numbered in node order), and the block of samples the drawn cells read.
fn pack(p: &Prepared) -> Packed {
    let tree = &p.tree;
    let decisions = p.selection.decisions();
    let mut number = vec![u32::MAX; decisions.len()];
    let mut coarse = Vec::new();
    let (mut lo, mut hi) = ([u32::MAX; 3], [0u32; 3]);
    for (i, d) in decisions.iter().enumerate() {
        let node = tree.node(i);
        if matches!(d, Decision::Constant | Decision::Trilinear) {
            let fit = p.selection.fit(tree, i);
            let corners = if *d == Decision::Constant { [fit.mean; 8] } else { fit.corners };
            number[i] = coarse.len() as u32;
            coarse.push(RegionRecord::new(corners, node.lo(), node.hi()));
        }
        let reads_cells = *d == Decision::Cell || (*d == Decision::Descend && node.level() == 1);
        if reads_cells {
            for a in 0..3 {
                lo[a] = lo[a].min(node.lo()[a]);
                hi[a] = hi[a].max(node.hi()[a]);
            }
        }
    }
    let (regions, bricks) = flatten(p, &number);
    let per_row = coarse.len().clamp(1, MAX_REGIONS_PER_ROW);
    coarse.resize(coarse.len().max(1).div_ceil(per_row) * per_row, RegionRecord::default());
    let regions_per_row = per_row as u32;
    let dims = p.volume.dims();
    if lo[0] == u32::MAX {
        let (samples, sample_lo, sample_dims) = (vec![0.0], [0; 3], [1; 3]);
        return Packed { coarse, regions_per_row, samples, sample_lo, sample_dims, regions, bricks };
    }
    // Samples lo..=hi of the cells, plus one on each side for central differences.
    let lo = [0, 1, 2].map(|a| lo[a].saturating_sub(1));
    let hi = [0, 1, 2].map(|a| (hi[a] + 1).min(dims[a] as u32 - 1));
    let sd = [0, 1, 2].map(|a| hi[a] - lo[a] + 1);
    let frame = p.samples();
    let mut samples = Vec::with_capacity((sd[0] * sd[1] * sd[2]) as usize);
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            let row = lo[0] as usize + dims[0] * (y as usize + dims[1] * z as usize);
            frame.sub(row..row + sd[0] as usize).append_to(&mut samples);
        }
    }
    Packed { coarse, regions_per_row, samples, sample_lo: lo, sample_dims: sd, regions, bricks }
}

/// The selection as a region id per cell and a drawn flag per brick (see the module doc). A cell
/// the selection counts as skipped (transparent over its 8 samples' range, or clipped) is
/// undrawn, so bricks of such cells are skipped whole.
fn flatten(p: &Prepared, number: &[u32]) -> (Vec<u32>, Vec<u8>) {
    let cells = p.tree.cells();
    let n = cells.map(|c| c as usize);
    let mut regions = vec![UNDRAWN; n[0] * n[1] * n[2]];
    let (samples, dims, params) = (p.samples(), p.volume.dims(), p.selection.params());
    let visible = |c: [u32; 3]| !cell_skipped(c, samples, dims, params);
    let mut fill = |lo: [u32; 3], hi: [u32; 3], id: &dyn Fn([u32; 3]) -> u32| {
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    regions[x as usize + n[0] * (y as usize + n[1] * z as usize)] = id([x, y, z]);
                }
            }
        }
    };
    let exact = |c: [u32; 3]| if visible(c) { EXACT_CELL } else { UNDRAWN };
    let tree = &p.tree;
    for (i, d) in p.selection.decisions().iter().enumerate() {
        let node = &tree.node(i);
        match d {
            Decision::Constant | Decision::Trilinear => fill(node.lo(), node.hi(), &|_| FIRST_REGION + number[i]),
            Decision::Cell => fill(node.lo(), node.hi(), &exact),
            Decision::Descend if node.level() == 1 => fill(node.lo(), node.hi(), &exact),
            _ => {}
        }
    }
    let b = cells.map(|c| c.div_ceil(BRICK) as usize);
    let mut bricks = vec![0u8; b[0] * b[1] * b[2]];
    for z in 0..n[2] {
        for y in 0..n[1] {
            for x in 0..n[0] {
                if regions[x + n[0] * (y + n[1] * z)] != UNDRAWN {
                    let k = [x, y, z].map(|v| v / BRICK as usize);
                    bricks[k[0] + b[0] * (k[1] + b[1] * k[2])] = 1;
                }
            }
        }
    }
    (regions, bricks)
}
