//! An offscreen colour target for the raster methods: an image, a render pass that clears it and
//! leaves it ready to copy out, and the framebuffer binding them.

use super::{Device, Image};
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct RenderTarget {
    device: Arc<Device>,
    pub image: Image,
    pub render_pass: vk::RenderPass,
    pub framebuffer: vk::Framebuffer,
}

impl RenderTarget {
    /// A `width × height` target of `format` (RGBA32F or RGBA16F for blending many layers).
    pub fn new(
        device: &Arc<Device>,
        width: u32,
        height: u32,
        format: vk::Format,
        name: &str,
    ) -> Result<RenderTarget, GpuError> {
        let usage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC;
        let image =
            Image::new(device, vk::ImageType::TYPE_2D, vk::Extent3D { width, height, depth: 1 }, format, usage, name)?;
        let attachment = [vk::AttachmentDescription::default()
            .format(format)
            .samples(vk::SampleCountFlags::TYPE_1)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
            .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
            .initial_layout(vk::ImageLayout::UNDEFINED)
            .final_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL)];
        let colour = [vk::AttachmentReference { attachment: 0, layout: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL }];
        let subpass = [vk::SubpassDescription::default()
            .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)
            .color_attachments(&colour)];
        // The copy after the pass waits for the colour writes.
        let deps = [vk::SubpassDependency::default()
            .src_subpass(0)
            .dst_subpass(vk::SUBPASS_EXTERNAL)
            .src_stage_mask(vk::PipelineStageFlags::COLOR_ATTACHMENT_OUTPUT)
            .dst_stage_mask(vk::PipelineStageFlags::TRANSFER)
            .src_access_mask(vk::AccessFlags::COLOR_ATTACHMENT_WRITE)
            .dst_access_mask(vk::AccessFlags::TRANSFER_READ)];
        let info = vk::RenderPassCreateInfo::default().attachments(&attachment).subpasses(&subpass).dependencies(&deps);
        let render_pass = unsafe { device.raw.create_render_pass(&info, None) }.vk("vkCreateRenderPass")?;
        let mut t = RenderTarget { device: device.clone(), image, render_pass, framebuffer: vk::Framebuffer::null() };
        let views = [t.image.view];
        let info = vk::FramebufferCreateInfo::default()
            .render_pass(render_pass)
            .attachments(&views)
            .width(width)
            .height(height)
            .layers(1);
        t.framebuffer = unsafe { device.raw.create_framebuffer(&info, None) }.vk("vkCreateFramebuffer")?;
        Ok(t)
    }

    /// Begins the pass (clearing to `clear`) with a viewport and scissor covering the target.
    pub fn begin(&self, cmd: vk::CommandBuffer, clear: [f32; 4]) {
        let e = self.image.extent;
        let area =
            vk::Rect2D { offset: vk::Offset2D::default(), extent: vk::Extent2D { width: e.width, height: e.height } };
        let clears = [vk::ClearValue { color: vk::ClearColorValue { float32: clear } }];
        let info = vk::RenderPassBeginInfo::default()
            .render_pass(self.render_pass)
            .framebuffer(self.framebuffer)
            .render_area(area)
            .clear_values(&clears);
        let viewport = vk::Viewport {
            x: 0.0,
            y: 0.0,
            width: e.width as f32,
            height: e.height as f32,
            min_depth: 0.0,
            max_depth: 1.0,
        };
        // SAFETY: `cmd` is recording; the pass and framebuffer live as long as `self`.
        unsafe {
            self.device.raw.cmd_begin_render_pass(cmd, &info, vk::SubpassContents::INLINE);
            self.device.raw.cmd_set_viewport(cmd, 0, &[viewport]);
            self.device.raw.cmd_set_scissor(cmd, 0, &[area]);
        }
    }

    pub fn end(&self, cmd: vk::CommandBuffer) {
        unsafe { self.device.raw.cmd_end_render_pass(cmd) };
    }
}

impl Drop for RenderTarget {
    fn drop(&mut self) {
        unsafe {
            self.device.raw.destroy_framebuffer(self.framebuffer, None);
            self.device.raw.destroy_render_pass(self.render_pass, None);
        }
    }
}
