//! The optical model's data as the shaders see it: the `std140` parameter block that
//! `shaders/include/params.glsl` declares (shared by the compute ray caster and the projection
//! vertex shader, so both read camera, optics and shading from one layout), and the transfer-function
//! buffers `shaders/include/optics.glsl` reads.

use super::driver::{as_bytes, Buffer, Device};
use super::GpuError;
use crate::camera::Projection;
use crate::optics::{GradientSource, Integrator};
use crate::scene::Prepared;
use glam::Vec3;
use std::sync::Arc;

/// `Params` of `shaders/include/params.glsl` (std140: every member a 16-byte vector).
#[repr(C)]
#[derive(Clone, Copy, Default)]
pub(super) struct Params {
    pub eye: [f32; 4],
    pub forward: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    pub scale: [f32; 4],
    pub origin: [f32; 4],
    pub clip_lo: [f32; 4],
    pub clip_hi: [f32; 4],
    pub background: [f32; 4],
    pub light_dir: [f32; 4],
    pub light_colour: [f32; 4],
    pub cam: [f32; 4],
    pub optics: [f32; 4],
    pub shade: [f32; 4],
    pub shade2: [f32; 4],
    pub dims: [u32; 4],
    pub cells: [u32; 4],
    pub sample_lo: [u32; 4],
    pub sample_dims: [u32; 4],
    pub counts: [u32; 4],
    pub size: [u32; 4],
    pub view_proj: [f32; 16],
}

/// Bits of `counts.w`, the modes `shaders/include/params.glsl` names `MODE_*` (and compiles in where
/// a pipeline specialises them).
pub mod modes {
    pub const PERSP: u32 = 1;
    pub const ACCURATE: u32 = 2;
    pub const SHADING: u32 = 4;
    pub const CENTRAL: u32 = 8;
    /// The ray caster writes each pixel's coordinates.
    pub const PATTERN: u32 = 16;
    /// Projection passes the model and the entry and exit points on instead of a colour.
    pub const PREINT: u32 = 32;
}
use modes::{ACCURATE, CENTRAL, PERSP, SHADING};

fn v4(v: Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

impl Params {
    /// Camera, clip box, optics and shading of the scene; the renderer fills its own fields
    /// (the uploaded sample block) after.
    pub fn new(p: &Prepared, tf: &TfBuffers) -> Params {
        let c = &p.camera;
        let mut flags = 0;
        if c.projection == Projection::Persp {
            flags |= PERSP;
        }
        if p.optics.integrator != Integrator::Paper {
            flags |= ACCURATE;
        }
        let cells = p.tree.cells();
        let (clip_lo, clip_hi) = p.clipped_box();
        let d = p.volume.dims();
        let mut params = Params {
            eye: v4(c.eye, 0.0),
            forward: v4(c.forward, 0.0),
            right: v4(c.right, 0.0),
            up: v4(c.up, 0.0),
            scale: v4(p.world.scale, 0.0),
            origin: v4(p.world.origin, 0.0),
            clip_lo: v4(clip_lo, 0.0),
            clip_hi: v4(clip_hi, 0.0),
            background: [p.background[0], p.background[1], p.background[2], 0.0],
            cam: [c.half_height, c.near, c.far, c.width as f32 / c.height.max(1) as f32],
            optics: [
                p.optics.bisection_tolerance(),
                p.optics.termination,
                p.scene.render.depth_cue,
                crate::optics::MAX_DEPTH as f32,
            ],
            dims: [d[0] as u32, d[1] as u32, d[2] as u32, 0],
            cells: [cells[0], cells[1], cells[2], 0],
            counts: [tf.points, tf.splits_len, 0, 0],
            size: [c.width, c.height, 0, 0],
            view_proj: c.view_projection().to_cols_array(),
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

/// The most transfer-function points and split points the shaders' uniform blocks hold
/// (`shaders/include/tf_block.glsl`; each block within the 16 KiB every device allows).
pub const TF_POINTS_MAX: usize = 1024;
pub const TF_SPLITS_MAX: usize = 1028;

/// The transfer function as `optics.glsl` reads it (`shaders/include/tf_block.glsl`): breakpoints,
/// colour and opacity at them, and the integrator's split points (breakpoints plus the shading
/// range's ends), each a device-local uniform buffer of the block's full size.
pub(super) struct TfBuffers {
    pub x: Buffer,
    pub rgba: Buffer,
    pub splits: Buffer,
    pub points: u32,
    pub splits_len: u32,
}

impl TfBuffers {
    pub fn new(dev: &Arc<Device>, p: &Prepared) -> Result<TfBuffers, GpuError> {
        let tf = &p.optics.tf;
        let splits = p.optics.splits();
        let (points, splits_len) = (tf.breakpoints().len(), splits.len());
        if points > TF_POINTS_MAX || splits_len > TF_SPLITS_MAX {
            return Err(GpuError::Unsupported(format!(
                "the transfer function has {points} points; the GPU methods take at most {TF_POINTS_MAX}, use --method cpu"
            )));
        }
        let mut xs = vec![0.0f32; TF_POINTS_MAX];
        xs[..points].copy_from_slice(tf.breakpoints());
        let mut rgba = vec![[0.0f32; 4]; TF_POINTS_MAX];
        for (slot, q) in rgba.iter_mut().zip(tf.points()) {
            *slot = [q[1], q[2], q[3], q[4]];
        }
        let mut split_block = vec![0.0f32; TF_SPLITS_MAX];
        split_block[..splits_len].copy_from_slice(splits);
        let data = [(as_bytes(&xs), "tf x"), (as_bytes(&rgba), "tf rgba"), (as_bytes(&split_block), "splits")];
        let [x, rgba, splits]: [Buffer; 3] =
            Buffer::device_uniform(dev, &data)?.try_into().unwrap_or_else(|_| unreachable!("three buffers"));
        Ok(TfBuffers { points: points as u32, splits_len: splits_len as u32, x, rgba, splits })
    }

    /// The three blocks' bindings, in order.
    pub fn bindings(&self) -> [super::driver::Binding<'_>; 3] {
        [&self.x, &self.rgba, &self.splits].map(super::driver::Binding::Uniform)
    }
}
