//! `--method gpu`: the compute ray caster (`shaders/raycast.comp`).
//!
//! Uploads only what the selection reaches: the nodes it decided on (re-indexed, children stay
//! contiguous because a refined node's children are all decided), their fits and decisions, and the
//! block of samples the drawn cells need (plus a one-sample border for central differences). The
//! shader mirrors the CPU traversal and optical model; the image is an RGBA32F storage image read back
//! into a [`Framebuffer`].

use super::driver::{Binding, Buffer, Commands, ComputePipeline, Context, DescriptorSet, Device, Image, Readback};
use super::GpuError;
use crate::framebuffer::Framebuffer;
use crate::optics::{GradientSource, Integrator};
use crate::piecewise::ZeroTable;
use crate::scene::Prepared;
use crate::selection::Decision;
use crate::tree::{BonNode, NodeFit};
use ash::vk;
use std::sync::Arc;
use std::time::Instant;

const BINDINGS: [vk::DescriptorType; 10] = [
    vk::DescriptorType::STORAGE_BUFFER, // nodes
    vk::DescriptorType::STORAGE_BUFFER, // fits
    vk::DescriptorType::STORAGE_BUFFER, // decisions
    vk::DescriptorType::STORAGE_BUFFER, // samples
    vk::DescriptorType::STORAGE_BUFFER, // tf x
    vk::DescriptorType::STORAGE_BUFFER, // tf rgba
    vk::DescriptorType::STORAGE_BUFFER, // splits
    vk::DescriptorType::STORAGE_BUFFER, // zero table
    vk::DescriptorType::UNIFORM_BUFFER, // params
    vk::DescriptorType::STORAGE_IMAGE,  // output
];

/// The uniform block of `raycast.comp` (std140: every member a 16-byte vector).
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct Params {
    eye: [f32; 4],
    forward: [f32; 4],
    right: [f32; 4],
    up: [f32; 4],
    scale: [f32; 4],
    origin: [f32; 4],
    clip_lo: [f32; 4],
    clip_hi: [f32; 4],
    background: [f32; 4],
    light_dir: [f32; 4],
    light_colour: [f32; 4],
    cam: [f32; 4],
    optics: [f32; 4],
    shade: [f32; 4],
    shade2: [f32; 4],
    zero: [f32; 4],
    dims: [u32; 4],
    cells: [u32; 4],
    sample_lo: [u32; 4],
    sample_dims: [u32; 4],
    counts: [u32; 4],
    size: [u32; 4],
}

const PERSP: u32 = 1;
const ACCURATE: u32 = 2;
const SHADING: u32 = 4;
const CENTRAL: u32 = 8;
const PATTERN: u32 = 16;

fn v4(v: glam::Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

/// The compute ray caster: its pipeline, made once per context.
pub struct GpuRaycaster {
    device: Arc<Device>,
    pipeline: ComputePipeline,
    /// Seconds spent creating the pipeline (the first-frame cost).
    pub setup_seconds: f64,
}

/// The selection, packed for upload.
struct Packed {
    nodes: Vec<BonNode>,
    fits: Vec<NodeFit>,
    decisions: Vec<u32>,
    samples: Vec<f32>,
    sample_lo: [u32; 3],
    sample_dims: [u32; 3],
}

impl GpuRaycaster {
    pub fn new(ctx: &Context) -> Result<GpuRaycaster, GpuError> {
        let start = Instant::now();
        let pipeline = ComputePipeline::new(&ctx.device, super::shaders::RAYCAST_COMP, &BINDINGS, "raycast.comp")?;
        Ok(GpuRaycaster { device: ctx.device.clone(), pipeline, setup_seconds: start.elapsed().as_secs_f64() })
    }

    /// Renders the scene; returns the image and the seconds from upload to readback.
    pub fn render(&self, p: &Prepared) -> Result<(Framebuffer, f64), GpuError> {
        self.run(p, 0)
    }

    /// Writes each pixel's own coordinates `(i, j, 0, 1)`: proves alignment and orientation.
    pub fn test_pattern(&self, p: &Prepared) -> Result<Framebuffer, GpuError> {
        Ok(self.run(p, PATTERN)?.0)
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
        let packed = pack(p);
        let tf = &p.optics.tf;
        let xs: Vec<f32> = tf.breakpoints().to_vec();
        let rgba: Vec<[f32; 4]> = tf.points().iter().map(|q| [q[1], q[2], q[3], q[4]]).collect();
        let mut splits: Vec<f32> = xs.clone();
        if let Some(s) = &p.optics.shading {
            splits.extend(s.range);
        }
        splits.sort_by(f32::total_cmp);
        splits.dedup();
        let (lo, hi) = p.volume.range();
        let zero = ZeroTable::new(&tf.opacity(), lo, hi, 4096);
        let (zlo, zinv, prefix) = zero.parts();

        let params = self.params(p, &packed, xs.len(), splits.len(), prefix.len() - 1, zlo, zinv, extra_flags);
        let bufs = [
            Buffer::storage(dev, &packed.nodes, "nodes")?,
            Buffer::storage(dev, &packed.fits, "fits")?,
            Buffer::storage(dev, &packed.decisions, "decisions")?,
            Buffer::storage(dev, &packed.samples, "samples")?,
            Buffer::storage(dev, &xs, "tf x")?,
            Buffer::storage(dev, &rgba, "tf rgba")?,
            Buffer::storage(dev, &splits, "splits")?,
            Buffer::storage(dev, prefix, "zero table")?,
        ];
        let ubo = Buffer::uniform(dev, &params, "params")?;
        let extent = vk::Extent3D { width: w, height: h, depth: 1 };
        let image = Image::new(
            dev,
            vk::ImageType::TYPE_2D,
            extent,
            vk::Format::R32G32B32A32_SFLOAT,
            vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_SRC,
            "raycast image",
        )?;
        let readback = Readback::new(dev, w, h)?;
        let mut bindings: Vec<Binding> = bufs.iter().map(Binding::Storage).collect();
        bindings.push(Binding::Uniform(&ubo));
        bindings.push(Binding::StorageImage(&image));
        let set = DescriptorSet::new(dev, self.pipeline.set_layout, &bindings)?;

        let cmds = Commands::new(dev)?;
        let d = &dev.raw;
        use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
        image.barrier(
            cmds.cmd,
            (L::UNDEFINED, L::GENERAL),
            (A::empty(), A::SHADER_WRITE),
            (S::TOP_OF_PIPE, S::COMPUTE_SHADER),
        );
        unsafe {
            d.cmd_bind_pipeline(cmds.cmd, vk::PipelineBindPoint::COMPUTE, self.pipeline.raw);
            d.cmd_bind_descriptor_sets(
                cmds.cmd,
                vk::PipelineBindPoint::COMPUTE,
                self.pipeline.layout,
                0,
                &[set.raw],
                &[],
            );
            d.cmd_dispatch(cmds.cmd, w.div_ceil(8), h.div_ceil(8), 1);
        }
        image.barrier(
            cmds.cmd,
            (L::GENERAL, L::TRANSFER_SRC_OPTIMAL),
            (A::SHADER_WRITE, A::TRANSFER_READ),
            (S::COMPUTE_SHADER, S::TRANSFER),
        );
        readback.record(dev, cmds.cmd, &image);
        cmds.submit_and_wait()?;
        Ok((readback.framebuffer()?, start.elapsed().as_secs_f64()))
    }

    #[allow(clippy::too_many_arguments)]
    fn params(
        &self,
        p: &Prepared,
        k: &Packed,
        n_tf: usize,
        n_splits: usize,
        n_zero: usize,
        zlo: f32,
        zinv: f32,
        extra: u32,
    ) -> Params {
        let c = &p.camera;
        let mut flags = extra;
        if c.projection == crate::camera::Projection::Persp {
            flags |= PERSP;
        }
        if p.optics.integrator == Integrator::Accurate {
            flags |= ACCURATE;
        }
        let cells = p.tree.cells();
        let (mut clip_lo, mut clip_hi) = ([0.0f32; 3], cells.map(|c| c as f32));
        if let Some(cb) = &p.selection.params().clip {
            for a in 0..3 {
                clip_lo[a] = clip_lo[a].max(cb.lo[a]);
                clip_hi[a] = clip_hi[a].min(cb.hi[a]);
            }
        }
        let mut params = Params {
            eye: v4(c.eye, 0.0),
            forward: v4(c.forward, 0.0),
            right: v4(c.right, 0.0),
            up: v4(c.up, 0.0),
            scale: v4(p.world.scale, 0.0),
            origin: v4(p.world.origin, 0.0),
            clip_lo: [clip_lo[0], clip_lo[1], clip_lo[2], 0.0],
            clip_hi: [clip_hi[0], clip_hi[1], clip_hi[2], 0.0],
            background: [p.background[0], p.background[1], p.background[2], 0.0],
            cam: [c.half_height, c.near, c.far, c.width as f32 / c.height.max(1) as f32],
            optics: [p.optics.tolerance, p.optics.termination, p.scene.render.depth_cue, 0.0],
            zero: [zlo, zinv, 0.0, 0.0],
            dims: {
                let d = p.volume.dims();
                [d[0] as u32, d[1] as u32, d[2] as u32, 0]
            },
            cells: [cells[0], cells[1], cells[2], 0],
            sample_lo: [k.sample_lo[0], k.sample_lo[1], k.sample_lo[2], 0],
            sample_dims: [k.sample_dims[0], k.sample_dims[1], k.sample_dims[2], 0],
            counts: [n_tf as u32, n_splits as u32, n_zero as u32, 0],
            size: [c.width, c.height, 0, 0],
            ..Default::default()
        };
        if let Some(s) = &p.optics.shading {
            flags |= SHADING;
            if s.gradient == GradientSource::CentralDifference {
                flags |= CENTRAL;
            }
            params.light_dir = v4(s.light_dir, 0.0);
            params.light_colour = [s.light_colour[0], s.light_colour[1], s.light_colour[2], 0.0];
            params.shade = [s.ambient, s.diffuse, s.specular, s.shininess];
            params.shade2 = [s.opacity, s.range[0], s.range[1], s.min_gradient];
        }
        params.counts[3] = flags;
        params
    }
}

/// The reached nodes (re-indexed), and the block of samples the drawn cells read.
fn pack(p: &Prepared) -> Packed {
    let tree = &p.tree;
    let decisions = p.selection.decisions();
    let mut remap = vec![u32::MAX; decisions.len()];
    let mut n = 0u32;
    for (i, d) in decisions.iter().enumerate() {
        if *d != Decision::Unreached {
            remap[i] = n;
            n += 1;
        }
    }
    let (mut lo, mut hi) = ([u32::MAX; 3], [0u32; 3]);
    let mut nodes = Vec::with_capacity(n as usize);
    let mut fits = Vec::with_capacity(n as usize);
    let mut decs = Vec::with_capacity(n as usize);
    for (i, d) in decisions.iter().enumerate() {
        if *d == Decision::Unreached {
            continue;
        }
        let mut node = tree.nodes()[i];
        if node.level() >= 2 && *d == Decision::Descend {
            node.first_child = remap[node.first_child as usize];
        }
        let reads_cells = (*d == Decision::Descend && node.level() == 1) || *d == Decision::Cell;
        if reads_cells {
            for a in 0..3 {
                lo[a] = lo[a].min(node.lo[a]);
                hi[a] = hi[a].max(node.hi[a]);
            }
        }
        nodes.push(node);
        fits.push(tree.fits()[i]);
        decs.push(*d as u32);
    }
    let dims = p.volume.dims();
    if lo[0] == u32::MAX {
        return Packed { nodes, fits, decisions: decs, samples: vec![0.0], sample_lo: [0; 3], sample_dims: [1; 3] };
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
            samples.extend_from_slice(&frame[row..row + sd[0] as usize]);
        }
    }
    Packed { nodes, fits, decisions: decs, samples, sample_lo: lo, sample_dims: sd }
}
