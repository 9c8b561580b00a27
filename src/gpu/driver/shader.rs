//! A shader module from embedded SPIR-V.

use super::Device;
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::sync::Arc;

pub struct ShaderModule {
    device: Arc<Device>,
    pub raw: vk::ShaderModule,
}

impl ShaderModule {
    pub fn new(device: &Arc<Device>, spirv: &[u8], name: &str) -> Result<ShaderModule, GpuError> {
        let words = ash::util::read_spv(&mut std::io::Cursor::new(spirv))
            .map_err(|e| GpuError::Unsupported(format!("bad SPIR-V for {name}: {e}")))?;
        let info = vk::ShaderModuleCreateInfo::default().code(&words);
        let raw = unsafe { device.raw.create_shader_module(&info, None) }.vk("vkCreateShaderModule")?;
        device.name(raw, name);
        Ok(ShaderModule { device: device.clone(), raw })
    }
}

impl Drop for ShaderModule {
    fn drop(&mut self) {
        unsafe { self.device.raw.destroy_shader_module(self.raw, None) };
    }
}
