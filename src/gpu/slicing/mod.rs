//! `--method slicing`: 3-D texture slicing (paper §6; Cabral et al., Wilson et al.).
//!
//! The volume is a 3-D texture — values normalised to the data range, quantised to 8, 12 (stored in
//! `R16_UNORM`: lavapipe cannot sample `R12X4_UNORM_PACK16`), 16 bits or kept as `f32` — cut by
//! view-aligned planes, back to front, blended "over" into an RGBA32F target. Classification:
//! `pre` (an RGBA texture of transfer-function values, interpolated: the old path), `post` (a 1-D
//! table of 4096 entries looked up per fragment) or `preint` (Engel et al. 2001: a 1024² table of
//! quarter slabs over front and back values, looked up four times per fragment along the quadratic
//! through three samples, the slab's faces and its middle; at 256² a sharp step's shell stopped
//! converging at 6e−4 RMS). The middle sample is what makes pre-integration better than
//! post-classification at equal slices:
//! the field taken as linear across a slab from its two faces is a coarser reconstruction than
//! post's one sample at the slab's middle (hipip at 32 slices: 0.029 RMS with two samples, 0.011
//! with three and two linear halves, 0.0085 along the quadratic; post 0.021). Opacity is corrected
//! for the length of the ray's path through a slab, in the voxel unit every method uses.
//!
//! Slices are half a voxel apart along the view whatever its direction (VTK's default sample
//! distance), unless `--slices` asks for a count across the volume's depth; so by default the
//! pre-integration table, whose entries are a quarter slab thick, does not change with the camera.
//!
//! [`Slicer`] keeps what a frame needs between frames, each piece keyed on what it is made from:
//! the bricks' textures (the volume, its time step, the texture format, the border; the transfer
//! function too for `pre`), the block ranges, the tables (the transfer function and slab), the
//! pipeline per classification, the target per size. A camera-only frame writes the parameter
//! block, orders the blocks and records their draws: the slice polygons are made in the vertex
//! shader from each block's box, so no geometry is uploaded.
//!
//! Bricking and blocks ([`layout`]): the volume is split into bricks when it exceeds
//! `maxImageDimension3D` or the texture budget; each brick's texture holds its cells' samples plus
//! one more on every side for filtering, and for pre-integration as many more as a slab reaches
//! along the steepest ray (so its middle and back samples never read past it). Bricks are tiled by
//! blocks, drawn back to front, each with its slices clipped to its box; blocks whose samples (and,
//! for pre-integration, those a slab reaches) are all transparent are not drawn. Slicing has no
//! error control: it draws every visible block at full resolution.

mod layout;

use super::driver::{
    as_bytes, Binding, Blend, Buffer, Commands, Context, DescriptorSet, Device, GraphicsDesc, GraphicsPipeline, Image,
    ReadableTarget, Sampler,
};
use super::GpuError;
use crate::camera::Projection;
use crate::framebuffer::Framebuffer;
use crate::optics::{Integrator, Optics};
use crate::scene::Prepared;
use crate::transfer::TransferFunction;
use ash::vk;
use glam::Vec3;
use layout::{runs, Block, BlockOrder, Layout};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the volume is stored in the texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextureFormat {
    R8,
    R12,
    R16,
    R32F,
}

/// How samples get their colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Classify {
    Pre,
    Post,
    Preint,
}

/// Slicing options (`--texture`, `--classify`, `--slices`, `--texture-budget`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SliceOptions {
    pub texture: TextureFormat,
    pub classify: Classify,
    /// Number of slices across the volume's depth; `None` = one every half voxel along the view.
    pub slices: Option<u32>,
    /// Largest texture per brick, MiB.
    pub budget_mib: Option<f64>,
}

impl Default for SliceOptions {
    fn default() -> Self {
        SliceOptions { texture: TextureFormat::R12, classify: Classify::Post, slices: None, budget_mib: None }
    }
}

/// Where the time of one slicing frame went, and what it drew.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SliceTimes {
    /// Work this frame did that later frames reuse (uploads, tables, pipeline, target); 0 when
    /// everything was reused.
    pub setup_seconds: f64,
    /// Of the setup: textures made and uploaded, tables built and uploaded, the pipeline made.
    pub upload_seconds: f64,
    pub table_seconds: f64,
    pub pipeline_seconds: f64,
    /// What every frame does: parameters, the blocks' order, drawing and readback.
    pub draw_seconds: f64,
    pub bricks: usize,
    /// Bricks none of whose blocks were drawn.
    pub bricks_skipped: usize,
    pub blocks: usize,
    /// Blocks left out as transparent (or outside the clip box).
    pub blocks_skipped: usize,
    pub slices: u32,
}

const LUT_SIZE: usize = 4096;
const PREINT_SIZE: usize = 1024;
/// Default slice spacing, world units (the smallest voxel spacing is 1).
const SPACING: f32 = 0.5;

/// The uniform block of `slice.vert` / `slice.frag` (std140).
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct Params {
    view_proj: [f32; 16],
    origin: [f32; 4],
    scale: [f32; 4],
    eye: [f32; 4],
    forward: [f32; 4],
    slab: [f32; 4],
    /// x: perspective.
    mode: [u32; 4],
    box_lo: [f32; 4],
    box_hi: [f32; 4],
    /// x: the depth slices count back from, y: the first slice's offset from it in spacings.
    slices: [f32; 4],
}

/// One draw of a frame: a run of blocks, its brick, and how many slices cut it.
struct Draw {
    /// Back-to-front order: larger is drawn first ([`BlockOrder::key`]).
    key: (f32, f32),
    brick: usize,
    constants: BlockConstants,
    slices: u32,
}

/// A block's push constants (`slice.vert`): its brick's texture (w of the first: the block's first
/// slice) and its box in world space.
#[repr(C)]
#[derive(Clone, Copy)]
struct BlockConstants {
    tex_lo: [f32; 4],
    tex_size: [f32; 4],
    box_lo: [f32; 4],
    box_hi: [f32; 4],
}

const BINDINGS: [vk::DescriptorType; 4] = [
    vk::DescriptorType::UNIFORM_BUFFER,
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // volume (the brick)
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // post-classification table
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER, // pre-integration table
];

/// The slicing renderer: what its frames share, each piece remade only when what it is made from
/// changes (see the module doc).
pub struct Slicer {
    // Field order is drop order: the descriptor sets before what they refer to.
    sets: Option<Sets>,
    pipelines: Vec<(Classify, GraphicsPipeline)>,
    textures: Option<Textures>,
    blocks: Option<Blocks>,
    tables: Option<Tables>,
    target: Option<ReadableTarget>,
    params: Buffer,
    commands: Commands,
    sampler: Sampler,
    device: Arc<Device>,
    /// Counts remakes of textures and tables, so the sets know when to follow.
    generation: u64,
}

/// The bricks' textures and what they were made from.
struct Textures {
    key: TextureKey,
    layout: Layout,
    images: Vec<Image>,
    generation: u64,
}

#[derive(PartialEq)]
struct TextureKey {
    volume: u64,
    time_step: usize,
    texture: TextureFormat,
    /// The transfer function, for pre-classified textures (whose texels are its colours).
    pre: Option<TransferFunction>,
    border: u32,
    budget_bytes: Option<u64>,
}

impl TextureKey {
    fn of(p: &Prepared, opts: &SliceOptions, border: u32) -> TextureKey {
        TextureKey {
            volume: p.volume.id(),
            time_step: p.time_step,
            texture: opts.texture,
            pre: (opts.classify == Classify::Pre).then(|| p.optics.tf.clone()),
            border,
            budget_bytes: budget_bytes(opts),
        }
    }

    /// Whether these textures are what `p` and `opts` ask for (compared in place: a reused frame
    /// copies nothing).
    fn matches(&self, p: &Prepared, opts: &SliceOptions, border: u32) -> bool {
        let pre = match &self.pre {
            Some(tf) => opts.classify == Classify::Pre && *tf == p.optics.tf,
            None => opts.classify != Classify::Pre,
        };
        pre && self.volume == p.volume.id()
            && self.time_step == p.time_step
            && self.texture == opts.texture
            && self.border == border
            && self.budget_bytes == budget_bytes(opts)
    }
}

/// `--texture-budget` in bytes.
fn budget_bytes(opts: &SliceOptions) -> Option<u64> {
    opts.budget_mib.map(|m| (m * 1024.0 * 1024.0) as u64)
}

/// Every block of the layout with the range of samples drawing it reads.
struct Blocks {
    textures: u64,
    margin: u32,
    list: Vec<Block>,
}

struct Tables {
    key: TableKey,
    lut: Image,
    preint: Image,
    generation: u64,
}

struct TableKey {
    tf: TransferFunction,
    range: (f32, f32),
    classify: Classify,
    /// The pre-integration table's segment length (preint only).
    thickness: Option<f32>,
}

impl TableKey {
    fn matches(&self, p: &Prepared, classify: Classify, thickness: Option<f32>) -> bool {
        self.classify == classify
            && self.thickness == thickness
            && self.range == p.volume.range()
            && self.tf == p.optics.tf
    }
}

/// One descriptor set per brick, for one pipeline, textures and tables.
struct Sets {
    key: (Classify, u64, u64),
    sets: Vec<DescriptorSet>,
}

impl Slicer {
    pub fn new(ctx: &Context) -> Result<Slicer, GpuError> {
        let device = ctx.device.clone();
        Ok(Slicer {
            sets: None,
            pipelines: Vec::new(),
            textures: None,
            blocks: None,
            tables: None,
            target: None,
            params: Buffer::uniform(&device, &Params::default(), "slice params")?,
            commands: Commands::new(&device)?,
            sampler: Sampler::new(&device, vk::Filter::LINEAR, "linear")?,
            device,
            generation: 0,
        })
    }

    /// Renders one frame; returns the image and where its time went.
    pub fn render(&mut self, p: &Prepared, opts: &SliceOptions) -> Result<(Framebuffer, SliceTimes), GpuError> {
        if p.optics.shading.is_some() {
            return Err(GpuError::Refused(
                "slicing does not shade (paper §6); use --shading off or a ray caster".into(),
            ));
        }
        let mut times = SliceTimes::default();
        let (spacing, n_slices) = slice_spacing(p, opts);
        self.prepare(p, opts, spacing, &mut times)?;
        let t_draw = Instant::now();
        times.slices = n_slices;
        let fb = self.draw(p, opts, (spacing, n_slices), &mut times)?;
        times.draw_seconds = t_draw.elapsed().as_secs_f64();
        Ok((fb, times))
    }

    /// Makes whatever the frame needs that is not there from an earlier frame, and counts the time
    /// that took as setup.
    fn prepare(
        &mut self,
        p: &Prepared,
        opts: &SliceOptions,
        spacing: f32,
        times: &mut SliceTimes,
    ) -> Result<(), GpuError> {
        let start = Instant::now();
        let border = border(p, opts, spacing);
        if self.textures.as_ref().is_none_or(|t| !t.key.matches(p, opts, border)) {
            self.sets = None;
            self.textures = None;
            self.generation += 1;
            let key = TextureKey::of(p, opts, border);
            self.textures = Some(Textures::new(&self.device, p, opts, key, self.generation)?);
            times.upload_seconds = start.elapsed().as_secs_f64();
        }
        let textures = self.textures.as_ref().expect("just made");
        // A fragment reads its own cell's samples; pre-integration's slab reaches `border − 1` more.
        let margin = if opts.classify == Classify::Preint { border - 1 } else { 0 };
        let mut made = Duration::ZERO;
        if self.blocks.as_ref().is_none_or(|b| b.textures != textures.generation || b.margin != margin) {
            let t0 = Instant::now();
            let list = textures.layout.blocks(p.samples(), p.volume.dims(), margin);
            self.blocks = Some(Blocks { textures: textures.generation, margin, list });
            made += t0.elapsed();
        }
        let thickness = (opts.classify == Classify::Preint).then_some(0.25 * spacing);
        if self.tables.as_ref().is_none_or(|t| !t.key.matches(p, opts.classify, thickness)) {
            let t0 = Instant::now();
            self.sets = None;
            self.generation += 1;
            let key = TableKey { tf: p.optics.tf.clone(), range: p.volume.range(), classify: opts.classify, thickness };
            self.tables = Some(Tables::new(&self.device, &p.optics, key, self.generation)?);
            times.table_seconds = t0.elapsed().as_secs_f64();
        }
        let (w, h) = (p.camera.width, p.camera.height);
        if self.target.as_ref().is_none_or(|t| t.size != (w, h)) {
            let t0 = Instant::now();
            self.target = None;
            self.target = Some(ReadableTarget::new(&self.device, w, h, "slicing target")?);
            made += t0.elapsed();
        }
        if !self.pipelines.iter().any(|(c, _)| *c == opts.classify) {
            let t0 = Instant::now();
            let render_pass = self.target.as_ref().expect("just made").target.render_pass;
            self.pipelines.push((opts.classify, pipeline(&self.device, opts.classify, render_pass)?));
            times.pipeline_seconds = t0.elapsed().as_secs_f64();
        }
        let (textures, tables) = (self.textures.as_ref().expect("made"), self.tables.as_ref().expect("made"));
        let sets_key = (opts.classify, textures.generation, tables.generation);
        if self.sets.as_ref().is_none_or(|s| s.key != sets_key) {
            let t0 = Instant::now();
            self.sets = None;
            let sets = self.descriptor_sets(opts.classify)?;
            self.sets = Some(Sets { key: sets_key, sets });
            made += t0.elapsed();
        }
        times.setup_seconds = times.upload_seconds + times.table_seconds + times.pipeline_seconds + made.as_secs_f64();
        Ok(())
    }

    /// One descriptor set per brick, for the pipeline of `classify` and the current tables.
    fn descriptor_sets(&self, classify: Classify) -> Result<Vec<DescriptorSet>, GpuError> {
        let (textures, tables) = (self.textures.as_ref().expect("made"), self.tables.as_ref().expect("made"));
        let pipeline = &self.pipelines.iter().find(|(c, _)| *c == classify).expect("made").1;
        let bindings = |img| {
            [
                Binding::Uniform(&self.params),
                Binding::Sampled(img, &self.sampler),
                Binding::Sampled(&tables.lut, &self.sampler),
                Binding::Sampled(&tables.preint, &self.sampler),
            ]
        };
        textures
            .images
            .iter()
            .map(|img| DescriptorSet::new(&self.device, pipeline.set_layout, &bindings(img)))
            .collect()
    }

    /// Draws the visible blocks back to front, each its slices back to front, and reads back.
    fn draw(
        &mut self,
        p: &Prepared,
        opts: &SliceOptions,
        (spacing, n_slices): (f32, u32),
        times: &mut SliceTimes,
    ) -> Result<Framebuffer, GpuError> {
        let cam = &p.camera;
        let vbox = volume_box(p);
        let (_, d_max) = depth_range(p, &vbox);
        // Post/pre classification samples each slab at its middle; pre-integration at its front
        // face (the back sample lies one spacing farther), so its slabs start one spacing in.
        let offset = if opts.classify == Classify::Preint { 1.0 } else { 0.5 };
        let params = Params {
            view_proj: cam.view_projection().to_cols_array(),
            origin: p.world.origin.extend(0.0).to_array(),
            scale: p.world.scale.extend(0.0).to_array(),
            eye: cam.eye.extend(0.0).to_array(),
            forward: cam.forward.extend(0.0).to_array(),
            slab: [spacing, 1.0 / PREINT_SIZE as f32, PREINT_SIZE as f32, 0.0],
            mode: [u32::from(cam.projection == Projection::Persp), 0, 0, 0],
            box_lo: vbox.0.extend(0.0).to_array(),
            box_hi: vbox.1.extend(0.0).to_array(),
            slices: [d_max, offset, 0.0, 0.0],
        };
        self.params.write(as_bytes(std::slice::from_ref(&params)))?;

        let draws = self.draw_list(p, (spacing, n_slices, offset), d_max, times);

        let target = self.target.as_ref().expect("prepared");
        let pipeline = &self.pipelines.iter().find(|(c, _)| *c == opts.classify).expect("prepared").1;
        let sets = &self.sets.as_ref().expect("prepared").sets;
        self.commands.restart()?;
        let cmd = self.commands.cmd;
        target.target.begin(cmd, [0.0; 4]);
        let d = &self.device.raw;
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        // SAFETY: recording; every resource outlives the submission below.
        unsafe {
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.raw);
            let mut bound = None;
            for draw in &draws {
                if bound != Some(draw.brick) {
                    let set = [sets[draw.brick].raw];
                    d.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.layout, 0, &set, &[]);
                    bound = Some(draw.brick);
                }
                let constants = as_bytes(std::slice::from_ref(&draw.constants));
                d.cmd_push_constants(cmd, pipeline.layout, stages, 0, constants);
                d.cmd_draw(cmd, 12, draw.slices, 0, 0);
            }
        }
        target.target.end(cmd);
        target.readback.record(&self.device, cmd, &target.target.image);
        self.commands.submit_and_wait()?;
        let mut fb = target.readback.framebuffer()?;
        fb.clamp_blending(true);
        fb.composite_over(p.background);
        Ok(fb)
    }

    /// The visible blocks' runs, back to front, with the slices that cut each: slice `k` lies at
    /// depth `d_max − (k + offset)·spacing`.
    fn draw_list(
        &self,
        p: &Prepared,
        (spacing, n_slices, offset): (f32, u32, f32),
        d_max: f32,
        times: &mut SliceTimes,
    ) -> Vec<Draw> {
        let textures = self.textures.as_ref().expect("prepared");
        let (vbox, clipped) = (volume_box(p), p.clipped_box());
        let cam = &p.camera;
        let opacity = p.optics.tf.opacity();
        let order = BlockOrder::new(cam, &p.world, textures.layout.side);
        let blocks = &self.blocks.as_ref().expect("prepared").list;
        let inside = |b: &&Block| (0..3).all(|a| (b.lo[a] as f32) < clipped.1[a] && (b.hi[a] as f32) > clipped.0[a]);
        let visible = blocks.iter().filter(|b| !opacity.is_zero_over(b.range.0, b.range.1)).filter(inside);
        times.blocks = blocks.len();
        times.blocks_skipped = blocks.len() - visible.clone().count();
        let mut draws: Vec<Draw> = Vec::new();
        let mut drawn_bricks = vec![false; textures.images.len()];
        for r in runs(visible) {
            let lo = Vec3::from(r.lo.map(|v| v as f32)).max(clipped.0);
            let hi = Vec3::from(r.hi.map(|v| v as f32)).min(clipped.1);
            let (mut lo, mut hi) = (p.world.to_world(lo), p.world.to_world(hi));
            // Where a run's face is a face of the volume, its polygons reach one spacing past it: a
            // ray whose first or last slab only partly overlaps the volume still gets that slab's
            // fragment (the shader cuts the slab at the box). Inner faces stay exact, so runs never
            // overlap.
            for a in 0..3 {
                if lo[a] <= vbox.0[a] {
                    lo[a] -= spacing;
                }
                if hi[a] >= vbox.1[a] {
                    hi[a] += spacing;
                }
            }
            let (near, far) = depth_range(p, &(lo, hi));
            // Slice k lies at depth d_max − (k + offset)·spacing; a run draws those in [near, far),
            // so a slice on the face two runs share is drawn once.
            let first = (((d_max - far) / spacing - offset).floor() + 1.0).max(0.0) as u32;
            let last = (((d_max - near) / spacing - offset).floor() as i64).min(n_slices as i64 - 1);
            if last < first as i64 {
                continue;
            }
            let brick = &textures.layout.bricks[r.brick];
            let constants = BlockConstants {
                tex_lo: [brick.tex_lo[0] as f32, brick.tex_lo[1] as f32, brick.tex_lo[2] as f32, first as f32],
                tex_size: [brick.tex_dims[0] as f32, brick.tex_dims[1] as f32, brick.tex_dims[2] as f32, 0.0],
                box_lo: lo.extend(0.0).to_array(),
                box_hi: hi.extend(0.0).to_array(),
            };
            drawn_bricks[r.brick] = true;
            let slices = (last - first as i64 + 1) as u32;
            draws.push(Draw { key: order.key(r.lo), brick: r.brick, constants, slices });
        }
        draws.sort_by(|a, b| b.key.0.total_cmp(&a.key.0).then(b.key.1.total_cmp(&a.key.1)));
        times.bricks = textures.images.len();
        times.bricks_skipped = drawn_bricks.iter().filter(|d| !**d).count();

        draws
    }
}

impl Textures {
    /// One texture per brick, uploaded through staging buffers in one submission.
    fn new(
        dev: &Arc<Device>,
        p: &Prepared,
        opts: &SliceOptions,
        key: TextureKey,
        generation: u64,
    ) -> Result<Textures, GpuError> {
        let (format, texel_bytes) = match (opts.classify, opts.texture) {
            (Classify::Pre, _) => (vk::Format::R32G32B32A32_SFLOAT, 16),
            (_, TextureFormat::R8) => (vk::Format::R8_UNORM, 1),
            (_, TextureFormat::R12 | TextureFormat::R16) => (vk::Format::R16_UNORM, 2),
            (_, TextureFormat::R32F) => (vk::Format::R32_SFLOAT, 4),
        };
        let features = unsafe { dev.instance().raw.get_physical_device_format_properties(dev.physical, format) }
            .optimal_tiling_features;
        if !features.contains(vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR) {
            return Err(GpuError::Unsupported(format!(
                "{format:?} textures cannot be sampled with linear filtering here"
            )));
        }
        let cells = p.tree.cells();
        let layout = Layout::new(cells, texel_bytes, dev.limits.max_image_dimension3_d, key.budget_bytes, key.border);
        let (lo, hi) = p.volume.range();
        let span = if hi > lo { hi - lo } else { 1.0 };
        let (frame, dims) = (p.samples(), p.volume.dims());
        let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
        let mut images = Vec::with_capacity(layout.bricks.len());
        let mut staging = Vec::with_capacity(layout.bricks.len());
        for b in &layout.bricks {
            let mut values = Vec::with_capacity((b.tex_dims[0] * b.tex_dims[1] * b.tex_dims[2]) as usize);
            for z in b.tex_lo[2]..b.tex_lo[2] + b.tex_dims[2] {
                for y in b.tex_lo[1]..b.tex_lo[1] + b.tex_dims[1] {
                    let row = b.tex_lo[0] as usize + dims[0] * (y as usize + dims[1] * z as usize);
                    frame.sub(row..row + b.tex_dims[0] as usize).append_to(&mut values);
                }
            }
            staging.push(Buffer::staging(dev, &texels(&values, opts, &p.optics, lo, span), "brick staging")?);
            // Every axis has at least two samples, so this is a 3-D image.
            let extent = vk::Extent3D { width: b.tex_dims[0], height: b.tex_dims[1], depth: b.tex_dims[2] };
            images.push(Image::new(dev, vk::ImageType::TYPE_3D, extent, format, usage, "brick")?);
        }
        let mut cmds = Commands::new(dev)?;
        for (img, s) in images.iter().zip(&staging) {
            img.record_upload(cmds.cmd, s);
        }
        cmds.submit_and_wait()?;
        Ok(Textures { key, layout, images, generation })
    }
}

impl Tables {
    /// The post-classification table and the pre-integrated one (1-texel stand-ins for the one the
    /// classification does not use).
    fn new(dev: &Arc<Device>, optics: &Optics, key: TableKey, generation: u64) -> Result<Tables, GpuError> {
        let (lo, hi) = key.range;
        let span = if hi > lo { hi - lo } else { 1.0 };
        let lut: Vec<[f32; 4]> = if key.classify == Classify::Post {
            (0..LUT_SIZE).map(|k| optics.tf.eval(lo + span * k as f32 / (LUT_SIZE - 1) as f32)).collect()
        } else {
            vec![[0.0; 4]]
        };
        // For a quarter slab: each fragment looks up its slab's four quarters. Fast: 1024² entries
        // are a million segments, seconds with the accurate integrator.
        let (table, n) = match key.thickness {
            Some(t) => (optics.preintegrated_table(lo, span, t, PREINT_SIZE, Integrator::Fast), PREINT_SIZE as u32),
            None => (vec![[0.0; 4]], 1),
        };
        let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
        let lut_img = Image::table_1d(dev, lut.len() as u32, "lut")?;
        let extent = vk::Extent3D { width: n, height: n, depth: 1 };
        let preint = Image::new(dev, vk::ImageType::TYPE_2D, extent, vk::Format::R32G32B32A32_SFLOAT, usage, "preint")?;
        Image::upload_all(dev, &[(&lut_img, as_bytes(&lut)), (&preint, as_bytes(&table))])?;
        Ok(Tables { key, lut: lut_img, preint, generation })
    }
}

/// The slicing pipeline for one classification (its specialization constant).
fn pipeline(dev: &Arc<Device>, classify: Classify, render_pass: vk::RenderPass) -> Result<GraphicsPipeline, GpuError> {
    let constant = match classify {
        Classify::Pre => 0,
        Classify::Post => 1,
        Classify::Preint => 2,
    };
    GraphicsPipeline::new(
        dev,
        &GraphicsDesc {
            vert: super::shaders::SLICE_VERT,
            frag: super::shaders::SLICE_FRAG,
            bindings: &BINDINGS,
            push_constant_bytes: std::mem::size_of::<BlockConstants>() as u32,
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            blend: Blend::Over,
            render_pass,
            name: "slicing",
            constants: &[constant],
        },
    )
}

/// Texture bytes for a brick's samples.
fn texels(values: &[f32], opts: &SliceOptions, optics: &Optics, lo: f32, span: f32) -> Vec<u8> {
    let norm = |v: f32| ((v - lo) / span).clamp(0.0, 1.0);
    match (opts.classify, opts.texture) {
        (Classify::Pre, _) => values.iter().flat_map(|&v| optics.tf.eval(v)).flat_map(f32::to_le_bytes).collect(),
        (_, TextureFormat::R8) => values.iter().map(|&v| (norm(v) * 255.0).round() as u8).collect(),
        (_, TextureFormat::R12) => values
            .iter()
            .flat_map(|&v| {
                let q = (norm(v) * 4095.0).round() / 4095.0;
                ((q * 65535.0).round() as u16).to_le_bytes()
            })
            .collect(),
        (_, TextureFormat::R16) => {
            values.iter().flat_map(|&v| ((norm(v) * 65535.0).round() as u16).to_le_bytes()).collect()
        }
        (_, TextureFormat::R32F) => values.iter().flat_map(|&v| norm(v).to_le_bytes()).collect(),
    }
}

/// Samples a brick's texture holds beyond its cells on every side: one for filtering, plus, for
/// pre-integration, the reach of a slab along the steepest ray (its middle and back samples lie up
/// to a slab's length along the ray from the slice, on either side of the brick as the ray runs).
fn border(p: &Prepared, opts: &SliceOptions, spacing: f32) -> u32 {
    if opts.classify != Classify::Preint {
        return 1;
    }
    let cam = &p.camera;
    // The smallest cosine between a ray and the view direction: 1 in parallel, at the image's
    // corners in perspective.
    let cos = match cam.projection {
        Projection::Ortho => 1.0,
        Projection::Persp => {
            let aspect = cam.width as f32 / cam.height.max(1) as f32;
            1.0 / (1.0 + cam.half_height * cam.half_height * (1.0 + aspect * aspect)).sqrt()
        }
    };
    let reach = spacing / cos / p.world.scale.min_element();
    1 + reach.ceil() as u32
}

/// The volume's box in world space, cut by the clip box.
fn volume_box(p: &Prepared) -> (Vec3, Vec3) {
    let (lo, hi) = p.clipped_box();
    (p.world.to_world(lo), p.world.to_world(hi))
}

/// Nearest and farthest depth (along the view direction from the eye) of a box's corners.
fn depth_range(p: &Prepared, (lo, hi): &(Vec3, Vec3)) -> (f32, f32) {
    let cam = &p.camera;
    (0..8).fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), k| {
        let c = Vec3::new(
            if k & 1 != 0 { hi.x } else { lo.x },
            if k & 2 != 0 { hi.y } else { lo.y },
            if k & 4 != 0 { hi.z } else { lo.z },
        );
        let d = (c - cam.eye).dot(cam.forward);
        (a.min(d), b.max(d))
    })
}

/// Slice spacing (world units) and the count of slabs that cover the volume's depth: `--slices`
/// across the depth, else [`SPACING`] apart (the last slab then reaches past the front face, where
/// the shader cuts it).
fn slice_spacing(p: &Prepared, opts: &SliceOptions) -> (f32, u32) {
    let (d_min, d_max) = depth_range(p, &volume_box(p));
    let depth = (d_max - d_min).max(1e-6);
    match opts.slices {
        Some(n) => (depth / n.max(1) as f32, n.max(1)),
        None => (SPACING, ((depth / SPACING - 1e-4).ceil() as u32).max(1)),
    }
}
