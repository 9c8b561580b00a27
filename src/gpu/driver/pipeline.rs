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

/// Constants `constant_id` 0, 1, … at 4-byte steps.
fn specialization_entries(constants: &[u32]) -> Vec<vk::SpecializationMapEntry> {
    (0..constants.len() as u32).map(|i| vk::SpecializationMapEntry { constant_id: i, offset: 4 * i, size: 4 }).collect()
}

impl ComputePipeline {
    /// A pipeline running `main` of `spirv`, with bindings `0..n` of the given kinds and its
    /// specialization constants `constant_id` 0, 1, … set to `constants` (32-bit each).
    pub fn new(
        device: &Arc<Device>,
        spirv: &[u8],
        bindings: &[vk::DescriptorType],
        constants: &[u32],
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
        let entries = specialization_entries(constants);
        let specialization = vk::SpecializationInfo::default().map_entries(&entries).data(super::as_bytes(constants));
        let stage = vk::PipelineShaderStageCreateInfo::default()
            .stage(vk::ShaderStageFlags::COMPUTE)
            .module(module.raw)
            .name(c"main")
            .specialization_info(&specialization);
        let info = [vk::ComputePipelineCreateInfo::default().stage(stage).layout(p.layout)];
        p.raw = unsafe { device.raw.create_compute_pipelines(device.pipeline_cache(), &info, None) }
            .map_err(|(_, e)| e)
            .vk("vkCreateComputePipelines")?[0];
        device.name(p.raw, name);
        Ok(p)
    }

    /// Records binding this pipeline and `set`, then a dispatch of `groups` workgroups.
    pub fn record_dispatch(&self, cmd: vk::CommandBuffer, set: &super::DescriptorSet, groups: [u32; 3]) {
        let d = &self.device.raw;
        // SAFETY: `cmd` is recording; the pipeline, its layout and the set outlive the submission
        // (the callers wait for it before dropping them).
        unsafe {
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, self.raw);
            d.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::COMPUTE, self.layout, 0, &[set.raw], &[]);
            d.cmd_dispatch(cmd, groups[0], groups[1], groups[2]);
        }
    }
}

/// Destroys a pipeline, then its layout, then its set layout (both pipeline kinds own the three).
fn destroy(device: &Device, raw: vk::Pipeline, layout: vk::PipelineLayout, set_layout: vk::DescriptorSetLayout) {
    // SAFETY: the owner is being dropped; no command buffer using it is pending (submissions wait).
    unsafe {
        device.raw.destroy_pipeline(raw, None);
        device.raw.destroy_pipeline_layout(layout, None);
        device.raw.destroy_descriptor_set_layout(set_layout, None);
    }
}

impl Drop for ComputePipeline {
    fn drop(&mut self) {
        destroy(&self.device, self.raw, self.layout, self.set_layout);
    }
}

/// How fragments combine with the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blend {
    /// Overwrite.
    None,
    /// Premultiplied "over", for back-to-front submission: `dst = src + (1 − src_a)·dst`.
    Over,
}

/// A graphics pipeline for one render pass: vertex and fragment stages, no vertex buffers (geometry
/// comes from storage buffers and the vertex/instance index), dynamic viewport and scissor, one
/// descriptor set, and push constants for both stages.
pub struct GraphicsPipeline {
    device: Arc<Device>,
    pub set_layout: vk::DescriptorSetLayout,
    pub layout: vk::PipelineLayout,
    pub raw: vk::Pipeline,
}

/// What a graphics pipeline is made of.
pub struct GraphicsDesc<'a> {
    pub vert: &'a [u8],
    pub frag: &'a [u8],
    pub bindings: &'a [vk::DescriptorType],
    pub push_constant_bytes: u32,
    pub topology: vk::PrimitiveTopology,
    pub blend: Blend,
    pub render_pass: vk::RenderPass,
    pub name: &'a str,
    /// Both stages' specialization constants, `constant_id` 0, 1, … in order (32-bit each; a stage
    /// ignores those it does not declare): a mode fixed per pipeline is compiled in, not branched
    /// on per vertex or fragment (a CPU rasteriser runs both sides of a branch it cannot prove
    /// uniform).
    pub constants: &'a [u32],
}

impl GraphicsPipeline {
    pub fn new(device: &Arc<Device>, d: &GraphicsDesc) -> Result<GraphicsPipeline, GpuError> {
        let vert = ShaderModule::new(device, d.vert, d.name)?;
        let frag = ShaderModule::new(device, d.frag, d.name)?;
        let stages = vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT;
        let set_layout = descriptor::layout(device, d.bindings, stages)?;
        let mut p = GraphicsPipeline {
            device: device.clone(),
            set_layout,
            layout: vk::PipelineLayout::null(),
            raw: vk::Pipeline::null(),
        };
        let layouts = [set_layout];
        let push = [vk::PushConstantRange { stage_flags: stages, offset: 0, size: d.push_constant_bytes }];
        let mut info = vk::PipelineLayoutCreateInfo::default().set_layouts(&layouts);
        if d.push_constant_bytes > 0 {
            info = info.push_constant_ranges(&push);
        }
        p.layout = unsafe { device.raw.create_pipeline_layout(&info, None) }.vk("vkCreatePipelineLayout")?;
        let entries = specialization_entries(d.constants);
        let specialization = vk::SpecializationInfo::default().map_entries(&entries).data(super::as_bytes(d.constants));
        let shader_stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vert.raw)
                .name(c"main")
                .specialization_info(&specialization),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(frag.raw)
                .name(c"main")
                .specialization_info(&specialization),
        ];
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default();
        let assembly = vk::PipelineInputAssemblyStateCreateInfo::default().topology(d.topology);
        let viewport = vk::PipelineViewportStateCreateInfo::default().viewport_count(1).scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .front_face(vk::FrontFace::COUNTER_CLOCKWISE)
            .line_width(1.0);
        let multisample =
            vk::PipelineMultisampleStateCreateInfo::default().rasterization_samples(vk::SampleCountFlags::TYPE_1);
        let all = vk::ColorComponentFlags::RGBA;
        let attachment = [match d.blend {
            Blend::None => vk::PipelineColorBlendAttachmentState::default().color_write_mask(all),
            Blend::Over => vk::PipelineColorBlendAttachmentState::default()
                .blend_enable(true)
                .src_color_blend_factor(vk::BlendFactor::ONE)
                .dst_color_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
                .color_blend_op(vk::BlendOp::ADD)
                .src_alpha_blend_factor(vk::BlendFactor::ONE)
                .dst_alpha_blend_factor(vk::BlendFactor::ONE_MINUS_SRC_ALPHA)
                .alpha_blend_op(vk::BlendOp::ADD)
                .color_write_mask(all),
        }];
        let blend = vk::PipelineColorBlendStateCreateInfo::default().attachments(&attachment);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let info = [vk::GraphicsPipelineCreateInfo::default()
            .stages(&shader_stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(p.layout)
            .render_pass(d.render_pass)
            .subpass(0)];
        p.raw = unsafe { device.raw.create_graphics_pipelines(device.pipeline_cache(), &info, None) }
            .map_err(|(_, e)| e)
            .vk("vkCreateGraphicsPipelines")?[0];
        device.name(p.raw, d.name);
        Ok(p)
    }
}

impl Drop for GraphicsPipeline {
    fn drop(&mut self) {
        destroy(&self.device, self.raw, self.layout, self.set_layout);
    }
}
