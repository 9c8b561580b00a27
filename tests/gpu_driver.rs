//! The driver layer's raster path on its own, with validation on: premultiplied "over" blending in
//! submission order into an RGBA32F target, y orientation of the target, and a 3-D R16_UNORM texture
//! read through a 1-D colour table (what coherent projection and slicing are built on).

use ash::vk;
use bonvol::gpu::driver::{
    Binding, Blend, Buffer, Commands, DescriptorSet, GraphicsDesc, GraphicsPipeline, Image, Readback, RenderTarget,
    Sampler,
};
use bonvol::gpu::shaders::{BLEND_TEST_FRAG, BLEND_TEST_VERT};
use bonvol::gpu::{Context, ContextOptions};

const BINDINGS: [vk::DescriptorType; 3] = [
    vk::DescriptorType::STORAGE_BUFFER,
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
    vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
];

/// Draws `quads` (rect in pixels, premultiplied colour) into a `w × h` target; `lut_mode` samples the
/// 3-D texture slice `z` through the table instead.
fn draw(
    ctx: &Context,
    w: u32,
    h: u32,
    quads: &[[f32; 4]],
    lut_mode: Option<f32>,
    volume: &Image,
    lut: &Image,
) -> bonvol::framebuffer::Framebuffer {
    let dev = &ctx.device;
    let target = RenderTarget::new(dev, w, h, vk::Format::R32G32B32A32_SFLOAT, "test target").unwrap();
    let pipeline = GraphicsPipeline::new(
        dev,
        &GraphicsDesc {
            vert: BLEND_TEST_VERT,
            frag: BLEND_TEST_FRAG,
            bindings: &BINDINGS,
            push_constant_bytes: 16,
            topology: vk::PrimitiveTopology::TRIANGLE_STRIP,
            blend: Blend::Over,
            render_pass: target.render_pass,
            name: "blend test",
            constants: &[],
        },
    )
    .unwrap();
    let buf = Buffer::storage(dev, quads, "quads").unwrap();
    let nearest = Sampler::new(dev, vk::Filter::NEAREST, "nearest").unwrap();
    let set = DescriptorSet::new(
        dev,
        pipeline.set_layout,
        &[Binding::Storage(&buf), Binding::Sampled(volume, &nearest), Binding::Sampled(lut, &nearest)],
    )
    .unwrap();
    let readback = Readback::new(dev, w, h).unwrap();
    let mut cmds = Commands::new(dev).unwrap();
    target.begin(cmds.cmd, [0.0; 4]);
    let push: [f32; 4] = [w as f32, h as f32, lut_mode.unwrap_or(0.0), if lut_mode.is_some() { 1.0 } else { 0.0 }];
    unsafe {
        let d = &dev.raw;
        d.cmd_bind_pipeline(cmds.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.raw);
        d.cmd_bind_descriptor_sets(cmds.cmd, vk::PipelineBindPoint::GRAPHICS, pipeline.layout, 0, &[set.raw], &[]);
        let bytes: Vec<u8> = push.iter().flat_map(|v| v.to_le_bytes()).collect();
        d.cmd_push_constants(
            cmds.cmd,
            pipeline.layout,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            0,
            &bytes,
        );
        d.cmd_draw(cmds.cmd, 4, (quads.len() / 2) as u32, 0, 0);
    }
    target.end(cmds.cmd);
    readback.record(dev, cmds.cmd, &target.image);
    cmds.submit_and_wait().unwrap();
    readback.framebuffer().unwrap()
}

/// A 3-D R16_UNORM texture and a 1-D RGBA32F table, uploaded through staging buffers.
fn textures(ctx: &Context, texels: &[u16], extent: vk::Extent3D, lut: &[[f32; 4]]) -> (Image, Image) {
    let dev = &ctx.device;
    let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
    let vol = Image::new(dev, vk::ImageType::TYPE_3D, extent, vk::Format::R16_UNORM, usage, "volume").unwrap();
    let table = Image::table_1d(dev, lut.len() as u32, "lut").unwrap();
    let s1 = Buffer::staging(dev, texels, "staging").unwrap();
    let s2 = Buffer::staging(dev, lut, "staging").unwrap();
    let mut cmds = Commands::new(dev).unwrap();
    vol.record_upload(cmds.cmd, &s1);
    table.record_upload(cmds.cmd, &s2);
    cmds.submit_and_wait().unwrap();
    (vol, table)
}

fn context() -> Context {
    Context::new(&ContextOptions { validation: true, ..Default::default() }).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn over_blending_in_submission_order_and_upright_rows() {
    let ctx = context();
    let messages = ctx.messages();
    {
        let (vol, lut) = textures(&ctx, &[0; 8], vk::Extent3D { width: 2, height: 2, depth: 2 }, &[[0.0; 4]; 2]);
        let (a, b, c) = ([0.2, 0.1, 0.0, 0.5], [0.0, 0.3, 0.3, 0.6], [0.05, 0.05, 0.05, 0.1]);
        // Back to front: A over everything, then B on the left half, then C on the top two rows.
        let quads = [[0.0, 0.0, 8.0, 4.0], a, [0.0, 0.0, 4.0, 4.0], b, [0.0, 0.0, 8.0, 2.0], c];
        let fb = draw(&ctx, 8, 4, &quads, None, &vol, &lut);
        let over = |f: [f32; 4], d: [f32; 4]| [0, 1, 2, 3].map(|k| f[k] + (1.0 - f[3]) * d[k]);
        for j in 0..4 {
            for i in 0..8 {
                let mut want = a;
                if i < 4 {
                    want = over(b, want);
                }
                if j < 2 {
                    want = over(c, want);
                }
                let got = fb.get(i, j);
                for k in 0..4 {
                    assert!((got[k] - want[k]).abs() < 1e-6, "pixel ({i},{j}) channel {k}: {} vs {}", got[k], want[k]);
                }
            }
        }
    }
    drop(ctx);
    assert_eq!(messages.count(), 0, "{:#?}", messages.texts());
}

#[test]
fn texture_through_lookup_table() {
    let ctx = context();
    let messages = ctx.messages();
    {
        // 4×4×2 texels; texel (x, y, z) holds the centre of LUT entry 2x + 8y + ... (distinct per texel).
        let n = 64usize;
        let entry = |x: usize, y: usize, z: usize| x + 4 * y + 16 * z;
        let mut texels = Vec::new();
        for z in 0..2 {
            for y in 0..4 {
                for x in 0..4 {
                    let s = (entry(x, y, z) as f64 + 0.5) / n as f64;
                    texels.push((s * 65535.0).round() as u16);
                }
            }
        }
        let lut: Vec<[f32; 4]> = (0..n).map(|k| [k as f32 / n as f32, 1.0 - k as f32 / n as f32, 0.5, 1.0]).collect();
        let (vol, table) = textures(&ctx, &texels, vk::Extent3D { width: 4, height: 4, depth: 2 }, &lut);
        for z in 0..2 {
            let fb = draw(&ctx, 4, 4, &[[0.0, 0.0, 4.0, 4.0], [0.0; 4]], Some(0.25 + 0.5 * z as f32), &vol, &table);
            for y in 0..4 {
                for x in 0..4 {
                    assert_eq!(fb.get(x as u32, y as u32), lut[entry(x, y, z)], "texel ({x},{y},{z})");
                }
            }
        }
    }
    drop(ctx);
    assert_eq!(messages.count(), 0, "{:#?}", messages.texts());
}

/// Validation includes synchronisation validation: two copies into one buffer with no barrier
/// between them are reported as a write-after-write hazard (and a reused command buffer records
/// cleanly again after its submission finished).
#[test]
fn a_missing_barrier_is_reported() {
    let ctx = context();
    let dev = &ctx.device;
    let usage = vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST;
    let location = gpu_allocator::MemoryLocation::GpuOnly;
    let (src, dst) = (
        Buffer::new(dev, 256, usage, location, "hazard src").unwrap(),
        Buffer::new(dev, 256, usage, location, "hazard dst").unwrap(),
    );
    let mut cmds = Commands::new(dev).unwrap();
    let region = [vk::BufferCopy { src_offset: 0, dst_offset: 0, size: 256 }];
    unsafe {
        dev.raw.cmd_copy_buffer(cmds.cmd, src.raw, dst.raw, &region);
        dev.raw.cmd_copy_buffer(cmds.cmd, src.raw, dst.raw, &region);
    }
    cmds.submit_and_wait().unwrap();
    let texts = ctx.messages().texts();
    assert!(texts.iter().any(|t| t.contains("SYNC-HAZARD-WRITE-AFTER-WRITE")), "{texts:#?}");
    let seen = texts.len();
    cmds.restart().unwrap();
    unsafe { dev.raw.cmd_copy_buffer(cmds.cmd, src.raw, dst.raw, &region) };
    cmds.submit_and_wait().unwrap();
    assert_eq!(ctx.messages().texts().len(), seen, "{:#?}", ctx.messages().texts());
}

/// The pipeline cache is written to the folder it is given when the device closes (the driver's
/// header: its length, version 1, vendor and device ids) and read back by the next device
/// without complaint.
#[test]
fn the_pipeline_cache_is_kept_on_disk() {
    let dir = tempfile::tempdir().unwrap();
    let open = || {
        let opts = ContextOptions { validation: true, cache_dir: Some(dir.path().to_path_buf()), ..Default::default() };
        Context::new(&opts).unwrap_or_else(|e| panic!("{e}"))
    };
    let ctx = open();
    let props = unsafe { ctx.device.instance().raw.get_physical_device_properties(ctx.device.physical) };
    let (vol, lut) = textures(&ctx, &[0u16; 8], vk::Extent3D { width: 2, height: 2, depth: 2 }, &[[0.0; 4]; 2]);
    draw(&ctx, 4, 4, &[[0.0, 0.0, 4.0, 4.0], [0.5, 0.5, 0.5, 0.5]], None, &vol, &lut);
    drop((vol, lut));
    let messages = ctx.messages();
    drop(ctx);
    let files: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().path()).collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let data = std::fs::read(&files[0]).unwrap();
    let word = |k: usize| u32::from_le_bytes(data[4 * k..4 * k + 4].try_into().unwrap());
    assert!(data.len() >= 32 && word(0) >= 32 && word(1) == 1, "{} bytes", data.len());
    assert_eq!((word(2), word(3)), (props.vendor_id, props.device_id));
    let again = open();
    let messages_again = again.messages();
    drop(again);
    assert_eq!(messages.count() + messages_again.count(), 0, "{:#?}", messages.texts());
}
