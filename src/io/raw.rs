//! Headerless sample blocks: the layout a header describes, the size checks made before decoding,
//! and raw files that carry their layout in their name (`name_XxYxZ_type.raw`).

use super::{header, read_all, LoadError, Problem};
use crate::volume::{check_dims, Endian, Volume, VoxelType};
use std::path::Path;

/// What a header says about a block of samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub dims: [usize; 3],
    pub time_steps: usize,
    pub voxel_type: VoxelType,
    pub endian: Endian,
    pub spacing: [f32; 3],
}

impl Layout {
    /// Bytes of sample data the layout needs, after checking dims, the sample limit and the memory
    /// the volume will take.
    pub fn byte_len(&self) -> Result<usize, Problem> {
        let n = check_dims(self.dims, self.time_steps)?;
        crate::memory::check(self.dims, self.time_steps, self.voxel_type.size())?;
        n.checked_mul(self.voxel_type.size())
            .ok_or_else(|| header(format!("dims {:?} overflow the address space", self.dims)))
    }

    /// Decodes exactly `byte_len()` bytes into a volume; `bytes` may be longer only if `allow_trailing`.
    pub fn decode(&self, bytes: &[u8], allow_trailing: bool) -> Result<Volume, Problem> {
        let need = self.byte_len()?;
        let have = bytes.len();
        if have < need {
            return Err(Problem::Truncated { need: need as u64, have: have as u64 });
        }
        if have > need && !allow_trailing {
            return Err(Problem::SizeMismatch { need: need as u64, have: have as u64 });
        }
        let data = self.voxel_type.decode(&bytes[..need], self.endian);
        Ok(Volume::new(self.dims, self.time_steps, self.spacing, self.voxel_type, data)?)
    }
}

/// Returns `bytes[offset..]`, or a truncation error naming how much was needed.
pub(crate) fn skip(bytes: &[u8], offset: u64, need: usize) -> Result<&[u8], Problem> {
    let offset = usize::try_from(offset)
        .ok()
        .filter(|&o| o <= bytes.len())
        .ok_or(Problem::Truncated { need: offset.saturating_add(need as u64), have: bytes.len() as u64 })?;
    Ok(&bytes[offset..])
}

/// Parses the common `name_XxYxZ_type.raw` convention (also `XxYxZxT`): layout little-endian, spacing 1.
pub fn parse_name(file_name: &str) -> Option<Layout> {
    let stem = file_name.strip_suffix(".raw").or_else(|| file_name.strip_suffix(".RAW"))?;
    let parts: Vec<&str> = stem.split('_').collect();
    let i = parts.iter().rposition(|p| VoxelType::parse(p).is_some())?;
    let voxel_type = VoxelType::parse(parts[i])?;
    let dims: Vec<usize> = parts.get(i.checked_sub(1)?)?.split('x').map(|d| d.parse().ok()).collect::<Option<_>>()?;
    let (dims, time_steps) = match dims[..] {
        [x, y, z] => ([x, y, z], 1),
        [x, y, z, t] => ([x, y, z], t),
        _ => return None,
    };
    Some(Layout { dims, time_steps, voxel_type, endian: Endian::Little, spacing: [1.0; 3] })
}

/// Loads a raw file whose name carries its layout.
pub(crate) fn load_by_name(path: &Path) -> Result<Volume, LoadError> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let layout = parse_name(&name).ok_or_else(|| {
        header("a raw file needs a descriptor toml or a name like NAME_64x64x64_uint8.raw (dims, then type)").at(path)
    })?;
    // Check sizes against the file length before reading it.
    let need = layout.byte_len().map_err(|p| p.at(path))?;
    let have = std::fs::metadata(path).map_err(|e| Problem::Io(e).at(path))?.len();
    if have != need as u64 {
        let p = if have < need as u64 {
            Problem::Truncated { need: need as u64, have }
        } else {
            Problem::SizeMismatch { need: need as u64, have }
        };
        return Err(p.at(path));
    }
    layout.decode(&read_all(path)?, false).map_err(|p| p.at(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_naming_convention() {
        let l = parse_name("neghip_64x64x64_uint8.raw").unwrap();
        assert_eq!((l.dims, l.voxel_type), ([64, 64, 64], VoxelType::U8));
        let l = parse_name("my_data_set_10x20x30x4_float32.raw").unwrap();
        assert_eq!((l.dims, l.time_steps, l.voxel_type), ([10, 20, 30], 4, VoxelType::F32));
        assert!(parse_name("foo.raw").is_none());
        assert!(parse_name("foo_64x64_uint8.raw").is_none());
        assert!(parse_name("foo_64x64x64_complex.raw").is_none());
    }

    #[test]
    fn decode_checks_sizes_first() {
        let l = Layout {
            dims: [2, 2, 2],
            time_steps: 1,
            voxel_type: VoxelType::U16,
            endian: Endian::Big,
            spacing: [1.0; 3],
        };
        assert!(matches!(l.decode(&[0; 15], false), Err(Problem::Truncated { need: 16, have: 15 })));
        assert!(matches!(l.decode(&[0; 17], false), Err(Problem::SizeMismatch { need: 16, have: 17 })));
        assert!(l.decode(&[0; 17], true).is_ok());
        let huge = Layout { dims: [1 << 20, 1 << 20, 1 << 20], ..l };
        assert!(matches!(huge.decode(&[], false), Err(Problem::Volume(_))));
    }
}
