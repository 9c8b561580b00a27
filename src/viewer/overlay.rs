//! The interface's pixels: egui's meshes drawn into the swapchain image over the copied frame, in
//! the present's own submission ([`Overlay`]). It owns the egui renderer (`egui-ash-renderer`), the
//! render pass that loads what the copy left, one framebuffer per swapchain image (made again when
//! the swapchain is rebuilt) and the command pool egui's texture uploads use.

use crate::gpu::driver::{Device, Overlay, OverlayTarget};
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use egui::epaint::ClippedPrimitive;
use egui_ash_renderer::{Options, RenderMode, Renderer, RendererError};
use std::mem::ManuallyDrop;
use std::sync::Arc;

pub struct EguiOverlay {
    /// Dropped first, in `Drop`: before the pass and pool it was made with.
    renderer: ManuallyDrop<Renderer<egui_ash_renderer::allocator::DefaultAllocator>>,
    device: Arc<Device>,
    render_pass: vk::RenderPass,
    format: vk::Format,
    /// Per swapchain image, for swapchain build `generation`.
    framebuffers: Vec<vk::Framebuffer>,
    generation: u64,
    pool: vk::CommandPool,
    primitives: Vec<ClippedPrimitive>,
    pixels_per_point: f32,
    /// Textures egui let go of last frame: freed once that frame is no longer drawn.
    to_free: Vec<egui::TextureId>,
}

fn egui_error(call: &'static str) -> impl Fn(RendererError) -> GpuError {
    move |e| match e {
        RendererError::Vulkan(result) => GpuError::Vk { call, result },
        other => GpuError::Unsupported(format!("{call}: {other}")),
    }
}

impl EguiOverlay {
    pub fn new(device: &Arc<Device>, format: vk::Format) -> Result<EguiOverlay, GpuError> {
        let render_pass = make_render_pass(device, format)?;
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(device.queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        let pool = match unsafe { device.raw.create_command_pool(&pool_info, None) }.vk("vkCreateCommandPool") {
            Ok(p) => p,
            Err(e) => {
                unsafe { device.raw.destroy_render_pass(render_pass, None) };
                return Err(e);
            }
        };
        let options = Options { srgb_framebuffer: is_srgb(format), ..Default::default() };
        let renderer = Renderer::with_default_allocator(
            &device.instance().raw,
            device.physical,
            device.raw.clone(),
            RenderMode::RenderPass(render_pass),
            options,
        );
        let renderer = match renderer.map_err(egui_error("egui renderer")) {
            Ok(r) => r,
            Err(e) => {
                unsafe {
                    device.raw.destroy_command_pool(pool, None);
                    device.raw.destroy_render_pass(render_pass, None);
                }
                return Err(e);
            }
        };
        Ok(EguiOverlay {
            renderer: ManuallyDrop::new(renderer),
            device: device.clone(),
            render_pass,
            format,
            framebuffers: Vec::new(),
            generation: 0,
            pool,
            primitives: Vec::new(),
            pixels_per_point: 1.0,
            to_free: Vec::new(),
        })
    }

    /// Takes one egui frame's output: uploads its texture changes and keeps its meshes to draw.
    pub fn prepare(&mut self, ctx: &egui::Context, mut output: egui::FullOutput) -> Result<(), GpuError> {
        // Taken out, so the delta is empty when dropped (egui checks that every delta was applied).
        let set = std::mem::take(&mut output.textures_delta.set);
        let free = std::mem::take(&mut output.textures_delta.free);
        for id in std::mem::take(&mut self.to_free) {
            self.renderer.free_texture(id).map_err(egui_error("egui free texture"))?;
        }
        {
            let queue = self.device.queue.lock().unwrap_or_else(|p| p.into_inner());
            for (id, deltas) in &set {
                for delta in deltas {
                    let set = self.renderer.set_texture(*queue, self.pool, *id, delta);
                    set.map_err(egui_error("egui texture upload"))?;
                }
            }
        }
        self.to_free = free.into_iter().collect();
        self.pixels_per_point = output.pixels_per_point;
        self.primitives = ctx.tessellate(output.shapes, output.pixels_per_point);
        Ok(())
    }

    /// The framebuffers for this build of the swapchain (made again after a rebuild).
    fn framebuffer(&mut self, target: &OverlayTarget) -> Result<vk::Framebuffer, GpuError> {
        if target.format != self.format {
            return Err(GpuError::Unsupported(format!(
                "the window's format changed from {:?} to {:?}",
                self.format, target.format
            )));
        }
        if target.generation != self.generation {
            self.destroy_framebuffers();
            self.generation = target.generation;
        }
        if self.framebuffers.len() <= target.index {
            self.framebuffers.resize(target.index + 1, vk::Framebuffer::null());
        }
        if self.framebuffers[target.index] == vk::Framebuffer::null() {
            let views = [target.view];
            let info = vk::FramebufferCreateInfo::default()
                .render_pass(self.render_pass)
                .attachments(&views)
                .width(target.extent.width)
                .height(target.extent.height)
                .layers(1);
            self.framebuffers[target.index] =
                unsafe { self.device.raw.create_framebuffer(&info, None) }.vk("vkCreateFramebuffer")?;
        }
        Ok(self.framebuffers[target.index])
    }

    fn destroy_framebuffers(&mut self) {
        for fb in self.framebuffers.drain(..) {
            if fb != vk::Framebuffer::null() {
                unsafe { self.device.raw.destroy_framebuffer(fb, None) };
            }
        }
    }
}

impl Overlay for EguiOverlay {
    fn record(&mut self, cmd: vk::CommandBuffer, target: &OverlayTarget) -> Result<(), GpuError> {
        let framebuffer = self.framebuffer(target)?;
        let info = vk::RenderPassBeginInfo::default()
            .render_pass(self.render_pass)
            .framebuffer(framebuffer)
            .render_area(vk::Rect2D { offset: vk::Offset2D { x: 0, y: 0 }, extent: target.extent });
        // SAFETY: recording; the framebuffer's view is the image the swapchain put in
        // COLOR_ATTACHMENT_OPTIMAL for this call.
        unsafe { self.device.raw.cmd_begin_render_pass(cmd, &info, vk::SubpassContents::INLINE) };
        let drawn = self.renderer.cmd_draw(cmd, target.extent, self.pixels_per_point, &self.primitives);
        unsafe { self.device.raw.cmd_end_render_pass(cmd) };
        drawn.map_err(egui_error("egui draw"))
    }
}

impl Drop for EguiOverlay {
    fn drop(&mut self) {
        unsafe {
            let _ = self.device.raw.device_wait_idle();
            // SAFETY: not used again.
            ManuallyDrop::drop(&mut self.renderer);
            self.destroy_framebuffers();
            self.device.raw.destroy_command_pool(self.pool, None);
            self.device.raw.destroy_render_pass(self.render_pass, None);
        }
    }
}

fn is_srgb(format: vk::Format) -> bool {
    matches!(format, vk::Format::B8G8R8A8_SRGB | vk::Format::R8G8B8A8_SRGB)
}

/// One colour attachment, loaded (the frame copied in) and stored, in and out of
/// `COLOR_ATTACHMENT_OPTIMAL` (the swapchain's barriers do the transitions).
fn make_render_pass(device: &Device, format: vk::Format) -> Result<vk::RenderPass, GpuError> {
    let layout = vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL;
    let attachments = [vk::AttachmentDescription::default()
        .format(format)
        .samples(vk::SampleCountFlags::TYPE_1)
        .load_op(vk::AttachmentLoadOp::LOAD)
        .store_op(vk::AttachmentStoreOp::STORE)
        .stencil_load_op(vk::AttachmentLoadOp::DONT_CARE)
        .stencil_store_op(vk::AttachmentStoreOp::DONT_CARE)
        .initial_layout(layout)
        .final_layout(layout)];
    let refs = [vk::AttachmentReference::default().attachment(0).layout(layout)];
    let subpasses = [vk::SubpassDescription::default()
        .pipeline_bind_point(vk::PipelineBindPoint::GRAPHICS)
        .color_attachments(&refs)];
    let info = vk::RenderPassCreateInfo::default().attachments(&attachments).subpasses(&subpasses);
    unsafe { device.raw.create_render_pass(&info, None) }.vk("vkCreateRenderPass")
}
