//! VolVis SLC: an ASCII header (`11111`, `nx ny nz bits`, spacing, `unit origin modification
//! compression`), an RGB icon, then one slice after another — raw, or run-length encoded as
//! `<n> X` followed by `n` code bytes.
//!
//! RLE: a byte `c` with run `c & 0x7f`; run 0 ends the slice; if `c & 0x80` the next `run` bytes are
//! copied, else the next byte is repeated `run` times. Policy for short slices: VolVis' own encoder
//! drops the last voxel of a slice in some files (the `embryo` dataset: every slice decodes to
//! `nx·ny − 1` bytes), so a slice exactly one voxel short is zero-filled; anything shorter, or longer,
//! is an error.

use super::{header, read_all, LoadError, Problem};
use crate::volume::{check_dims, Volume, VoxelType};
use std::path::Path;

pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let bytes = read_all(path)?;
    parse(&bytes).map_err(|p| p.at(path))
}

/// A cursor over the header's whitespace-separated tokens and the binary parts between them.
struct Cursor<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn token(&mut self, what: &str) -> Result<&'a str, Problem> {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        let start = self.pos;
        while self.pos < self.b.len() && !self.b[self.pos].is_ascii_whitespace() && self.b[self.pos] != b'X' {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(header(format!("{what}: missing")));
        }
        std::str::from_utf8(&self.b[start..self.pos]).map_err(|_| header(format!("{what}: not text")))
    }

    fn int(&mut self, what: &str) -> Result<i64, Problem> {
        super::text::number(self.token(what)?, what)
    }

    fn float(&mut self, what: &str) -> Result<f64, Problem> {
        super::text::number(self.token(what)?, what)
    }

    /// Skips whitespace and an `X` marker; binary data follows it immediately.
    fn marker(&mut self, what: &str) -> Result<(), Problem> {
        while self.pos < self.b.len() && self.b[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if self.b.get(self.pos) != Some(&b'X') {
            return Err(header(format!("{what}: expected the 'X' marker")));
        }
        self.pos += 1;
        Ok(())
    }

    fn bytes(&mut self, n: usize, what: &str) -> Result<&'a [u8], Problem> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.b.len()).ok_or_else(|| Problem::Truncated {
            need: (self.pos as u64).saturating_add(n as u64),
            have: self.b.len() as u64,
        });
        let end = end.map_err(|e| header(format!("{what}: {e}")))?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }
}

fn size(v: i64, what: &str) -> Result<usize, Problem> {
    usize::try_from(v).map_err(|_| header(format!("{what} = {v} is not a size")))
}

fn parse(bytes: &[u8]) -> Result<Volume, Problem> {
    let mut c = Cursor { b: bytes, pos: 0 };
    if c.int("magic")? != 11111 {
        return Err(header("not an SLC file (magic is not 11111)"));
    }
    let dims = [size(c.int("nx")?, "nx")?, size(c.int("ny")?, "ny")?, size(c.int("nz")?, "nz")?];
    let bits = c.int("bits")?;
    if bits != 8 {
        return Err(Problem::Unsupported(format!("{bits} bits per voxel (SLC is 8-bit)")));
    }
    let sp = [c.float("x spacing")?, c.float("y spacing")?, c.float("z spacing")?];
    let spacing = super::text::spacing(&sp, "spacing")?;
    for what in ["unit type", "data origin", "data modification"] {
        c.int(what)?;
    }
    let compression = c.int("compression")?;
    let n = check_dims(dims, 1)?;
    crate::memory::check(dims, 1, 1)?;
    let plane = dims[0] * dims[1];
    let (iw, ih) = (size(c.int("icon width")?, "icon width")?, size(c.int("icon height")?, "icon height")?);
    c.marker("icon")?;
    let icon = iw.checked_mul(ih).and_then(|p| p.checked_mul(3)).ok_or_else(|| header("icon size overflows"))?;
    c.bytes(icon, "icon")?;
    // RLE expands at most 127 voxels per 2 code bytes: never reserve more than the file can hold.
    let mut out = Vec::with_capacity(n.min(bytes.len().saturating_mul(64)));
    for z in 0..dims[2] {
        match compression {
            0 => out.extend_from_slice(c.bytes(plane, &format!("slice {z}"))?),
            1 => {
                let len = size(c.int(&format!("slice {z} size"))?, "slice size")?;
                c.marker(&format!("slice {z}"))?;
                let codes = c.bytes(len, &format!("slice {z}"))?;
                let before = out.len();
                rle_decode(codes, plane, &mut out).map_err(|m| header(format!("slice {z}: {m}")))?;
                let got = out.len() - before;
                if got + 1 == plane {
                    out.push(0); // the documented one-voxel-short quirk
                } else if got != plane {
                    return Err(Problem::Truncated { need: plane as u64, have: got as u64 });
                }
            }
            k => return Err(Problem::Unsupported(format!("compression type {k} (0 = none, 1 = RLE)"))),
        }
    }
    let data = out.iter().map(|&b| b as f32).collect();
    Ok(Volume::new(dims, 1, spacing, VoxelType::U8, data)?)
}

/// Decodes one RLE slice, appending at most `limit` bytes to `out`.
fn rle_decode(codes: &[u8], limit: usize, out: &mut Vec<u8>) -> Result<(), String> {
    let start = out.len();
    let mut i = 0;
    while i < codes.len() {
        let c = codes[i];
        i += 1;
        let run = (c & 0x7f) as usize;
        if run == 0 {
            return Ok(());
        }
        if out.len() - start + run > limit {
            return Err(format!("runs decode to more than the {limit} voxels of a slice"));
        }
        if c & 0x80 != 0 {
            let lit = codes.get(i..i + run).ok_or("a literal run goes past the slice data")?;
            out.extend_from_slice(lit);
            i += run;
        } else {
            let v = *codes.get(i).ok_or("a repeat run has no value byte")?;
            out.extend(std::iter::repeat_n(v, run));
            i += 1;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(codes: &[&[u8]]) -> Vec<u8> {
        let mut f = b"11111\n2 2 2 8\n1 1 1\n1 6 0 1\n1 1 X\x01\x02\x03".to_vec();
        for c in codes {
            f.extend(format!("{} X", c.len()).into_bytes());
            f.extend(*c);
        }
        f
    }

    #[test]
    fn decodes_runs_and_the_one_short_quirk() {
        // Slice 0: repeat 7 ×3, literal [1]; slice 1: repeat 9 ×3 (one short → zero-filled).
        let v = parse(&file(&[&[0x03, 7, 0x81, 1, 0], &[0x03, 9, 0]])).unwrap();
        assert_eq!(v.data().to_vec(), &[7.0, 7.0, 7.0, 1.0, 9.0, 9.0, 9.0, 0.0]);
    }

    #[test]
    fn rejects_bad_runs() {
        assert!(parse(&file(&[&[0x02, 7, 0], &[0x04, 9, 0]])).is_err(), "two short");
        assert!(parse(&file(&[&[0x05, 7, 0], &[0x04, 9, 0]])).is_err(), "overlong run");
        assert!(parse(&file(&[&[0x84, 1], &[0x04, 9, 0]])).is_err(), "literal past the end");
        assert!(parse(&file(&[&[0x04, 7, 0]])).is_err(), "missing slice");
        assert!(parse(b"11111\n2 2 2 16\n1 1 1\n1 6 0 1\n").is_err());
    }
}
