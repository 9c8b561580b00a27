//! The sampled scalar field every other part of bonvol reads.
//!
//! A [`Volume`] is a rectilinear grid of `nx × ny × nz` samples (optionally `nt` time steps), x fastest,
//! with a per-axis spacing. Samples are the corners of `(nx−1)(ny−1)(nz−1)` cells; inside a cell the
//! field is the trilinear interpolant of its 8 corners. Readers hand over `f32` values; the volume keeps
//! them in the narrowest type that holds them exactly ([`samples`]), shared by its clones, together with
//! the type the file stored, so a reader test can re-serialise them bit for bit. Construction validates
//! everything the tree and the renderers rely on (at least two samples per axis, finite values, positive
//! spacing), so no later stage has to.

mod orientation;
mod samples;
pub mod synthetic;

pub use samples::{MappedSamples, Sample, SampleSlice, Samples};

pub use orientation::{from_ras, PatientAxes};
mod voxel;

pub use voxel::{Endian, VoxelType};

use crate::with_samples;
use thiserror::Error;

/// The largest number of samples bonvol will allocate for one volume (8 GiB of `f32`). Readers check
/// a header's sizes against this before allocating anything.
pub const MAX_SAMPLES: u64 = 1 << 31;

/// Why a set of samples cannot be a [`Volume`].
#[derive(Debug, Error, PartialEq)]
pub enum VolumeError {
    /// An axis has fewer than two samples, so it has no cell.
    #[error("dims {dims:?}: every axis needs at least 2 samples (one cell); axis {axis} has {n}")]
    TooThin { dims: [usize; 3], axis: usize, n: usize },
    /// An axis longer than the tree's cell indices reach.
    #[error("dims {dims:?}: axis {axis} has {n} samples, over the limit of {} per axis", crate::tree::MAX_AXIS)]
    AxisTooLong { dims: [usize; 3], axis: usize, n: usize },
    /// The sizes multiply to more than bonvol will hold.
    #[error("dims {dims:?} x {time_steps} time steps = {samples} samples, over the limit of {MAX_SAMPLES}")]
    TooLarge { dims: [usize; 3], time_steps: usize, samples: u128 },
    /// The sample array does not match the sizes.
    #[error("expected {expected} samples for the given dims, got {got}")]
    WrongLength { expected: usize, got: usize },
    /// A spacing that is not a positive finite number.
    #[error("spacing {spacing:?} must be positive and finite on every axis")]
    BadSpacing { spacing: [f32; 3] },
    /// The data hold NaN or infinite values (rejected: no stage of the pipeline can render them).
    #[error("{count} non-finite sample(s) (NaN or Inf), the first at index {first}; bonvol rejects them")]
    NonFinite { count: usize, first: usize },
    /// Holding the volume needs more memory than the machine has available ([`crate::memory`]).
    #[error(
        "dims {dims:?} x {time_steps} time step(s) need about {} of memory (samples as f32, octree, file), {} \
         available (BONVOL_MEMORY overrides), nor room for scratch files (BONVOL_SCRATCH names their folder): \
         downsample it (data.downsample_xy = true), crop it, or use a bigger machine",
        crate::memory::human(*need),
        crate::memory::human(*available)
    )]
    OutOfMemory { dims: [usize; 3], time_steps: usize, need: u64, available: u64 },
    /// `BONVOL_MEMORY` is not a byte count.
    #[error("BONVOL_MEMORY = {0:?}: expected a number of bytes, optionally with a K, M or G suffix")]
    BadMemoryLimit(String),
    /// A time step was asked for that the volume does not have.
    #[error("time step {step} out of range: the volume has {time_steps}")]
    NoSuchTimeStep { step: usize, time_steps: usize },
    /// A part asked for that is not inside the volume.
    #[error("the part of {n:?} samples at {lo:?} is not inside the volume's {dims:?}")]
    PartOutside { lo: [usize; 3], n: [usize; 3], dims: [usize; 3] },
}

/// Checks sizes before anything is allocated: every axis ≥ 2 samples, the product within [`MAX_SAMPLES`].
/// Returns the number of samples.
pub fn check_dims(dims: [usize; 3], time_steps: usize) -> Result<usize, VolumeError> {
    for (axis, &n) in dims.iter().enumerate() {
        if n < 2 {
            return Err(VolumeError::TooThin { dims, axis, n });
        }
        if n > crate::tree::MAX_AXIS {
            return Err(VolumeError::AxisTooLong { dims, axis, n });
        }
    }
    let samples = dims.iter().map(|&n| n as u128).product::<u128>() * time_steps.max(1) as u128;
    if samples > MAX_SAMPLES as u128 {
        return Err(VolumeError::TooLarge { dims, time_steps, samples });
    }
    Ok(samples as usize)
}

/// Summary statistics of one time step, in data units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stats {
    pub min: f32,
    pub max: f32,
    pub mean: f64,
    /// Population standard deviation σ (the unit of the selection tolerance).
    pub std: f64,
}

/// A scalar volume: samples on a rectilinear grid, x fastest, then y, z and t.
#[derive(Debug, Clone)]
pub struct Volume {
    dims: [usize; 3],
    time_steps: usize,
    spacing: [f32; 3],
    voxel_type: VoxelType,
    data: std::sync::Arc<Samples>,
    range: (f32, f32),
    /// Where the file says the index axes point in the patient, when it says so.
    patient_axes: Option<PatientAxes>,
    /// Unique per volume built; clones share it (the samples never change after construction).
    id: u64,
}

impl Volume {
    /// Builds a volume, validating dims, spacing, length and finiteness. A negative spacing flips the
    /// samples along its axis (index order then runs along +axis in space) and is kept positive.
    pub fn new(
        dims: [usize; 3],
        time_steps: usize,
        spacing: [f32; 3],
        voxel_type: VoxelType,
        data: Vec<f32>,
    ) -> Result<Self, VolumeError> {
        let time_steps = time_steps.max(1);
        let expected = check_dims(dims, time_steps)?;
        if data.len() != expected {
            return Err(VolumeError::WrongLength { expected, got: data.len() });
        }
        if !spacing.iter().all(|s| s.is_finite() && *s != 0.0) {
            return Err(VolumeError::BadSpacing { spacing });
        }
        let mut data = data;
        for axis in (0..3).filter(|&a| spacing[a] < 0.0) {
            flip(&mut data, dims, axis);
        }
        Volume::from_samples(dims, time_steps, spacing.map(f32::abs), voxel_type, Samples::compact(data))
    }

    /// A volume over samples read in place from a file ([`MappedSamples`]), validated as [`Volume::new`]
    /// validates (one pass over the file). The spacing must be positive: a mapped file cannot be
    /// flipped.
    pub fn mapped(
        dims: [usize; 3],
        time_steps: usize,
        spacing: [f32; 3],
        voxel_type: VoxelType,
        samples: MappedSamples,
    ) -> Result<Self, VolumeError> {
        Volume::mapped_unscanned(dims, time_steps, spacing, voxel_type, samples)?.scanned()
    }

    /// [`Volume::mapped`] without the pass over the samples: their range is unknown (NaN) and
    /// their finiteness unchecked, so the volume is only for cutting parts from ([`Volume::part`]
    /// checks each part's samples) — a rank of a distributed volume reads none of the file but
    /// its part.
    pub fn mapped_unscanned(
        dims: [usize; 3],
        time_steps: usize,
        spacing: [f32; 3],
        voxel_type: VoxelType,
        samples: MappedSamples,
    ) -> Result<Self, VolumeError> {
        let time_steps = time_steps.max(1);
        let expected = check_dims(dims, time_steps)?;
        let samples = Samples::Mapped(samples);
        let got = samples.as_slice().len();
        if got != expected {
            return Err(VolumeError::WrongLength { expected, got });
        }
        if !spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(VolumeError::BadSpacing { spacing });
        }
        Ok(Volume::unscanned(dims, time_steps, spacing, voxel_type, samples))
    }

    /// The checks on the values (finite), their range and a new identity.
    fn from_samples(
        dims: [usize; 3],
        time_steps: usize,
        spacing: [f32; 3],
        voxel_type: VoxelType,
        samples: Samples,
    ) -> Result<Self, VolumeError> {
        Volume::unscanned(dims, time_steps, spacing, voxel_type, samples).scanned()
    }

    fn unscanned(
        dims: [usize; 3],
        time_steps: usize,
        spacing: [f32; 3],
        voxel_type: VoxelType,
        samples: Samples,
    ) -> Self {
        let data = std::sync::Arc::new(samples);
        let range = (f32::NAN, f32::NAN);
        Volume { dims, time_steps, spacing, voxel_type, data, range, patient_axes: None, id: next_id() }
    }

    /// The range found in one pass, which also refuses non-finite samples.
    fn scanned(mut self) -> Result<Self, VolumeError> {
        let (range, non_finite) = range_of(self.data());
        if let Some((count, first)) = non_finite {
            return Err(VolumeError::NonFinite { count, first });
        }
        self.range = range;
        Ok(self)
    }

    /// Whether the samples are read in place from the file rather than held in memory.
    pub fn is_mapped(&self) -> bool {
        self.data.is_mapped()
    }

    /// This volume's identity: equal only for it and its clones, so a renderer may keep the
    /// textures it made from the samples while the id stays.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Samples per axis `[x, y, z]`.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Cells per axis: one fewer than samples.
    pub fn cells(&self) -> [usize; 3] {
        self.dims.map(|n| n - 1)
    }

    /// Number of time steps (1 for a plain 3-D volume).
    pub fn time_steps(&self) -> usize {
        self.time_steps
    }

    /// Distance between samples along each axis, in the dataset's units.
    pub fn spacing(&self) -> [f32; 3] {
        self.spacing
    }

    /// The type the samples were stored in.
    pub fn voxel_type(&self) -> VoxelType {
        self.voxel_type
    }

    /// Smallest and largest sample over all time steps (NaN for [`Volume::mapped_unscanned`]).
    pub fn range(&self) -> (f32, f32) {
        self.range
    }

    /// Widens the range to hold `[lo, hi]`: a part of a distributed volume takes the whole's, so
    /// what the methods tabulate over it is what one process tabulates.
    pub fn widen_range(&mut self, lo: f32, hi: f32) {
        self.range = (self.range.0.min(lo), self.range.1.max(hi));
    }

    /// All samples, x fastest, then y, z, t.
    pub fn data(&self) -> SampleSlice<'_> {
        self.data.as_slice()
    }

    /// The samples themselves, shared (a tree refits small boxes from them).
    pub(crate) fn shared_samples(&self) -> std::sync::Arc<Samples> {
        self.data.clone()
    }

    /// The samples of one time step.
    pub fn frame(&self, step: usize) -> Result<SampleSlice<'_>, VolumeError> {
        if step >= self.time_steps {
            return Err(VolumeError::NoSuchTimeStep { step, time_steps: self.time_steps });
        }
        let n = self.dims.iter().product::<usize>();
        Ok(self.data().sub(step * n..(step + 1) * n))
    }

    /// Linear index of sample `(x, y, z)` within a frame.
    #[inline]
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// Mean and standard deviation of one time step, accumulated in `f64`.
    pub fn stats(&self, step: usize) -> Result<Stats, VolumeError> {
        let frame = self.frame(step)?;
        Ok(stats_of(frame))
    }

    /// The samples written back in their original type, little-endian, x fastest (what the dataset
    /// tomls' `decoded_sha256` hashes).
    pub fn encode_le(&self) -> Vec<u8> {
        self.voxel_type.encode_le(&self.data().to_f32())
    }

    /// The samples of time step `step` in the box `lo..lo + n` (per axis) as a volume of their own,
    /// in the same type and spacing: a rank's part of a distributed volume. Only the box's rows are
    /// read, so a mapped file pages in only them.
    pub fn part(&self, step: usize, lo: [usize; 3], n: [usize; 3]) -> Result<Volume, VolumeError> {
        if (0..3).any(|a| n[a] == 0 || lo[a] + n[a] > self.dims[a]) {
            return Err(VolumeError::PartOutside { lo, n, dims: self.dims });
        }
        let frame = self.frame(step)?;
        fn rows<S: Copy>(s: &[S], dims: [usize; 3], lo: [usize; 3], n: [usize; 3]) -> Vec<S> {
            let mut out = Vec::with_capacity(n.iter().product());
            for z in lo[2]..lo[2] + n[2] {
                for y in lo[1]..lo[1] + n[1] {
                    let start = lo[0] + dims[0] * (y + dims[1] * z);
                    out.extend_from_slice(&s[start..start + n[0]]);
                }
            }
            out
        }
        let d = self.dims;
        let samples = match frame {
            SampleSlice::U8(s) => Samples::U8(rows(s, d, lo, n)),
            SampleSlice::I8(s) => Samples::I8(rows(s, d, lo, n)),
            SampleSlice::U16(s) => Samples::U16(rows(s, d, lo, n)),
            SampleSlice::I16(s) => Samples::I16(rows(s, d, lo, n)),
            SampleSlice::F32(s) => Samples::F32(rows(s, d, lo, n)),
        };
        Volume::from_samples(n, 1, self.spacing, self.voxel_type, samples)
    }

    /// A volume over the same grid with other samples (same dims, spacing and type).
    pub fn with_data(&self, data: Vec<f32>) -> Result<Self, VolumeError> {
        Volume::new(self.dims, self.time_steps, self.spacing, self.voxel_type, data)
    }
}

/// A new volume identity.
fn next_id() -> u64 {
    static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Reverses the samples of every time step along `axis` (x fastest).
fn flip(data: &mut [f32], dims: [usize; 3], axis: usize) {
    let [nx, ny, nz] = dims;
    let at = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
    for frame in data.chunks_exact_mut(nx * ny * nz) {
        for z in 0..nz {
            for y in 0..ny {
                for x in 0..nx {
                    let (i, j) = match axis {
                        0 if x < nx / 2 => (at(x, y, z), at(nx - 1 - x, y, z)),
                        1 if y < ny / 2 => (at(x, y, z), at(x, ny - 1 - y, z)),
                        2 if z < nz / 2 => (at(x, y, z), at(x, y, nz - 1 - z)),
                        _ => continue,
                    };
                    frame.swap(i, j);
                }
            }
        }
    }
}

/// The smallest and largest of the finite samples, and for non-finite ones (only `f32` can hold
/// them) their count and the first one's index; in parallel, in chunks.
fn range_of(samples: SampleSlice<'_>) -> ((f32, f32), Option<(usize, usize)>) {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 16;
    let extremes = |c: &[f32]| c.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    let join = |a: (f32, f32), b: (f32, f32)| (a.0.min(b.0), a.1.max(b.1));
    let SampleSlice::F32(values) = samples else {
        let range = with_samples!(samples, s => s
            .par_chunks(CHUNK)
            .map(|c| c.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v.value()), hi.max(v.value()))))
            .reduce(|| (f32::INFINITY, f32::NEG_INFINITY), join));
        return (range, None);
    };
    let range = values.par_chunks(CHUNK).map(extremes).reduce(|| (f32::INFINITY, f32::NEG_INFINITY), join);
    let count = values.par_chunks(CHUNK).map(|c| c.iter().filter(|v| !v.is_finite()).count()).sum::<usize>();
    let non_finite = (count > 0).then(|| (count, values.par_iter().position_first(|v| !v.is_finite()).unwrap_or(0)));
    (range, non_finite)
}

/// Min, max, mean and population σ of a run of samples.
pub fn stats_of<'a>(samples: impl Into<SampleSlice<'a>>) -> Stats {
    with_samples!(samples.into(), s => stats_typed(s))
}

fn stats_typed<S: Sample>(samples: &[S]) -> Stats {
    use rayon::prelude::*;
    // Chunked so the f64 sums stay exact enough and the work splits over threads.
    let (n, sum, min, max) = samples
        .par_chunks(1 << 16)
        .map(|c| {
            // In lanes, so no sum or extreme waits on the one before (samples are finite).
            const LANES: usize = 8;
            let (mut s, mut lo, mut hi) = ([0.0f64; LANES], [f32::INFINITY; LANES], [f32::NEG_INFINITY; LANES]);
            let chunks = c.chunks_exact(LANES);
            let tail = chunks.remainder();
            for ch in chunks.chain(std::iter::once(tail)) {
                for (l, &v) in ch.iter().enumerate() {
                    let v = v.value();
                    s[l] += v as f64;
                    lo[l] = if v < lo[l] { v } else { lo[l] };
                    hi[l] = if v > hi[l] { v } else { hi[l] };
                }
            }
            let fold = |a: [f32; LANES], pick: fn(f32, f32) -> f32| a.into_iter().reduce(pick).unwrap_or(f32::NAN);
            (c.len(), s.iter().sum::<f64>(), fold(lo, f32::min), fold(hi, f32::max))
        })
        .reduce(
            || (0, 0.0, f32::INFINITY, f32::NEG_INFINITY),
            |a, b| (a.0 + b.0, a.1 + b.1, a.2.min(b.2), a.3.max(b.3)),
        );
    let mean = sum / n.max(1) as f64;
    // Two passes: the variance from squared deviations, not E[x²] − E[x]², which cancels badly.
    let ss: f64 = samples
        .par_chunks(1 << 16)
        .map(|c| {
            let mut s = [0.0f64; 8];
            for ch in c.chunks(8) {
                for (l, &v) in ch.iter().enumerate() {
                    s[l] += (v.value() as f64 - mean).powi(2);
                }
            }
            s.iter().sum::<f64>()
        })
        .sum();
    Stats { min, max, mean, std: (ss / n.max(1) as f64).sqrt() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_thin_axes_and_overflow() {
        assert!(matches!(check_dims([1, 4, 4], 1), Err(VolumeError::TooThin { axis: 0, .. })));
        assert!(matches!(check_dims([4, 0, 4], 1), Err(VolumeError::TooThin { axis: 1, .. })));
        let huge = usize::MAX / 2;
        assert!(matches!(check_dims([huge, huge, huge], 1), Err(VolumeError::AxisTooLong { .. })));
        assert!(matches!(check_dims([1 << 16, 1 << 16, 2], 1), Err(VolumeError::TooLarge { .. })));
        assert_eq!(check_dims([2, 3, 4], 2), Ok(48));
        assert_eq!(check_dims([1 << 16, 2, 2], 1), Ok(1 << 18));
        assert!(matches!(check_dims([(1 << 16) + 1, 2, 2], 1), Err(VolumeError::AxisTooLong { axis: 0, .. })));
    }

    #[test]
    fn rejects_non_finite_and_bad_spacing() {
        let mut d = vec![0.0; 8];
        d[3] = f32::NAN;
        d[5] = f32::INFINITY;
        let e = Volume::new([2, 2, 2], 1, [1.0; 3], VoxelType::F32, d).unwrap_err();
        assert_eq!(e, VolumeError::NonFinite { count: 2, first: 3 });
        let e = Volume::new([2, 2, 2], 1, [1.0, 0.0, 1.0], VoxelType::F32, vec![0.0; 8]).unwrap_err();
        assert!(matches!(e, VolumeError::BadSpacing { .. }));
        let e = Volume::new([2, 2, 2], 1, [1.0; 3], VoxelType::F32, vec![0.0; 7]).unwrap_err();
        assert_eq!(e, VolumeError::WrongLength { expected: 8, got: 7 });
    }

    /// A negative spacing flips its axis: the sample at index 0 is the file's last along it.
    #[test]
    fn negative_spacing_flips_the_axis() {
        let data: Vec<f32> = (0..24).map(|i| i as f32).collect(); // 2×3×2, two time steps
        let v = Volume::new([2, 3, 2], 2, [1.0, -2.0, 1.0], VoxelType::F32, data.clone()).unwrap();
        assert_eq!(v.spacing(), [1.0, 2.0, 1.0]);
        for t in 0..2 {
            for (z, y, x) in (0..2).flat_map(|z| (0..3).flat_map(move |y| (0..2).map(move |x| (z, y, x)))) {
                let want = data[12 * t + x + 2 * ((2 - y) + 3 * z)];
                assert_eq!(v.frame(t).unwrap().get(v.index(x, y, z)), want, "t {t} ({x}, {y}, {z})");
            }
        }
        let back = Volume::new([2, 3, 2], 2, [-1.0, 1.0, -1.0], VoxelType::F32, data.clone()).unwrap();
        assert_eq!(back.frame(0).unwrap().get(0), data[1 + 2 * 3]); // (x, y, z) = (1, 0, 1)
    }

    #[test]
    fn stats_match_closed_form() {
        // 0..n-1: mean (n-1)/2, variance (n²-1)/12.
        let n = 1000usize;
        let s = stats_of(&(0..n).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!((s.min, s.max), (0.0, 999.0));
        assert!((s.mean - 499.5).abs() < 1e-9);
        assert!((s.std - (((n * n - 1) as f64) / 12.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn frames_split_time_steps() {
        let data: Vec<f32> = (0..16).map(|i| i as f32).collect();
        let v = Volume::new([2, 2, 2], 2, [1.0; 3], VoxelType::F32, data).unwrap();
        assert_eq!(v.frame(1).unwrap().get(0), 8.0);
        assert!(v.frame(2).is_err());
        assert_eq!(v.range(), (0.0, 15.0));
    }
}
