//! VTK legacy files: `DATASET STRUCTURED_POINTS` with `SCALARS` point data, `BINARY` (big-endian, as
//! the format defines) or `ASCII`.
//!
//! The first attribute after `POINT_DATA` must be a one-component `SCALARS` array; anything after the
//! samples (more arrays, a trailing newline, version-5 metadata) is ignored.

use super::raw::Layout;
use super::{header, read_all, text, LoadError, Problem};
use crate::volume::{Endian, Volume, VoxelType};
use std::path::Path;

pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let bytes = read_all(path)?;
    parse(&bytes).map_err(|p| p.at(path))
}

/// Header lines over a byte buffer; `pos` is where the next line (or the binary data) starts.
struct Lines<'a> {
    b: &'a [u8],
    pos: usize,
}

impl Lines<'_> {
    fn next(&mut self) -> Result<Option<String>, Problem> {
        if self.pos >= self.b.len() {
            return Ok(None);
        }
        let end = self.b[self.pos..].iter().position(|&b| b == b'\n').map_or(self.b.len(), |e| self.pos + e);
        let line = std::str::from_utf8(&self.b[self.pos..end]).map_err(|_| header("header line is not text"))?;
        self.pos = end + 1;
        Ok(Some(line.trim().to_string()))
    }

    /// The next line that is not blank (legacy writers put blank lines between header lines).
    fn next_nonempty(&mut self) -> Result<Option<String>, Problem> {
        while let Some(l) = self.next()? {
            if !l.is_empty() {
                return Ok(Some(l));
            }
        }
        Ok(None)
    }
}

/// Reads lines up to the end of the `LOOKUP_TABLE` (or `SCALARS`) line, then the samples.
fn parse(bytes: &[u8]) -> Result<Volume, Problem> {
    let mut lines = Lines { b: bytes, pos: 0 };
    let magic = lines.next()?.unwrap_or_default();
    if !magic.starts_with("# vtk DataFile Version") {
        return Err(header("not a VTK legacy file (no '# vtk DataFile Version' line)"));
    }
    let _title = lines.next()?;
    let binary = match lines.next_nonempty()?.as_deref().map(str::to_ascii_uppercase).as_deref() {
        Some("BINARY") => true,
        Some("ASCII") => false,
        other => return Err(header(format!("third line must be ASCII or BINARY, got {other:?}"))),
    };
    let dataset = lines.next_nonempty()?.unwrap_or_default();
    if dataset.split_whitespace().collect::<Vec<_>>() != ["DATASET", "STRUCTURED_POINTS"] {
        return Err(Problem::Unsupported(format!("'{dataset}': bonvol reads DATASET STRUCTURED_POINTS")));
    }
    let (mut dims, mut spacing, mut points, mut scalars) = (None, [1.0f32; 3], None, None);
    while let Some(line) = lines.next()? {
        if line.is_empty() {
            continue;
        }
        let (key, rest) = line.split_once(char::is_whitespace).unwrap_or((&line, ""));
        match key.to_ascii_uppercase().as_str() {
            "DIMENSIONS" => dims = Some(text::sizes(rest, 3, "DIMENSIONS")?),
            "SPACING" | "ASPECT_RATIO" => spacing = text::spacing(&text::numbers::<f64>(rest, 3, key)?, key)?,
            "ORIGIN" => {
                text::numbers::<f64>(rest, 3, "ORIGIN")?;
            }
            "POINT_DATA" => points = Some(text::number::<usize>(rest, "POINT_DATA")?),
            "SCALARS" => {
                let parts: Vec<&str> = rest.split_whitespace().collect();
                let t = parts.get(1).ok_or_else(|| header("SCALARS needs a name and a type"))?;
                let t = t.trim_start_matches("vtktype");
                let vt = VoxelType::parse(t).ok_or_else(|| Problem::Unsupported(format!("SCALARS type '{t}'")))?;
                if let Some(n) = parts.get(2) {
                    if text::number::<usize>(n, "SCALARS components")? != 1 {
                        return Err(Problem::Unsupported("SCALARS with more than one component".into()));
                    }
                }
                scalars = Some(vt);
                // The LOOKUP_TABLE line is optional in practice; peek for it.
                let save = lines.pos;
                match lines.next() {
                    Ok(Some(l)) if l.starts_with("LOOKUP_TABLE") => {}
                    _ => lines.pos = save,
                }
                break;
            }
            "CELL_DATA" | "FIELD" | "VECTORS" | "NORMALS" | "TENSORS" | "COLOR_SCALARS" => {
                return Err(Problem::Unsupported(format!(
                    "'{key}' before the point SCALARS; bonvol reads SCALARS point data"
                )));
            }
            _ => return Err(header(format!("unexpected line '{line}'"))),
        }
    }
    let dims = dims.ok_or_else(|| header("DIMENSIONS missing"))?;
    let voxel_type = scalars.ok_or_else(|| header("no SCALARS point data"))?;
    let layout = Layout { dims: [dims[0], dims[1], dims[2]], time_steps: 1, voxel_type, endian: Endian::Big, spacing };
    let need = layout.byte_len()?;
    let n = need / voxel_type.size();
    if points != Some(n) {
        return Err(header(format!("POINT_DATA {points:?} does not match DIMENSIONS {dims:?} ({n} points)")));
    }
    let body = &bytes[lines.pos.min(bytes.len())..];
    if binary {
        return layout.decode(body, true);
    }
    let text = std::str::from_utf8(body).map_err(|_| header("ASCII data is not text"))?;
    let samples = text::ascii_samples(text, n, true)?;
    Ok(Volume::new(layout.dims, 1, spacing, voxel_type, samples)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\nSPACING 1 2 3\nORIGIN 0 0 0\nPOINT_DATA 8\nSCALARS s float 1\nLOOKUP_TABLE default\n";

    #[test]
    fn ascii_and_binary() {
        let v = parse(format!("{HEAD}0 1 2 3\n4 5 6 7\n").as_bytes()).unwrap();
        assert_eq!((v.data().get(7), v.spacing()), (7.0, [1.0, 2.0, 3.0]));
        let mut b = HEAD.replace("ASCII", "BINARY").replace("float", "short").into_bytes();
        for i in 0..8i16 {
            b.extend((i * 100).to_be_bytes());
        }
        assert_eq!(parse(&b).unwrap().data().get(3), 300.0);
    }

    #[test]
    fn rejects_lies() {
        assert!(parse(HEAD.replace("POINT_DATA 8", "POINT_DATA 9").as_bytes()).is_err());
        assert!(parse(format!("{HEAD}0 1 2\n").as_bytes()).is_err());
        assert!(parse(format!("{}0 1 2 3 4 5 6 7", HEAD.replace("STRUCTURED_POINTS", "POLYDATA")).as_bytes()).is_err());
        assert!(parse(format!("{}0 1 2 3 4 5 6 7", HEAD.replace("DIMENSIONS 2 2 2", "DIMENSIONS 2 x 2")).as_bytes())
            .is_err());
    }
}
