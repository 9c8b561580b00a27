//! `--method projection` and `projection-preint`: coherent projection of the selection (paper §6;
//! Wilhelms & Van Gelder 1991) through the Vulkan rasteriser.
//!
//! Every drawn region is drawn as its template's triangles (one indexed draw per chunk, so each
//! template vertex is shaded once per region), submitted back to front in the BON visibility order (the reverse of the ray casters' front-to-back walk, valid for parallel and
//! perspective views). Its triangles come from [`crate::template`]: under parallel projection one
//! template per box shape serves every region of that shape (in practice a handful per frame); under
//! perspective each region's projection differs, so each gets its own template, computed on the CPU
//! in parallel — the extra cost the paper warns of. `shaders/projection.vert` integrates at the
//! template's vertices with the paper integrator and the rasteriser interpolates colour
//! (`projection`, the paper's method); or it passes the region's model and the ray's entry and exit
//! points on, `projection_preint.frag` evaluates the model along the segment per fragment, in pieces
//! about the table's thickness, and looks each up in a pre-integrated table (`projection-preint`,
//! beyond the paper: its §7.1 suggestion, taken one
//! step further than interpolating the two values — interpolating points is exact under parallel
//! projection, interpolating values is not where the model twists).
//!
//! Regions are drawn in chunks, each its own submission onto what the last one left, so a frame of
//! millions of cells never needs all its region data at once. [`Projector`] keeps the pipelines,
//! the transfer function's buffers and table, the target and the chunks' buffers between frames; a
//! frame remakes only the view-dependent part, the order and the templates. A region cut by the
//! clip box is drawn as its clipped box with the model restricted to it (a trilinear function stays
//! trilinear).
//!
//! Differences from the ray casters, by design: no early ray termination (a region behind an opaque
//! one is still blended, under it), shading with the model's own gradient only, and the eye must be
//! outside the volume under perspective.

use super::driver::{as_bytes, Device, Image, ReadableTarget, Sampler};
use super::driver::{Binding, Blend, Buffer, Commands, Context, DescriptorSet, GraphicsDesc, GraphicsPipeline};
use super::optics_data::modes::{ACCURATE, PREINT};
use super::optics_data::{Params, TfBuffers};
use super::GpuError;
use crate::camera::Projection;
use crate::framebuffer::Framebuffer;
use crate::optics::patch::trilinear;
use crate::optics::{GradientSource, Integrator};
use crate::scene::Prepared;
use crate::selection::{Model, Region, ViewOrder};
use crate::template::{indexed, template, TemplateVertex, Viewpoint, MAX_VERTICES};
use crate::transfer::TransferFunction;
use ash::vk;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;
use std::time::Instant;

/// `Region` of `projection.vert` (std430, 64 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
struct DrawnRegion {
    lo: [f32; 3],
    first: u32,
    hi: [f32; 3],
    count: u32,
    corners: [f32; 8],
}

/// Thickness of the pre-integrated table's segments (voxel units; a cell's chord is 0..√3).
const PREINT_LENGTH: f32 = 1.0;
const PREINT_SIZE: usize = 256;
/// Regions per submission.
const CHUNK_PARALLEL: usize = 1 << 18;
const CHUNK_PERSPECTIVE: usize = 1 << 15;

/// Where the time of one projection frame went.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct ProjectionTimes {
    /// Walking the selection into back-to-front regions, with their boxes and models.
    pub regions_seconds: f64,
    /// Computing templates (once per box shape, or per region under perspective).
    pub template_seconds: f64,
    /// Uploading, drawing and reading back.
    pub draw_seconds: f64,
    /// Making what later frames reuse (the transfer function's buffers and table, the target, the
    /// pipeline); 0 when everything was there.
    pub setup_seconds: f64,
    pub regions: u64,
    pub templates: u64,
    pub chunks: u32,
}

const BINDINGS: [vk::DescriptorType; 7] = [
    vk::DescriptorType::STORAGE_BUFFER, // regions
    vk::DescriptorType::STORAGE_BUFFER, // template vertices
    vk::DescriptorType::UNIFORM_BUFFER, // params
    vk::DescriptorType::UNIFORM_BUFFER, // tf x
    vk::DescriptorType::UNIFORM_BUFFER, // tf rgba
    vk::DescriptorType::UNIFORM_BUFFER, // splits
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
];

/// The projection renderer: its pipelines (one per variant and set of modes), the transfer
/// function's buffers and pre-integrated table (while the transfer function stays), the target
/// (while the size stays) and each chunk's buffers (grown when a frame needs more), kept between
/// frames. A frame walks the selection, assigns templates and writes its regions into those
/// buffers: the order and the templates follow the camera, nothing else is remade for it.
pub struct Projector {
    // Field order is drop order: the sets (in the chunks) before what they refer to.
    chunks: Vec<ChunkBuffers>,
    pipelines: Vec<((bool, u32), GraphicsPipeline)>,
    optics: Option<OpticsData>,
    target: Option<ReadableTarget>,
    params: Buffer,
    commands: Commands,
    sampler: Sampler,
    device: Arc<Device>,
    /// Counts remakes of the optics data, so the chunks' sets know when to follow.
    generation: u64,
}

/// The transfer function's buffers and the pre-integrated table made from it.
struct OpticsData {
    tf: TransferFunction,
    splits: Vec<f32>,
    range: (f32, f32),
    preint: bool,
    buffers: TfBuffers,
    table: Image,
    generation: u64,
}

/// One chunk's region, template and index buffers, and the descriptor set over them.
struct ChunkBuffers {
    set: Option<((bool, u32), u64, DescriptorSet)>,
    instances: Buffer,
    vertices: Buffer,
    indices: Buffer,
}

impl Projector {
    pub fn new(ctx: &Context) -> Result<Projector, GpuError> {
        let device = ctx.device.clone();
        Ok(Projector {
            chunks: Vec::new(),
            pipelines: Vec::new(),
            optics: None,
            target: None,
            params: Buffer::uniform(&device, &Params::default(), "projection params")?,
            commands: Commands::new(&device)?,
            sampler: Sampler::new(&device, vk::Filter::LINEAR, "linear")?,
            device,
            generation: 0,
        })
    }

    /// Renders the scene by projection (`preint`: with the pre-integrated table).
    pub fn render(&mut self, p: &Prepared, preint: bool) -> Result<(Framebuffer, ProjectionTimes), GpuError> {
        check(p, preint)?;
        let mut times = ProjectionTimes::default();
        let t0 = Instant::now();
        let regions = regions(p);
        times.regions = regions.len() as u64;
        times.regions_seconds = t0.elapsed().as_secs_f64();

        let (modes, setup) = self.prepare(p, preint)?;
        times.setup_seconds = setup;
        let mut params = Params::new(p, &self.optics.as_ref().expect("prepared").buffers);
        params.counts[3] = modes;
        self.params.write(as_bytes(std::slice::from_ref(&params)))?;

        let persp = p.camera.projection == Projection::Persp;
        let mut shapes = Shapes::new(p);
        let chunk = if persp { CHUNK_PERSPECTIVE } else { CHUNK_PARALLEL };
        let (lo, hi) = p.volume.range();
        let push = [lo, 1.0 / if hi > lo { hi - lo } else { 1.0 }, PREINT_LENGTH, 0.0];
        let t_draw = Instant::now();
        let mut template_seconds = 0.0;
        let parts: Vec<&[DrawnRegion]> = if regions.is_empty() { vec![&[]] } else { regions.chunks(chunk).collect() };
        let key = (preint, modes);
        for (k, part) in parts.iter().enumerate() {
            let t_tpl = Instant::now();
            let data = if persp { shapes.per_region(part) } else { shapes.shared(part) };
            template_seconds += t_tpl.elapsed().as_secs_f64();
            let last = k + 1 == parts.len();
            self.draw_chunk(k, &data, key, push, last)?;
            times.chunks += 1;
        }
        let mut fb = self.target.as_ref().expect("prepared").readback.framebuffer()?;
        fb.clamp_blending(p.optics.shading.is_none());
        fb.composite_over(p.background);
        times.templates = shapes.templates;
        times.template_seconds = template_seconds;
        times.draw_seconds = t_draw.elapsed().as_secs_f64() - template_seconds;
        Ok((fb, times))
    }

    /// Writes chunk `k`'s data into its buffers (made or grown when it needs) and draws it onto
    /// what the chunks before it left (clearing first for chunk 0); the last reads the image back.
    fn draw_chunk(
        &mut self,
        k: usize,
        data: &ChunkData,
        key: (bool, u32),
        push: [f32; 4],
        last: bool,
    ) -> Result<(), GpuError> {
        let dev = self.device.clone();
        let optics = self.optics.as_ref().expect("prepared");
        let pipeline = &self.pipelines.iter().find(|(k, _)| *k == key).expect("prepared").1;
        let ReadableTarget { target, readback, .. } = self.target.as_ref().expect("prepared");
        if self.chunks.len() == k {
            self.chunks.push(ChunkBuffers::new(&dev, data)?);
        }
        let bufs = &mut self.chunks[k];
        bufs.write(&dev, data)?;
        if bufs.set.as_ref().is_none_or(|(k, g, _)| *k != key || *g != optics.generation) {
            bufs.set = None;
            let set = DescriptorSet::new(
                &dev,
                pipeline.set_layout,
                &[
                    [
                        Binding::Storage(&bufs.instances),
                        Binding::Storage(&bufs.vertices),
                        Binding::Uniform(&self.params),
                    ]
                    .as_slice(),
                    &optics.buffers.bindings(),
                    &[Binding::Sampled(&optics.table, &self.sampler)],
                ]
                .concat(),
            )?;
            bufs.set = Some((key, optics.generation, set));
        }
        let set = &bufs.set.as_ref().expect("just made").2;
        self.commands.restart()?;
        let cmd = self.commands.cmd;
        if k == 0 {
            target.begin(cmd, [0.0; 4]);
        } else {
            target.begin_load(cmd);
        }
        let d = &dev.raw;
        // SAFETY: recording; every resource outlives the submission below.
        unsafe {
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.raw);
            d.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.layout, 0, &[set.raw], &[]);
            let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
            d.cmd_push_constants(cmd, pipeline.layout, stages, 0, as_bytes(&push));
            if !data.indices.is_empty() {
                d.cmd_bind_index_buffer(cmd, bufs.indices.raw, 0, vk::IndexType::UINT32);
                d.cmd_draw_indexed(cmd, data.indices.len() as u32, 1, 0, 0, 0);
            }
        }
        target.end(cmd);
        if last {
            readback.record(&dev, cmd, &target.image);
        }
        self.commands.submit_and_wait()?;
        Ok(())
    }

    /// Makes what the frame needs that an earlier frame did not leave: the optics data for this
    /// transfer function, the target for this size, the pipeline for these modes. Returns the modes
    /// and the seconds spent making things.
    fn prepare(&mut self, p: &Prepared, preint: bool) -> Result<(u32, f64), GpuError> {
        let mut made = std::time::Duration::ZERO;
        let range = p.volume.range();
        let fresh = |o: &OpticsData| {
            o.preint == preint && o.range == range && o.tf == p.optics.tf && o.splits == p.optics.splits()
        };
        if self.optics.as_ref().is_none_or(|o| !fresh(o)) {
            let t0 = Instant::now();
            self.generation += 1;
            for c in &mut self.chunks {
                c.set = None;
            }
            self.optics = None;
            self.optics = Some(OpticsData::new(&self.device, p, preint, self.generation)?);
            made += t0.elapsed();
        }
        let (w, h) = (p.camera.width, p.camera.height);
        if self.target.as_ref().is_none_or(|t| t.size != (w, h)) {
            let t0 = Instant::now();
            self.target = None;
            self.target = Some(ReadableTarget::new(&self.device, w, h, "projection target")?);
            made += t0.elapsed();
        }
        let mut modes = Params::new(p, &self.optics.as_ref().expect("made").buffers).counts[3];
        modes &= !ACCURATE; // the paper integrator at the vertices, whatever the scene says
        if preint {
            modes |= PREINT;
        }
        if !self.pipelines.iter().any(|(k, _)| *k == (preint, modes)) {
            let t0 = Instant::now();
            let render_pass = self.target.as_ref().expect("made").target.render_pass;
            let pipeline = GraphicsPipeline::new(
                &self.device,
                &GraphicsDesc {
                    vert: super::shaders::PROJECTION_VERT,
                    frag: if preint { super::shaders::PROJECTION_PREINT_FRAG } else { super::shaders::PROJECTION_FRAG },
                    bindings: &BINDINGS,
                    push_constant_bytes: 16,
                    topology: vk::PrimitiveTopology::TRIANGLE_LIST,
                    blend: Blend::Over,
                    render_pass,
                    name: if preint { "projection-preint" } else { "projection" },
                    // The modes compiled into the shaders (see params.glsl).
                    constants: &[modes],
                },
            )?;
            self.pipelines.push(((preint, modes), pipeline));
            made += t0.elapsed();
        }
        Ok((modes, made.as_secs_f64()))
    }
}

impl OpticsData {
    fn new(dev: &Arc<Device>, p: &Prepared, preint: bool, generation: u64) -> Result<OpticsData, GpuError> {
        let (lo, hi) = p.volume.range();
        let span = if hi > lo { hi - lo } else { 1.0 };
        let (table, n) = if preint {
            (
                p.optics.preintegrated_table(lo, span, PREINT_LENGTH, PREINT_SIZE, Integrator::Accurate),
                PREINT_SIZE as u32,
            )
        } else {
            (vec![[0.0; 4]], 1)
        };
        let image = Image::table_2d(dev, n, "projection preint")?;
        let staging = Buffer::staging(dev, &table, "preint staging")?;
        let mut cmds = Commands::new(dev)?;
        image.record_upload(cmds.cmd, &staging);
        cmds.submit_and_wait()?;
        Ok(OpticsData {
            tf: p.optics.tf.clone(),
            splits: p.optics.splits().to_vec(),
            range: (lo, hi),
            preint,
            buffers: TfBuffers::new(dev, p)?,
            table: image,
            generation,
        })
    }
}

impl ChunkBuffers {
    fn new(dev: &Arc<Device>, data: &ChunkData) -> Result<ChunkBuffers, GpuError> {
        Ok(ChunkBuffers {
            set: None,
            instances: Buffer::storage(dev, &data.instances, "projection regions")?,
            vertices: Buffer::storage(dev, &data.vertices, "projection templates")?,
            indices: Buffer::filled(dev, &data.indices, vk::BufferUsageFlags::INDEX_BUFFER, "projection indices")?,
        })
    }

    /// Writes a chunk's data, remaking (and unbinding) a buffer only where it has grown past it.
    fn write(&mut self, dev: &Arc<Device>, data: &ChunkData) -> Result<(), GpuError> {
        let fits = |b: &Buffer, bytes: &[u8]| bytes.len() as u64 <= b.size;
        let (inst, verts, idx) = (as_bytes(&data.instances), as_bytes(&data.vertices), as_bytes(&data.indices));
        if !(fits(&self.instances, inst) && fits(&self.vertices, verts) && fits(&self.indices, idx)) {
            self.set = None;
            *self = ChunkBuffers::new(dev, data)?;
            return Ok(());
        }
        self.instances.write(inst)?;
        self.vertices.write(verts)?;
        self.indices.write(idx)
    }
}

/// What projection cannot draw faithfully is refused, naming the alternative.
fn check(p: &Prepared, preint: bool) -> Result<(), GpuError> {
    if let Some(s) = &p.optics.shading {
        if preint {
            return Err(GpuError::Refused(
                "projection-preint does not shade (its table has no gradient); use --method projection or a ray caster"
                    .into(),
            ));
        }
        if s.gradient == GradientSource::CentralDifference {
            return Err(GpuError::Refused(
                "projection shades with the model's gradient; set shading.gradient = \"trilinear\" or use a ray caster"
                    .into(),
            ));
        }
    }
    if p.camera.projection == Projection::Persp {
        let (lo, hi) = p.clipped_box();
        let e = p.world.to_index(p.camera.eye);
        if (0..3).all(|a| e[a] >= lo[a] && e[a] <= hi[a]) {
            return Err(GpuError::Refused(
                "perspective projection needs the eye outside the volume; move the camera back (camera.distance) or use a ray caster".into(),
            ));
        }
    }
    Ok(())
}

/// The drawn regions back to front, each with its (clipped) box and model at the box's corners;
/// `first` and `count` are filled when templates are assigned.
fn regions(p: &Prepared) -> Vec<DrawnRegion> {
    let cam = &p.camera;
    let order = match cam.projection {
        Projection::Ortho => ViewOrder::Direction(cam.forward / p.world.scale),
        Projection::Persp => ViewOrder::Eye(p.world.to_index(cam.eye)),
    };
    let (samples, dims) = (p.samples(), p.volume.dims());
    let (clip_lo, clip_hi) = p.clipped_box();
    let tree = &p.tree;
    let cell = |c: [u32; 3]| -> [f32; 8] {
        std::array::from_fn(|k| {
            let [x, y, z] = [0, 1, 2].map(|a| (c[a] + ((k as u32 >> a) & 1)) as usize);
            samples.get(x + dims[0] * (y + dims[1] * z))
        })
    };
    let mut out = Vec::new();
    p.selection.visit_front_to_back(tree, samples, dims, order, |r| {
        let (lo, hi, corners) = match r {
            Region::Node { index, model } => {
                let n = tree.node(index as usize);
                let fit = &p.selection.fit(tree, index as usize);
                let corners = match model {
                    Model::Constant => [fit.mean; 8],
                    Model::Trilinear => fit.corners,
                    Model::Cell => cell(n.lo()),
                };
                (n.lo(), n.hi(), corners)
            }
            Region::Cell { cell: c } => (c, c.map(|v| v + 1), cell(c)),
        };
        let lo = Vec3::new(lo[0] as f32, lo[1] as f32, lo[2] as f32);
        let hi = Vec3::new(hi[0] as f32, hi[1] as f32, hi[2] as f32);
        let (clo, chi) = (lo.max(clip_lo), hi.min(clip_hi));
        if (0..3).any(|a| clo[a] >= chi[a]) {
            return;
        }
        let corners = if clo == lo && chi == hi { corners } else { restrict(&corners, lo, hi, clo, chi) };
        out.push(DrawnRegion { lo: clo.to_array(), hi: chi.to_array(), corners, ..Default::default() });
    });
    out.reverse();
    out
}

/// The trilinear model on `[lo, hi]` restricted to the sub-box `[clo, chi]`: its values at the
/// sub-box's corners.
fn restrict(c: &[f32; 8], lo: Vec3, hi: Vec3, clo: Vec3, chi: Vec3) -> [f32; 8] {
    std::array::from_fn(|k| {
        let corner = Vec3::new(
            if k & 1 != 0 { chi.x } else { clo.x },
            if k & 2 != 0 { chi.y } else { clo.y },
            if k & 4 != 0 { chi.z } else { clo.z },
        );
        trilinear(c, (corner - lo) / (hi - lo))
    })
}

/// One chunk's draw data: regions with their template's first vertex and vertex count, the
/// template vertices, and the index list (`region × MAX_VERTICES + template vertex`).
struct ChunkData {
    instances: Vec<DrawnRegion>,
    vertices: Vec<TemplateVertex>,
    indices: Vec<u32>,
}

impl ChunkData {
    fn new(part: &[DrawnRegion]) -> ChunkData {
        ChunkData { instances: part.to_vec(), vertices: Vec::new(), indices: Vec::with_capacity(part.len() * 30) }
    }

    /// Gives region `i` the template whose vertices start at `first`.
    fn assign(&mut self, i: usize, first: usize, count: usize, indices: &[u32]) {
        let inst = &mut self.instances[i];
        inst.first = first as u32;
        inst.count = count as u32;
        let base = (i * MAX_VERTICES) as u32;
        self.indices.extend(indices.iter().map(|&l| base + l));
    }
}

/// Template bookkeeping: shared per box shape (parallel) or per region (perspective).
struct Shapes {
    /// The view direction and the eye, in sample-index space.
    direction: Vec3,
    eye: Vec3,
    /// Parallel: templates by box extent (f32 bits), as (first vertex, vertex count, indices).
    cache: HashMap<[u32; 3], (usize, usize, Vec<u32>)>,
    shared: Vec<TemplateVertex>,
    templates: u64,
}

impl Shapes {
    fn new(p: &Prepared) -> Shapes {
        Shapes {
            direction: p.camera.forward / p.world.scale,
            eye: p.world.to_index(p.camera.eye),
            cache: HashMap::new(),
            shared: Vec::new(),
            templates: 0,
        }
    }

    /// Parallel projection: one template per box extent, kept across chunks.
    fn shared(&mut self, part: &[DrawnRegion]) -> ChunkData {
        let mut chunk = ChunkData::new(part);
        for (i, inst) in part.iter().enumerate() {
            let ext = Vec3::from(inst.hi) - Vec3::from(inst.lo);
            let (first, count, indices) = self.cache.entry(ext.to_array().map(f32::to_bits)).or_insert_with(|| {
                let (v, idx) = indexed(&template(Viewpoint::Parallel(self.direction / ext)));
                let first = self.shared.len();
                self.shared.extend_from_slice(&v);
                self.templates += 1;
                (first, v.len(), idx)
            });
            chunk.assign(i, *first, *count, indices);
        }
        chunk.vertices = self.shared.clone();
        chunk
    }

    /// Perspective: each region's own template, from the eye in its unit coordinates.
    fn per_region(&mut self, part: &[DrawnRegion]) -> ChunkData {
        let eye = self.eye;
        let templates: Vec<(Vec<TemplateVertex>, Vec<u32>)> = part
            .par_iter()
            .map(|inst| {
                let (lo, hi) = (Vec3::from(inst.lo), Vec3::from(inst.hi));
                indexed(&template(Viewpoint::Eye((eye - lo) / (hi - lo))))
            })
            .collect();
        self.templates += templates.len() as u64;
        let mut chunk = ChunkData::new(part);
        for (i, (v, idx)) in templates.iter().enumerate() {
            chunk.assign(i, chunk.vertices.len(), v.len(), idx);
            chunk.vertices.extend_from_slice(v);
        }
        chunk
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn restricting_a_trilinear_model_keeps_it() {
        let f = |p: Vec3| 1.0 + 2.0 * p.x - p.y + 0.5 * p.z + 0.25 * p.x * p.y * p.z;
        let (lo, hi) = (Vec3::new(2.0, 0.0, 4.0), Vec3::new(6.0, 2.0, 8.0));
        let at = |lo: Vec3, hi: Vec3| -> [f32; 8] {
            std::array::from_fn(|k| {
                f(Vec3::new(
                    if k & 1 != 0 { hi.x } else { lo.x },
                    if k & 2 != 0 { hi.y } else { lo.y },
                    if k & 4 != 0 { hi.z } else { lo.z },
                ))
            })
        };
        let (clo, chi) = (Vec3::new(3.0, 0.5, 4.0), Vec3::new(6.0, 1.25, 5.5));
        let r = restrict(&at(lo, hi), lo, hi, clo, chi);
        for (a, b) in r.iter().zip(at(clo, chi)) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
}
