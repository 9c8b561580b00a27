//! The Vulkan instance and the validation messenger.
//!
//! With validation on, `VK_LAYER_KHRONOS_validation` is enabled and a debug-utils messenger is both
//! chained into `VkInstanceCreateInfo` (so instance creation and destruction are covered) and created
//! as an object. The callback only counts warnings and errors and keeps their text; it never panics
//! (a panic across `extern "system"` aborts).

use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};

const VALIDATION: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Validation warnings and errors seen by the messenger.
#[derive(Debug, Default)]
pub struct Messages {
    count: AtomicU32,
    texts: Mutex<Vec<String>>,
}

impl Messages {
    pub fn count(&self) -> u32 {
        self.count.load(Ordering::SeqCst)
    }

    pub fn texts(&self) -> Vec<String> {
        self.texts.lock().map(|t| t.clone()).unwrap_or_default()
    }
}

unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    let counted = vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR;
    if !severity.intersects(counted) || user.is_null() {
        return vk::FALSE;
    }
    let _ = std::panic::catch_unwind(|| {
        // SAFETY: `user` is the `Messages` the instance keeps alive for as long as the messenger.
        let messages = unsafe { &*(user as *const Messages) };
        messages.count.fetch_add(1, Ordering::SeqCst);
        let text = unsafe { data.as_ref() }
            .and_then(|d| {
                (!d.p_message.is_null()).then(|| unsafe { CStr::from_ptr(d.p_message) }.to_string_lossy().into_owned())
            })
            .unwrap_or_default();
        if let Ok(mut t) = messages.texts.lock() {
            t.push(text);
        }
    });
    vk::FALSE
}

/// The loader entry, the instance, and the messenger when validating.
pub struct Instance {
    pub entry: ash::Entry,
    pub raw: ash::Instance,
    debug: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    messages: Arc<Messages>,
}

impl Instance {
    pub fn new(validation: bool) -> Result<Instance, GpuError> {
        Instance::with_extensions(validation, &[])
    }

    /// An instance with extra instance extensions (the window-system ones, for a surface).
    pub fn with_extensions(validation: bool, extra: &[*const std::ffi::c_char]) -> Result<Instance, GpuError> {
        // SAFETY: loading libvulkan has no preconditions beyond the library being a Vulkan loader.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| GpuError::NoLoader(e.to_string()))?;
        let messages = Arc::new(Messages::default());
        let app = vk::ApplicationInfo::default().application_name(c"bonvol").api_version(vk::API_VERSION_1_2);
        let mut layers = Vec::new();
        let mut extensions = extra.to_vec();
        if validation {
            let available =
                unsafe { entry.enumerate_instance_layer_properties() }.vk("vkEnumerateInstanceLayerProperties")?;
            let found = available.iter().any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION));
            if !found {
                return Err(GpuError::NoValidationLayer);
            }
            layers.push(VALIDATION.as_ptr());
            extensions.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        let mut debug_info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(on_message))
            .user_data(Arc::as_ptr(&messages) as *mut c_void);
        // Synchronisation validation too: a missing barrier is reported like any other error.
        let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if validation {
            info = info.push_next(&mut debug_info).push_next(&mut features);
        }
        // SAFETY: every pointer in `info` outlives the call.
        let raw = match unsafe { entry.create_instance(&info, None) } {
            Ok(raw) => raw,
            // The loader says this when it finds no driver at all.
            Err(vk::Result::ERROR_INCOMPATIBLE_DRIVER) => return Err(GpuError::NoDevice),
            Err(e) => return Err(e).vk("vkCreateInstance"),
        };
        let debug = if validation {
            let loader = ash::ext::debug_utils::Instance::new(&entry, &raw);
            match unsafe { loader.create_debug_utils_messenger(&debug_info, None) } {
                Ok(m) => Some((loader, m)),
                Err(e) => {
                    unsafe { raw.destroy_instance(None) };
                    return Err(GpuError::Vk { call: "vkCreateDebugUtilsMessengerEXT", result: e });
                }
            }
        } else {
            None
        };
        Ok(Instance { entry, raw, debug, messages })
    }

    pub fn messages(&self) -> Arc<Messages> {
        self.messages.clone()
    }

    pub fn validating(&self) -> bool {
        self.debug.is_some()
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        // SAFETY: the device (which holds an Arc of this instance) is gone; nothing else uses these.
        unsafe {
            if let Some((loader, m)) = self.debug.take() {
                loader.destroy_debug_utils_messenger(m, None);
            }
            self.raw.destroy_instance(None);
        }
    }
}
