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
//! Bricking: the volume is split when it exceeds `maxImageDimension3D` or the texture budget; each
//! brick's texture holds its cells' samples plus one more on every side for filtering, and for
//! pre-integration as many more as a slab reaches along the steepest ray (so its middle and back
//! samples never read past it), its slices are clipped to its cells, and bricks are drawn back to
//! front. Bricks whose samples are all transparent are skipped. Slicing has no error control:
//! it draws every brick at full resolution (see the issue notes for why coarse mip levels are not
//! used).

use super::driver::{
    as_bytes, Binding, Blend, Buffer, Commands, Context, DescriptorSet, GraphicsDesc, GraphicsPipeline, Image,
    Readback, RenderTarget, Sampler,
};
use super::GpuError;
use crate::camera::Projection;
use crate::framebuffer::Framebuffer;
use crate::optics::{Integrator, Optics};
use crate::scene::Prepared;
use ash::vk;
use glam::Vec3;
use std::time::Instant;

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
    /// Number of slices across the volume's depth; `None` = twice the samples along the long diagonal.
    pub slices: Option<u32>,
    /// Largest texture per brick, MiB.
    pub budget_mib: Option<f64>,
}

impl Default for SliceOptions {
    fn default() -> Self {
        SliceOptions { texture: TextureFormat::R12, classify: Classify::Post, slices: None, budget_mib: None }
    }
}

/// Where the time of one slicing frame went.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct SliceTimes {
    pub upload_seconds: f64,
    pub table_seconds: f64,
    /// Slice geometry, pipeline, drawing and readback (includes `pipeline_seconds`).
    pub draw_seconds: f64,
    /// Creating the graphics pipeline (the first-frame cost).
    pub pipeline_seconds: f64,
    pub bricks: usize,
    pub bricks_skipped: usize,
    pub slices: u32,
}

const LUT_SIZE: usize = 4096;
const PREINT_SIZE: usize = 1024;

/// The uniform block of `slice.vert` / `slice.frag` (std140).
#[repr(C)]
#[derive(Clone, Copy)]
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
}

/// A brick: cells `[lo, hi)`, its texture's samples `[tex_lo, tex_lo + tex_dims)`.
#[derive(Debug, Clone, Copy)]
struct Brick {
    lo: [u32; 3],
    hi: [u32; 3],
    tex_lo: [u32; 3],
    tex_dims: [u32; 3],
}

/// Renders the scene by slicing; returns the image and its timings.
pub fn render(ctx: &Context, p: &Prepared, opts: &SliceOptions) -> Result<(Framebuffer, SliceTimes), GpuError> {
    if p.optics.shading.is_some() {
        return Err(GpuError::Refused("slicing does not shade (paper §6); use --shading off or a ray caster".into()));
    }
    let dev = &ctx.device;
    let mut times = SliceTimes::default();
    let start = Instant::now();
    let (format, texel_bytes) = match (opts.classify, opts.texture) {
        (Classify::Pre, _) => (vk::Format::R32G32B32A32_SFLOAT, 16),
        (_, TextureFormat::R8) => (vk::Format::R8_UNORM, 1),
        (_, TextureFormat::R12 | TextureFormat::R16) => (vk::Format::R16_UNORM, 2),
        (_, TextureFormat::R32F) => (vk::Format::R32_SFLOAT, 4),
    };
    let features = unsafe { dev.instance().raw.get_physical_device_format_properties(dev.physical, format) }
        .optimal_tiling_features;
    if !features.contains(vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR) {
        return Err(GpuError::Unsupported(format!("{format:?} textures cannot be sampled with linear filtering here")));
    }
    let (lo, hi) = p.volume.range();
    let span = if hi > lo { hi - lo } else { 1.0 };
    let bricks = bricks(p, texel_bytes, dev.limits.max_image_dimension3_d, opts.budget_mib, border(p, opts));
    let opacity = p.optics.tf.opacity();
    let frame = p.samples();
    let dims = p.volume.dims();
    // Textures for the bricks that are not transparent throughout.
    let mut resident = Vec::new();
    let mut staging = Vec::new();
    let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
    for b in &bricks {
        let mut values = Vec::with_capacity((b.tex_dims[0] * b.tex_dims[1] * b.tex_dims[2]) as usize);
        for z in b.tex_lo[2]..b.tex_lo[2] + b.tex_dims[2] {
            for y in b.tex_lo[1]..b.tex_lo[1] + b.tex_dims[1] {
                let row = b.tex_lo[0] as usize + dims[0] * (y as usize + dims[1] * z as usize);
                values.extend_from_slice(&frame[row..row + b.tex_dims[0] as usize]);
            }
        }
        let (vmin, vmax) = values.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, c), &v| (a.min(v), c.max(v)));
        if opacity.is_zero_over(vmin, vmax) {
            times.bricks_skipped += 1;
            continue;
        }
        let bytes = texels(&values, opts, &p.optics, lo, span);
        let s = Buffer::staging(dev, &bytes, "brick staging")?;
        // Every axis has at least two samples, so this is a 3-D image.
        let extent = vk::Extent3D { width: b.tex_dims[0], height: b.tex_dims[1], depth: b.tex_dims[2] };
        resident.push((*b, Image::new(dev, vk::ImageType::TYPE_3D, extent, format, usage, "brick")?));
        staging.push(s);
    }
    times.bricks = resident.len();
    // Tables: the 1-D post-classification table and the 2-D pre-integrated one (or 1-texel stand-ins).
    let t0 = Instant::now();
    let spacing = slice_spacing(p, opts);
    let lut: Vec<[f32; 4]> = if opts.classify == Classify::Post {
        (0..LUT_SIZE).map(|k| p.optics.tf.eval(lo + span * k as f32 / (LUT_SIZE - 1) as f32)).collect()
    } else {
        vec![[0.0; 4]]
    };
    let table: Vec<[f32; 4]> = if opts.classify == Classify::Preint {
        // For a quarter slab: each fragment looks up its slab's four quarters. Fast: 1024² entries
        // are a million segments, seconds with the accurate integrator, rebuilt every frame (#16).
        p.optics.preintegrated_table(lo, span, 0.25 * spacing.0, PREINT_SIZE, Integrator::Fast)
    } else {
        vec![[0.0; 4]]
    };
    let n_table = if opts.classify == Classify::Preint { PREINT_SIZE as u32 } else { 1 };
    times.table_seconds = t0.elapsed().as_secs_f64();
    let lut_img = Image::table_1d(dev, lut.len() as u32, "lut")?;
    let table_img = Image::new(
        dev,
        vk::ImageType::TYPE_2D,
        vk::Extent3D { width: n_table, height: n_table, depth: 1 },
        vk::Format::R32G32B32A32_SFLOAT,
        usage,
        "preint",
    )?;
    let lut_staging = Buffer::staging(dev, &lut, "lut staging")?;
    let table_staging = Buffer::staging(dev, &table, "table staging")?;
    let cmds = Commands::new(dev)?;
    for ((_, img), s) in resident.iter().zip(&staging) {
        img.record_upload(cmds.cmd, s);
    }
    lut_img.record_upload(cmds.cmd, &lut_staging);
    table_img.record_upload(cmds.cmd, &table_staging);
    cmds.submit_and_wait()?;
    drop(staging);
    times.upload_seconds = start.elapsed().as_secs_f64() - times.table_seconds;

    // Geometry: for each brick back to front, its slices back to front.
    let t_draw = Instant::now();
    let (spacing, n_slices) = spacing;
    times.slices = n_slices;
    let cam = &p.camera;
    let order_key = |b: &Brick| -> f32 {
        let c = p.world.to_world(
            Vec3::new((b.lo[0] + b.hi[0]) as f32, (b.lo[1] + b.hi[1]) as f32, (b.lo[2] + b.hi[2]) as f32) * 0.5,
        );
        match cam.projection {
            Projection::Ortho => (c - cam.eye).dot(cam.forward),
            Projection::Persp => (c - cam.eye).length(),
        }
    };
    resident.sort_by(|a, b| order_key(&b.0).total_cmp(&order_key(&a.0)));
    let vbox = volume_box(p);
    let (d_min, d_max) = depth_range(p, &vbox);
    let mut verts: Vec<[f32; 4]> = Vec::new();
    let mut draws = Vec::new();
    for (b, _) in &resident {
        // Where a brick face is a face of the volume, its polygons reach one spacing past it: a ray
        // whose first or last slab only partly overlaps the volume still gets that slab's fragment
        // (the shader cuts the slab at the box). Inner faces stay exact, so bricks never overlap.
        let mut bbox = clip_box(p, b);
        for a in 0..3 {
            if bbox.0[a] <= vbox.0[a] {
                bbox.0[a] -= spacing;
            }
            if bbox.1[a] >= vbox.1[a] {
                bbox.1[a] += spacing;
            }
        }
        let first = verts.len();
        // Post/pre classification samples each slab at its middle; pre-integration at its front
        // face (the back sample lies one spacing farther), so its slabs start one spacing in.
        let offset = if opts.classify == Classify::Preint { 1.0 } else { 0.5 };
        for k in 0..n_slices {
            let d = d_max - (k as f32 + offset) * spacing;
            if d < d_min - 1e-4 * spacing {
                break;
            }
            let poly = slice_polygon(cam.eye + cam.forward * d, cam.forward, cam.right, &bbox);
            for t in 1..poly.len().saturating_sub(1) {
                for v in [poly[0], poly[t], poly[t + 1]] {
                    verts.push([v.x, v.y, v.z, 1.0]);
                }
            }
        }
        draws.push((first as u32, (verts.len() - first) as u32));
    }
    let (w, h) = (cam.width, cam.height);
    let target = RenderTarget::new(dev, w, h, vk::Format::R32G32B32A32_SFLOAT, "slicing target")?;
    let kinds = [
        vk::DescriptorType::STORAGE_BUFFER,
        vk::DescriptorType::UNIFORM_BUFFER,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
    ];
    // The classification, as the fragment shader's specialization constant.
    let classify = match opts.classify {
        Classify::Pre => 0,
        Classify::Post => 1,
        Classify::Preint => 2,
    };
    let t_pipe = Instant::now();
    let pipeline = GraphicsPipeline::new(
        dev,
        &GraphicsDesc {
            vert: super::shaders::SLICE_VERT,
            frag: super::shaders::SLICE_FRAG,
            bindings: &kinds,
            push_constant_bytes: 32,
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            blend: Blend::Over,
            render_pass: target.render_pass,
            name: "slicing",
            constants: &[classify],
        },
    )?;
    times.pipeline_seconds = t_pipe.elapsed().as_secs_f64();
    let vbuf = Buffer::storage(dev, &verts, "slice vertices")?;
    let params = Params {
        view_proj: cam.view_projection().to_cols_array(),
        origin: p.world.origin.extend(0.0).to_array(),
        scale: p.world.scale.extend(0.0).to_array(),
        eye: cam.eye.extend(0.0).to_array(),
        forward: cam.forward.extend(0.0).to_array(),
        slab: [spacing, 1.0 / n_table as f32, n_table as f32, 0.0],
        mode: [u32::from(cam.projection == Projection::Persp), 0, 0, 0],
        box_lo: vbox.0.extend(0.0).to_array(),
        box_hi: vbox.1.extend(0.0).to_array(),
    };
    let ubo = Buffer::uniform(dev, &params, "slice params")?;
    let linear = Sampler::new(dev, vk::Filter::LINEAR, "linear")?;
    let sets: Vec<DescriptorSet> = resident
        .iter()
        .map(|(_, img)| {
            DescriptorSet::new(
                dev,
                pipeline.set_layout,
                &[
                    Binding::Storage(&vbuf),
                    Binding::Uniform(&ubo),
                    Binding::Sampled(img, &linear),
                    Binding::Sampled(&lut_img, &linear),
                    Binding::Sampled(&table_img, &linear),
                ],
            )
        })
        .collect::<Result<_, _>>()?;
    let readback = Readback::new(dev, w, h)?;
    let cmds = Commands::new(dev)?;
    target.begin(cmds.cmd, [0.0; 4]);
    let d = &dev.raw;
    unsafe { d.cmd_bind_pipeline(cmds.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.raw) };
    for (((b, _), set), &(first, count)) in resident.iter().zip(&sets).zip(&draws) {
        if count == 0 {
            continue;
        }
        let push = [
            b.tex_lo[0] as f32,
            b.tex_lo[1] as f32,
            b.tex_lo[2] as f32,
            0.0,
            b.tex_dims[0] as f32,
            b.tex_dims[1] as f32,
            b.tex_dims[2] as f32,
            0.0,
        ];
        // SAFETY: recording; every resource outlives the submission below.
        unsafe {
            d.cmd_bind_descriptor_sets(cmds.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.layout, 0, &[set.raw], &[]);
            d.cmd_push_constants(
                cmds.cmd,
                pipeline.layout,
                vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
                0,
                as_bytes(&push),
            );
            d.cmd_draw(cmds.cmd, count, 1, first, 0);
        }
    }
    target.end(cmds.cmd);
    readback.record(dev, cmds.cmd, &target.image);
    cmds.submit_and_wait()?;
    let mut fb = readback.framebuffer()?;
    fb.clamp_blending(true);
    fb.composite_over(p.background);
    times.draw_seconds = t_draw.elapsed().as_secs_f64();
    Ok((fb, times))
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
fn border(p: &Prepared, opts: &SliceOptions) -> u32 {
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
    let reach = slice_spacing(p, opts).0 / cos / p.world.scale.min_element();
    1 + reach.ceil() as u32
}

/// Bricks over the cells, each texture `border` samples wider on every side: the whole volume
/// unless a texture would exceed the device limit or budget.
fn bricks(p: &Prepared, texel_bytes: u64, max_dim: u32, budget_mib: Option<f64>, border: u32) -> Vec<Brick> {
    let cells = p.tree.cells();
    let dims = p.volume.dims().map(|d| d as u32);
    let budget = budget_mib.map(|m| (m * 1024.0 * 1024.0) as u64);
    let mut size = cells;
    loop {
        let tex = size.map(|s| s + 1 + 2 * border);
        let bytes = tex.iter().map(|&t| t as u64).product::<u64>() * texel_bytes;
        let too_big = tex.iter().any(|&t| t > max_dim) || budget.is_some_and(|b| bytes > b);
        if !too_big || size.iter().all(|&s| s <= 1) {
            break;
        }
        let a = (0..3).max_by_key(|&a| size[a]).expect("three axes");
        size[a] = size[a].div_ceil(2);
    }
    let mut out = Vec::new();
    for z in (0..cells[2]).step_by(size[2] as usize) {
        for y in (0..cells[1]).step_by(size[1] as usize) {
            for x in (0..cells[0]).step_by(size[0] as usize) {
                let lo = [x, y, z];
                let hi = [0, 1, 2].map(|a| (lo[a] + size[a]).min(cells[a]));
                let tex_lo = lo.map(|l| l.saturating_sub(border));
                let tex_hi = [0, 1, 2].map(|a| (hi[a] + border).min(dims[a] - 1));
                out.push(Brick { lo, hi, tex_lo, tex_dims: [0, 1, 2].map(|a| tex_hi[a] - tex_lo[a] + 1) });
            }
        }
    }
    out
}

/// The volume's box in world space, cut by the clip box.
fn volume_box(p: &Prepared) -> (Vec3, Vec3) {
    let (lo, hi) = p.clipped_box();
    (p.world.to_world(lo), p.world.to_world(hi))
}

/// A brick's cells in world space, cut by the clip box.
fn clip_box(p: &Prepared, b: &Brick) -> (Vec3, Vec3) {
    let (vlo, vhi) = volume_box(p);
    let lo = p.world.to_world(Vec3::new(b.lo[0] as f32, b.lo[1] as f32, b.lo[2] as f32));
    let hi = p.world.to_world(Vec3::new(b.hi[0] as f32, b.hi[1] as f32, b.hi[2] as f32));
    (lo.max(vlo), hi.min(vhi))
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

/// Slice spacing (voxel units) and count across the volume's depth.
fn slice_spacing(p: &Prepared, opts: &SliceOptions) -> (f32, u32) {
    let (d_min, d_max) = depth_range(p, &volume_box(p));
    let depth = (d_max - d_min).max(1e-6);
    let n = opts.slices.unwrap_or_else(|| {
        let d = p.volume.dims().map(|n| n as f32);
        (2.0 * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()).ceil() as u32
    });
    let n = n.max(1);
    (depth / n as f32, n)
}

/// The polygon where the plane through `point` with normal `n` cuts the box, ordered around its
/// centre (3 to 6 vertices, or none).
pub fn slice_polygon(point: Vec3, n: Vec3, axis: Vec3, (lo, hi): &(Vec3, Vec3)) -> Vec<Vec3> {
    let corner = |k: usize| {
        Vec3::new(
            if k & 1 != 0 { hi.x } else { lo.x },
            if k & 2 != 0 { hi.y } else { lo.y },
            if k & 4 != 0 { hi.z } else { lo.z },
        )
    };
    let mut pts: Vec<Vec3> = Vec::with_capacity(6);
    for a in 0..8usize {
        for bit in [1usize, 2, 4] {
            if a & bit != 0 {
                continue;
            }
            let (p0, p1) = (corner(a), corner(a | bit));
            let (d0, d1) = ((p0 - point).dot(n), (p1 - point).dot(n));
            if (d0 <= 0.0 && d1 > 0.0) || (d0 > 0.0 && d1 <= 0.0) {
                let t = d0 / (d0 - d1);
                pts.push(p0 + (p1 - p0) * t);
            }
        }
    }
    if pts.len() < 3 {
        return Vec::new();
    }
    let c = pts.iter().copied().sum::<Vec3>() / pts.len() as f32;
    let u = axis.normalize();
    let v = n.cross(u);
    pts.sort_by(|a, b| {
        let (da, db) = (*a - c, *b - c);
        da.dot(v).atan2(da.dot(u)).total_cmp(&db.dot(v).atan2(db.dot(u)))
    });
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slice_polygons_of_a_cube() {
        let b = (Vec3::splat(-1.0), Vec3::splat(1.0));
        // Axis-aligned cut: a square.
        assert_eq!(slice_polygon(Vec3::ZERO, Vec3::Z, Vec3::X, &b).len(), 4);
        // Through the centre along the diagonal: a hexagon; near a corner: a triangle.
        let n = Vec3::ONE.normalize();
        assert_eq!(slice_polygon(Vec3::ZERO, n, Vec3::X.cross(n), &b).len(), 6);
        assert_eq!(slice_polygon(n * 1.6, n, Vec3::X.cross(n), &b).len(), 3);
        assert!(slice_polygon(Vec3::splat(5.0), Vec3::Z, Vec3::X, &b).is_empty());
    }
}
