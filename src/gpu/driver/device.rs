//! Physical-device choice and the logical device with its one compute queue and memory allocator,
//! and the checks of the capabilities the renderers rely on beyond Vulkan's guarantees (graphics on
//! that queue, format features, buffer ranges), each failing with the feature it misses.
//!
//! Preference: discrete GPU, then integrated, then virtual, then CPU (lavapipe); `BONVOL_DEVICE` (an
//! index into the listed devices or a name substring) overrides. The allocator lives in the device and
//! is dropped before `vkDestroyDevice`; every resource holds an `Arc<Device>`, so it cannot outlive it.

use super::pipeline_cache::PipelineCache;
use super::Instance;
use crate::gpu::{GpuError, VkContext};
use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// What `bonvol devices` shows of one device.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub kind: String,
    pub api: String,
    pub max_image_dimension_3d: u32,
    pub has_compute: bool,
}

/// The logical device, its compute queue and its allocator.
pub struct Device {
    instance: Arc<Instance>,
    pub physical: vk::PhysicalDevice,
    pub raw: ash::Device,
    pub queue: Mutex<vk::Queue>,
    pub queue_family: u32,
    /// Whether the queue also takes graphics work (slicing and projection need it).
    pub graphics: bool,
    pub info: DeviceInfo,
    pub limits: vk::PhysicalDeviceLimits,
    allocator: ManuallyDrop<Mutex<Allocator>>,
    /// Every pipeline is made through it (`pipeline_cache`).
    cache: Mutex<PipelineCache>,
    debug: Option<ash::ext::debug_utils::Device>,
    /// Most bytes of device memory the renderers may hold (`--gpu-budget`), and what they hold.
    budget: Option<u64>,
    used: AtomicU64,
}

fn kind_rank(t: vk::PhysicalDeviceType) -> (u32, &'static str) {
    match t {
        vk::PhysicalDeviceType::DISCRETE_GPU => (0, "discrete"),
        vk::PhysicalDeviceType::INTEGRATED_GPU => (1, "integrated"),
        vk::PhysicalDeviceType::VIRTUAL_GPU => (2, "virtual"),
        vk::PhysicalDeviceType::CPU => (3, "cpu"),
        _ => (4, "other"),
    }
}

/// A queue family with compute, one that also does graphics where there is one (the raster methods
/// and the compute ray caster then share one queue).
fn compute_family(instance: &Instance, pd: vk::PhysicalDevice) -> Option<u32> {
    let families = unsafe { instance.raw.get_physical_device_queue_family_properties(pd) };
    let with = |flags: vk::QueueFlags| families.iter().position(|f| f.queue_flags.contains(flags));
    with(vk::QueueFlags::COMPUTE | vk::QueueFlags::GRAPHICS).or_else(|| with(vk::QueueFlags::COMPUTE)).map(|i| i as u32)
}

/// Every physical device, in the loader's order.
pub(crate) fn list(instance: &Instance) -> Result<Vec<DeviceInfo>, GpuError> {
    let pds = unsafe { instance.raw.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    Ok(pds.iter().enumerate().map(|(index, &pd)| describe(instance, pd, index)).collect())
}

fn describe(instance: &Instance, pd: vk::PhysicalDevice, index: usize) -> DeviceInfo {
    let p = unsafe { instance.raw.get_physical_device_properties(pd) };
    let name = p.device_name_as_c_str().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let v = p.api_version;
    DeviceInfo {
        index,
        name,
        kind: kind_rank(p.device_type).1.to_string(),
        api: format!("{}.{}.{}", vk::api_version_major(v), vk::api_version_minor(v), vk::api_version_patch(v)),
        max_image_dimension_3d: p.limits.max_image_dimension3_d,
        has_compute: compute_family(instance, pd).is_some(),
    }
}

/// What a device must offer beyond a compute queue: its queue able to present (to a surface), and
/// device extensions (the swapchain).
#[derive(Default)]
pub struct DeviceNeeds<'a> {
    pub presents: Option<&'a dyn Fn(vk::PhysicalDevice, u32) -> bool>,
    pub extensions: &'a [*const std::ffi::c_char],
    /// Where the pipeline cache is kept between runs.
    pub cache_dir: Option<&'a std::path::Path>,
}

impl Device {
    pub fn new(instance: Arc<Instance>, choice: Option<&str>, budget: Option<u64>) -> Result<Device, GpuError> {
        Device::with_needs(instance, choice, budget, &DeviceNeeds::default())
    }

    pub fn with_needs(
        instance: Arc<Instance>,
        choice: Option<&str>,
        budget: Option<u64>,
        needs: &DeviceNeeds,
    ) -> Result<Device, GpuError> {
        let pds = unsafe { instance.raw.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
        let infos: Vec<DeviceInfo> = pds.iter().enumerate().map(|(i, &pd)| describe(&instance, pd, i)).collect();
        let fits = |i: usize| match (compute_family(&instance, pds[i]), needs.presents) {
            (Some(f), Some(presents)) => presents(pds[i], f),
            (f, None) => f.is_some(),
            (None, _) => false,
        };
        let usable: Vec<usize> = (0..pds.len()).filter(|&i| fits(i)).collect();
        if usable.is_empty() {
            return Err(GpuError::NoDevice);
        }
        let index = match choice.filter(|c| !c.is_empty()) {
            Some(c) => {
                let by_index = c.parse::<usize>().ok().filter(|i| usable.contains(i));
                let by_name =
                    usable.iter().copied().find(|&i| infos[i].name.to_lowercase().contains(&c.to_lowercase()));
                by_index.or(by_name).ok_or_else(|| {
                    let names: Vec<String> =
                        infos.iter().map(|d| format!("{}: {} ({})", d.index, d.name, d.kind)).collect();
                    GpuError::NoSuchDevice(c.to_string(), names.join(", "))
                })?
            }
            None => *usable
                .iter()
                .min_by_key(|&&i| {
                    kind_rank(unsafe { instance.raw.get_physical_device_properties(pds[i]) }.device_type).0
                })
                .expect("usable is not empty"),
        };
        let physical = pds[index];
        let queue_family = compute_family(&instance, physical).ok_or(GpuError::NoDevice)?;
        let graphics = unsafe { instance.raw.get_physical_device_queue_family_properties(physical) }
            [queue_family as usize]
            .queue_flags
            .contains(vk::QueueFlags::GRAPHICS);
        let limits = unsafe { instance.raw.get_physical_device_properties(physical) }.limits;
        let priorities = [1.0f32];
        let queues =
            [vk::DeviceQueueCreateInfo::default().queue_family_index(queue_family).queue_priorities(&priorities)];
        let info =
            vk::DeviceCreateInfo::default().queue_create_infos(&queues).enabled_extension_names(needs.extensions);
        let raw = unsafe { instance.raw.create_device(physical, &info, None) }.vk("vkCreateDevice")?;
        let queue = unsafe { raw.get_device_queue(queue_family, 0) };
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.raw.clone(),
            device: raw.clone(),
            physical_device: physical,
            debug_settings: Default::default(),
            buffer_device_address: false,
            allocation_sizes: Default::default(),
        });
        let allocator = match allocator {
            Ok(a) => a,
            Err(e) => {
                unsafe { raw.destroy_device(None) };
                return Err(e.into());
            }
        };
        let props = unsafe { instance.raw.get_physical_device_properties(physical) };
        let cache = match PipelineCache::open(&raw, &props, needs.cache_dir) {
            Ok(c) => c,
            Err(e) => {
                drop(allocator);
                unsafe { raw.destroy_device(None) };
                return Err(e);
            }
        };
        let debug = instance.validating().then(|| ash::ext::debug_utils::Device::new(&instance.raw, &raw));
        Ok(Device {
            info: infos[index].clone(),
            instance,
            physical,
            raw,
            queue: Mutex::new(queue),
            queue_family,
            graphics,
            limits,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            cache: Mutex::new(cache),
            debug,
            budget,
            used: AtomicU64::new(0),
        })
    }

    /// Fails unless images of `format` with optimal tiling support `needed`, naming `what` needs it.
    pub fn require_format(
        &self,
        format: vk::Format,
        needed: vk::FormatFeatureFlags,
        what: &str,
    ) -> Result<(), GpuError> {
        let props = unsafe { self.instance.raw.get_physical_device_format_properties(self.physical, format) };
        let missing = needed & !props.optimal_tiling_features;
        if missing.is_empty() {
            Ok(())
        } else {
            Err(GpuError::Unsupported(format!(
                "{what} needs {format:?} images with {missing:?}, which this device lacks"
            )))
        }
    }

    /// Fails unless the queue takes graphics work, naming `what` needs it.
    pub fn require_graphics(&self, what: &str) -> Result<(), GpuError> {
        if self.graphics {
            Ok(())
        } else {
            Err(GpuError::Unsupported(format!(
                "{what} needs a queue with graphics, which this device's compute queue lacks; use --method gpu or cpu"
            )))
        }
    }

    /// The pipeline cache every pipeline is made through.
    pub fn pipeline_cache(&self) -> vk::PipelineCache {
        self.cache.lock().unwrap_or_else(|p| p.into_inner()).raw
    }

    pub fn instance(&self) -> &Instance {
        &self.instance
    }

    /// Runs `f` with the allocator locked.
    pub fn with_allocator<T>(&self, f: impl FnOnce(&mut Allocator) -> T) -> T {
        let mut a = self.allocator.lock().unwrap_or_else(|p| p.into_inner());
        f(&mut a)
    }

    /// Allocates memory for `requirements`; on failure runs `cleanup` (destroying the handle that
    /// wanted it) before returning the error.
    pub fn allocate(
        &self,
        requirements: vk::MemoryRequirements,
        location: gpu_allocator::MemoryLocation,
        linear: bool,
        name: &str,
        cleanup: impl FnOnce(),
    ) -> Result<gpu_allocator::vulkan::Allocation, GpuError> {
        use gpu_allocator::vulkan::{AllocationCreateDesc, AllocationScheme};
        let desc = AllocationCreateDesc {
            name,
            requirements,
            location,
            linear,
            allocation_scheme: AllocationScheme::GpuAllocatorManaged,
        };
        if let Some(budget) = self.budget {
            let used = self.used.load(Ordering::SeqCst);
            if used + requirements.size > budget {
                cleanup();
                return Err(GpuError::Budget { name: name.to_string(), need: requirements.size, used, budget });
            }
        }
        let a = self.with_allocator(|a| a.allocate(&desc)).map_err(|e| {
            cleanup();
            GpuError::from(e)
        })?;
        self.used.fetch_add(a.size(), Ordering::SeqCst);
        Ok(a)
    }

    /// Returns an allocation to the allocator.
    pub fn free(&self, a: gpu_allocator::vulkan::Allocation) {
        self.used.fetch_sub(a.size(), Ordering::SeqCst);
        let _ = self.with_allocator(|al| al.free(a));
    }

    /// Names an object for validation messages and debuggers (no-op without debug utils).
    pub fn name<H: vk::Handle>(&self, handle: H, name: &str) {
        if let Some(d) = &self.debug {
            if let Ok(c) = std::ffi::CString::new(name) {
                let info = vk::DebugUtilsObjectNameInfoEXT::default().object_handle(handle).object_name(&c);
                // Naming is best effort.
                let _ = unsafe { d.set_debug_utils_object_name(&info) };
            }
        }
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: every resource holds an Arc<Device>, so all are gone; the allocator's memory blocks
        // are freed before the device is destroyed.
        unsafe {
            let _ = self.raw.device_wait_idle();
            self.cache.get_mut().unwrap_or_else(|p| p.into_inner()).close(&self.raw);
            ManuallyDrop::drop(&mut self.allocator);
            self.raw.destroy_device(None);
        }
    }
}
