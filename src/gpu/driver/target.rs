//! An offscreen colour target for the raster methods: an image, a render pass that clears it and
//! leaves it ready to copy out, a compatible one that keeps what is there (for drawing in several
//! submissions, so a frame's geometry need not fit in memory at once), and the framebuffer.

use super::{Device, Image, Readback};
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct RenderTarget {
    device: Arc<Device>,
    pub image: Image,
    pub render_pass: vk::RenderPass,
    /// Like `render_pass`, but loads the image as the last pass left it.
    load_pass: vk::RenderPass,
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
        device.require_graphics(name)?;
        use vk::FormatFeatureFlags as F;
        device.require_format(format, F::COLOR_ATTACHMENT | F::COLOR_ATTACHMENT_BLEND | F::TRANSFER_SRC, name)?;
        let usage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC;
        let image =
            Image::new(device, vk::ImageType::TYPE_2D, vk::Extent3D { width, height, depth: 1 }, format, usage, name)?;
        let render_pass = pass(device, format, false)?;
        let load_pass = pass(device, format, true).inspect_err(|_| unsafe {
            device.raw.destroy_render_pass(render_pass, None);
        })?;
        let mut t = RenderTarget {
            device: device.clone(),
            image,
            render_pass,
            load_pass,
            framebuffer: vk::Framebuffer::null(),
        };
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
        self.begin_pass(cmd, self.render_pass, clear);
    }

    /// Begins a pass that draws over what an earlier pass (submitted before) left in the image.
    pub fn begin_load(&self, cmd: vk::CommandBuffer) {
        self.begin_pass(cmd, self.load_pass, [0.0; 4]);
    }

    fn begin_pass(&self, cmd: vk::CommandBuffer, render_pass: vk::RenderPass, clear: [f32; 4]) {
        let e = self.image.extent;
        let area =
            vk::Rect2D { offset: vk::Offset2D::default(), extent: vk::Extent2D { width: e.width, height: e.height } };
        let clears = [vk::ClearValue { color: vk::ClearColorValue { float32: clear } }];
        let info = vk::RenderPassBeginInfo::default()
            .render_pass(render_pass)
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
            self.device.raw.destroy_render_pass(self.load_pass, None);
        }
    }
}

/// A one-subpass colour pass ending in `TRANSFER_SRC_OPTIMAL`; `load` keeps the contents an earlier
/// pass left (in that layout), else clears.
fn pass(device: &Device, format: vk::Format, load: bool) -> Result<vk::RenderPass, GpuError> {
    let (load_op, initial) = if load {
        (vk::AttachmentLoadOp::LOAD, vk::ImageLayout::TRANSFER_SRC_OPTIMAL)
    } else {
        (vk::AttachmentLoadOp::CLEAR, vk::ImageLayout::UNDEFINED)
    };
    let attachment = [vk::AttachmentDescription::default()
        .format(format)
        .samples(vk::SampleCountFlags::TYPE_1)
        .load_op(load_op)
        .store_op(vk::AttachmentStoreOp::STORE)
        .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
        .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
        .initial_layout(initial)
        .final_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL)];
    let colour = [vk::AttachmentReference { attachment: 0, layout: vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL }];
    let subpass = [vk::SubpassDescription::default()
        .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)
        .color_attachments(&colour)];
    use vk::{AccessFlags as A, PipelineStageFlags as S};
    // The copy after the pass waits for the colour writes; a loading pass waits for the earlier
    // pass's writes (and any copy out) before blending onto them. Both passes carry both
    // dependencies: compatible render passes must have identical ones.
    let deps = [
        vk::SubpassDependency::default()
            .src_subpass(0)
            .dst_subpass(vk::SUBPASS_EXTERNAL)
            .src_stage_mask(S::COLOR_ATTACHMENT_OUTPUT)
            .dst_stage_mask(S::TRANSFER)
            .src_access_mask(A::COLOR_ATTACHMENT_WRITE)
            .dst_access_mask(A::TRANSFER_READ),
        vk::SubpassDependency::default()
            .src_subpass(vk::SUBPASS_EXTERNAL)
            .dst_subpass(0)
            .src_stage_mask(S::COLOR_ATTACHMENT_OUTPUT | S::TRANSFER)
            .dst_stage_mask(S::COLOR_ATTACHMENT_OUTPUT)
            .src_access_mask(A::COLOR_ATTACHMENT_WRITE)
            .dst_access_mask(A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE),
    ];
    let info = vk::RenderPassCreateInfo::default().attachments(&attachment).subpasses(&subpass).dependencies(&deps);
    unsafe { device.raw.create_render_pass(&info, None) }.vk("vkCreateRenderPass")
}

/// An RGBA32F render target with the buffer its image is read back into: what a raster method
/// draws its frames into while the image size stays.
pub struct ReadableTarget {
    pub size: (u32, u32),
    pub target: RenderTarget,
    pub readback: Readback,
}

impl ReadableTarget {
    pub fn new(device: &Arc<Device>, width: u32, height: u32, name: &str) -> Result<ReadableTarget, GpuError> {
        let target = RenderTarget::new(device, width, height, vk::Format::R32G32B32A32_SFLOAT, name)?;
        Ok(ReadableTarget { size: (width, height), target, readback: Readback::new(device, width, height)? })
    }
}
