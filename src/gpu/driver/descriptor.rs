//! Descriptor set layouts, pools and sets: one pool per set, sized exactly for its bindings.

use super::{Buffer, Device, Image, Sampler};
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::sync::Arc;

/// One binding of a set, with the resource bound there.
#[derive(Clone, Copy)]
pub enum Binding<'a> {
    Storage(&'a Buffer),
    Uniform(&'a Buffer),
    StorageImage(&'a Image),
    /// A combined image sampler; the image must be in `SHADER_READ_ONLY_OPTIMAL`.
    Sampled(&'a Image, &'a Sampler),
}

impl Binding<'_> {
    fn kind(&self) -> vk::DescriptorType {
        match self {
            Binding::Storage(_) => vk::DescriptorType::STORAGE_BUFFER,
            Binding::Uniform(_) => vk::DescriptorType::UNIFORM_BUFFER,
            Binding::StorageImage(_) => vk::DescriptorType::STORAGE_IMAGE,
            Binding::Sampled(..) => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
        }
    }
}

/// The layout for bindings `0..n` of the given kinds, visible to `stages`.
pub(crate) fn layout(
    device: &Device,
    kinds: &[vk::DescriptorType],
    stages: vk::ShaderStageFlags,
) -> Result<vk::DescriptorSetLayout, GpuError> {
    let bindings: Vec<_> = kinds
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            vk::DescriptorSetLayoutBinding::default()
                .binding(i as u32)
                .descriptor_type(k)
                .descriptor_count(1)
                .stage_flags(stages)
        })
        .collect();
    let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
    unsafe { device.raw.create_descriptor_set_layout(&info, None) }.vk("vkCreateDescriptorSetLayout")
}

/// A descriptor set and the pool it came from.
pub struct DescriptorSet {
    device: Arc<Device>,
    pool: vk::DescriptorPool,
    pub raw: vk::DescriptorSet,
}

impl DescriptorSet {
    /// Allocates a set of `layout` and writes `bindings` (binding `i` = `bindings[i]`).
    pub fn new(
        device: &Arc<Device>,
        layout: vk::DescriptorSetLayout,
        bindings: &[Binding],
    ) -> Result<DescriptorSet, GpuError> {
        let mut sizes: Vec<vk::DescriptorPoolSize> = Vec::new();
        for b in bindings {
            match sizes.iter_mut().find(|s| s.ty == b.kind()) {
                Some(s) => s.descriptor_count += 1,
                None => sizes.push(vk::DescriptorPoolSize { ty: b.kind(), descriptor_count: 1 }),
            }
        }
        let info = vk::DescriptorPoolCreateInfo::default().max_sets(1).pool_sizes(&sizes);
        let pool = unsafe { device.raw.create_descriptor_pool(&info, None) }.vk("vkCreateDescriptorPool")?;
        let mut set = DescriptorSet { device: device.clone(), pool, raw: vk::DescriptorSet::null() };
        let layouts = [layout];
        let alloc = vk::DescriptorSetAllocateInfo::default().descriptor_pool(pool).set_layouts(&layouts);
        set.raw = unsafe { device.raw.allocate_descriptor_sets(&alloc) }.vk("vkAllocateDescriptorSets")?[0];
        let buffers: Vec<[vk::DescriptorBufferInfo; 1]> = bindings
            .iter()
            .map(|b| match b {
                Binding::Storage(buf) | Binding::Uniform(buf) => {
                    [vk::DescriptorBufferInfo { buffer: buf.raw, offset: 0, range: vk::WHOLE_SIZE }]
                }
                Binding::StorageImage(_) | Binding::Sampled(..) => [vk::DescriptorBufferInfo::default()],
            })
            .collect();
        let images: Vec<[vk::DescriptorImageInfo; 1]> = bindings
            .iter()
            .map(|b| match b {
                Binding::StorageImage(img) => [vk::DescriptorImageInfo {
                    sampler: vk::Sampler::null(),
                    image_view: img.view,
                    image_layout: vk::ImageLayout::GENERAL,
                }],
                Binding::Sampled(img, s) => [vk::DescriptorImageInfo {
                    sampler: s.raw,
                    image_view: img.view,
                    image_layout: vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                }],
                _ => [vk::DescriptorImageInfo::default()],
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = bindings
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let w =
                    vk::WriteDescriptorSet::default().dst_set(set.raw).dst_binding(i as u32).descriptor_type(b.kind());
                match b {
                    Binding::StorageImage(_) | Binding::Sampled(..) => w.image_info(&images[i]),
                    _ => w.buffer_info(&buffers[i]),
                }
            })
            .collect();
        unsafe { device.raw.update_descriptor_sets(&writes, &[]) };
        Ok(set)
    }
}

impl Drop for DescriptorSet {
    fn drop(&mut self) {
        // Destroying the pool frees its sets.
        unsafe { self.device.raw.destroy_descriptor_pool(self.pool, None) };
    }
}
