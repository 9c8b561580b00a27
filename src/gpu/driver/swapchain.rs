//! A window's surface and swapchain, and putting a [`Framebuffer`] on it.
//!
//! The framebuffer's 8-bit bytes (exactly what its PNG stores, [`Framebuffer::to_rgb8`]) are copied
//! into the swapchain image with `vkCmdCopyBufferToImage`. A copy moves bits without any colour
//! conversion, so the screen shows the PNG's bytes whether the surface format is UNORM or sRGB —
//! only the byte order (BGRA or RGBA) is chosen per format. Out-of-date or suboptimal swapchains are
//! rebuilt on the next frame; a zero-sized (minimised) window presents nothing.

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
    pub format: vk::Format,
    bgra: bool,
    pub extent: vk::Extent2D,
    acquired: vk::Fence,
    /// The frame's copy, recorded again each present, and the pixels it copies (grown when a
    /// frame needs more): presenting allocates nothing once the window's size has been seen.
    commands: Commands,
    staging: Option<Buffer>,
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
            acquired,
            commands,
            staging: None,
        };
        s.rebuild(width, height)?;
        Ok(s)
    }

    /// (Re)creates the swapchain for a `width × height` window (no-op while it is zero-sized).
    pub fn rebuild(&mut self, width: u32, height: u32) -> Result<(), GpuError> {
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
        if !caps.supported_usage_flags.contains(vk::ImageUsageFlags::TRANSFER_DST) {
            return Err(GpuError::Unsupported("the window surface cannot be a copy destination".into()));
        }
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
            .image_usage(vk::ImageUsageFlags::TRANSFER_DST)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(caps.current_transform)
            .composite_alpha(alpha)
            .present_mode(vk::PresentModeKHR::FIFO)
            .clipped(true)
            .old_swapchain(old);
        unsafe { self.device.raw.device_wait_idle() }.vk("vkDeviceWaitIdle")?;
        self.raw = unsafe { self.loader.create_swapchain(&info, None) }.vk("vkCreateSwapchainKHR")?;
        if old != vk::SwapchainKHR::null() {
            unsafe { self.loader.destroy_swapchain(old, None) };
        }
        self.images = unsafe { self.loader.get_swapchain_images(self.raw) }.vk("vkGetSwapchainImagesKHR")?;
        self.format = format;
        self.bgra = bgra;
        self.extent = extent;
        Ok(())
    }

    /// Shows `fb` at the window's top-left (cut to the window; the rest black).
    pub fn present(&mut self, fb: &Framebuffer, width: u32, height: u32) -> Result<Presented, GpuError> {
        if self.extent.width == 0 || self.extent.height == 0 || self.raw == vk::SwapchainKHR::null() {
            self.rebuild(width, height)?;
            return Ok(Presented::Hidden);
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
                self.rebuild(width, height)?;
                return Ok(Presented::Rebuilt);
            }
            Err(e) => return Err(e).vk("vkAcquireNextImageKHR"),
        };
        unsafe { d.wait_for_fences(&[self.acquired], true, u64::MAX) }.vk("vkWaitForFences")?;
        unsafe { d.reset_fences(&[self.acquired]) }.vk("vkResetFences")?;

        let (w, h) = (fb.width.min(self.extent.width), fb.height.min(self.extent.height));
        let rgb = fb.to_rgb8();
        let mut bytes = Vec::with_capacity((w * h * 4) as usize);
        for j in 0..h {
            for i in 0..w {
                let [r, g, b] = rgb[(j * fb.width + i) as usize];
                bytes.extend_from_slice(&if self.bgra { [b, g, r, 255] } else { [r, g, b, 255] });
            }
        }
        let image = self.images[index as usize];
        if self.staging.as_ref().is_none_or(|b| b.size < bytes.len() as u64) {
            self.staging = None;
            let usage = vk::BufferUsageFlags::TRANSFER_SRC;
            let size = bytes.len() as u64;
            self.staging = Some(Buffer::new(&self.device, size, usage, MemoryLocation::CpuToGpu, "present staging")?);
        }
        let staging = self.staging.as_mut().expect("just made");
        staging.write(&bytes)?;
        self.commands.restart()?;
        let cmds = &mut self.commands;
        let range =
            vk::ImageSubresourceRange::default().aspect_mask(vk::ImageAspectFlags::COLOR).level_count(1).layer_count(1);
        let barrier = |old, new, src, dst| {
            vk::ImageMemoryBarrier::default()
                .old_layout(old)
                .new_layout(new)
                .src_access_mask(src)
                .dst_access_mask(dst)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .image(image)
                .subresource_range(range)
        };
        use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
        // SAFETY: recording; the image belongs to this swapchain and the buffer outlives the wait.
        unsafe {
            let to_dst = barrier(L::UNDEFINED, L::TRANSFER_DST_OPTIMAL, A::empty(), A::TRANSFER_WRITE);
            d.cmd_pipeline_barrier(
                cmds.cmd,
                S::TOP_OF_PIPE,
                S::TRANSFER,
                vk::DependencyFlags::empty(),
                &[],
                &[],
                &[to_dst],
            );
            let black = vk::ClearColorValue { float32: [0.0, 0.0, 0.0, 1.0] };
            d.cmd_clear_color_image(cmds.cmd, image, L::TRANSFER_DST_OPTIMAL, &black, &[range]);
            let after_clear =
                barrier(L::TRANSFER_DST_OPTIMAL, L::TRANSFER_DST_OPTIMAL, A::TRANSFER_WRITE, A::TRANSFER_WRITE);
            d.cmd_pipeline_barrier(
                cmds.cmd,
                S::TRANSFER,
                S::TRANSFER,
                vk::DependencyFlags::empty(),
                &[],
                &[],
                &[after_clear],
            );
            if w > 0 && h > 0 {
                let region = vk::BufferImageCopy::default()
                    .image_subresource(
                        vk::ImageSubresourceLayers::default().aspect_mask(vk::ImageAspectFlags::COLOR).layer_count(1),
                    )
                    .image_extent(vk::Extent3D { width: w, height: h, depth: 1 });
                d.cmd_copy_buffer_to_image(cmds.cmd, staging.raw, image, L::TRANSFER_DST_OPTIMAL, &[region]);
            }
            let to_present = barrier(L::TRANSFER_DST_OPTIMAL, L::PRESENT_SRC_KHR, A::TRANSFER_WRITE, A::empty());
            d.cmd_pipeline_barrier(
                cmds.cmd,
                S::TRANSFER,
                S::BOTTOM_OF_PIPE,
                vk::DependencyFlags::empty(),
                &[],
                &[],
                &[to_present],
            );
        }
        // The copy is complete when this returns, so presenting needs no semaphore (and the staging
        // buffer may be written again next frame).
        cmds.submit_and_wait()?;
        let swapchains = [self.raw];
        let indices = [index];
        let info = vk::PresentInfoKHR::default().swapchains(&swapchains).image_indices(&indices);
        let result = {
            let queue = self.device.queue.lock().unwrap_or_else(|p| p.into_inner());
            unsafe { self.loader.queue_present(*queue, &info) }
        };
        match result {
            Ok(false) => Ok(Presented::Shown),
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => {
                self.rebuild(width, height)?;
                Ok(Presented::Rebuilt)
            }
            Err(e) => Err(e).vk("vkQueuePresentKHR"),
        }
    }
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        unsafe {
            let _ = self.device.raw.device_wait_idle();
            if self.raw != vk::SwapchainKHR::null() {
                self.loader.destroy_swapchain(self.raw, None);
            }
            self.device.raw.destroy_fence(self.acquired, None);
        }
    }
}
