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
//! millions of cells never needs all its region data at once. A region cut by the clip box is drawn
//! as its clipped box with the model restricted to it (a trilinear function stays trilinear).
//!
//! Differences from the ray casters, by design: no early ray termination (a region behind an opaque
//! one is still blended, under it), shading with the model's own gradient only, and the eye must be
//! outside the volume under perspective.

use super::driver::{as_bytes, Image, Readback, RenderTarget, Sampler};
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
use ash::vk;
use glam::Vec3;
use rayon::prelude::*;
use std::collections::HashMap;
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
    /// The pre-integrated table and the pipeline (the first-frame cost).
    pub setup_seconds: f64,
    pub regions: u64,
    pub templates: u64,
    pub chunks: u32,
}

/// Renders the scene by projection (`preint`: with the pre-integrated table).
pub fn render(ctx: &Context, p: &Prepared, preint: bool) -> Result<(Framebuffer, ProjectionTimes), GpuError> {
    check(p, preint)?;
    let dev = &ctx.device;
    let mut times = ProjectionTimes::default();
    let t0 = Instant::now();
    let regions = regions(p);
    times.regions = regions.len() as u64;
    times.regions_seconds = t0.elapsed().as_secs_f64();

    let t_setup = Instant::now();
    let (w, h) = (p.camera.width, p.camera.height);
    let target = RenderTarget::new(dev, w, h, vk::Format::R32G32B32A32_SFLOAT, "projection target")?;
    let kinds = [
        vk::DescriptorType::STORAGE_BUFFER,
        vk::DescriptorType::STORAGE_BUFFER,
        vk::DescriptorType::STORAGE_BUFFER,
        vk::DescriptorType::STORAGE_BUFFER,
        vk::DescriptorType::STORAGE_BUFFER,
        vk::DescriptorType::UNIFORM_BUFFER,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
    ];
    let (lo, hi) = p.volume.range();
    let span = if hi > lo { hi - lo } else { 1.0 };
    let table: Vec<[f32; 4]> = if preint {
        p.optics.preintegrated_table(lo, span, PREINT_LENGTH, PREINT_SIZE, Integrator::Accurate)
    } else {
        vec![[0.0; 4]]
    };
    let n_table = if preint { PREINT_SIZE as u32 } else { 1 };
    let table_img = Image::table_2d(dev, n_table, "projection preint")?;
    let staging = Buffer::staging(dev, &table, "preint staging")?;
    let mut cmds = Commands::new(dev)?;
    table_img.record_upload(cmds.cmd, &staging);
    cmds.submit_and_wait()?;
    drop(staging);
    let linear = Sampler::new(dev, vk::Filter::LINEAR, "linear")?;
    let tf = TfBuffers::new(dev, p)?;
    let mut params = Params::new(p, &tf);
    params.counts[3] &= !ACCURATE; // the paper integrator at the vertices, whatever the scene says
    if preint {
        params.counts[3] |= PREINT;
    }
    let pipeline = GraphicsPipeline::new(
        dev,
        &GraphicsDesc {
            vert: super::shaders::PROJECTION_VERT,
            frag: if preint { super::shaders::PROJECTION_PREINT_FRAG } else { super::shaders::PROJECTION_FRAG },
            bindings: &kinds,
            push_constant_bytes: 16,
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            blend: Blend::Over,
            render_pass: target.render_pass,
            name: if preint { "projection-preint" } else { "projection" },
            // The modes compiled into the shaders (see params.glsl).
            constants: &[params.counts[3]],
        },
    )?;
    let ubo = Buffer::uniform(dev, &params, "projection params")?;
    times.setup_seconds = t_setup.elapsed().as_secs_f64();

    let persp = p.camera.projection == Projection::Persp;
    let mut shapes = Shapes::new(p);
    let chunk = if persp { CHUNK_PERSPECTIVE } else { CHUNK_PARALLEL };
    let readback = Readback::new(dev, w, h)?;
    let push = [lo, 1.0 / span, PREINT_LENGTH, 0.0];
    let t_draw = Instant::now();
    let mut template_seconds = 0.0;
    let chunks: Vec<&[DrawnRegion]> = if regions.is_empty() { vec![&[]] } else { regions.chunks(chunk).collect() };
    for (k, part) in chunks.iter().enumerate() {
        let t_tpl = Instant::now();
        let data = if persp { shapes.per_region(part) } else { shapes.shared(part) };
        template_seconds += t_tpl.elapsed().as_secs_f64();
        let inst_buf = Buffer::storage(dev, &data.instances, "projection regions")?;
        let tpl_buf = Buffer::storage(dev, &data.vertices, "projection templates")?;
        let idx_buf = Buffer::filled(dev, &data.indices, vk::BufferUsageFlags::INDEX_BUFFER, "projection indices")?;
        let set = DescriptorSet::new(
            dev,
            pipeline.set_layout,
            &[
                Binding::Storage(&inst_buf),
                Binding::Storage(&tpl_buf),
                Binding::Storage(&tf.x),
                Binding::Storage(&tf.rgba),
                Binding::Storage(&tf.splits),
                Binding::Uniform(&ubo),
                Binding::Sampled(&table_img, &linear),
            ],
        )?;
        let mut cmds = Commands::new(dev)?;
        if k == 0 {
            target.begin(cmds.cmd, [0.0; 4]);
        } else {
            target.begin_load(cmds.cmd);
        }
        let d = &dev.raw;
        // SAFETY: recording; every resource outlives the submission below.
        unsafe {
            d.cmd_bind_pipeline(cmds.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.raw);
            d.cmd_bind_descriptor_sets(cmds.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.layout, 0, &[set.raw], &[]);
            d.cmd_push_constants(
                cmds.cmd,
                pipeline.layout,
                vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
                0,
                as_bytes(&push),
            );
            if !data.indices.is_empty() {
                d.cmd_bind_index_buffer(cmds.cmd, idx_buf.raw, 0, vk::IndexType::UINT32);
                d.cmd_draw_indexed(cmds.cmd, data.indices.len() as u32, 1, 0, 0, 0);
            }
        }
        target.end(cmds.cmd);
        if k + 1 == chunks.len() {
            readback.record(dev, cmds.cmd, &target.image);
        }
        cmds.submit_and_wait()?;
        times.chunks += 1;
    }
    let mut fb = readback.framebuffer()?;
    fb.clamp_blending(p.optics.shading.is_none());
    fb.composite_over(p.background);
    times.templates = shapes.templates;
    times.template_seconds = template_seconds;
    times.draw_seconds = t_draw.elapsed().as_secs_f64() - template_seconds;
    Ok((fb, times))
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
            samples[x + dims[0] * (y + dims[1] * z)]
        })
    };
    let mut out = Vec::new();
    p.selection.visit_front_to_back(tree, samples, dims, order, |r| {
        let (lo, hi, corners) = match r {
            Region::Node { index, model } => {
                let n = tree.nodes()[index as usize];
                let fit = &tree.fits()[index as usize];
                let corners = match model {
                    Model::Constant => [fit.mean; 8],
                    Model::Trilinear => fit.corners,
                    Model::Cell => cell(n.lo),
                };
                (n.lo, n.hi, corners)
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
