//! A window's surface and swapchain, and putting a [`Framebuffer`] on it.
//!
//! The framebuffer's 8-bit bytes (exactly what its PNG stores, [`Framebuffer::to_rgb8`]) are copied
//! into the swapchain image with `vkCmdCopyBufferToImage`. A copy moves bits without any colour
//! conversion, so the screen shows the PNG's bytes whether the surface format is UNORM or sRGB —
//! only the byte order (BGRA or RGBA) is chosen per format. Out-of-date or suboptimal swapchains are
//! rebuilt on the next frame; a zero-sized (minimised) window presents nothing.
//!
//! An [`Overlay`] (the viewer's interface) may draw over the copied frame in the same submission,
//! as a colour attachment of the swapchain image, and a present may also read the whole window
//! back (what a screenshot shows is what was presented).

use super::{Buffer, Commands, Device, Instance};
use crate::framebuffer::Framebuffer;
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// The window's surface (destroyed after the swapchain that uses it).
pub struct Surface {
    /// Keeps the instance alive until the surface is destroyed.
    _instance: Arc<Instance>,
    pub loader: ash::khr::surface::Instance,
    pub raw: vk::SurfaceKHR,
}

impl Surface {
    /// Takes ownership of a surface made for `instance` (e.g. by `ash_window::create_surface`).
    pub fn new(instance: &Arc<Instance>, raw: vk::SurfaceKHR) -> Surface {
        let loader = ash::khr::surface::Instance::new(&instance.entry, &instance.raw);
        Surface { _instance: instance.clone(), loader, raw }
    }

    /// Whether queue `family` of `pd` can present to this surface.
    pub fn supports(&self, pd: vk::PhysicalDevice, family: u32) -> bool {
        unsafe { self.loader.get_physical_device_surface_support(pd, family, self.raw) }.unwrap_or(false)
    }
}

impl Drop for Surface {
    fn drop(&mut self) {
        unsafe { self.loader.destroy_surface(self.raw, None) };
    }
}

/// Formats whose bytes we can fill directly, in order of preference: (format, BGRA byte order).
const FORMATS: [(vk::Format, bool); 4] = [
    (vk::Format::B8G8R8A8_UNORM, true),
    (vk::Format::R8G8B8A8_UNORM, false),
    (vk::Format::B8G8R8A8_SRGB, true),
    (vk::Format::R8G8B8A8_SRGB, false),
];

pub struct Swapchain {
    device: Arc<Device>,
    surface: Arc<Surface>,
    loader: ash::khr::swapchain::Device,
    raw: vk::SwapchainKHR,
    images: Vec<vk::Image>,
    /// One colour view per image, for an overlay's render pass.
    views: Vec<vk::ImageView>,
    /// Counts rebuilds, so an overlay knows when its framebuffers are stale.
    generation: u64,
    /// Whether the images can be read back (`TRANSFER_SRC` is optional for surfaces).
    capturable: bool,
    pub format: vk::Format,
    bgra: bool,
    pub extent: vk::Extent2D,
    /// The window's inner size last asked for (what a stale swapchain is rebuilt to).
    window: (u32, u32),
    acquired: vk::Fence,
    /// The frame's copy, recorded again each present, and the pixels it copies (grown when a
    /// frame needs more): presenting allocates nothing once the window's size has been seen.
    commands: Commands,
    staging: Option<Buffer>,
    capture: Option<Buffer>,
}

/// Draws over the frame in the swapchain image: called while the image is a colour attachment
/// (`COLOR_ATTACHMENT_OPTIMAL`, kept so), after the copy.
pub trait Overlay {
    fn record(&mut self, cmd: vk::CommandBuffer, target: &OverlayTarget) -> Result<(), GpuError>;
}

/// The swapchain image an overlay draws into.
pub struct OverlayTarget {
    pub view: vk::ImageView,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    /// Which image of the swapchain, and which build of it.
    pub index: usize,
    pub generation: u64,
}

/// One present: the frame (none yet: black) at `offset` in the window, what draws over it, and
/// whether to read the result back.
pub struct PresentRequest<'a> {
    pub frame: Option<&'a Framebuffer>,
    pub offset: [u32; 2],
    pub overlay: Option<&'a mut dyn Overlay>,
    pub capture: bool,
}

/// The window's pixels as presented, 8-bit RGB rows from the top.
pub struct Capture {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[u8; 3]>,
}

/// What presenting a frame did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Presented {
    Shown,
    /// The window is minimised (zero-sized): nothing shown.
    Hidden,
    /// The swapchain no longer matched the window; it was rebuilt, present again.
    Rebuilt,
}

impl Swapchain {
    pub fn new(device: &Arc<Device>, surface: &Arc<Surface>, width: u32, height: u32) -> Result<Swapchain, GpuError> {
        let loader = ash::khr::swapchain::Device::new(&device.instance().raw, &device.raw);
        let commands = Commands::new(device)?;
        let acquired = unsafe { device.raw.create_fence(&vk::FenceCreateInfo::default(), None) }.vk("vkCreateFence")?;
        let mut s = Swapchain {
            device: device.clone(),
            surface: surface.clone(),
            loader,
            raw: vk::SwapchainKHR::null(),
            images: Vec::new(),
            format: vk::Format::UNDEFINED,
            bgra: true,
            extent: vk::Extent2D { width: 0, height: 0 },
            window: (width, height),
            acquired,
            commands,
            staging: None,
            capture: None,
            views: Vec::new(),
            generation: 0,
            capturable: false,
        };
        s.rebuild(width, height)?;
        Ok(s)
    }

    /// (Re)creates the swapchain for a `width × height` window (no-op while it is zero-sized).
    pub fn rebuild(&mut self, width: u32, height: u32) -> Result<(), GpuError> {
        self.window = (width, height);
        let (pd, sl, surf) = (self.device.physical, &self.surface.loader, self.surface.raw);
        let caps = unsafe { sl.get_physical_device_surface_capabilities(pd, surf) }
            .vk("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")?;
        let extent = if caps.current_extent.width != u32::MAX {
            caps.current_extent
        } else {
            vk::Extent2D {
                width: width.clamp(caps.min_image_extent.width, caps.max_image_extent.width),
                height: height.clamp(caps.min_image_extent.height, caps.max_image_extent.height),
            }
        };
        if extent.width == 0 || extent.height == 0 {
            self.extent = extent;
            return Ok(());
        }
        // Colour attachment is guaranteed for surfaces; the copy's destination and source are not.
        let needed = vk::ImageUsageFlags::TRANSFER_DST | vk::ImageUsageFlags::COLOR_ATTACHMENT;
        if !caps.supported_usage_flags.contains(needed) {
            return Err(GpuError::Unsupported(
                "the window surface cannot be a copy destination and colour attachment".into(),
            ));
        }
        self.capturable = caps.supported_usage_flags.contains(vk::ImageUsageFlags::TRANSFER_SRC);
        let usage = if self.capturable { needed | vk::ImageUsageFlags::TRANSFER_SRC } else { needed };
        let formats =
            unsafe { sl.get_physical_device_surface_formats(pd, surf) }.vk("vkGetPhysicalDeviceSurfaceFormatsKHR")?;
        let (format, bgra) = FORMATS
            .iter()
            .copied()
            .find(|(f, _)| formats.iter().any(|s| s.format == *f))
            .ok_or_else(|| GpuError::Unsupported(format!("no 8-bit RGBA surface format among {formats:?}")))?;
        let colour_space = formats.iter().find(|s| s.format == format).expect("found above").color_space;
        // Opaque where the surface offers it (the image's alpha is not the window's); else whatever
        // it does (one bit is always set).
        let alpha = [
            vk::CompositeAlphaFlagsKHR::OPAQUE,
            vk::CompositeAlphaFlagsKHR::INHERIT,
            vk::CompositeAlphaFlagsKHR::PRE_MULTIPLIED,
            vk::CompositeAlphaFlagsKHR::POST_MULTIPLIED,
        ]
        .into_iter()
        .find(|&a| caps.supported_composite_alpha.contains(a))
        .ok_or_else(|| GpuError::Unsupported("the window surface supports no composite alpha mode".into()))?;
        let count =
            (caps.min_image_count + 1).min(if caps.max_image_count == 0 { u32::MAX } else { caps.max_image_count });
        let old = self.raw;
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(surf)
            .min_image_count(count)
            .image_format(format)
            .image_color_space(colour_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(alpha)
            .present_mode(vk::PresentModeKHR::FIFO)
            .clipped(true)
            .old_swapchain(old);
        unsafe { self.device.raw.device_wait_idle() }.vk("vkDeviceWaitIdle")?;
        self.destroy_views();
        self.raw = unsafe { self.loader.create_swapchain(&info, None) }.vk("vkCreateSwapchainKHR")?;
        if old != vk::SwapchainKHR::null() {
            unsafe { self.loader.destroy_swapchain(old, None) };
        }
        self.images = unsafe { self.loader.get_swapchain_images(self.raw) }.vk("vkGetSwapchainImagesKHR")?;
        for &image in &self.images {
            let info = vk::ImageViewCreateInfo::default()
                .image(image)
                .view_type(vk::ImageViewType::TYPE_2D)
                .format(format)
                .subresource_range(colour_range());
            let view = unsafe { self.device.raw.create_image_view(&info, None) }.vk("vkCreateImageView")?;
            self.views.push(view);
        }
        self.format = format;
        self.bgra = bgra;
        self.extent = extent;
        self.generation += 1;
        Ok(())
    }

    fn destroy_views(&mut self) {
        for view in self.views.drain(..) {
            unsafe { self.device.raw.destroy_image_view(view, None) };
        }
    }

    /// Shows the request's frame at its offset (cut to the window; the rest black), its overlay
    /// over it, and reads the window back when asked (`None` when the surface cannot be read).
    pub fn present(&mut self, req: PresentRequest<'_>) -> Result<(Presented, Option<Capture>), GpuError> {
        if self.extent.width == 0 || self.extent.height == 0 || self.raw == vk::SwapchainKHR::null() {
            self.rebuild(self.window.0, self.window.1)?;
            return Ok((Presented::Hidden, None));
        }
        let d = &self.device.raw;
        let acquired =
            unsafe { self.loader.acquire_next_image(self.raw, u64::MAX, vk::Semaphore::null(), self.acquired) };
        let index = match acquired {
            Ok((i, false)) => i,
            Ok((_, true)) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                if acquired.is_ok() {
                    unsafe { d.wait_for_fences(&[self.acquired], true, u64::MAX) }.vk("vkWaitForFences")?;
                    unsafe { d.reset_fences(&[self.acquired]) }.vk("vkResetFences")?;
                }
                self.rebuild(self.window.0, self.window.1)?;
                return Ok((Presented::Rebuilt, None));
            }
            Err(e) => return Err(e).vk("vkAcquireNextImageKHR"),
        };
        unsafe { d.wait_for_fences(&[self.acquired], true, u64::MAX) }.vk("vkWaitForFences")?;
        unsafe { d.reset_fences(&[self.acquired]) }.vk("vkResetFences")?;
        let copied = match req.frame {
            Some(fb) => self.stage(fb, req.offset)?,
            None => None,
        };
        let capture = req.capture && self.capturable;
        if capture {
            let size = self.extent.width as u64 * self.extent.height as u64 * 4;
            if self.capture.as_ref().is_none_or(|b| b.size < size) {
                self.capture = None;
                let usage = vk::BufferUsageFlags::TRANSFER_DST;
                self.capture =
                    Some(Buffer::new(&self.device, size, usage, MemoryLocation::GpuToCpu, "window capture")?);
            }
        }
        self.commands.restart()?;
        self.record(index as usize, copied, req.overlay, capture)?;
        // The copy is complete when this returns, so presenting needs no semaphore (and the staging
        // buffer may be written again next frame).
        self.commands.submit_and_wait()?;
        let shot = if capture { Some(self.read_capture()?) } else { None };
        let swapchains = [self.raw];
        let indices = [index];
        let info = vk::PresentInfoKHR::default().swapchains(&swapchains).image_indices(&indices);
        let result = {
            let queue = self.device.queue.lock().unwrap_or_else(|p| p.into_inner());
            unsafe { self.loader.queue_present(*queue, &info) }
        };
        match result {
            Ok(false) => Ok((Presented::Shown, shot)),
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.rebuild(self.window.0, self.window.1)?;
                Ok((Presented::Rebuilt, shot))
            }
            Err(e) => Err(e).vk("vkQueuePresentKHR"),
        }
    }

    /// Writes the part of `fb` that fits at `offset` into the staging buffer; returns the copy's
    /// region (`None` when nothing fits).
    fn stage(&mut self, fb: &Framebuffer, offset: [u32; 2]) -> Result<Option<vk::BufferImageCopy>, GpuError> {
        let room = |e: u32, o: u32| e.saturating_sub(o);
        let (w, h) =
            (fb.width.min(room(self.extent.width, offset[0])), fb.height.min(room(self.extent.height, offset[1])));
        if w == 0 || h == 0 {
            return Ok(None);
        }
        let rgb = fb.to_rgb8();
        let mut bytes = Vec::with_capacity((w * h * 4) as usize);
        for j in 0..h {
            for i in 0..w {
                let [r, g, b] = rgb[(j * fb.width + i) as usize];
                bytes.extend_from_slice(&if self.bgra { [b, g, r, 255] } else { [r, g, b, 255] });
            }
        }
        if self.staging.as_ref().is_none_or(|b| b.size < bytes.len() as u64) {
            self.staging = None;
            let usage = vk::BufferUsageFlags::TRANSFER_SRC;
            let size = bytes.len() as u64;
            self.staging = Some(Buffer::new(&self.device, size, usage, MemoryLocation::CpuToGpu, "present staging")?);
        }
        self.staging.as_mut().expect("just made").write(&bytes)?;
        Ok(Some(
            vk::BufferImageCopy::default()
                .image_subresource(
                    vk::ImageSubresourceLayers::default().aspect_mask(vk::ImageAspectFlags::COLOR).layer_count(1),
                )
                .image_offset(vk::Offset3D { x: offset[0] as i32, y: offset[1] as i32, z: 0 })
                .image_extent(vk::Extent3D { width: w, height: h, depth: 1 }),
        ))
    }

    /// Records clear, copy, overlay and capture for image `index`, ending in `PRESENT_SRC_KHR`.
    fn record(
        &mut self,
        index: usize,
        copied: Option<vk::BufferImageCopy>,
        overlay: Option<&mut dyn Overlay>,
        capture: bool,
    ) -> Result<(), GpuError> {
        use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
        let (d, cmd, image) = (&self.device.raw, self.commands.cmd, self.images[index]);
        // Each transition waits for the stage and access before it.
        let mut state = (L::UNDEFINED, S::TOP_OF_PIPE, A::empty());
        let mut to = |layout: L, stage: S, access: A| {
            let b = vk::ImageMemoryBarrier::default()
                .old_layout(state.0)
                .new_layout(layout)
                .src_access_mask(state.2)
                .dst_access_mask(access)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .image(image)
                .subresource_range(colour_range());
            // SAFETY: recording; the image belongs to this swapchain.
            unsafe { d.cmd_pipeline_barrier(cmd, state.1, stage, vk::DependencyFlags::empty(), &[], &[], &[b]) };
            state = (layout, stage, access);
        };
        to(L::TRANSFER_DST_OPTIMAL, S::TRANSFER, A::TRANSFER_WRITE);
        let black = vk::ClearColorValue { float32: [0.0, 0.0, 0.0, 1.0] };
        // SAFETY: recording; the staging buffer outlives the wait in `present`.
        unsafe { d.cmd_clear_color_image(cmd, image, L::TRANSFER_DST_OPTIMAL, &black, &[colour_range()]) };
        to(L::TRANSFER_DST_OPTIMAL, S::TRANSFER, A::TRANSFER_WRITE);
        if let (Some(region), Some(staging)) = (copied, &self.staging) {
            unsafe { d.cmd_copy_buffer_to_image(cmd, staging.raw, image, L::TRANSFER_DST_OPTIMAL, &[region]) };
        }
        if let Some(overlay) = overlay {
            let access = A::COLOR_ATTACHMENT_READ | A::COLOR_ATTACHMENT_WRITE;
            to(L::COLOR_ATTACHMENT_OPTIMAL, S::COLOR_ATTACHMENT_OUTPUT, access);
            let target = OverlayTarget {
                view: self.views[index],
                format: self.format,
                extent: self.extent,
                index,
                generation: self.generation,
            };
            overlay.record(cmd, &target)?;
        }
        if let (true, Some(buffer)) = (capture, &self.capture) {
            to(L::TRANSFER_SRC_OPTIMAL, S::TRANSFER, A::TRANSFER_READ);
            let region = vk::BufferImageCopy::default()
                .image_subresource(
                    vk::ImageSubresourceLayers::default().aspect_mask(vk::ImageAspectFlags::COLOR).layer_count(1),
                )
                .image_extent(vk::Extent3D { width: self.extent.width, height: self.extent.height, depth: 1 });
            let to_host = vk::BufferMemoryBarrier::default()
                .src_access_mask(A::TRANSFER_WRITE)
                .dst_access_mask(A::HOST_READ)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .buffer(buffer.raw)
                .size(vk::WHOLE_SIZE);
            // SAFETY: recording; the buffer is read only after the wait in `present`.
            unsafe {
                d.cmd_copy_image_to_buffer(cmd, image, L::TRANSFER_SRC_OPTIMAL, buffer.raw, &[region]);
                d.cmd_pipeline_barrier(cmd, S::TRANSFER, S::HOST, vk::DependencyFlags::empty(), &[], &[to_host], &[]);
            }
        }
        to(L::PRESENT_SRC_KHR, S::BOTTOM_OF_PIPE, A::empty());
        Ok(())
    }

    /// The captured window as RGB, after the submission finished.
    fn read_capture(&self) -> Result<Capture, GpuError> {
        let (width, height) = (self.extent.width, self.extent.height);
        let bytes = self.capture.as_ref().expect("made before recording").read()?;
        let rgb = bytes[..(width * height * 4) as usize]
            .chunks_exact(4)
            .map(|p| if self.bgra { [p[2], p[1], p[0]] } else { [p[0], p[1], p[2]] })
            .collect();
        Ok(Capture { width, height, rgb })
    }
}

fn colour_range() -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default().aspect_mask(vk::ImageAspectFlags::COLOR).level_count(1).layer_count(1)
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        unsafe {
            let _ = self.device.raw.device_wait_idle();
            self.destroy_views();
            if self.raw != vk::SwapchainKHR::null() {
                self.loader.destroy_swapchain(self.raw, None);
            }
            self.device.raw.destroy_fence(self.acquired, None);
        }
    }
}
