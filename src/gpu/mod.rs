//! The Vulkan side: a small driver layer ([`driver`], one file per Vulkan object, RAII throughout) and
//! one module per rendering method. Nothing in the CPU core depends on this module.
//!
//! Errors at this boundary are one narrow enum, [`GpuError`]: a missing loader, device or layer names
//! what to install and that the CPU methods still work.

pub mod driver;
mod optics_data;
pub mod projection;
pub mod raycast;
pub mod segment_pin;
pub mod shaders;
pub mod slicing;

pub use driver::{Context, ContextOptions, DeviceInfo};
pub use optics_data::{modes, TF_POINTS_MAX, TF_SPLITS_MAX};

use ash::vk;
use thiserror::Error;

/// What can go wrong on the GPU side.
#[derive(Debug, Error)]
pub enum GpuError {
    #[error("no Vulkan loader ({0}): install libvulkan1 and a driver (mesa-vulkan-drivers gives lavapipe); the CPU methods (--method cpu) still work")]
    NoLoader(String),
    #[error("no Vulkan device with a compute queue: install mesa-vulkan-drivers (lavapipe) or a GPU driver; the CPU methods (--method cpu) still work")]
    NoDevice,
    #[error("BONVOL_DEVICE={0} matches none of the devices: {1}")]
    NoSuchDevice(String, String),
    #[error("validation requested but VK_LAYER_KHRONOS_validation is not installed: install vulkan-validationlayers")]
    NoValidationLayer,
    #[error("{call} failed: {result}")]
    Vk { call: &'static str, result: vk::Result },
    #[error("GPU memory: {0}; try a smaller image or volume, or --method cpu")]
    Memory(#[from] gpu_allocator::AllocationError),
    #[error("GPU memory budget exceeded allocating {name}: needs {need} bytes with {used} of {budget} in use; raise --gpu-budget or use --method cpu")]
    Budget { name: String, need: u64, used: u64, budget: u64 },
    #[error("the device lost its context (VK_ERROR_DEVICE_LOST) during {0}; the GPU may have hung or reset")]
    DeviceLost(&'static str),
    #[error("unsupported on this device: {0}")]
    Unsupported(String),
    /// The method cannot draw this scene as asked (a user's choice, not the device's limit).
    #[error("{0}")]
    Refused(String),
}

/// Attaches the Vulkan call's name to its error.
pub(crate) trait VkContext<T> {
    fn vk(self, call: &'static str) -> Result<T, GpuError>;
}

impl<T> VkContext<T> for Result<T, vk::Result> {
    fn vk(self, call: &'static str) -> Result<T, GpuError> {
        self.map_err(|result| match result {
            vk::Result::ERROR_DEVICE_LOST => GpuError::DeviceLost(call),
            result => GpuError::Vk { call, result },
        })
    }
}
