//! NRRD (teem's "nearly raw raster data"): attached `.nrrd` and detached `.nhdr` headers.
//!
//! Supported: `type`, `dimension` 3 or 4 (the fourth axis is time), `sizes`, `endian`, `encoding`
//! raw/gzip/ascii, `spacings` or `space directions` (spacing = length of each direction vector),
//! `byte skip` (−1 = data at the end, raw only), `line skip`, and `data file` as one name, `LIST`, or
//! `FORMAT MIN MAX STEP [SUBDIM]`. An anatomical `space` (RAS, LAS, LPS) with `space directions` gives
//! the patient axes the samples are reordered onto. Fields bonvol has no use for (`kinds`, `space
//! origin`, key/value pairs, ...) are ignored as the format allows.

use super::raw::{Layout, MapPolicy};
use super::{
    check_raw_length, gunzip_limited, header, read_all, read_head, read_rest, regular_file, sibling, text, LoadError,
    Problem, HEAD_BYTES,
};
use crate::volume::{from_ras, Endian, PatientAxes, Volume, VoxelType};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Encoding {
    Raw,
    Gzip,
    Ascii,
}

#[derive(Debug, Default)]
struct Header {
    fields: Vec<(String, String)>,
    list_files: Vec<String>,
}

impl Header {
    fn get(&self, key: &str) -> Option<&str> {
        self.fields.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }
}

pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let (len, head) = read_head(path)?;
    let (hdr, data_start) = parse_header(&head).map_err(|p| p.at(path))?;
    if data_start == head.len() && (head.len() as u64) < len {
        return Err(header(format!("no end of the header (a blank line) in its first {HEAD_BYTES} bytes")).at(path));
    }
    let (layout, encoding) = layout(&hdr).map_err(|p| p.at(path))?;
    let axes = patient_axes(&hdr).map_err(|p| p.at(path))?;
    let volume = samples(path, len, head, &hdr, data_start, &layout, encoding)?;
    Ok(match axes {
        Some(axes) => volume.with_patient_axes(axes),
        None => volume,
    })
}

/// The samples, from after the header or from the data files it names.
fn samples(
    path: &Path,
    len: u64,
    head: Vec<u8>,
    hdr: &Header,
    data_start: usize,
    layout: &Layout,
    encoding: Encoding,
) -> Result<Volume, LoadError> {
    let need = layout.sample_bytes().map_err(|p| p.at(path))?;
    let policy = MapPolicy::from_env().map_err(|p| p.at(path))?;
    let byte_skip: i64 =
        hdr.get("byte skip").map(|s| text::number(s, "byte skip")).transpose().map_err(|p| p.at(path))?.unwrap_or(0);
    let line_skip: usize =
        hdr.get("line skip").map(|s| text::number(s, "line skip")).transpose().map_err(|p| p.at(path))?.unwrap_or(0);
    if byte_skip < -1 || (byte_skip == -1 && encoding != Encoding::Raw) {
        return Err(header(format!("byte skip {byte_skip}: only raw encoding may use -1")).at(path));
    }
    let files = data_files(path, hdr).map_err(|p| p.at(path))?;
    let per_file = need / files.len().max(1);
    if files.is_empty() {
        // Attached: the data follows the header's blank line.
        if encoding == Encoding::Raw && line_skip == 0 {
            check_raw_length(len - data_start as u64, byte_skip, need).map_err(|p| p.at(path))?;
            let offset = if byte_skip < 0 { len - need as u64 } else { data_start as u64 + byte_skip as u64 };
            return layout.load_at(path, offset, policy);
        }
        layout.byte_len().map_err(|p| p.at(path))?;
        let bytes = read_rest(path, len, head)?;
        let data = extract(&bytes[data_start..], encoding, byte_skip, line_skip, need).map_err(|p| p.at(path))?;
        return decode(layout, encoding, &data, need).map_err(|p| p.at(path));
    }
    if need % files.len() != 0 {
        return Err(header(format!("{} data files do not split {need} bytes evenly", files.len())).at(path));
    }
    if let [f] = &files[..] {
        if encoding == Encoding::Raw && line_skip == 0 && f.exists() {
            let len = regular_file(f)?;
            check_raw_length(len, byte_skip, need).map_err(|p| p.at(f))?;
            let offset = if byte_skip < 0 { len - need as u64 } else { byte_skip as u64 };
            return layout.load_at(f, offset, policy);
        }
    }
    layout.byte_len().map_err(|p| p.at(path))?;
    let mut all = Vec::new();
    for f in &files {
        if !f.exists() {
            return Err(header("data file listed in the NRRD header is missing").at(f));
        }
        let len = regular_file(f)?; // a folder or a device is named as such
        if encoding == Encoding::Raw && line_skip == 0 {
            check_raw_length(len, byte_skip, per_file).map_err(|p| p.at(f))?;
        }
        let raw = read_all(f)?;
        all.extend(extract(&raw, encoding, byte_skip, line_skip, per_file).map_err(|p| p.at(f))?);
    }
    decode(layout, encoding, &all, need).map_err(|p| p.at(path))
}

/// Splits the header lines from the attached data; returns the fields and where the data starts.
fn parse_header(bytes: &[u8]) -> Result<(Header, usize), Problem> {
    if !bytes.starts_with(b"NRRD000") {
        return Err(header("not a NRRD file (no NRRD000x magic)"));
    }
    let mut hdr = Header::default();
    let mut pos = 0;
    let mut first = true;
    let mut in_list = false;
    while pos < bytes.len() {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map_or(bytes.len(), |e| pos + e);
        let line = std::str::from_utf8(&bytes[pos..end]).map_err(|_| header("header line is not text"))?;
        let line = line.trim_end_matches('\r');
        pos = (end + 1).min(bytes.len());
        if first {
            first = false;
            continue;
        }
        if line.is_empty() {
            return Ok((hdr, pos));
        }
        if in_list {
            hdr.list_files.push(line.trim().to_string());
            continue;
        }
        if line.starts_with('#') || line.contains(":=") {
            continue;
        }
        let (k, v) = line.split_once(": ").ok_or_else(|| header(format!("line '{line}' is not 'field: value'")))?;
        let k = k.trim().to_ascii_lowercase();
        let k = if k == "datafile" { "data file".to_string() } else { k };
        if k == "data file" && v.trim().starts_with("LIST") {
            in_list = true;
        }
        hdr.fields.push((k, v.trim().to_string()));
    }
    Ok((hdr, bytes.len()))
}

fn layout(hdr: &Header) -> Result<(Layout, Encoding), Problem> {
    let req = |k: &str| hdr.get(k).ok_or_else(|| header(format!("required field '{k}' missing")));
    let tname = req("type")?;
    let voxel_type = VoxelType::parse(tname).ok_or_else(|| header(format!("type '{tname}' is not supported")))?;
    let dimension: usize = text::number(req("dimension")?, "dimension")?;
    if !(3..=4).contains(&dimension) {
        return Err(Problem::Unsupported(format!(
            "dimension {dimension}: bonvol reads 3-D volumes and 4-D time series"
        )));
    }
    let sizes = text::sizes(req("sizes")?, dimension, "sizes")?;
    // Axes whose kind says they hold a sample's components, not a position or a time: bonvol
    // reads scalar volumes, and such an axis read as x (or time) gives a wrong image.
    if let Some(kinds) = hdr.get("kinds") {
        let spatial = ["domain", "space", "time", "none", "???", "stub", "scalar"];
        if let Some(k) = kinds.split_whitespace().find(|k| !spatial.contains(&k.to_ascii_lowercase().as_str())) {
            return Err(Problem::Unsupported(format!(
                "kinds '{kinds}': an axis of kind '{k}' holds components; bonvol reads scalar volumes"
            )));
        }
    }
    let endian = match hdr.get("endian") {
        Some("little") => Endian::Little,
        Some("big") => Endian::Big,
        None if voxel_type.size() == 1 => Endian::Little,
        None if hdr.get("encoding") == Some("ascii") || hdr.get("encoding") == Some("text") => Endian::Little,
        None => return Err(header("field 'endian' is required for multi-byte types")),
        Some(e) => return Err(header(format!("endian '{e}' is neither little nor big"))),
    };
    let encoding = match req("encoding")? {
        "raw" => Encoding::Raw,
        "gzip" | "gz" => Encoding::Gzip,
        "ascii" | "text" | "txt" => Encoding::Ascii,
        e => return Err(Problem::Unsupported(format!("encoding '{e}' (raw, gzip and ascii are)"))),
    };
    let spacing = if let Some(s) = hdr.get("spacings") {
        let v: Vec<f64> =
            s.split_whitespace().take(3).map(|t| text::number(t, "spacings")).collect::<Result<_, _>>()?;
        if v.len() < 3 {
            return Err(header("spacings: expected a value per axis"));
        }
        text::spacing(&v, "spacings")?
    } else if let Some(s) = hdr.get("space directions") {
        let lengths: Vec<f64> = directions(s)?.iter().map(|v| v.iter().map(|c| c * c).sum::<f64>().sqrt()).collect();
        text::spacing(&lengths, "space directions")?
    } else {
        [1.0; 3]
    };
    let time_steps = if dimension == 4 { sizes[3] } else { 1 };
    Ok((Layout { dims: [sizes[0], sizes[1], sizes[2]], time_steps, voxel_type, endian, spacing }, encoding))
}

/// The first three vectors of a `space directions` field (their first three components).
fn directions(s: &str) -> Result<Vec<[f64; 3]>, Problem> {
    let mut out = Vec::new();
    for tok in s.split_whitespace().take(3) {
        if tok == "none" {
            return Err(header("space directions: a spatial axis is 'none'"));
        }
        let inner = tok.trim_start_matches('(').trim_end_matches(')');
        let v: Vec<f64> = inner.split(',').map(|c| text::number(c, "space directions")).collect::<Result<_, _>>()?;
        if v.len() < 3 {
            return Err(header(format!("space directions: '{tok}' is not a 3-D vector")));
        }
        out.push([v[0], v[1], v[2]]);
    }
    if out.len() < 3 {
        return Err(header("space directions: expected a vector per axis"));
    }
    Ok(out)
}

/// The index axes' patient directions, where `space` names an anatomical frame and `space
/// directions` gives the axes in it (`scanner-xyz` and the handed frames say nothing anatomical).
fn patient_axes(hdr: &Header) -> Result<Option<PatientAxes>, Problem> {
    let (Some(space), Some(dirs)) = (hdr.get("space"), hdr.get("space directions")) else { return Ok(None) };
    let space = space.to_ascii_lowercase();
    let space = space.trim_end_matches("-time");
    let d = directions(dirs)?;
    let axes = [d[0], d[1], d[2]];
    Ok(match space {
        "left-posterior-superior" | "lps" => Some(axes),
        "right-anterior-superior" | "ras" => Some(from_ras(axes)),
        "left-anterior-superior" | "las" => Some(axes.map(|[x, y, z]| [x, -y, z])),
        _ => None,
    })
}

/// The detached data files, in order (empty for attached data).
fn data_files(path: &Path, hdr: &Header) -> Result<Vec<PathBuf>, Problem> {
    let Some(spec) = hdr.get("data file") else { return Ok(Vec::new()) };
    let parts: Vec<&str> = spec.split_whitespace().collect();
    match parts[..] {
        ["LIST", ..] => Ok(hdr.list_files.iter().map(|f| sibling(path, f)).collect()),
        [pattern, min, max, step, ..] if pattern.contains('%') => {
            let (min, max, step): (i64, i64, i64) = (
                text::number(min, "data file min")?,
                text::number(max, "data file max")?,
                text::number(step, "data file step")?,
            );
            if step == 0 || (max - min).signum() * step.signum() < 0 {
                return Err(header(format!("data file range {min}..{max} step {step} is empty or endless")));
            }
            let n = (max - min) / step + 1;
            if n > 1 << 20 {
                return Err(header(format!("data file pattern lists {n} files")));
            }
            (0..n).map(|i| Ok(sibling(path, &text::expand_pattern(pattern, min + i * step)?))).collect()
        }
        [single] => Ok(vec![sibling(path, single)]),
        _ => Err(header(format!("data file '{spec}' is neither a name, LIST, nor 'FORMAT MIN MAX STEP'"))),
    }
}

/// Applies line/byte skips and inflation to one data block.
fn extract(
    bytes: &[u8],
    encoding: Encoding,
    byte_skip: i64,
    line_skip: usize,
    need: usize,
) -> Result<Vec<u8>, Problem> {
    let mut b = bytes;
    for _ in 0..line_skip {
        let nl = b.iter().position(|&c| c == b'\n').ok_or_else(|| header("line skip runs past the end of the data"))?;
        b = &b[nl + 1..];
    }
    if byte_skip == -1 {
        let start = b.len().checked_sub(need).ok_or(Problem::Truncated { need: need as u64, have: b.len() as u64 })?;
        return Ok(b[start..].to_vec());
    }
    let b = super::raw::skip(b, byte_skip as u64, need)?;
    Ok(match encoding {
        Encoding::Raw | Encoding::Ascii => b.to_vec(),
        Encoding::Gzip => gunzip_limited(b, need as u64)?,
    })
}

fn decode(layout: &Layout, encoding: Encoding, data: &[u8], need: usize) -> Result<Volume, Problem> {
    if encoding == Encoding::Ascii {
        let text = std::str::from_utf8(data).map_err(|_| header("ascii data is not text"))?;
        let n = need / layout.voxel_type.size();
        let samples = text::ascii_samples(text, n, false)?;
        return Ok(Volume::new(layout.dims, layout.time_steps, layout.spacing, layout.voxel_type, samples)?);
    }
    layout.decode(data, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hdr(text: &str) -> Header {
        parse_header(text.as_bytes()).unwrap().0
    }

    #[test]
    fn reads_spacing_from_space_directions() {
        let h = hdr("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nspace directions: (2,0,0) (0,3,0) (0,0,4)\n\n");
        assert_eq!(layout(&h).unwrap().0.spacing, [2.0, 3.0, 4.0]);
    }

    /// An anatomical `space` turns the directions into LPS; a non-anatomical one gives none.
    #[test]
    fn patient_axes_follow_the_space() {
        let base = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";
        let dirs = "space directions: (0,-1,0) (1,0,0) (0,0,2)\n";
        let ras = hdr(&format!("{base}space: right-anterior-superior\n{dirs}\n"));
        assert_eq!(patient_axes(&ras).unwrap(), Some([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]));
        let las = hdr(&format!("{base}space: LAS\n{dirs}\n"));
        assert_eq!(patient_axes(&las).unwrap(), Some([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 2.0]]));
        assert_eq!(patient_axes(&hdr(&format!("{base}space: scanner-xyz\n{dirs}\n"))).unwrap(), None);
        assert_eq!(patient_axes(&hdr(&format!("{base}{dirs}\n"))).unwrap(), None);
        let flat = hdr(&format!("{base}space: RAS\nspace directions: (1,0) (0,1) (0,0)\n\n"));
        assert!(patient_axes(&flat).is_err(), "a 2-component direction");
    }

    /// Through `io::load`: an RAS volume whose x runs toward the right is mirrored along x.
    #[test]
    fn a_right_running_x_is_mirrored_on_load() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("r.nrrd");
        let head = "NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\nspace: RAS\n";
        let mut f = format!("{head}space directions: (1,0,0) (0,-1,0) (0,0,1)\n\n").into_bytes();
        f.extend(0u8..8);
        std::fs::write(&p, &f).unwrap();
        let v = crate::io::load(&p).unwrap();
        assert_eq!(v.data().to_vec(), &[1.0, 0.0, 3.0, 2.0, 5.0, 4.0, 7.0, 6.0]);
        assert_eq!(
            crate::io::load_as_stored(&p, None).unwrap().data().to_vec(),
            &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
        );
    }

    #[test]
    fn rejects_bad_fields() {
        let base = "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n";
        assert!(layout(&hdr(base)).is_err(), "endian missing for a 2-byte type");
        assert!(layout(&hdr(&base.replace("short", "complex"))).is_err());
        assert!(layout(&hdr(&base.replace("sizes: 2 2 2", "sizes: 2 two 2"))).is_err());
        assert!(layout(&hdr(&base.replace("dimension: 3", "dimension: 2"))).is_err());
        assert!(layout(&hdr(&format!("{base}endian: little\n").replace("raw", "bzip2"))).is_err());
        assert!(parse_header(b"P5\n").is_err());
    }

    #[test]
    fn attached_ascii_and_gzip_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.nrrd");
        std::fs::write(&p, "NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: ascii\n\n1 2 3 4 5 6 7 8\n")
            .unwrap();
        assert_eq!(load(&p).unwrap().data().to_vec(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut gz, &[1u8, 2, 3, 4, 5, 6, 7]).unwrap();
        let mut f = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n\n".to_vec();
        f.extend(gz.finish().unwrap());
        std::fs::write(&p, &f).unwrap();
        let e = load(&p).unwrap_err().to_string();
        assert!(e.contains("truncated"), "{e}");
    }
}
