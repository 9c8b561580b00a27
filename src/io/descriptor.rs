//! The bonvol dataset descriptor: the `[volume]` table of a dataset's `<name>.toml`.
//!
//! It describes headerless data (`raw`, or `slices`: one file per z slice in numeric order) completely,
//! and for self-describing formats (`nrrd`, `nifti`, `mhd`, `vtk`, `vti`, `slc`) names the file to open.
//! Keys outside the schema, or keys that do not apply to the format, are errors: a typo must not
//! silently give another volume.

use super::raw::Layout;
use super::{header, read_all, sibling, LoadError, Problem};
use crate::volume::{Endian, Volume, VoxelType};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct VolumeTable {
    format: String,
    file: Option<String>,
    slices: Option<String>,
    first: Option<i64>,
    count: Option<usize>,
    dims: Option<Vec<usize>>,
    #[serde(rename = "type")]
    voxel_type: Option<String>,
    endian: Option<String>,
    header_bytes: Option<u64>,
    spacing: Option<Vec<f64>>,
}

/// The descriptor of a dataset folder: `<folder name>.toml`, or its only toml.
pub(crate) fn find_in_folder(dir: &Path) -> Result<PathBuf, LoadError> {
    if let Some(name) = dir.canonicalize().ok().and_then(|d| d.file_name().map(|n| n.to_owned())) {
        let p = dir.join(format!("{}.toml", name.to_string_lossy()));
        if p.is_file() {
            return Ok(p);
        }
    }
    let tomls: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Problem::Io(e).at(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    match tomls.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(header("a dataset folder needs a <name>.toml descriptor; none found").at(dir)),
        _ => Err(header("several .toml files and none named after the folder; pass the descriptor itself").at(dir)),
    }
}

/// True when the toml at `path` has a `[volume]` table (a folder's toml may only describe its files).
pub(crate) fn describes_volume(path: &Path) -> bool {
    let text = read_all(path).ok().and_then(|b| String::from_utf8(b).ok());
    text.and_then(|t| t.parse::<toml::Table>().ok()).is_some_and(|t| t.contains_key("volume"))
}

/// Loads the volume a descriptor describes.
pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let text = String::from_utf8(read_all(path)?).map_err(|_| header("descriptor is not UTF-8 text").at(path))?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| header(e.message().to_string()).at(path))?;
    let volume = table.get("volume").ok_or_else(|| header("no [volume] table").at(path))?;
    let v: VolumeTable = volume
        .clone()
        .try_into()
        .map_err(|e: toml::de::Error| header(format!("[volume]: {}", e.message())).at(path))?;
    match v.format.as_str() {
        "raw" => load_raw(path, &v),
        "slices" => load_slices(path, &v),
        "nrrd" | "nifti" | "mhd" | "vtk" | "vti" | "slc" => {
            reject_keys(
                path,
                &v,
                &[
                    ("slices", v.slices.is_some()),
                    ("first", v.first.is_some()),
                    ("count", v.count.is_some()),
                    ("dims", v.dims.is_some()),
                    ("type", v.voxel_type.is_some()),
                    ("endian", v.endian.is_some()),
                    ("header_bytes", v.header_bytes.is_some()),
                    ("spacing", v.spacing.is_some()),
                ],
            )?;
            let file = v
                .file
                .as_deref()
                .ok_or_else(|| header(format!("[volume] format '{}' needs `file`", v.format)).at(path))?;
            let target = sibling(path, file);
            let expected_ext: &[&str] = match v.format.as_str() {
                "nrrd" => &[".nrrd", ".nhdr"],
                "nifti" => &[".nii", ".nii.gz", ".hdr"],
                "mhd" => &[".mhd", ".mha"],
                "vtk" => &[".vtk"],
                "vti" => &[".vti"],
                _ => &[".slc"],
            };
            if !expected_ext.iter().any(|e| file.to_ascii_lowercase().ends_with(e)) {
                return Err(header(format!(
                    "[volume] format '{}' but file '{file}' does not end in {}",
                    v.format,
                    expected_ext.join(" or ")
                ))
                .at(path));
            }
            super::load_as_stored(&target, None)
        }
        other => {
            Err(header(format!("[volume] unknown format '{other}' (raw, slices, nrrd, nifti, mhd, vtk, vti, slc)"))
                .at(path))
        }
    }
}

fn reject_keys(path: &Path, v: &VolumeTable, present: &[(&str, bool)]) -> Result<(), LoadError> {
    match present.iter().find(|(_, p)| *p) {
        Some((key, _)) => Err(header(format!("[volume] key `{key}` does not apply to format '{}'", v.format)).at(path)),
        None => Ok(()),
    }
}

/// The layout of raw and slice data from the table's dims, type, endian and spacing.
fn layout(path: &Path, v: &VolumeTable) -> Result<Layout, LoadError> {
    let need = |k: &str| header(format!("[volume] format '{}' needs `{k}`", v.format)).at(path);
    let dims = v.dims.as_ref().ok_or_else(|| need("dims"))?;
    let (dims, time_steps) = match dims[..] {
        [x, y, z] => ([x, y, z], 1),
        [x, y, z, t] => ([x, y, z], t),
        _ => return Err(header(format!("[volume] dims must have 3 or 4 entries, got {}", dims.len())).at(path)),
    };
    let tname = v.voxel_type.as_deref().ok_or_else(|| need("type"))?;
    let voxel_type = VoxelType::parse(tname).ok_or_else(|| {
        header(format!("[volume] unknown type '{tname}' (u8, i8, u16, i16, u32, i32, f32, f64)")).at(path)
    })?;
    let endian = match v.endian.as_deref() {
        Some("little") => Endian::Little,
        Some("big") => Endian::Big,
        None if voxel_type.size() == 1 => Endian::Little,
        None => return Err(need("endian")),
        Some(e) => return Err(header(format!("[volume] endian must be 'little' or 'big', got '{e}'")).at(path)),
    };
    let spacing = match &v.spacing {
        None => [1.0; 3],
        Some(s) if s.len() == 3 => super::text::spacing(s, "[volume] spacing").map_err(|p| p.at(path))?,
        Some(s) => return Err(header(format!("[volume] spacing must have 3 entries, got {}", s.len())).at(path)),
    };
    Ok(Layout { dims, time_steps, voxel_type, endian, spacing })
}

fn load_raw(path: &Path, v: &VolumeTable) -> Result<Volume, LoadError> {
    reject_keys(
        path,
        v,
        &[("slices", v.slices.is_some()), ("first", v.first.is_some()), ("count", v.count.is_some())],
    )?;
    let layout = layout(path, v)?;
    let file = sibling(path, v.file.as_deref().ok_or_else(|| header("[volume] format 'raw' needs `file`").at(path))?);
    let policy = super::raw::MapPolicy::from_env().map_err(|p| p.at(path))?;
    layout.load_at(&file, v.header_bytes.unwrap_or(0), policy)
}

fn load_slices(path: &Path, v: &VolumeTable) -> Result<Volume, LoadError> {
    reject_keys(path, v, &[("file", v.file.is_some())])?;
    let layout = layout(path, v)?;
    let total = layout.byte_len().map_err(|p| p.at(path))?;
    let pattern = v.slices.as_deref().ok_or_else(|| header("[volume] format 'slices' needs `slices`").at(path))?;
    if pattern.matches("{}").count() != 1 {
        return Err(header(format!("[volume] slices pattern '{pattern}' needs exactly one {{}}")).at(path));
    }
    let first = v.first.unwrap_or(1);
    let count = v.count.unwrap_or(layout.dims[2] * layout.time_steps);
    if count != layout.dims[2] * layout.time_steps {
        return Err(header(format!(
            "[volume] count {count} does not match dims z × t = {}",
            layout.dims[2] * layout.time_steps
        ))
        .at(path));
    }
    let files: Vec<PathBuf> =
        (0..count as i64).map(|i| sibling(path, &pattern.replace("{}", &(first + i).to_string()))).collect();
    let bytes = concat_slices(&files, total / count, v.header_bytes.unwrap_or(0))?;
    layout.decode(&bytes, false).map_err(|p| p.at(path))
}

/// Reads one file per slice, each `header_bytes` + exactly `per` bytes of samples, in order.
pub(crate) fn concat_slices(files: &[PathBuf], per: usize, header_bytes: u64) -> Result<Vec<u8>, LoadError> {
    // Grown as files are read: the header's sizes are not trusted for an allocation.
    let mut out = Vec::new();
    for f in files {
        if !f.is_file() {
            return Err(header("slice file missing from the stack").at(f));
        }
        let bytes = read_all(f)?;
        let data = super::raw::skip(&bytes, header_bytes, per).map_err(|p| p.at(f))?;
        match data.len().cmp(&per) {
            std::cmp::Ordering::Less => {
                return Err(Problem::Truncated { need: per as u64, have: data.len() as u64 }.at(f))
            }
            std::cmp::Ordering::Greater => {
                return Err(Problem::SizeMismatch { need: per as u64, have: data.len() as u64 }.at(f))
            }
            std::cmp::Ordering::Equal => out.extend_from_slice(data),
        }
    }
    Ok(out)
}
