//! How a volume holds its samples: in the narrowest of `u8`, `i8`, `u16` and `i16` that holds every
//! value exactly, else as `f32`.
//!
//! Most scanned data are 8- or 12-bit integers; holding them as `f32` made the samples 2–4× the
//! file and the largest single cost of a render (issue #14). Every value of those types converts to
//! `f32` exactly, so readers still decode to `f32`, [`Samples::compact`] narrows what they made, and
//! everything downstream reads the same numbers it read before — bit for bit.
//!
//! Readers of a frame get a [`SampleSlice`]: [`SampleSlice::get`] and [`SampleSlice::cell`] for
//! scattered reads (one match per call, which the branch predictor learns at once), and the
//! [`with_samples!`](crate::with_samples) macro to run a loop once per stored type, monomorphised, where
//! a per-sample match would cost.
//!
//! A volume too large to copy keeps its samples where they lie in the file ([`MappedSamples`]): the
//! kernel pages them in as rays reach them and drops them again under memory pressure, so a volume
//! larger than the memory given to the process still renders (issue #20). They stay in the file's type.

use super::{Endian, VoxelType};
use std::borrow::Cow;

/// A stored sample type: converts to `f32` exactly.
pub trait Sample: Copy + Send + Sync + 'static {
    fn value(self) -> f32;
}

macro_rules! exact_in_f32 {
    ($($t:ty),*) => {
        $(impl Sample for $t {
            #[inline]
            fn value(self) -> f32 {
                f32::from(self)
            }
        })*
    };
}
exact_in_f32!(u8, i8, u16, i16, f32);

/// The samples of a volume, all time steps, x fastest.
#[derive(Debug)]
pub enum Samples {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    F32(Vec<f32>),
    /// Read in place from a file.
    Mapped(MappedSamples),
}

/// Samples read in place from a memory-mapped file: a type bonvol stores, in the machine's byte
/// order, at an offset aligned to the type. The file must not change while it is mapped (the
/// kernel would show the change, or fault on a truncation) — what any reader that maps its data
/// asks, and why only files too large to copy are mapped ([`crate::io::map_policy`]).
#[derive(Debug)]
pub struct MappedSamples {
    map: memmap2::Mmap,
    voxel_type: VoxelType,
}

impl MappedSamples {
    /// Maps `count` samples of `voxel_type` stored at byte `offset` of `file`; `None` when they
    /// cannot be read in place: a type wider than `f32`'s exact range or converted on reading, a byte
    /// order not the machine's, or an offset not a multiple of the sample's size.
    pub fn map(
        file: &std::fs::File,
        offset: u64,
        count: usize,
        voxel_type: VoxelType,
        endian: Endian,
    ) -> std::io::Result<Option<MappedSamples>> {
        let native = endian == Endian::native() || voxel_type.size() == 1;
        let stored =
            matches!(voxel_type, VoxelType::U8 | VoxelType::I8 | VoxelType::U16 | VoxelType::I16 | VoxelType::F32);
        if !native || !stored || !offset.is_multiple_of(voxel_type.size() as u64) {
            return Ok(None);
        }
        let len = count.checked_mul(voxel_type.size()).ok_or(std::io::ErrorKind::InvalidInput)?;
        // SAFETY: the mapping is read-only and private to this process; a file changed under it by
        // another shows changed values (bonvol validated the old ones), which the type documents.
        let map = unsafe { memmap2::MmapOptions::new().offset(offset).len(len).map(file)? };
        // The kernel maps at a page boundary and memmap2 adds the offset's remainder, so an offset
        // aligned to the type gives an aligned slice; checked, not assumed.
        if map.as_ptr().align_offset(voxel_type.size()) != 0 {
            return Ok(None);
        }
        Ok(Some(MappedSamples { map, voxel_type }))
    }

    fn as_slice(&self) -> SampleSlice<'_> {
        fn cast<T: Sample>(bytes: &[u8]) -> &[T] {
            let n = bytes.len() / std::mem::size_of::<T>();
            // SAFETY: `map` checked the alignment and the length is whole samples; every bit
            // pattern is a valid value of these types (non-finite floats are rejected by the volume).
            unsafe { std::slice::from_raw_parts(bytes.as_ptr().cast::<T>(), n) }
        }
        let b = &self.map[..];
        match self.voxel_type {
            VoxelType::U8 => SampleSlice::U8(b),
            VoxelType::I8 => SampleSlice::I8(cast(b)),
            VoxelType::U16 => SampleSlice::U16(cast(b)),
            VoxelType::I16 => SampleSlice::I16(cast(b)),
            _ => SampleSlice::F32(cast(b)),
        }
    }
}

/// A run of samples (one time step, or part of one) in their stored type.
#[derive(Debug, Clone, Copy)]
pub enum SampleSlice<'a> {
    U8(&'a [u8]),
    I8(&'a [i8]),
    U16(&'a [u16]),
    I16(&'a [i16]),
    F32(&'a [f32]),
}

/// Runs `$body` with `$s` bound to the slice in its stored type (`&[u8]`, …, `&[f32]`): one copy of
/// the body per type, so a loop over samples has no match inside it. Values convert with [`Sample::value`].
#[macro_export]
macro_rules! with_samples {
    ($slice:expr, $s:ident => $body:expr) => {
        match $slice {
            $crate::volume::SampleSlice::U8($s) => $body,
            $crate::volume::SampleSlice::I8($s) => $body,
            $crate::volume::SampleSlice::U16($s) => $body,
            $crate::volume::SampleSlice::I16($s) => $body,
            $crate::volume::SampleSlice::F32($s) => $body,
        }
    };
}

impl Samples {
    /// The narrowest storage that holds every value exactly: an integer type when all values are
    /// integers in its range, else `f32` (the vector itself, not a copy).
    pub fn compact(values: Vec<f32>) -> Samples {
        let integral = values.iter().all(|v| v.fract() == 0.0);
        if !integral || values.is_empty() {
            return Samples::F32(values);
        }
        let (lo, hi) = values.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let fits = |min: f32, max: f32| lo >= min && hi <= max;
        // `as` from an integral f32 inside the type's range is exact.
        if fits(0.0, u8::MAX as f32) {
            Samples::U8(values.iter().map(|&v| v as u8).collect())
        } else if fits(i8::MIN as f32, i8::MAX as f32) {
            Samples::I8(values.iter().map(|&v| v as i8).collect())
        } else if fits(0.0, u16::MAX as f32) {
            Samples::U16(values.iter().map(|&v| v as u16).collect())
        } else if fits(i16::MIN as f32, i16::MAX as f32) {
            Samples::I16(values.iter().map(|&v| v as i16).collect())
        } else {
            Samples::F32(values)
        }
    }

    /// All the samples.
    pub fn as_slice(&self) -> SampleSlice<'_> {
        match self {
            Samples::U8(v) => SampleSlice::U8(v),
            Samples::I8(v) => SampleSlice::I8(v),
            Samples::U16(v) => SampleSlice::U16(v),
            Samples::I16(v) => SampleSlice::I16(v),
            Samples::F32(v) => SampleSlice::F32(v),
            Samples::Mapped(m) => m.as_slice(),
        }
    }

    /// Whether the samples are read in place from a file.
    pub fn is_mapped(&self) -> bool {
        matches!(self, Samples::Mapped(_))
    }
}

impl<'a> SampleSlice<'a> {
    /// Number of samples.
    pub fn len(&self) -> usize {
        with_samples!(self, s => s.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes each sample takes.
    pub fn bytes_per_sample(&self) -> usize {
        fn width<T>(_: &[T]) -> usize {
            std::mem::size_of::<T>()
        }
        with_samples!(self, s => width(s))
    }

    /// Bytes the samples take.
    pub fn bytes(&self) -> usize {
        self.len() * self.bytes_per_sample()
    }

    /// Sample `i` as `f32`.
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        with_samples!(self, s => s[i].value())
    }

    /// The 8 samples of cell `c` of a frame of `dims` samples: x-high = bit 0, y-high = bit 1, z-high
    /// = bit 2.
    #[inline]
    pub fn cell(&self, dims: [usize; 3], c: [u32; 3]) -> [f32; 8] {
        let (sy, sz) = (dims[0], dims[0] * dims[1]);
        let base = c[0] as usize + sy * c[1] as usize + sz * c[2] as usize;
        with_samples!(self, s => [
            s[base].value(),
            s[base + 1].value(),
            s[base + sy].value(),
            s[base + sy + 1].value(),
            s[base + sz].value(),
            s[base + sz + 1].value(),
            s[base + sz + sy].value(),
            s[base + sz + sy + 1].value(),
        ])
    }

    /// Samples `range` of this run.
    #[inline]
    pub fn sub(&self, range: std::ops::Range<usize>) -> SampleSlice<'a> {
        match *self {
            SampleSlice::U8(s) => SampleSlice::U8(&s[range]),
            SampleSlice::I8(s) => SampleSlice::I8(&s[range]),
            SampleSlice::U16(s) => SampleSlice::U16(&s[range]),
            SampleSlice::I16(s) => SampleSlice::I16(&s[range]),
            SampleSlice::F32(s) => SampleSlice::F32(&s[range]),
        }
    }

    /// The samples as `f32`: borrowed when stored so, else converted (for uploads and one-off
    /// passes that want a plain slice).
    pub fn to_f32(&self) -> Cow<'a, [f32]> {
        match *self {
            SampleSlice::F32(s) => Cow::Borrowed(s),
            other => Cow::Owned(with_samples!(other, s => s.iter().map(|&v| v.value()).collect())),
        }
    }

    /// Calls `f` with each sample in order, as `f32` (one match for the run, not one per sample).
    #[inline]
    pub fn for_each(&self, mut f: impl FnMut(f32)) {
        with_samples!(self, s => s.iter().for_each(|v| f(v.value())))
    }

    /// Appends the samples, as `f32`, to `out`.
    pub fn append_to(&self, out: &mut Vec<f32>) {
        out.reserve(self.len());
        self.for_each(|v| out.push(v));
    }

    /// The samples in order, as `f32`, one match per sample (for one-off passes; a loop over many
    /// uses [`for_each`](Self::for_each) or [`with_samples!`](crate::with_samples)).
    pub fn values(&self) -> impl ExactSizeIterator<Item = f32> + 'a {
        let s = *self;
        (0..s.len()).map(move |i| s.get(i))
    }

    /// The samples as a new `f32` vector.
    pub fn to_vec(&self) -> Vec<f32> {
        self.to_f32().into_owned()
    }
}

impl<'a> From<&'a [f32]> for SampleSlice<'a> {
    fn from(s: &'a [f32]) -> SampleSlice<'a> {
        SampleSlice::F32(s)
    }
}

impl<'a> From<&'a Vec<f32>> for SampleSlice<'a> {
    fn from(s: &'a Vec<f32>) -> SampleSlice<'a> {
        SampleSlice::F32(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compact_picks_the_narrowest_exact_type() {
        let kind = |v: &[f32]| match Samples::compact(v.to_vec()) {
            Samples::U8(_) => "u8",
            Samples::I8(_) => "i8",
            Samples::U16(_) => "u16",
            Samples::I16(_) => "i16",
            Samples::F32(_) => "f32",
            Samples::Mapped(_) => "mapped",
        };
        assert_eq!(kind(&[0.0, 255.0]), "u8");
        assert_eq!(kind(&[-128.0, 127.0]), "i8");
        assert_eq!(kind(&[0.0, 65535.0]), "u16");
        assert_eq!(kind(&[-1024.0, 3071.0]), "i16");
        assert_eq!(kind(&[0.0, 65536.0]), "f32");
        assert_eq!(kind(&[0.0, 1.5]), "f32");
        assert_eq!(kind(&[-40000.0, 0.0]), "f32");
    }

    /// Whatever the storage, reads give back the values compacted, bit for bit.
    #[test]
    fn reads_return_the_values_exactly() {
        for values in [vec![0.0, 7.0, 255.0, 3.0], vec![-5.0, 100.0, -128.0, 0.0], vec![-1024.0, 3071.0, 0.0, 1.0]] {
            let s = Samples::compact(values.clone());
            let slice = s.as_slice();
            assert_eq!(slice.to_vec(), values);
            assert_eq!((0..4).map(|i| slice.get(i)).collect::<Vec<_>>(), values);
            assert_eq!(slice.sub(1..3).to_vec(), &values[1..3]);
        }
        assert_eq!(Samples::compact(vec![0.0; 3]).as_slice().bytes(), 3);
        assert_eq!(Samples::compact(vec![-1024.0; 3]).as_slice().bytes(), 6);
        assert_eq!(Samples::compact(vec![0.5; 3]).as_slice().bytes(), 12);
    }

    #[test]
    fn a_cell_reads_its_eight_corners_in_order() {
        // 2×2×2 grid: sample index = x + 2y + 4z, value = index.
        let s = Samples::compact((0..8).map(|i| i as f32).collect());
        assert_eq!(s.as_slice().cell([2, 2, 2], [0, 0, 0]), [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    }
}
