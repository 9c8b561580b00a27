//! The pipeline cache, kept on disk between runs: a later run hands the driver what it compiled
//! before, so a method's first frame skips most of its pipeline creation. One file per device and
//! driver build (named by the device's `pipelineCacheUUID`), read when the device opens and written
//! when it closes (through a temporary file and a rename, so a crash never leaves half a cache).
//! The driver checks the data's header itself and ignores a cache from another device or driver.

use crate::gpu::{GpuError, VkContext};
use ash::vk;
use std::path::{Path, PathBuf};

pub(super) struct PipelineCache {
    pub raw: vk::PipelineCache,
    /// Where the cache is written back; none when it is kept in memory only.
    path: Option<PathBuf>,
}

impl PipelineCache {
    /// Opens the cache for a device with properties `props`, from `dir` when given (unreadable or
    /// missing data starts an empty cache).
    pub fn open(
        device: &ash::Device,
        props: &vk::PhysicalDeviceProperties,
        dir: Option<&Path>,
    ) -> Result<PipelineCache, GpuError> {
        let uuid: String = props.pipeline_cache_uuid.iter().map(|b| format!("{b:02x}")).collect();
        let path = dir.map(|d| d.join(format!("pipelines-{uuid}.bin")));
        let data = path.as_ref().and_then(|p| std::fs::read(p).ok()).unwrap_or_default();
        let info = vk::PipelineCacheCreateInfo::default().initial_data(&data);
        let raw = match unsafe { device.create_pipeline_cache(&info, None) } {
            Ok(raw) => raw,
            // Data the driver refuses outright: start empty.
            Err(_) if !data.is_empty() => {
                unsafe { device.create_pipeline_cache(&Default::default(), None) }.vk("vkCreatePipelineCache")?
            }
            Err(e) => return Err(e).vk("vkCreatePipelineCache"),
        };
        Ok(PipelineCache { raw, path })
    }

    /// Writes the cache back (best effort: a cache that cannot be saved only costs a later run
    /// time) and destroys it.
    pub fn close(&mut self, device: &ash::Device) {
        if let Some(path) = &self.path {
            if let Ok(data) = unsafe { device.get_pipeline_cache_data(self.raw) } {
                let _ = save(path, &data);
            }
        }
        unsafe { device.destroy_pipeline_cache(self.raw, None) };
        self.raw = vk::PipelineCache::null();
    }
}

fn save(path: &Path, data: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, data)?;
    std::fs::rename(&tmp, path)
}

/// The cache folder for this user: `BONVOL_CACHE_DIR` (`off`: none), else `$XDG_CACHE_HOME/bonvol`,
/// else `~/.cache/bonvol`.
pub fn default_dir() -> Option<PathBuf> {
    match std::env::var_os("BONVOL_CACHE_DIR") {
        Some(d) if d == "off" => None,
        Some(d) => Some(PathBuf::from(d)),
        None => std::env::var_os("XDG_CACHE_HOME")
            .map(PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
            .map(|d| d.join("bonvol")),
    }
}
