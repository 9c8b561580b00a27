//! NIfTI-1: single files (`.nii`, `.nii.gz`, magic `n+1`) and header/image pairs (`.hdr` + `.img`).
//!
//! The 348-byte header is parsed by the `nifti` crate (which also detects the byte order); the voxel
//! block is read here, after `vox_offset`, so that its size is checked against the file before anything
//! is allocated. Up to four dimensions (x, y, z, t); higher ones must be 1. When `scl_slope` is set
//! (finite and non-zero, and not the identity 1/0) the samples are scaled to `slope·v + inter` and the
//! volume's type becomes `f32`, since the scaled values no longer fit the stored type. The sform
//! (else the qform) gives the patient axes the samples are reordered onto.

use super::raw::Layout;
use super::{header, sibling, LoadError, Problem};
use crate::volume::{from_ras, Endian, PatientAxes, Volume, VoxelType};
use nifti::{Endianness, NiftiHeader};
use std::io::Read;
use std::path::Path;

const HEADER_LEN: usize = 348;

/// The header's byte order is told by which reading of `sizeof_hdr` is 348; a `dim[0]` outside 1–7 in
/// that order is named as such (the NIfTI crate would guess the other order from it and report a
/// wrong `sizeof_hdr`).
fn check_dim0(head: &[u8]) -> Result<(), Problem> {
    let size = [head[0], head[1], head[2], head[3]];
    let dim0 = [head[40], head[41]];
    let d = if i32::from_le_bytes(size) == HEADER_LEN as i32 {
        i16::from_le_bytes(dim0)
    } else if i32::from_be_bytes(size) == HEADER_LEN as i32 {
        i16::from_be_bytes(dim0)
    } else {
        return Ok(()); // not a NIfTI-1 header: the crate says why
    };
    if !(1..=7).contains(&d) {
        return Err(header(format!("dim[0] = {d}: the number of dimensions must be 1 to 7")));
    }
    Ok(())
}

pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let name = path.to_string_lossy().to_ascii_lowercase();
    let gz = name.ends_with(".gz");
    super::regular_file(path)?;
    let file = std::fs::File::open(path).map_err(|e| Problem::Io(e).at(path))?;
    let mut reader: Box<dyn Read> = if gz {
        Box::new(flate2::read::MultiGzDecoder::new(std::io::BufReader::new(file)))
    } else {
        Box::new(std::io::BufReader::new(file))
    };
    let mut head = vec![0u8; HEADER_LEN];
    reader
        .read_exact(&mut head)
        .map_err(|e| header(format!("cannot read the {HEADER_LEN}-byte header: {e}")).at(path))?;
    check_dim0(&head).map_err(|p| p.at(path))?;
    let hdr = NiftiHeader::from_reader(&head[..]).map_err(|e| header(format!("{e}")).at(path))?;
    let (layout, scale) = layout(&hdr).map_err(|p| p.at(path))?;
    let need = layout.byte_len().map_err(|p| p.at(path))?;

    let pair = &hdr.magic == b"ni1\0";
    let bytes = if pair {
        let img = sibling(path, &image_name(path));
        let bytes = super::read_all(&img)?;
        let off = hdr.vox_offset as u64;
        super::raw::skip(&bytes, off, need).map_err(|p| p.at(&img))?.to_vec()
    } else {
        // `as` saturates: an absurd offset becomes usize::MAX and fails the streaming skip below.
        let off = hdr.vox_offset as usize;
        if off < HEADER_LEN {
            return Err(header(format!("vox_offset {} lies inside the header", hdr.vox_offset)).at(path));
        }
        // Skip the extensions by streaming them away (vox_offset comes from the file: never allocate it).
        let ext = (off - HEADER_LEN) as u64;
        let skipped = std::io::copy(&mut reader.by_ref().take(ext), &mut std::io::sink())
            .map_err(|e| Problem::Corrupt(format!("{e}")).at(path))?;
        if skipped != ext {
            return Err(header(format!("file ends before vox_offset {off} (inside the header extensions)")).at(path));
        }
        // Grown as the (possibly compressed) stream yields data, never sized from the header alone.
        let mut data = Vec::new();
        reader.take(need as u64).read_to_end(&mut data).map_err(|e| Problem::Corrupt(format!("{e}")).at(path))?;
        data
    };
    let vol = layout.decode(&bytes, false).map_err(|p| p.at(path))?;
    let vol = match scale {
        None => vol,
        Some((slope, inter)) => {
            let data = vol.data().values().map(|v| (slope as f64 * v as f64 + inter as f64) as f32).collect();
            Volume::new(vol.dims(), vol.time_steps(), vol.spacing(), VoxelType::F32, data)
                .map_err(|e| Problem::Volume(e).at(path))?
        }
    };
    Ok(match patient_axes(&hdr) {
        Some(axes) => vol.with_patient_axes(axes),
        None => vol,
    })
}

/// The index axes' directions from the sform (preferred, as most readers do) or else the qform,
/// from RAS into LPS; none when neither is set.
fn patient_axes(h: &NiftiHeader) -> Option<PatientAxes> {
    let ras = if h.sform_code > 0 {
        let rows = [h.srow_x, h.srow_y, h.srow_z].map(|r| r.map(f64::from));
        [0, 1, 2].map(|i| [rows[0][i], rows[1][i], rows[2][i]])
    } else if h.qform_code > 0 {
        // The rotation of the unit quaternion (a, b, c, d); qfac (pixdim[0], ±1) flips the third axis.
        let [b, c, d] = [h.quatern_b, h.quatern_c, h.quatern_d].map(f64::from);
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        [
            [a * a + b * b - c * c - d * d, 2.0 * (b * c + a * d), 2.0 * (b * d - a * c)],
            [2.0 * (b * c - a * d), a * a + c * c - b * b - d * d, 2.0 * (c * d + a * b)],
            [2.0 * (b * d + a * c), 2.0 * (c * d - a * b), a * a + d * d - c * c - b * b].map(|v| qfac * v),
        ]
    } else {
        return None;
    };
    Some(from_ras(ras))
}

/// `x.hdr` → `x.img`.
fn image_name(path: &Path) -> String {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    format!("{stem}.img")
}

fn layout(h: &NiftiHeader) -> Result<(Layout, Option<(f32, f32)>), Problem> {
    if h.sizeof_hdr != HEADER_LEN as i32 {
        return Err(header(format!("sizeof_hdr is {}, not 348 (not NIfTI-1)", h.sizeof_hdr)));
    }
    if &h.magic != b"n+1\0" && &h.magic != b"ni1\0" {
        return Err(header("magic is neither 'n+1' nor 'ni1'"));
    }
    let nd = h.dim[0] as usize;
    if !(3..=7).contains(&nd) {
        return Err(header(format!("dim[0] = {nd}: bonvol needs 3 or 4 dimensions")));
    }
    let dims: Vec<usize> = h.dim[1..=nd].iter().map(|&d| d as i16 as i64).map(|d| d.max(0) as usize).collect();
    if dims[4.min(nd)..].iter().any(|&d| d != 1) {
        return Err(Problem::Unsupported(format!("dims {dims:?}: dimensions beyond time must be 1")));
    }
    let time_steps = if nd >= 4 { dims[3] } else { 1 };
    if time_steps == 0 {
        return Err(header("dim[4] (time) is 0"));
    }
    let voxel_type = match h.datatype {
        2 => VoxelType::U8,
        4 => VoxelType::I16,
        8 => VoxelType::I32,
        16 => VoxelType::F32,
        64 => VoxelType::F64,
        256 => VoxelType::I8,
        512 => VoxelType::U16,
        768 => VoxelType::U32,
        t => {
            return Err(Problem::Unsupported(format!(
                "datatype code {t} (bonvol reads scalar integer and float types)"
            )))
        }
    };
    if h.bitpix as usize != 8 * voxel_type.size() {
        return Err(header(format!(
            "bitpix {} disagrees with datatype {} ({} bits per voxel)",
            h.bitpix,
            h.datatype,
            8 * voxel_type.size()
        )));
    }
    if !h.vox_offset.is_finite() || h.vox_offset < 0.0 {
        return Err(header(format!("vox_offset {} is invalid", h.vox_offset)));
    }
    let spacing: Vec<f64> = h.pixdim[1..4].iter().map(|&p| p as f64).collect();
    // NIfTI keeps orientation in qfac and the q/s-forms, not in pixdim's sign.
    let spacing = super::text::spacing(&spacing, "pixdim")?.map(f32::abs);
    let endian = match h.endianness {
        Endianness::Little => Endian::Little,
        Endianness::Big => Endian::Big,
    };
    let scale = (h.scl_slope.is_finite() && h.scl_slope != 0.0 && !(h.scl_slope == 1.0 && h.scl_inter == 0.0))
        .then_some((h.scl_slope, if h.scl_inter.is_finite() { h.scl_inter } else { 0.0 }));
    Ok((Layout { dims: [dims[0], dims[1], dims[2]], time_steps, voxel_type, endian, spacing }, scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// anatomical_be's qform (b, c, d = 0, 1, 0, qfac −1) says what its sform says: x toward the
    /// patient's left, y toward the front, z up; the sform wins where both are set.
    #[test]
    fn qform_and_sform_give_the_same_axes() {
        let mut h = NiftiHeader { qform_code: 1, sform_code: 0, quatern_c: 1.0, ..Default::default() };
        h.pixdim[0] = -1.0;
        assert_eq!(patient_axes(&h), Some([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]));
        h.sform_code = 1;
        h.srow_x = [0.0, 0.0, 3.0, 0.0];
        h.srow_y = [2.0, 0.0, 0.0, 0.0];
        h.srow_z = [0.0, 2.0, 0.0, 0.0];
        assert_eq!(patient_axes(&h), Some([[0.0, -2.0, 0.0], [0.0, 0.0, 2.0], [-3.0, 0.0, 0.0]]));
        assert_eq!(patient_axes(&NiftiHeader { qform_code: 0, sform_code: 0, ..Default::default() }), None);
    }
}
