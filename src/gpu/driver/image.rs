//! An image (1-D, 2-D or 3-D) with its memory and one view.

use super::Device;
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use gpu_allocator::vulkan::Allocation;
use gpu_allocator::MemoryLocation;
use std::sync::Arc;

pub struct Image {
    device: Arc<Device>,
    pub raw: vk::Image,
    pub view: vk::ImageView,
    allocation: Option<Allocation>,
    pub extent: vk::Extent3D,
    pub format: vk::Format,
}

impl Image {
    /// A device-local image of the given type (1-D, 2-D or 3-D), with a view of the same type.
    pub fn new(
        device: &Arc<Device>,
        ty: vk::ImageType,
        extent: vk::Extent3D,
        format: vk::Format,
        usage: vk::ImageUsageFlags,
        name: &str,
    ) -> Result<Image, GpuError> {
        let view_ty = match ty {
            vk::ImageType::TYPE_1D => vk::ImageViewType::TYPE_1D,
            vk::ImageType::TYPE_2D => vk::ImageViewType::TYPE_2D,
            _ => vk::ImageViewType::TYPE_3D,
        };
        let info = vk::ImageCreateInfo::default()
            .image_type(ty)
            .format(format)
            .extent(extent)
            .mip_levels(1)
            .array_layers(1)
            .samples(vk::SampleCountFlags::TYPE_1)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        let raw = unsafe { device.raw.create_image(&info, None) }.vk("vkCreateImage")?;
        let requirements = unsafe { device.raw.get_image_memory_requirements(raw) };
        let allocation = device.allocate(requirements, MemoryLocation::GpuOnly, false, name, || unsafe {
            device.raw.destroy_image(raw, None)
        })?;
        let mut img =
            Image { device: device.clone(), raw, view: vk::ImageView::null(), allocation: None, extent, format };
        unsafe { device.raw.bind_image_memory(raw, allocation.memory(), allocation.offset()) }
            .vk("vkBindImageMemory")?;
        img.allocation = Some(allocation);
        let range =
            vk::ImageSubresourceRange::default().aspect_mask(vk::ImageAspectFlags::COLOR).level_count(1).layer_count(1);
        let vinfo =
            vk::ImageViewCreateInfo::default().image(raw).view_type(view_ty).format(format).subresource_range(range);
        img.view = unsafe { device.raw.create_image_view(&vinfo, None) }.vk("vkCreateImageView")?;
        device.name(raw, name);
        Ok(img)
    }

    /// Records a layout transition of the whole image, with the access masks and stages around it.
    pub fn barrier(
        &self,
        cmd: vk::CommandBuffer,
        (old, new): (vk::ImageLayout, vk::ImageLayout),
        (src_access, dst_access): (vk::AccessFlags, vk::AccessFlags),
        (src_stage, dst_stage): (vk::PipelineStageFlags, vk::PipelineStageFlags),
    ) {
        let range =
            vk::ImageSubresourceRange::default().aspect_mask(vk::ImageAspectFlags::COLOR).level_count(1).layer_count(1);
        let b = vk::ImageMemoryBarrier::default()
            .src_access_mask(src_access)
            .dst_access_mask(dst_access)
            .old_layout(old)
            .new_layout(new)
            .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
            .image(self.raw)
            .subresource_range(range);
        // SAFETY: `cmd` is recording and the image is alive for as long as it runs.
        unsafe {
            self.device.raw.cmd_pipeline_barrier(
                cmd,
                src_stage,
                dst_stage,
                vk::DependencyFlags::empty(),
                &[],
                &[],
                &[b],
            )
        };
    }

    /// A 1-D RGBA32F table of `width` entries to sample (a colour lookup table), filled by upload.
    pub fn table_1d(device: &Arc<Device>, width: u32, name: &str) -> Result<Image, GpuError> {
        Image::table(device, vk::ImageType::TYPE_1D, vk::Extent3D { width, height: 1, depth: 1 }, name)
    }

    /// An `n × n` RGBA32F table to sample (a pre-integration table), filled by upload.
    pub fn table_2d(device: &Arc<Device>, n: u32, name: &str) -> Result<Image, GpuError> {
        Image::table(device, vk::ImageType::TYPE_2D, vk::Extent3D { width: n, height: n, depth: 1 }, name)
    }

    /// An RGBA32F table sampled with linear filtering: checks the format can be.
    fn table(device: &Arc<Device>, ty: vk::ImageType, extent: vk::Extent3D, name: &str) -> Result<Image, GpuError> {
        use vk::FormatFeatureFlags as F;
        let format = vk::Format::R32G32B32A32_SFLOAT;
        device.require_format(format, F::SAMPLED_IMAGE | F::SAMPLED_IMAGE_FILTER_LINEAR | F::TRANSFER_DST, name)?;
        let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
        Image::new(device, ty, extent, format, usage, name)
    }

    /// A 2-D (`dims[2] == 1`) or 3-D image of `dims` texels that shaders fetch by integer
    /// coordinates (no filtering), checked against the format's features and the device's largest
    /// image of that type.
    pub fn texels(
        device: &Arc<Device>,
        ty: vk::ImageType,
        dims: [u32; 3],
        format: vk::Format,
        name: &str,
    ) -> Result<Image, GpuError> {
        use vk::FormatFeatureFlags as F;
        device.require_format(format, F::SAMPLED_IMAGE | F::TRANSFER_DST, name)?;
        let (limit, what) = match ty {
            vk::ImageType::TYPE_2D => (device.limits.max_image_dimension2_d, "maxImageDimension2D"),
            _ => (device.limits.max_image_dimension3_d, "maxImageDimension3D"),
        };
        if dims.iter().any(|&d| d > limit) || (ty == vk::ImageType::TYPE_2D && dims[2] != 1) {
            return Err(GpuError::Unsupported(format!(
                "{name} is {}x{}x{} texels, more than an image may hold here ({what} {limit}); use --method cpu",
                dims[0], dims[1], dims[2]
            )));
        }
        let extent = vk::Extent3D { width: dims[0], height: dims[1], depth: dims[2] };
        let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
        Image::new(device, ty, extent, format, usage, name)
    }

    /// Uploads each image's tightly packed texels through a staging buffer, all in one submission,
    /// leaving the images in `SHADER_READ_ONLY_OPTIMAL`.
    pub fn upload_all(device: &Arc<Device>, uploads: &[(&Image, &[u8])]) -> Result<(), GpuError> {
        let staging: Vec<super::Buffer> = uploads
            .iter()
            .map(|(_, bytes)| super::Buffer::staging(device, bytes, "image staging"))
            .collect::<Result<_, _>>()?;
        let mut cmds = super::Commands::new(device)?;
        for ((img, _), s) in uploads.iter().zip(&staging) {
            img.record_upload(cmds.cmd, s);
        }
        cmds.submit_and_wait()
    }

    /// Records the upload of `staging` (tightly packed texels) into the whole image, leaving it in
    /// `SHADER_READ_ONLY_OPTIMAL` for sampling.
    pub fn record_upload(&self, cmd: vk::CommandBuffer, staging: &super::Buffer) {
        use vk::{AccessFlags as A, ImageLayout as L, PipelineStageFlags as S};
        self.barrier(
            cmd,
            (L::UNDEFINED, L::TRANSFER_DST_OPTIMAL),
            (A::empty(), A::TRANSFER_WRITE),
            (S::TOP_OF_PIPE, S::TRANSFER),
        );
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default().aspect_mask(vk::ImageAspectFlags::COLOR).layer_count(1),
            )
            .image_extent(self.extent);
        // SAFETY: `cmd` is recording; both resources outlive its execution.
        unsafe {
            self.device.raw.cmd_copy_buffer_to_image(cmd, staging.raw, self.raw, L::TRANSFER_DST_OPTIMAL, &[region])
        };
        self.barrier(
            cmd,
            (L::TRANSFER_DST_OPTIMAL, L::SHADER_READ_ONLY_OPTIMAL),
            (A::TRANSFER_WRITE, A::SHADER_READ),
            (S::TRANSFER, S::FRAGMENT_SHADER | S::COMPUTE_SHADER),
        );
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        unsafe { self.device.raw.destroy_image_view(self.view, None) };
        if let Some(a) = self.allocation.take() {
            self.device.free(a);
        }
        unsafe { self.device.raw.destroy_image(self.raw, None) };
    }
}
