//! A compute pipeline with its set layout and pipeline layout (one descriptor set, push constants
//! none: parameters go in a uniform buffer).

use super::{descriptor, Device, ShaderModule};
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct ComputePipeline {
    device: Arc<Device>,
    pub set_layout: vk::DescriptorSetLayout,
    pub layout: vk::PipelineLayout,
    pub raw: vk::Pipeline,
}

impl ComputePipeline {
    /// A pipeline running `main` of `spirv`, with bindings `0..n` of the given kinds.
    pub fn new(
        device: &Arc<Device>,
        spirv: &[u8],
        bindings: &[vk::DescriptorType],
        name: &str,
    ) -> Result<ComputePipeline, GpuError> {
        let module = ShaderModule::new(device, spirv, name)?;
        let set_layout = descriptor::layout(device, bindings, vk::ShaderStageFlags::COMPUTE)?;
        let mut p = ComputePipeline {
            device: device.clone(),
            set_layout,
            layout: vk::PipelineLayout::null(),
            raw: vk::Pipeline::null(),
        };
        let layouts = [set_layout];
        let info = vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts);
        p.layout = unsafe { device.raw.create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")?;
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module.raw)
            .name(c"main");
        let info = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(p.layout)];
        p.raw = unsafe { device.raw.create_compute_pipelines(vk::PipelineCache::null(), &info, None) }
            .map_err(|(_, e)| e)
            .vk("vkCreateComputePipelines")?[0];
        device.name(p.raw, name);
        Ok(p)
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        unsafe {
            self.device.raw.destroy_pipeline(self.raw, None);
            self.device.raw.destroy_pipeline_layout(self.layout, None);
            self.device.raw.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
