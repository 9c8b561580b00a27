//! MetaImage (ITK): a `Key = Value` text header, `.mhd` with a separate data file or `.mha` with the
//! data after the header (`ElementDataFile = LOCAL`).
//!
//! Supported: `NDims` 3 or 4, `DimSize`, `ElementSpacing` (else `ElementSize`), `ElementType` MET_*
//! scalars, `ElementByteOrderMSB`/`BinaryDataByteOrderMSB`, `HeaderSize` (−1 = data at the end),
//! `CompressedData` (zlib), `ElementNumberOfChannels` 1, and `ElementDataFile` as `LOCAL`, one file,
//! `LIST` of slice files, or a `%d` pattern `FORMAT MIN MAX STEP`; `TransformMatrix` gives the patient
//! axes the samples are reordered onto.

use super::raw::Layout;
use super::{
    check_raw_length, header, read_all, read_head, read_rest, regular_file, sibling, text, unzlib_limited, LoadError,
    Problem,
};
use crate::volume::{Endian, PatientAxes, Volume, VoxelType};
use std::path::{Path, PathBuf};

pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let (len, head) = read_head(path)?;
    let (fields, data_start, list) = parse_header(&head).map_err(|p| p.at(path))?;
    let get = |k: &str| fields.iter().find(|(f, _)| f.eq_ignore_ascii_case(k)).map(|(_, v)| v.as_str());
    let (layout, compressed) = layout(&get).map_err(|p| p.at(path))?;
    let need = layout.byte_len().map_err(|p| p.at(path))?;
    let header_size: i64 =
        get("HeaderSize").map(|s| text::number(s, "HeaderSize")).transpose().map_err(|p| p.at(path))?.unwrap_or(0);
    if header_size < -1 {
        return Err(header(format!("HeaderSize {header_size} is negative")).at(path));
    }
    let spec = get("ElementDataFile").ok_or_else(|| header("ElementDataFile missing").at(path))?;
    let files = data_files(path, spec, &list).map_err(|p| p.at(path))?;
    let data = if files.is_empty() {
        if !compressed {
            check_raw_length(len - data_start as u64, header_size, need).map_err(|p| p.at(path))?;
        }
        let bytes = read_rest(path, len, head)?;
        payload(&bytes[data_start..], header_size, compressed, need).map_err(|p| p.at(path))?
    } else if files.len() == 1 {
        if !compressed {
            check_raw_length(regular_file(&files[0])?, header_size, need).map_err(|p| p.at(&files[0]))?;
        }
        payload(&read_all(&files[0])?, header_size, compressed, need).map_err(|p| p.at(&files[0]))?
    } else {
        if compressed || need % files.len() != 0 {
            return Err(header("a file list needs uncompressed slices that split the volume evenly").at(path));
        }
        super::descriptor::concat_slices(&files, need / files.len(), header_size.max(0) as u64)?
    };
    let volume = layout.decode(&data, false).map_err(|p| p.at(path))?;
    Ok(match patient_axes(&get).map_err(|p| p.at(path))? {
        Some(axes) => volume.with_patient_axes(axes),
        None => volume,
    })
}

/// `TransformMatrix` (also spelled `Rotation` or `Orientation`): each index axis's direction in turn, in ITK's physical frame, which is LPS.
fn patient_axes<'a>(get: &impl Fn(&str) -> Option<&'a str>) -> Result<Option<PatientAxes>, Problem> {
    let Some(m) = get("TransformMatrix").or_else(|| get("Rotation")).or_else(|| get("Orientation")) else {
        return Ok(None);
    };
    let v: Vec<f64> = m.split_whitespace().map(|t| text::number(t, "TransformMatrix")).collect::<Result<_, _>>()?;
    // NDims × NDims values; a 4-D series's fourth axis is time.
    let n = match v.len() {
        9 => 3,
        16 => 4,
        k => return Err(header(format!("TransformMatrix has {k} values (9 or 16 expected)"))),
    };
    Ok(Some([0, 1, 2].map(|i| [v[n * i], v[n * i + 1], v[n * i + 2]])))
}

type Fields = Vec<(String, String)>;

/// Header fields up to and including `ElementDataFile`, where the data starts, and any LIST names.
fn parse_header(bytes: &[u8]) -> Result<(Fields, usize, Vec<String>), Problem> {
    let mut fields = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| header("header line is not text"))?.trim();
        pos = (end + 1).min(bytes.len());
        if line.is_empty() {
            continue;
        }
        let (k, v) = line.split_once('=').ok_or_else(|| header(format!("line '{line}' is not 'Key = Value'")))?;
        let (k, v) = (k.trim().to_string(), v.trim().to_string());
        let last = k.eq_ignore_ascii_case("ElementDataFile");
        fields.push((k, v.clone()));
        if last {
            let mut list = Vec::new();
            if v.starts_with("LIST") {
                let rest = std::str::from_utf8(&bytes[pos..]).map_err(|_| header("LIST is not text"))?;
                list = rest.lines().map(|l| l.trim().to_string()).filter(|l| !l.is_empty()).collect();
            }
            return Ok((fields, pos, list));
        }
    }
    Err(header("no ElementDataFile line (it must end the header)"))
}

fn layout<'a>(get: &impl Fn(&str) -> Option<&'a str>) -> Result<(Layout, bool), Problem> {
    let req = |k: &str| get(k).ok_or_else(|| header(format!("required key {k} missing")));
    let nd: usize = text::number(req("NDims")?, "NDims")?;
    if !(3..=4).contains(&nd) {
        return Err(Problem::Unsupported(format!("NDims = {nd}: bonvol reads 3-D volumes and 4-D series")));
    }
    let sizes = text::sizes(req("DimSize")?, nd, "DimSize")?;
    let et = req("ElementType")?;
    let voxel_type = match et {
        "MET_UCHAR" => VoxelType::U8,
        "MET_CHAR" => VoxelType::I8,
        "MET_USHORT" => VoxelType::U16,
        "MET_SHORT" => VoxelType::I16,
        "MET_UINT" => VoxelType::U32,
        "MET_INT" => VoxelType::I32,
        "MET_FLOAT" => VoxelType::F32,
        "MET_DOUBLE" => VoxelType::F64,
        t => return Err(Problem::Unsupported(format!("ElementType {t}"))),
    };
    if let Some(c) = get("ElementNumberOfChannels") {
        if text::number::<usize>(c, "ElementNumberOfChannels")? != 1 {
            return Err(Problem::Unsupported("more than one channel per element".into()));
        }
    }
    let msb = get("ElementByteOrderMSB").or_else(|| get("BinaryDataByteOrderMSB")).unwrap_or("False");
    let endian = if boolean(msb, "ElementByteOrderMSB")? { Endian::Big } else { Endian::Little };
    let spacing = match get("ElementSpacing").or_else(|| get("ElementSize")) {
        Some(s) => text::spacing(&text::numbers::<f64>(s, nd, "ElementSpacing")?, "ElementSpacing")?,
        None => [1.0; 3],
    };
    let compressed = get("CompressedData").map(|c| boolean(c, "CompressedData")).transpose()?.unwrap_or(false);
    let time_steps = if nd == 4 { sizes[3] } else { 1 };
    Ok((Layout { dims: [sizes[0], sizes[1], sizes[2]], time_steps, voxel_type, endian, spacing }, compressed))
}

fn boolean(s: &str, what: &str) -> Result<bool, Problem> {
    match s.to_ascii_lowercase().as_str() {
        "true" | "1" => Ok(true),
        "false" | "0" => Ok(false),
        _ => Err(header(format!("{what} = '{s}' is neither True nor False"))),
    }
}

fn data_files(path: &Path, spec: &str, list: &[String]) -> Result<Vec<PathBuf>, Problem> {
    let parts: Vec<&str> = spec.split_whitespace().collect();
    match parts[..] {
        ["LOCAL"] => Ok(Vec::new()),
        ["LIST", ..] => Ok(list.iter().map(|f| sibling(path, f)).collect()),
        [pattern, min, max, step] if pattern.contains('%') => {
            let (min, max, step): (i64, i64, i64) =
                (text::number(min, "min")?, text::number(max, "max")?, text::number(step, "step")?);
            if step <= 0 || max < min || (max - min) / step > 1 << 20 {
                return Err(header(format!("ElementDataFile range {min}..{max} step {step} is invalid")));
            }
            (0..=(max - min) / step)
                .map(|i| Ok(sibling(path, &text::expand_pattern(pattern, min + i * step)?)))
                .collect()
        }
        _ => Ok(vec![sibling(path, spec)]),
    }
}

/// The sample bytes of one data block after `HeaderSize`, inflated when compressed.
fn payload(bytes: &[u8], header_size: i64, compressed: bool, need: usize) -> Result<Vec<u8>, Problem> {
    if compressed {
        return unzlib_limited(super::raw::skip(bytes, header_size.max(0) as u64, need)?, need as u64);
    }
    if header_size == -1 {
        let start =
            bytes.len().checked_sub(need).ok_or(Problem::Truncated { need: need as u64, have: bytes.len() as u64 })?;
        return Ok(bytes[start..].to_vec());
    }
    Ok(super::raw::skip(bytes, header_size as u64, need)?.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mha_local_and_compressed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mha");
        let hdr =
            "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_SHORT\nElementByteOrderMSB = True\n";
        let mut f = format!("{hdr}ElementDataFile = LOCAL\n").into_bytes();
        for i in 0..8i16 {
            f.extend((i - 4).to_be_bytes());
        }
        std::fs::write(&p, &f).unwrap();
        assert_eq!(load(&p).unwrap().data().to_vec(), &[-4.0, -3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]);
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut z, &f[f.len() - 16..]).unwrap();
        let mut g = format!("{hdr}CompressedData = True\nElementDataFile = LOCAL\n").into_bytes();
        g.extend(z.finish().unwrap());
        std::fs::write(&p, &g).unwrap();
        assert_eq!(load(&p).unwrap().data().get(7), 3.0);
        // Garbage in place of the zlib stream.
        let mut h = format!("{hdr}CompressedData = True\nElementDataFile = LOCAL\n").into_bytes();
        h.extend([1u8, 2, 3, 4, 5]);
        std::fs::write(&p, &h).unwrap();
        assert!(load(&p).unwrap_err().to_string().contains("corrupt"));
    }

    /// `TransformMatrix` lists each index axis's direction in turn (ITK's LPS frame); a 4-D
    /// header's 16 values have time as the fourth.
    #[test]
    fn transform_matrix_gives_the_axes() {
        let axes = |m: &str| patient_axes(&|k: &str| (k == "TransformMatrix").then_some(m));
        assert_eq!(axes("0 1 0 0 0 -1 -1 0 0").unwrap(), Some([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]]));
        assert_eq!(
            axes("1 0 0 0 0 -1 0 0 0 0 1 0 0 0 0 1").unwrap(),
            Some([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
        );
        assert!(axes("1 0 0 1").is_err());
        assert!(patient_axes(&|_: &str| None).unwrap().is_none());
    }
}
