//! Reading volumes from files: one module per format, one entry point, one error type.
//!
//! [`load`] takes what a user passes to `--data`: a file in any supported format, a dataset folder
//! (its `<name>.toml` descriptor) or a descriptor toml. Every reader checks the header's sizes against
//! [`crate::volume::MAX_SAMPLES`] and against the bytes actually present *before* allocating samples,
//! and reports problems as a [`LoadError`] naming the file — never a panic. Decoding of sample bytes is
//! shared in [`raw`]; compressed streams are inflated with a size cap so a lying header cannot make a
//! reader allocate more than the volume it claims.

mod descriptor;
mod dicom;
mod dicom_guard;
mod metaimage;
mod nifti;
mod nrrd;
pub mod raw;
mod slc;
mod text;
mod vti;
mod vtk_legacy;

pub use dicom::SeriesSummary;

use crate::volume::{Volume, VolumeError};
use std::io::Read;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// A volume file that could not be read, and why.
#[derive(Debug, Error)]
#[error("{}: {problem}", path.display())]
pub struct LoadError {
    pub path: PathBuf,
    #[source]
    pub problem: Problem,
}

/// What was wrong with a volume file.
#[derive(Debug, Error)]
pub enum Problem {
    #[error("cannot read: {0}")]
    Io(#[from] std::io::Error),
    #[error("truncated: the header needs {need} bytes of voxel data, the file has {have}")]
    Truncated { need: u64, have: u64 },
    #[error("size mismatch: the header needs {need} bytes of voxel data, the file has {have}")]
    SizeMismatch { need: u64, have: u64 },
    #[error("bad header: {0}")]
    Header(String),
    #[error("unsupported: {0}")]
    Unsupported(String),
    /// Images that do not stack into one regular grid (DICOM).
    #[error("not a regular volume: {0}")]
    NotAVolume(String),
    /// A DICOM series asked for that is not there, or none asked for where several are.
    #[error("{0}")]
    Series(String),
    #[error("corrupt compressed data: {0}")]
    Corrupt(String),
    #[error("{0}")]
    Volume(#[from] VolumeError),
}

impl Problem {
    /// Attaches the file the problem was found in.
    pub fn at(self, path: &Path) -> LoadError {
        LoadError { path: path.to_path_buf(), problem: self }
    }
}

/// Shorthand for a header problem.
pub(crate) fn header(msg: impl Into<String>) -> Problem {
    Problem::Header(msg.into())
}

/// The folders searched for datasets named by folder name: `BONVOL_DATA` (a `:`-separated list), then
/// `../shared/data` from the current directory, then the same beside the crate's source tree.
pub fn data_search_path() -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(v) = std::env::var("BONVOL_DATA") {
        out.extend(std::env::split_paths(&v).filter(|p| !p.as_os_str().is_empty()));
    }
    out.push(PathBuf::from("../shared/data"));
    out.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data"));
    out
}

/// Turns a `--data` argument into a path: an existing path as is, otherwise a dataset folder name
/// looked up on [`data_search_path`].
pub fn resolve(spec: &str) -> Result<PathBuf, LoadError> {
    let direct = PathBuf::from(spec);
    if direct.exists() {
        return Ok(direct);
    }
    if !spec.contains(['/', '\\']) {
        for root in data_search_path() {
            let p = root.join(spec);
            if p.is_dir() {
                return Ok(p);
            }
        }
    }
    let searched: Vec<String> = data_search_path().iter().map(|p| p.display().to_string()).collect();
    Err(header(format!(
        "no such file or dataset (searched as a path and under: {}; set BONVOL_DATA to the data folder)",
        searched.join(", ")
    ))
    .at(&direct))
}

/// Loads a volume from a file, a dataset folder or a descriptor toml.
pub fn load(path: &Path) -> Result<Volume, LoadError> {
    load_series(path, None)
}

/// [`load`], choosing DICOM series `series` where a folder holds several (an error elsewhere).
/// Samples are reordered onto the patient axes where the file says where those are
/// ([`Volume::on_patient_axes`]).
pub fn load_series(path: &Path, series: Option<&str>) -> Result<Volume, LoadError> {
    load_as_stored(path, series)?.on_patient_axes().map_err(|e| Problem::Volume(e).at(path))
}

/// The volume with its samples in the file's order, and the file's orientation recorded
/// ([`Volume::patient_axes`]).
pub fn load_as_stored(path: &Path, series: Option<&str>) -> Result<Volume, LoadError> {
    let dicom = is_dicom_source(path);
    if let Some(uid) = series.filter(|_| !dicom) {
        return Err(Problem::Series(format!("--series {uid}: only DICOM data has series")).at(path));
    }
    if dicom {
        return dicom::load(path, series);
    }
    if path.is_dir() {
        return descriptor::load(&descriptor::find_in_folder(path)?);
    }
    let name = path.file_name().map(|n| n.to_string_lossy().to_ascii_lowercase()).unwrap_or_default();
    let ext = |e: &str| name.ends_with(e);
    if ext(".toml") {
        descriptor::load(path)
    } else if ext(".nrrd") || ext(".nhdr") {
        nrrd::load(path)
    } else if ext(".nii") || ext(".nii.gz") || ext(".hdr") {
        nifti::load(path)
    } else if ext(".mhd") || ext(".mha") {
        metaimage::load(path)
    } else if ext(".vtk") {
        vtk_legacy::load(path)
    } else if ext(".vti") {
        vti::load(path)
    } else if ext(".slc") {
        slc::load(path)
    } else if ext(".raw") {
        raw::load_by_name(path)
    } else {
        Err(Problem::Unsupported(
            "unknown format (expected .toml, .nrrd/.nhdr, .nii/.nii.gz/.hdr, .mhd/.mha, .vtk, .vti, .slc, \
             DICOM (a file, a folder of one series, a DICOMDIR), a raw file named NAME_XxYxZ_TYPE.raw, or a \
             dataset folder)"
                .into(),
        )
        .at(path))
    }
}

/// True when `path` is read as DICOM: a DICOM file (by its marker, whatever its name), a DICOMDIR,
/// or a folder with DICOM files and no descriptor of a volume.
fn is_dicom_source(path: &Path) -> bool {
    if path.is_dir() {
        let described = descriptor::find_in_folder(path).is_ok_and(|d| descriptor::describes_volume(&d));
        !described && dicom::folder_has_dicom(path)
    } else {
        dicom::is_dicomdir(path) || dicom::is_dicom(path)
    }
}

/// The DICOM series under `path` (for `info`); `None` when it is not a DICOM source.
pub fn dicom_series(path: &Path) -> Option<Result<Vec<SeriesSummary>, LoadError>> {
    is_dicom_source(path).then(|| dicom::series(path))
}

/// The largest file [`read_all`] reads: the biggest volume a header can describe (every sample an
/// `f64`) plus room for a header.
const MAX_FILE_BYTES: u64 = crate::volume::MAX_SAMPLES * 8 + (64 << 20);

/// Reads a whole regular file. Devices, FIFOs and folders are refused by what they are — reading
/// `/dev/zero` behind a volume's extension would never end — and so is a file larger than any
/// volume could be.
pub(crate) fn read_all(path: &Path) -> Result<Vec<u8>, LoadError> {
    regular_file(path)?;
    std::fs::read(path).map_err(|e| Problem::Io(e).at(path))
}

/// The most header bytes [`read_head`] reads before a reader checks the data's size.
pub(crate) const HEAD_BYTES: u64 = 1 << 20;

/// A regular file's length and its first [`HEAD_BYTES`] (all of it when shorter): enough to parse a
/// header and check the data's size against the file's before reading the rest.
pub(crate) fn read_head(path: &Path) -> Result<(u64, Vec<u8>), LoadError> {
    let len = regular_file(path)?;
    let mut out = Vec::new();
    let file = std::fs::File::open(path).map_err(|e| Problem::Io(e).at(path))?;
    file.take(HEAD_BYTES).read_to_end(&mut out).map_err(|e| Problem::Io(e).at(path))?;
    Ok((len, out))
}

/// The whole file whose `head` [`read_head`] read (the head itself when that was all of it).
pub(crate) fn read_rest(path: &Path, len: u64, head: Vec<u8>) -> Result<Vec<u8>, LoadError> {
    if head.len() as u64 == len {
        Ok(head)
    } else {
        read_all(path)
    }
}

/// The size checks an uncompressed payload gets when it is decoded, made from lengths alone so a
/// header over a huge or sparse file is refused before anything is read: after skipping `skip`
/// bytes of the `have` that follow the header exactly `need` remain (`skip` = −1: the data is the
/// last `need` bytes).
pub(crate) fn check_raw_length(have: u64, skip: i64, need: usize) -> Result<(), Problem> {
    let need = need as u64;
    let rest = if skip < 0 { have.min(need) } else { have.saturating_sub(skip as u64) };
    match rest.cmp(&need) {
        std::cmp::Ordering::Less => Err(Problem::Truncated { need: need + skip.max(0) as u64, have }),
        std::cmp::Ordering::Greater => Err(Problem::SizeMismatch { need, have: rest }),
        std::cmp::Ordering::Equal => Ok(()),
    }
}

/// The length of `path`, when it is a regular file no larger than any volume could be.
pub(crate) fn regular_file(path: &Path) -> Result<u64, LoadError> {
    let meta = std::fs::metadata(path).map_err(|e| Problem::Io(e).at(path))?;
    if !meta.is_file() {
        let what = if meta.is_dir() { "a folder" } else { "not a regular file (a device, socket or FIFO)" };
        return Err(Problem::Unsupported(format!("{what}: volumes are read from regular files")).at(path));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(Problem::Unsupported(format!(
            "{} bytes: larger than any volume of at most {} samples",
            meta.len(),
            crate::volume::MAX_SAMPLES
        ))
        .at(path));
    }
    Ok(meta.len())
}

/// Inflates a gzip stream, refusing to produce more than `limit` bytes.
pub(crate) fn gunzip_limited(bytes: &[u8], limit: u64) -> Result<Vec<u8>, Problem> {
    inflate_limited(flate2::read::MultiGzDecoder::new(bytes), limit, "gzip")
}

/// Inflates a zlib stream, refusing to produce more than `limit` bytes.
pub(crate) fn unzlib_limited(bytes: &[u8], limit: u64) -> Result<Vec<u8>, Problem> {
    inflate_limited(flate2::read::ZlibDecoder::new(bytes), limit, "zlib")
}

fn inflate_limited(reader: impl Read, limit: u64, what: &str) -> Result<Vec<u8>, Problem> {
    let mut out = Vec::new();
    // One byte past the limit tells "too long" apart from "exactly right".
    reader.take(limit.saturating_add(1)).read_to_end(&mut out).map_err(|e| Problem::Corrupt(format!("{what}: {e}")))?;
    if out.len() as u64 > limit {
        return Err(Problem::Corrupt(format!(
            "{what} stream inflates to more than the {limit} bytes the header describes"
        )));
    }
    Ok(out)
}

/// The folder a header's relative data-file names are relative to.
pub(crate) fn sibling(path: &Path, name: &str) -> PathBuf {
    path.parent().unwrap_or(Path::new(".")).join(name)
}
