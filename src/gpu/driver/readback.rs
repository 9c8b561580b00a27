//! Reading an RGBA32F image back into a [`Framebuffer`]: a host-visible buffer, the copy into it
//! (the image must be in `TRANSFER_SRC_OPTIMAL`), and the barrier that makes it visible to the host.

use super::{Buffer, Device, Image};
use crate::framebuffer::Framebuffer;
use crate::gpu::GpuError;
use ash::vk;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

pub struct Readback {
    buffer: Buffer,
    width: u32,
    height: u32,
}

impl Readback {
    pub fn new(device: &Arc<Device>, width: u32, height: u32) -> Result<Readback, GpuError> {
        let size = width as u64 * height as u64 * 16;
        let buffer =
            Buffer::new(device, size, vk::BufferUsageFlags::TRANSFER_DST, MemoryLocation::GpuToCpu, "readback")?;
        Ok(Readback { buffer, width, height })
    }

    /// Records the copy of `image` (RGBA32F, `TRANSFER_SRC_OPTIMAL`) into the buffer.
    pub fn record(&self, device: &Device, cmd: vk::CommandBuffer, image: &Image) {
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default().aspect_mask(vk::ImageAspectFlags::COLOR).layer_count(1),
            )
            .image_extent(vk::Extent3D { width: self.width, height: self.height, depth: 1 });
        let to_host = vk::BufferMemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(vk::AccessFlags::HOST_READ)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .buffer(self.buffer.raw)
            .size(vk::WHOLE_SIZE);
        // SAFETY: `cmd` is recording; image and buffer outlive its execution.
        unsafe {
            device.raw.cmd_copy_image_to_buffer(
                cmd,
                image.raw,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                self.buffer.raw,
                &[region],
            );
            device.raw.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::HOST,
                vk::DependencyFlags::empty(),
                &[],
                &[to_host],
                &[],
            );
        }
    }

    /// The pixels, after the commands ran.
    pub fn framebuffer(&self) -> Result<Framebuffer, GpuError> {
        let n = self.width as usize * self.height as usize;
        let bytes = &self.buffer.read()?[..n * 16];
        let pixels = bytes
            .chunks_exact(16)
            .map(|c| [0, 1, 2, 3].map(|k| f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]])))
            .collect();
        Ok(Framebuffer { width: self.width, height: self.height, pixels })
    }
}
