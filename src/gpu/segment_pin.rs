//! The GLSL optical model on single segments (`shaders/segment_pin.comp`): what tests use to pin
//! `shaders/include/optics.glsl` to [`crate::optics::Optics::integrate`] segment by segment, where
//! image comparisons would average a wrong term away.

use super::driver::{Binding, Buffer, Commands, ComputePipeline, Context, DescriptorSet, Device};
use super::optics_data::{Params, TfBuffers};
use super::GpuError;
use crate::optics::Rgba;
use crate::scene::Prepared;
use ash::vk;
use std::sync::Arc;

const BINDINGS: [vk::DescriptorType; 6] = [
    vk::DescriptorType::UNIFORM_BUFFER, // params
    vk::DescriptorType::UNIFORM_BUFFER, // tf x
    vk::DescriptorType::UNIFORM_BUFFER, // tf rgba
    vk::DescriptorType::UNIFORM_BUFFER, // splits
    vk::DescriptorType::STORAGE_BUFFER, // segments
    vk::DescriptorType::STORAGE_BUFFER, // results
];

/// One segment as the shader reads it: a trilinear patch seen from `u0` to `u0 + du` (local
/// coordinates), `length` voxel units long.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PinSegment {
    pub corners: [f32; 8],
    /// `u0` and the length.
    pub u0_length: [f32; 4],
    pub du: [f32; 4],
    pub inv_extent: [f32; 4],
}

/// The harness's pipeline.
pub struct SegmentPin {
    device: Arc<Device>,
    pipeline: ComputePipeline,
}

impl SegmentPin {
    pub fn new(ctx: &Context) -> Result<SegmentPin, GpuError> {
        let pipeline =
            ComputePipeline::new(&ctx.device, super::shaders::SEGMENT_PIN_COMP, &BINDINGS, &[], "segment_pin.comp")?;
        Ok(SegmentPin { device: ctx.device.clone(), pipeline })
    }

    /// Each segment's premultiplied colour and opacity, integrated on the device with the optics of
    /// `p` (its transfer function, integrator, tolerance and termination; view along +z).
    pub fn integrate(&self, p: &Prepared, segments: &[PinSegment]) -> Result<Vec<Rgba>, GpuError> {
        let dev = &self.device;
        let tf = TfBuffers::new(dev, p)?;
        let mut params = Params::new(p, &tf);
        params.size = [segments.len() as u32, 1, 0, 0];
        let ubo = Buffer::uniform(dev, &params, "params")?;
        let input = Buffer::storage(dev, segments, "segments")?;
        let output = Buffer::storage(dev, &vec![[0.0f32; 4]; segments.len()], "results")?;
        let bindings = [
            [Binding::Uniform(&ubo)].as_slice(),
            &tf.bindings(),
            &[Binding::Storage(&input), Binding::Storage(&output)],
        ]
        .concat();
        let set = DescriptorSet::new(dev, self.pipeline.set_layout, &bindings)?;
        let mut cmds = Commands::new(dev)?;
        let to_host = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::SHADER_WRITE)
            .dst_access_mask(vk::AccessFlags::HOST_READ);
        self.pipeline.record_dispatch(cmds.cmd, &set, [(segments.len() as u32).div_ceil(64), 1, 1]);
        // SAFETY: `cmds.cmd` is recording.
        unsafe {
            dev.raw.cmd_pipeline_barrier(
                cmds.cmd,
                vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::PipelineStageFlags::HOST,
                vk::DependencyFlags::empty(),
                &[to_host],
                &[],
                &[],
            );
        }
        cmds.submit_and_wait()?;
        let bytes = &output.read()?[..segments.len() * 16];
        Ok(bytes
            .chunks_exact(16)
            .map(|c| {
                let f = |k: usize| f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]]);
                Rgba { rgb: [f(0), f(1), f(2)], alpha: f(3) }
            })
            .collect())
    }
}
