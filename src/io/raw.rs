//! Headerless sample blocks: the layout a header describes, the size checks made before decoding,
//! raw files that carry their layout in their name (`name_XxYxZ_type.raw`), and when a block is
//! read in place from its file instead of copied ([`MapPolicy`]).

use super::{header, read_all, regular_file, LoadError, Problem};
use crate::volume::{check_dims, Endian, MappedSamples, Volume, VoxelType};
use std::path::Path;

/// Sample blocks of at least this many bytes are read in place by default ([`MapPolicy::Auto`]):
/// a copy of them would be a large share of a machine's memory, and the first frame pays for
/// paging them in only once.
pub const MAP_MIN_BYTES: u64 = 64 << 20;

/// When a block of raw samples is memory-mapped rather than read (`BONVOL_MAP`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapPolicy {
    /// Blocks of [`MAP_MIN_BYTES`] or more, and any block whose copy would not fit in memory.
    Auto,
    Always,
    Never,
}

thread_local! {
    /// Whether this thread loads volumes to cut into the parts of a distributed volume ([`PartLoads`]).
    static FOR_PARTS: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// While it lives, loads on this thread map every raw block whose layout allows it (whatever its
/// size), leave the scan of its samples to the parts cut from it ([`Volume::part`] checks its own)
/// and check the memory of no whole-volume tree: a rank of a distributed volume then reads and
/// holds only its part of the file.
pub struct PartLoads(());

impl PartLoads {
    pub fn begin() -> PartLoads {
        FOR_PARTS.with(|f| f.set(true));
        PartLoads(())
    }
}

impl Drop for PartLoads {
    fn drop(&mut self) {
        FOR_PARTS.with(|f| f.set(false));
    }
}

fn for_parts() -> bool {
    FOR_PARTS.with(|f| f.get())
}

impl MapPolicy {
    /// `BONVOL_MAP` = `auto` (or unset), `always` or `never`; `auto` maps always while this thread
    /// loads for parts ([`PartLoads`]).
    pub fn from_env() -> Result<MapPolicy, Problem> {
        match std::env::var("BONVOL_MAP").as_deref() {
            Err(_) | Ok("auto") if for_parts() => Ok(MapPolicy::Always),
            Err(_) | Ok("auto") => Ok(MapPolicy::Auto),
            Ok("always") => Ok(MapPolicy::Always),
            Ok("never") => Ok(MapPolicy::Never),
            Ok(other) => Err(Problem::Unsupported(format!("BONVOL_MAP = {other:?}: expected auto, always or never"))),
        }
    }
}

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
    /// a copy of the volume will take.
    pub fn byte_len(&self) -> Result<usize, Problem> {
        let need = self.sample_bytes()?;
        crate::memory::check(self.dims, self.time_steps, self.voxel_type.size())?;
        Ok(need)
    }

    /// Bytes of sample data the layout needs, after checking dims and the sample limit (not the
    /// memory: a block read in place is not copied).
    pub fn sample_bytes(&self) -> Result<usize, Problem> {
        let n = check_dims(self.dims, self.time_steps)?;
        n.checked_mul(self.voxel_type.size())
            .ok_or_else(|| header(format!("dims {:?} overflow the address space", self.dims)))
    }

    /// The volume from the samples at byte `offset` of `file`, which must end with them: read in
    /// place where `policy` asks and the layout allows ([`Layout::map_at`]), else read and decoded.
    pub fn load_at(&self, file: &Path, offset: u64, policy: MapPolicy) -> Result<Volume, LoadError> {
        let need = self.sample_bytes().map_err(|p| p.at(file))?;
        let wanted = match policy {
            MapPolicy::Always => true,
            MapPolicy::Never => false,
            MapPolicy::Auto => {
                need as u64 >= MAP_MIN_BYTES
                    || !crate::memory::copy_fits(self.dims, self.time_steps, self.voxel_type.size())
            }
        };
        if wanted {
            if let Some(v) = self.map_at(file, offset, need)? {
                return Ok(v);
            }
        }
        self.byte_len().map_err(|p| p.at(file))?;
        let bytes = read_all(file)?;
        let data = skip(&bytes, offset, need).map_err(|p| p.at(file))?;
        self.decode(data, false).map_err(|p| p.at(file))
    }

    /// The volume over the `need` bytes at `offset` of `file`, mapped ([`MappedSamples::map`]);
    /// `None` where they cannot be read in place: the file not exactly that long, a negative
    /// spacing (a mapped file is not flipped), a type or byte order converted on reading.
    fn map_at(&self, file: &Path, offset: u64, need: usize) -> Result<Option<Volume>, LoadError> {
        let have = regular_file(file)?.saturating_sub(offset);
        if have != need as u64 || self.spacing.iter().any(|&s| s <= 0.0) {
            return Ok(None);
        }
        let f = std::fs::File::open(file).map_err(|e| Problem::Io(e).at(file))?;
        let count = need / self.voxel_type.size();
        let mapped =
            MappedSamples::map(&f, offset, count, self.voxel_type, self.endian).map_err(|e| Problem::Io(e).at(file))?;
        let Some(samples) = mapped else { return Ok(None) };
        if for_parts() {
            let v = Volume::mapped_unscanned(self.dims, self.time_steps, self.spacing, self.voxel_type, samples);
            return v.map(Some).map_err(|e| Problem::Volume(e).at(file));
        }
        crate::memory::check_mapped(self.dims, self.time_steps).map_err(|e| Problem::Volume(e).at(file))?;
        let v = Volume::mapped(self.dims, self.time_steps, self.spacing, self.voxel_type, samples);
        v.map(Some).map_err(|e| Problem::Volume(e).at(file))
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
    let need = layout.sample_bytes().map_err(|p| p.at(path))?;
    let have = regular_file(path)?;
    if have != need as u64 {
        let p = if have < need as u64 {
            Problem::Truncated { need: need as u64, have }
        } else {
            Problem::SizeMismatch { need: need as u64, have }
        };
        return Err(p.at(path));
    }
    layout.load_at(path, 0, MapPolicy::from_env().map_err(|p| p.at(path))?)
}

/// Writes `volume` (all time steps) as raw samples in the type it holds them in, little-endian,
/// x fastest, beside a descriptor at `descriptor` (a `.toml`) that reads them back — in place when
/// they are large ([`MapPolicy`]): how a compressed or sliced volume becomes one bonvol maps. The
/// raw file is named by the convention [`parse_name`] reads. Returns the raw file's path.
pub fn export(volume: &Volume, descriptor: &Path) -> std::io::Result<std::path::PathBuf> {
    use std::io::Write;
    let samples = volume.data();
    let type_name = match samples {
        crate::volume::SampleSlice::U8(_) => "uint8",
        crate::volume::SampleSlice::I8(_) => "int8",
        crate::volume::SampleSlice::U16(_) => "uint16",
        crate::volume::SampleSlice::I16(_) => "int16",
        crate::volume::SampleSlice::F32(_) => "float32",
    };
    let [x, y, z] = volume.dims();
    let dims =
        if volume.time_steps() > 1 { format!("{x}x{y}x{z}x{}", volume.time_steps()) } else { format!("{x}x{y}x{z}") };
    let stem = descriptor.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "volume".into());
    let raw_name = format!("{stem}_{dims}_{type_name}.raw");
    let raw = descriptor.with_file_name(&raw_name);
    let mut out = std::io::BufWriter::with_capacity(1 << 20, std::fs::File::create(&raw)?);
    // In chunks: a volume read in place is written without a copy of it in memory.
    for start in (0..samples.len()).step_by(1 << 16) {
        let chunk = samples.sub(start..(start + (1 << 16)).min(samples.len()));
        let bytes: Vec<u8> = crate::with_samples!(chunk, s => s.iter().flat_map(|v| v.to_le_bytes()).collect());
        out.write_all(&bytes)?;
    }
    out.flush()?;
    let mut dims: Vec<usize> = volume.dims().to_vec();
    if volume.time_steps() > 1 {
        dims.push(volume.time_steps());
    }
    let mut table = toml::Table::new();
    table.insert("format".into(), "raw".into());
    table.insert("file".into(), raw_name.into());
    table.insert("dims".into(), toml::Value::Array(dims.iter().map(|&d| toml::Value::Integer(d as i64)).collect()));
    table.insert("type".into(), type_name.into());
    table.insert("endian".into(), "little".into());
    table.insert(
        "spacing".into(),
        toml::Value::Array(volume.spacing().iter().map(|&s| toml::Value::Float(s as f64)).collect()),
    );
    let mut doc = toml::Table::new();
    doc.insert("volume".into(), toml::Value::Table(table));
    std::fs::write(descriptor, toml::to_string(&doc).map_err(std::io::Error::other)?)?;
    Ok(raw)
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

    /// Loading for parts maps even a small block and reads none of it; each part cut from it holds
    /// its own samples and range, and a non-finite sample is refused by the part that holds it.
    #[test]
    fn loads_for_parts_leave_the_scan_to_the_parts() {
        let dir = tempfile::tempdir().unwrap();
        let dims = [4, 3, 5];
        let mut values: Vec<f32> = (0..60).map(|i| i as f32).collect();
        values[59] = f32::NAN;
        let path = dir.path().join("parts.raw");
        std::fs::write(&path, values.iter().flat_map(|f| f.to_ne_bytes()).collect::<Vec<u8>>()).unwrap();
        let l = Layout { dims, time_steps: 1, voxel_type: VoxelType::F32, endian: Endian::native(), spacing: [1.0; 3] };
        let auto = MapPolicy::from_env().unwrap();
        let whole = {
            let _parts = PartLoads::begin();
            assert_eq!(MapPolicy::from_env().unwrap(), if auto == MapPolicy::Auto { MapPolicy::Always } else { auto });
            l.load_at(&path, 0, MapPolicy::Always).unwrap()
        };
        assert!(whole.is_mapped() && whole.range().0.is_nan(), "unscanned");
        let low = whole.part(0, [0, 0, 0], [4, 3, 3]).unwrap();
        assert_eq!(low.data().to_vec(), values[..36].to_vec());
        assert_eq!(low.range(), (0.0, 35.0));
        let e = whole.part(0, [1, 1, 2], [3, 2, 3]).unwrap_err();
        assert_eq!(e, crate::volume::VolumeError::NonFinite { count: 1, first: 17 });
        // The guard ends with its scope.
        assert_eq!(MapPolicy::from_env().unwrap(), auto);
    }

    /// Samples read in place are those read and decoded; a layout that cannot be read in place
    /// (another byte order, an offset not aligned to the type, a negative spacing) is copied, with
    /// the same values; non-finite samples are refused either way.
    #[test]
    fn mapped_samples_equal_decoded_ones() {
        let dir = tempfile::tempdir().unwrap();
        let dims = [4, 3, 5];
        let values: Vec<u16> = (0..60).map(|i| (i * 997 % 4099) as u16).collect();
        let other = if Endian::native() == Endian::Little { Endian::Big } else { Endian::Little };
        for (endian, offset, flip, in_place) in [
            (Endian::native(), 0, false, true),
            (Endian::native(), 6, false, true),
            (Endian::native(), 3, false, false),
            (other, 0, false, false),
            (Endian::native(), 0, true, false),
        ] {
            let mut bytes = vec![0xAB; offset];
            for v in &values {
                bytes.extend(if endian == Endian::Little { v.to_le_bytes() } else { v.to_be_bytes() });
            }
            let path = dir.path().join(format!("v{offset}{flip}.raw"));
            std::fs::write(&path, &bytes).unwrap();
            let spacing = [1.0, if flip { -2.0 } else { 2.0 }, 1.0];
            let l = Layout { dims, time_steps: 1, voxel_type: VoxelType::U16, endian, spacing };
            let mapped = l.load_at(&path, offset as u64, MapPolicy::Always).unwrap();
            let copied = l.load_at(&path, offset as u64, MapPolicy::Never).unwrap();
            assert_eq!((mapped.is_mapped(), copied.is_mapped()), (in_place, false), "{endian:?} at {offset}");
            assert_eq!(mapped.data().to_vec(), copied.data().to_vec());
            assert_eq!((mapped.range(), mapped.spacing()), (copied.range(), copied.spacing()));
            let short = l.load_at(&path, offset as u64 + 2, MapPolicy::Always).unwrap_err();
            assert!(matches!(short.problem, Problem::Truncated { .. }), "{short}");
        }
        let mut floats = vec![0.5f32; 60];
        floats[17] = f32::NAN;
        let path = dir.path().join("nan.raw");
        std::fs::write(&path, floats.iter().flat_map(|f| f.to_ne_bytes()).collect::<Vec<u8>>()).unwrap();
        let l = Layout { dims, time_steps: 1, voxel_type: VoxelType::F32, endian: Endian::native(), spacing: [1.0; 3] };
        let e = l.load_at(&path, 0, MapPolicy::Always).unwrap_err();
        assert!(
            matches!(e.problem, Problem::Volume(crate::volume::VolumeError::NonFinite { count: 1, first: 17 })),
            "{e}"
        );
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
