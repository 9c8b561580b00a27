//! DICOM: a folder of slice files (one series, or several to pick from), one multi-frame file, or a
//! DICOMDIR. The files are parsed and their pixel data decoded by the `dicom` crates (dicom-object,
//! dicom-pixeldata: native, RLE and JPEG transfer syntaxes), after [`super::dicom_guard`] has checked
//! that no length in them lies; this module only decides how
//! images become one regular volume, and refuses what is not one.
//!
//! Slices are ordered by their position along the slice normal — the cross product of
//! ImageOrientationPatient's row and column directions, dotted with ImagePositionPatient — never by
//! file name or InstanceNumber, which scanners number in either direction. The in-plane spacing is
//! PixelSpacing (row spacing is y, column spacing x); the slice spacing is measured from the sorted
//! positions, which must be distinct, evenly spaced (to 0.1 % of the gap, or 1 µm) and stacked
//! along the normal (no gantry tilt): anything else is not a regular grid, and stacking it as one
//! would draw a silently wrong volume, so it is refused. A multi-frame RT dose grid places its frames
//! by GridFrameOffsetVector and is scaled by DoseGridScaling (values in Gy); images are rescaled by
//! their own RescaleSlope and RescaleIntercept (CT in HU). Rescaled values are kept as `f32`; data
//! that no rescale touches keeps its stored type.
//!
//! Not read: colour images, deflated data sets, enhanced multi-frame files (per-frame functional groups instead of a
//! frame offset vector), and compressed syntaxes the crates cannot decode (JPEG 2000, JPEG-LS); each
//! is refused with the file and the reason. The row, column and normal directions go with the
//! samples as the volume's patient axes, which [`super::load`] reorders onto (so a series stands
//! upright whether axial, coronal or sagittal; [`crate::volume::PatientAxes`]).

use super::{header, read_all, LoadError, Problem};
use crate::volume::{check_dims, PatientAxes, Volume, VoxelType};
use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, OpenFileOptions};
use dicom_pixeldata::{ConvertOptions, ModalityLutOption, PixelDecoder};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The Part-10 marker after the 128-byte preamble.
const MAGIC: &[u8; 4] = b"DICM";

/// Relative (to the mean gap) and absolute (mm) slack on slice positions.
const GAP_RELATIVE: f64 = 1e-3;
const GAP_ABSOLUTE: f64 = 1e-3;

/// True when `path` is a regular file that starts as a DICOM Part-10 file does.
pub(crate) fn is_dicom(path: &Path) -> bool {
    let mut head = [0u8; 132];
    path.is_file()
        && std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok()
        && &head[128..] == MAGIC
}

/// True when `dir` holds a DICOMDIR or at least one DICOM file.
pub(crate) fn folder_has_dicom(dir: &Path) -> bool {
    dir.join("DICOMDIR").is_file() || regular_files(dir).is_ok_and(|files| files.iter().any(|f| is_dicom(f)))
}

/// True when `path` names a DICOMDIR.
pub(crate) fn is_dicomdir(path: &Path) -> bool {
    path.file_name().is_some_and(|n| n.eq_ignore_ascii_case("DICOMDIR"))
}

/// One series found under a path, as `info` lists it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeriesSummary {
    pub uid: String,
    pub modality: String,
    pub description: String,
    /// Files in the series.
    pub images: usize,
    /// Frames over all its files (one per slice file).
    pub frames: usize,
    pub rows: u32,
    pub columns: u32,
}

impl std::fmt::Display for SeriesSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} ({} {}×{}×{}", self.uid, self.modality, self.columns, self.rows, self.frames)?;
        if !self.description.is_empty() {
            write!(f, ", \"{}\"", self.description)?;
        }
        write!(f, ")")
    }
}

/// The series under `path` (a folder, a DICOMDIR or one file), in UID order.
pub fn series(path: &Path) -> Result<Vec<SeriesSummary>, LoadError> {
    let images = headers(path)?;
    Ok(group(&images).into_values().map(|imgs| summary(&imgs)).collect())
}

/// Loads the one series under `path`, or the series `uid` when a folder holds several.
pub fn load(path: &Path, uid: Option<&str>) -> Result<Volume, LoadError> {
    let images = headers(path)?;
    let groups = group(&images);
    let chosen = match uid {
        Some(uid) => groups.get(uid).ok_or_else(|| {
            Problem::Series(format!("no series {uid} here; the series are: {}", listing(&groups))).at(path)
        })?,
        None if groups.len() > 1 => {
            return Err(Problem::Series(format!(
                "{} series here; pick one with --series UID (scene key data.series): {}",
                groups.len(),
                listing(&groups)
            ))
            .at(path))
        }
        None => groups.values().next().ok_or_else(|| header("no DICOM images here").at(path))?,
    };
    match chosen.as_slice() {
        [one] if one.frames > 1 => multi_frame(one),
        [one] => Err(Problem::NotAVolume(format!(
            "one {}×{} image: pass a folder of its series' slices or a multi-frame file",
            one.columns, one.rows
        ))
        .at(&one.path)),
        many => slice_series(many),
    }
}

fn listing(groups: &BTreeMap<String, Vec<&Image>>) -> String {
    groups.values().map(|imgs| summary(imgs).to_string()).collect::<Vec<_>>().join("; ")
}

/// What stacking needs from one file's header.
#[derive(Debug, Clone)]
struct Image {
    path: PathBuf,
    series: String,
    modality: String,
    description: String,
    rows: u32,
    columns: u32,
    frames: u32,
    position: Option<[f64; 3]>,
    orientation: Option<[f64; 6]>,
    pixel_spacing: Option<[f64; 2]>,
}

fn summary(imgs: &[&Image]) -> SeriesSummary {
    let first = imgs[0];
    SeriesSummary {
        uid: first.series.clone(),
        modality: first.modality.clone(),
        description: first.description.clone(),
        images: imgs.len(),
        frames: imgs.iter().map(|i| i.frames as usize).sum(),
        rows: first.rows,
        columns: first.columns,
    }
}

/// Images by series UID.
fn group(images: &[Image]) -> BTreeMap<String, Vec<&Image>> {
    let mut out: BTreeMap<String, Vec<&Image>> = BTreeMap::new();
    for img in images {
        out.entry(img.series.clone()).or_default().push(img);
    }
    out
}

/// The headers of every image under `path`.
fn headers(path: &Path) -> Result<Vec<Image>, LoadError> {
    let files = if path.is_dir() {
        let dicomdir = path.join("DICOMDIR");
        if dicomdir.is_file() {
            dicomdir_files(&dicomdir)?
        } else {
            let files: Vec<PathBuf> = regular_files(path)?.into_iter().filter(|f| is_dicom(f)).collect();
            if files.is_empty() {
                return Err(header("no DICOM files in this folder").at(path));
            }
            files
        }
    } else if is_dicomdir(path) {
        dicomdir_files(path)?
    } else {
        vec![path.to_path_buf()]
    };
    files.iter().map(|f| image_header(f)).collect()
}

/// The regular files directly in `dir`, by name.
fn regular_files(dir: &Path) -> Result<Vec<PathBuf>, LoadError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Problem::Io(e).at(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    Ok(files)
}

/// Opens a DICOM file (after the checks every reader makes), up to its pixel data or whole.
/// The file is read once: the guard walks the bytes the crates then parse.
fn open(path: &Path, pixels: bool) -> Result<DefaultDicomObject, LoadError> {
    let bytes = read_all(path)?;
    if bytes.get(128..132) != Some(MAGIC.as_slice()) {
        return Err(header("not a DICOM file (no DICM marker after the 128-byte preamble)").at(path));
    }
    super::dicom_guard::check(&bytes).map_err(|why| header(format!("DICOM: {why}")).at(path))?;
    let options = OpenFileOptions::new();
    let options = if pixels { options } else { options.read_until(tags::PIXEL_DATA) };
    options.from_reader(&bytes[128..]).map_err(|e| header(format!("DICOM: {}", one_line(&e))).at(path))
}

/// An error and its causes on one line.
fn one_line(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut source = e.source();
    while let Some(c) = source {
        s.push_str(": ");
        s.push_str(&c.to_string());
        source = c.source();
    }
    s.replace('\n', " ")
}

/// The files a DICOMDIR's image records point at (relative to the DICOMDIR's folder), each checked
/// to exist.
fn dicomdir_files(path: &Path) -> Result<Vec<PathBuf>, LoadError> {
    let obj = open(path, true)?;
    let records = obj
        .element(tags::DIRECTORY_RECORD_SEQUENCE)
        .ok()
        .and_then(|e| e.items())
        .ok_or_else(|| header("DICOMDIR without a directory record sequence").at(path))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut files = Vec::new();
    for record in records {
        let kind = record.element(tags::DIRECTORY_RECORD_TYPE).ok().and_then(|e| e.to_str().ok());
        if kind.is_none_or(|k| k.trim() != "IMAGE") {
            continue;
        }
        let Some(parts) = record.element(tags::REFERENCED_FILE_ID).ok().and_then(|e| e.to_multi_str().ok()) else {
            return Err(header("DICOMDIR image record without a ReferencedFileID").at(path));
        };
        let mut file = base.to_path_buf();
        for part in parts.iter() {
            let part = part.trim();
            if part.is_empty() || part == "." || part == ".." || part.contains(['/', '\\']) {
                return Err(
                    header(format!("DICOMDIR ReferencedFileID component {part:?} is not a plain name")).at(path)
                );
            }
            file.push(part);
        }
        if !file.is_file() {
            return Err(header(format!("DICOMDIR points at {}, which is missing", file.display())).at(path));
        }
        files.push(file);
    }
    if files.is_empty() {
        return Err(header("DICOMDIR lists no images").at(path));
    }
    Ok(files)
}

fn text(obj: &DefaultDicomObject, tag: dicom_object::Tag) -> Option<String> {
    obj.element(tag).ok().and_then(|e| e.to_str().ok()).map(|s| s.trim().to_string())
}

fn floats<const N: usize>(obj: &DefaultDicomObject, tag: dicom_object::Tag) -> Option<[f64; N]> {
    let v = obj.element(tag).ok()?.to_multi_float64().ok()?;
    v.try_into().ok().filter(|a: &[f64; N]| a.iter().all(|x| x.is_finite()))
}

fn number(obj: &DefaultDicomObject, tag: dicom_object::Tag) -> Option<f64> {
    obj.element(tag).ok()?.to_float64().ok().filter(|x| x.is_finite())
}

fn image_header(path: &Path) -> Result<Image, LoadError> {
    let obj = open(path, false)?;
    let int = |tag| obj.element(tag).ok().and_then(|e| e.to_int::<u32>().ok());
    let (Some(rows), Some(columns)) = (int(tags::ROWS), int(tags::COLUMNS)) else {
        return Err(header("no Rows/Columns: not an image").at(path));
    };
    if int(tags::SAMPLES_PER_PIXEL).unwrap_or(1) != 1 {
        return Err(Problem::Unsupported("a colour image (SamplesPerPixel ≠ 1): volumes are scalar".into()).at(path));
    }
    Ok(Image {
        path: path.to_path_buf(),
        series: text(&obj, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        modality: text(&obj, tags::MODALITY).unwrap_or_else(|| "?".into()),
        description: text(&obj, tags::SERIES_DESCRIPTION).unwrap_or_default(),
        rows,
        columns,
        frames: int(tags::NUMBER_OF_FRAMES).unwrap_or(1).max(1),
        position: floats(&obj, tags::IMAGE_POSITION_PATIENT),
        orientation: floats(&obj, tags::IMAGE_ORIENTATION_PATIENT),
        pixel_spacing: floats(&obj, tags::PIXEL_SPACING),
    })
}

/// The slice normal of an orientation (row × column direction), unit length.
fn normal(path: &Path, o: [f64; 6]) -> Result<[f64; 3], LoadError> {
    let (r, c) = ([o[0], o[1], o[2]], [o[3], o[4], o[5]]);
    let n = [r[1] * c[2] - r[2] * c[1], r[2] * c[0] - r[0] * c[2], r[0] * c[1] - r[1] * c[0]];
    let len = dot(n, n).sqrt();
    // Also false for NaN.
    if len.is_nan() || len <= 0.5 {
        return Err(
            header(format!("ImageOrientationPatient {o:?}: row and column directions are not orthonormal")).at(path)
        );
    }
    Ok(n.map(|x| x / len))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The in-plane spacing `[x, y]` of an image (PixelSpacing is row spacing, then column spacing).
fn in_plane(img: &Image) -> Result<[f64; 2], LoadError> {
    match img.pixel_spacing {
        Some([row, col]) if row > 0.0 && col > 0.0 => Ok([col, row]),
        Some(s) => Err(header(format!("PixelSpacing {s:?} must be positive")).at(&img.path)),
        None => Err(header("no PixelSpacing: the slice has no size in space").at(&img.path)),
    }
}

/// The common gap of sorted positions along the normal, or why they are not a regular grid.
fn even_gap(positions: &[f64], what: &str) -> Result<f64, String> {
    let gaps: Vec<f64> = positions.windows(2).map(|w| w[1] - w[0]).collect();
    let mean = (positions[positions.len() - 1] - positions[0]) / gaps.len() as f64;
    if let Some(k) = gaps.iter().position(|&g| g <= GAP_ABSOLUTE) {
        return Err(format!("two {what} at the same position ({:.4} mm along the slice normal)", positions[k]));
    }
    let slack = GAP_RELATIVE * mean + GAP_ABSOLUTE;
    if gaps.iter().any(|g| (g - mean).abs() > slack) {
        let (lo, hi) = gaps.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &g| (a.min(g), b.max(g)));
        return Err(format!(
            "{what} are unevenly spaced (gaps from {lo:.4} to {hi:.4} mm along the slice normal), and bonvol \
             does not resample"
        ));
    }
    Ok(mean)
}

/// One file's samples as stored (no rescale), frame after frame.
fn stored_samples(obj: &DefaultDicomObject, path: &Path) -> Result<Vec<f64>, LoadError> {
    let unsupported = |e: &dyn std::error::Error| {
        let ts = obj.meta().transfer_syntax().trim_end_matches('\0').to_string();
        Problem::Unsupported(format!("pixel data in transfer syntax {ts}: {}", one_line(e))).at(path)
    };
    if obj.element(tags::PIXEL_DATA).is_err() {
        return Err(header("no PixelData: the file holds no image").at(path));
    }
    let decoded = obj.decode_pixel_data().map_err(|e| unsupported(&e))?;
    if decoded.bits_allocated() != 32 {
        let options = ConvertOptions::new().with_modality_lut(ModalityLutOption::None);
        return decoded.to_vec_with_options::<f64>(&options).map_err(|e| unsupported(&e));
    }
    // The crate converts 8- and 16-bit samples only; 32-bit ones (RT dose) are read from its
    // decoded bytes, in the byte order of the transfer syntax.
    let big = obj.meta().transfer_syntax().trim_end_matches('\0') == "1.2.840.10008.1.2.2";
    let signed = decoded.pixel_representation() == dicom_pixeldata::PixelRepresentation::Signed;
    Ok(decoded
        .data()
        .chunks_exact(4)
        .map(|c| {
            let b = [c[0], c[1], c[2], c[3]];
            match (big, signed) {
                (false, false) => u32::from_le_bytes(b) as f64,
                (false, true) => i32::from_le_bytes(b) as f64,
                (true, false) => u32::from_be_bytes(b) as f64,
                (true, true) => i32::from_be_bytes(b) as f64,
            }
        })
        .collect())
}

/// The stored type of a file's samples.
fn stored_type(obj: &DefaultDicomObject, path: &Path) -> Result<VoxelType, LoadError> {
    let int = |tag| obj.element(tag).ok().and_then(|e| e.to_int::<u32>().ok());
    let signed = int(tags::PIXEL_REPRESENTATION) == Some(1);
    Ok(match (int(tags::BITS_ALLOCATED), signed) {
        (Some(8), false) => VoxelType::U8,
        (Some(8), true) => VoxelType::I8,
        (Some(16), false) => VoxelType::U16,
        (Some(16), true) => VoxelType::I16,
        (Some(32), false) => VoxelType::U32,
        (Some(32), true) => VoxelType::I32,
        (bits, _) => return Err(Problem::Unsupported(format!("BitsAllocated {bits:?}")).at(path)),
    })
}

/// A file's samples in physical units: stored × RescaleSlope + RescaleIntercept, × DoseGridScaling;
/// whether that changed anything.
fn physical(obj: &DefaultDicomObject, path: &Path, expected: usize) -> Result<(Vec<f32>, bool), LoadError> {
    let stored = stored_samples(obj, path)?;
    if stored.len() != expected {
        return Err(
            header(format!("pixel data holds {} samples, the header describes {expected}", stored.len())).at(path)
        );
    }
    let slope = number(obj, tags::RESCALE_SLOPE).unwrap_or(1.0);
    let intercept = number(obj, tags::RESCALE_INTERCEPT).unwrap_or(0.0);
    let dose = number(obj, tags::DOSE_GRID_SCALING).unwrap_or(1.0);
    let scale = slope * dose;
    let rescaled = scale != 1.0 || intercept != 0.0;
    Ok((stored.iter().map(|&v| (v * scale + intercept) as f32).collect(), rescaled))
}

/// Builds the volume, checking its size and the memory it needs first.
fn volume(
    dims: [usize; 3],
    spacing: [f64; 3],
    voxel_type: VoxelType,
    data: Vec<f32>,
    path: &Path,
) -> Result<Volume, LoadError> {
    Volume::new(dims, 1, spacing.map(|s| s as f32), voxel_type, data).map_err(|e| Problem::Volume(e).at(path))
}

fn check_size(dims: [usize; 3], path: &Path) -> Result<(), LoadError> {
    check_dims(dims, 1).map_err(|e| Problem::Volume(e).at(path))?;
    crate::memory::check(dims, 1, 4).map_err(|e| Problem::Volume(e).at(path))
}

/// A series of single-frame slice files.
fn slice_series(images: &[&Image]) -> Result<Volume, LoadError> {
    let first = images[0];
    let stack = stack(images)?;
    let dims = [first.columns as usize, first.rows as usize, stack.slices.len()];
    check_size(dims, &first.path)?;
    let per_slice = dims[0] * dims[1];
    let mut data = Vec::with_capacity(per_slice * dims[2]);
    let mut types = Vec::new();
    let mut rescaled = false;
    for img in &stack.slices {
        let obj = open(&img.path, true)?;
        types.push(stored_type(&obj, &img.path)?);
        let (samples, r) = physical(&obj, &img.path, per_slice)?;
        rescaled |= r;
        data.extend(samples);
    }
    let voxel_type = if rescaled || types.iter().any(|t| *t != types[0]) { VoxelType::F32 } else { types[0] };
    Ok(volume(dims, stack.spacing, voxel_type, data, &first.path)?.with_patient_axes(stack.axes))
}

/// Slices in order along their normal, with the grid they make.
struct Stack<'a> {
    slices: Vec<&'a Image>,
    /// x, y (PixelSpacing) and the measured slice gap.
    spacing: [f64; 3],
    /// The patient directions of the row, the column and the slice normal.
    axes: PatientAxes,
}

/// Orders slice headers by position along the normal and checks they make one regular grid: one
/// size, orientation and pixel spacing, distinct evenly spaced positions on the normal's line.
fn stack<'a>(images: &[&'a Image]) -> Result<Stack<'a>, LoadError> {
    let first = images[0];
    let Some(orientation) = first.orientation else {
        return Err(header("no ImageOrientationPatient: the slices cannot be ordered in space").at(&first.path));
    };
    let n = normal(&first.path, orientation)?;
    let spacing = in_plane(first)?;
    let mut placed = Vec::with_capacity(images.len());
    for &img in images {
        let mismatch = |what: String| {
            Err(Problem::NotAVolume(format!("{what} differs from {}", first.path.display())).at(&img.path))
        };
        if img.frames != 1 {
            return mismatch(format!("a multi-frame file ({} frames) among single slices:", img.frames));
        }
        if (img.rows, img.columns) != (first.rows, first.columns) {
            return mismatch(format!("size {}×{}", img.columns, img.rows));
        }
        let same = |a: &[f64], b: &[f64], tol: f64| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol);
        if !img.orientation.is_some_and(|o| same(&o, &orientation, 1e-4)) {
            return mismatch(format!("ImageOrientationPatient {:?}", img.orientation.unwrap_or_default()));
        }
        if !same(&in_plane(img)?, &spacing, 1e-4 * spacing[0].max(spacing[1])) {
            return mismatch(format!("PixelSpacing {:?}", img.pixel_spacing));
        }
        let Some(p) = img.position else {
            return Err(header("no ImagePositionPatient: the slice cannot be placed").at(&img.path));
        };
        placed.push((dot(p, n), p, img));
    }
    placed.sort_by(|a, b| a.0.total_cmp(&b.0));
    let positions: Vec<f64> = placed.iter().map(|p| p.0).collect();
    let dz = even_gap(&positions, "slices").map_err(|why| Problem::NotAVolume(why).at(&first.path))?;
    // Each slice must lie on the normal through the first: a tilted gantry shears the stack.
    let origin = placed[0].1;
    for (d, p, img) in &placed {
        let off = [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
        let along = d - positions[0];
        let side = [off[0] - along * n[0], off[1] - along * n[1], off[2] - along * n[2]];
        if dot(side, side).sqrt() > GAP_RELATIVE * dz.max(spacing[0]) + GAP_ABSOLUTE {
            return Err(Problem::NotAVolume(
                "slices offset across the normal (a tilted gantry or a sheared stack)".into(),
            )
            .at(&img.path));
        }
    }
    let o = orientation;
    Ok(Stack {
        slices: placed.into_iter().map(|p| p.2).collect(),
        spacing: [spacing[0], spacing[1], dz],
        axes: [[o[0], o[1], o[2]], [o[3], o[4], o[5]], n],
    })
}

/// One multi-frame file whose frames GridFrameOffsetVector places along the normal (RT dose).
fn multi_frame(img: &Image) -> Result<Volume, LoadError> {
    let path = &img.path;
    let obj = open(path, true)?;
    let frames = img.frames as usize;
    let offsets =
        obj.element(tags::GRID_FRAME_OFFSET_VECTOR).ok().and_then(|e| e.to_multi_float64().ok()).ok_or_else(|| {
            Problem::Unsupported(
                "a multi-frame file without GridFrameOffsetVector (an enhanced multi-frame image): not read yet".into(),
            )
            .at(path)
        })?;
    if offsets.len() != frames || offsets.iter().any(|o| !o.is_finite()) {
        return Err(
            header(format!("GridFrameOffsetVector has {} finite values for {frames} frames", offsets.len())).at(path)
        );
    }
    let spacing = in_plane(img)?;
    let dims = [img.columns as usize, img.rows as usize, frames];
    check_size(dims, path)?;
    // Frames in ascending position: reverse when the offsets descend.
    let descending = offsets[frames - 1] < offsets[0];
    let mut sorted = offsets.clone();
    if descending {
        sorted.reverse();
    }
    let dz = even_gap(&sorted, "frames").map_err(|why| Problem::NotAVolume(why).at(path))?;
    let (mut data, rescaled) = physical(&obj, path, dims[0] * dims[1] * frames)?;
    if descending {
        let per = dims[0] * dims[1];
        let reversed: Vec<f32> = data.chunks(per).rev().flatten().copied().collect();
        data = reversed;
    }
    let voxel_type = if rescaled { VoxelType::F32 } else { stored_type(&obj, path)? };
    let spacing = [spacing[0], spacing[1], dz];
    let v = volume(dims, spacing, voxel_type, data, path)?;
    Ok(match img.orientation {
        Some(o) => v.with_patient_axes([[o[0], o[1], o[2]], [o[3], o[4], o[5]], normal(path, o)?]),
        None => v,
    })
}
