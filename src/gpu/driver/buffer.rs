//! A buffer with its memory: host-visible for uploads, readback and what a frame rewrites (lavapipe
//! and integrated GPUs share memory; on discrete GPUs the driver places `CpuToGpu` memory in BAR or
//! system memory), device-local for what shaders read frame after frame ([`Buffer::device_storage`]).

use super::Device;
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use gpu_allocator::vulkan::Allocation;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

/// Fails unless `bytes` fit one storage buffer binding (`maxStorageBufferRange`).
fn storage_fits(device: &Device, bytes: usize, name: &str) -> Result<(), GpuError> {
    let limit = device.limits.max_storage_buffer_range as u64;
    if bytes as u64 > limit {
        return Err(GpuError::Unsupported(format!(
            "{name} is {bytes} bytes, more than one storage buffer may hold here (maxStorageBufferRange {limit}); use --method cpu or a smaller volume"
        )));
    }
    Ok(())
}

/// Plain `Copy` data viewed as bytes (buffer contents, push constants).
pub fn as_bytes<T: Copy>(v: &[T]) -> &[u8] {
    // SAFETY: `T: Copy` plain data; the slice covers exactly its bytes.
    unsafe { std::slice::from_raw_parts(v.as_ptr() as *const u8, std::mem::size_of_val(v)) }
}

pub struct Buffer {
    device: Arc<Device>,
    pub raw: vk::Buffer,
    allocation: Option<Allocation>,
    pub size: u64,
}

impl Buffer {
    pub fn new(
        device: &Arc<Device>,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
        name: &str,
    ) -> Result<Buffer, GpuError> {
        let size = size.max(16);
        let info = vk::BufferCreateInfo::default().size(size).usage(usage).sharing_mode(vk::SharingMode::EXCLUSIVE);
        let raw = unsafe { device.raw.create_buffer(&info, None) }.vk("vkCreateBuffer")?;
        let requirements = unsafe { device.raw.get_buffer_memory_requirements(raw) };
        let allocation =
            device.allocate(requirements, location, true, name, || unsafe { device.raw.destroy_buffer(raw, None) })?;
        let mut b = Buffer { device: device.clone(), raw, allocation: None, size };
        unsafe { device.raw.bind_buffer_memory(raw, allocation.memory(), allocation.offset()) }
            .vk("vkBindBufferMemory")?;
        b.allocation = Some(allocation);
        device.name(raw, name);
        Ok(b)
    }

    /// A host-visible buffer of `usage` holding `data`.
    pub fn filled<T: Copy>(
        device: &Arc<Device>,
        data: &[T],
        usage: vk::BufferUsageFlags,
        name: &str,
    ) -> Result<Buffer, GpuError> {
        let bytes = as_bytes(data);
        // Empty data is fine: `new` never makes a buffer smaller than 16 bytes.
        let mut b = Buffer::new(device, bytes.len() as u64, usage, MemoryLocation::CpuToGpu, name)?;
        b.write(bytes)?;
        Ok(b)
    }

    /// A storage buffer holding `data`; no larger than a shader may bind (`maxStorageBufferRange`,
    /// as little as 128 MiB).
    pub fn storage<T: Copy>(device: &Arc<Device>, data: &[T], name: &str) -> Result<Buffer, GpuError> {
        storage_fits(device, std::mem::size_of_val(data), name)?;
        Buffer::filled(device, data, vk::BufferUsageFlags::STORAGE_BUFFER, name)
    }

    /// Device-local storage buffers holding `data` (one per entry, with its name), uploaded through
    /// staging buffers in one submission and made visible to the shaders: for what they read frame
    /// after frame, which host-visible memory would serve across the bus on a discrete GPU.
    pub fn device_storage(device: &Arc<Device>, data: &[(&[u8], &str)]) -> Result<Vec<Buffer>, GpuError> {
        for (bytes, name) in data {
            storage_fits(device, bytes.len(), name)?;
        }
        Buffer::device_local(device, data, vk::BufferUsageFlags::STORAGE_BUFFER)
    }

    /// Device-local uniform buffers holding `data`, as [`Buffer::device_storage`] makes storage
    /// buffers; each no larger than one uniform binding may be (`maxUniformBufferRange`).
    pub fn device_uniform(device: &Arc<Device>, data: &[(&[u8], &str)]) -> Result<Vec<Buffer>, GpuError> {
        let limit = device.limits.max_uniform_buffer_range as usize;
        if let Some((bytes, name)) = data.iter().find(|(b, _)| b.len() > limit) {
            return Err(GpuError::Unsupported(format!(
                "{name} is {} bytes, more than a uniform buffer may hold here (maxUniformBufferRange {limit})",
                bytes.len()
            )));
        }
        Buffer::device_local(device, data, vk::BufferUsageFlags::UNIFORM_BUFFER)
    }

    fn device_local(
        device: &Arc<Device>,
        data: &[(&[u8], &str)],
        kind: vk::BufferUsageFlags,
    ) -> Result<Vec<Buffer>, GpuError> {
        let mut out = Vec::with_capacity(data.len());
        let mut staging = Vec::with_capacity(data.len());
        for (bytes, name) in data {
            let usage = kind | vk::BufferUsageFlags::TRANSFER_DST;
            out.push(Buffer::new(device, bytes.len() as u64, usage, MemoryLocation::GpuOnly, name)?);
            staging.push(Buffer::staging(device, bytes, name)?);
        }
        let mut cmds = super::Commands::new(device)?;
        let mut shaders = vk::PipelineStageFlags::COMPUTE_SHADER;
        if device.graphics {
            shaders |= vk::PipelineStageFlags::VERTEX_SHADER | vk::PipelineStageFlags::FRAGMENT_SHADER;
        }
        let visible = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(vk::AccessFlags::SHADER_READ);
        // SAFETY: recording; the buffers outlive the submission, which is waited for.
        unsafe {
            for ((bytes, _), (dst, src)) in data.iter().zip(out.iter().zip(&staging)) {
                if !bytes.is_empty() {
                    let region = [vk::BufferCopy { src_offset: 0, dst_offset: 0, size: bytes.len() as u64 }];
                    device.raw.cmd_copy_buffer(cmds.cmd, src.raw, dst.raw, &region);
                }
            }
            device.raw.cmd_pipeline_barrier(
                cmds.cmd,
                vk::PipelineStageFlags::TRANSFER,
                shaders,
                vk::DependencyFlags::empty(),
                &[visible],
                &[],
                &[],
            );
        }
        cmds.submit_and_wait()?;
        Ok(out)
    }

    /// A uniform buffer holding one `#[repr(C)]` block.
    pub fn uniform<T: Copy>(device: &Arc<Device>, value: &T, name: &str) -> Result<Buffer, GpuError> {
        Buffer::filled(device, std::slice::from_ref(value), vk::BufferUsageFlags::UNIFORM_BUFFER, name)
    }

    /// A staging buffer (transfer source) holding `data`, for uploads to images.
    pub fn staging<T: Copy>(device: &Arc<Device>, data: &[T], name: &str) -> Result<Buffer, GpuError> {
        Buffer::filled(device, data, vk::BufferUsageFlags::TRANSFER_SRC, name)
    }

    /// Copies bytes into the mapped memory.
    pub fn write(&mut self, bytes: &[u8]) -> Result<(), GpuError> {
        let slice = self
            .allocation
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .ok_or_else(|| GpuError::Unsupported("buffer memory is not host-visible".into()))?;
        slice[..bytes.len()].copy_from_slice(bytes);
        Ok(())
    }

    /// The mapped memory.
    pub fn read(&self) -> Result<&[u8], GpuError> {
        self.allocation
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .ok_or_else(|| GpuError::Unsupported("buffer memory is not host-visible".into()))
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        if let Some(a) = self.allocation.take() {
            self.device.free(a);
        }
        unsafe { self.device.raw.destroy_buffer(self.raw, None) };
    }
}
