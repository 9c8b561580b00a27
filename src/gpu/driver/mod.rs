//! The Vulkan driver layer, after screen-13: one file per object kind (instance and messenger, device,
//! buffer, image, sampler, shader module, descriptor set, compute and graphics pipelines, offscreen
//! render target, command submission, readback, window surface and swapchain), each an RAII wrapper that owns
//! an `Arc<Device>` and frees its memory, then its handle, in `Drop`. [`Context`] is the entry point: an
//! instance (with the validation messenger when asked), a device, its queue and a `gpu-allocator`.
//! Destruction order is guaranteed by the `Arc`s: resources before the device, the allocator before
//! `vkDestroyDevice`, the device before the instance.

mod buffer;
mod descriptor;
mod device;
mod image;
mod instance;
mod pipeline;
mod pipeline_cache;
mod readback;
mod sampler;
mod shader;
mod submit;
mod swapchain;
mod target;

pub use buffer::{as_bytes, Buffer};
pub use descriptor::{Binding, DescriptorSet};
pub use device::{Device, DeviceInfo, DeviceNeeds};
pub use image::Image;
pub use instance::{Instance, Messages};
pub use pipeline::{Blend, ComputePipeline, GraphicsDesc, GraphicsPipeline};
pub use readback::Readback;
pub use sampler::Sampler;
pub use shader::ShaderModule;
pub use submit::Commands;
pub use swapchain::{Capture, Overlay, OverlayTarget, PresentRequest, Presented, Surface, Swapchain};
pub use target::{ReadableTarget, RenderTarget};

use super::GpuError;
use std::sync::Arc;

/// How to open the GPU.
#[derive(Debug, Clone, Default)]
pub struct ContextOptions {
    /// Enable `VK_LAYER_KHRONOS_validation` and count its messages (an error when the layer is missing).
    pub validation: bool,
    /// Device index or name substring; `None` reads `BONVOL_DEVICE`, then picks discrete > integrated >
    /// CPU (lavapipe).
    pub device: Option<String>,
    /// Most device memory the renderers may allocate, MiB (`--gpu-budget`).
    pub budget_mib: Option<f64>,
    /// Where the pipeline cache is kept between runs; `None` keeps it in memory only.
    pub cache_dir: Option<std::path::PathBuf>,
}

impl ContextOptions {
    /// Validation from `BONVOL_VALIDATION=1` (tests and CI set it) or a debug build; the pipeline
    /// cache in `BONVOL_CACHE_DIR` (`off`: none), else the user's cache folder.
    pub fn from_env() -> ContextOptions {
        let validation = cfg!(debug_assertions) || std::env::var("BONVOL_VALIDATION").is_ok_and(|v| v != "0");
        ContextOptions {
            validation,
            device: std::env::var("BONVOL_DEVICE").ok(),
            budget_mib: None,
            cache_dir: pipeline_cache::default_dir(),
        }
    }
}

/// An open GPU: everything a renderer needs.
pub struct Context {
    pub device: Arc<Device>,
}

impl Context {
    pub fn new(opts: &ContextOptions) -> Result<Context, GpuError> {
        let instance = Arc::new(Instance::new(opts.validation)?);
        let budget = opts.budget_mib.map(|m| (m * 1024.0 * 1024.0) as u64);
        let needs = DeviceNeeds { cache_dir: opts.cache_dir.as_deref(), ..Default::default() };
        let device = Arc::new(Device::with_needs(instance, opts.device.as_deref(), budget, &needs)?);
        Ok(Context { device })
    }

    /// The validation messages counted so far (readable after the context is dropped).
    pub fn messages(&self) -> Arc<Messages> {
        self.device.instance().messages()
    }

    /// The devices the loader sees, for `bonvol devices`.
    pub fn list() -> Result<Vec<DeviceInfo>, GpuError> {
        let instance = Instance::new(false)?;
        device::list(&instance)
    }
}
