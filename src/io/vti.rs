//! VTK XML ImageData (`.vti`): the point-data scalar array, inline (`ascii` or base64 `binary`) or
//! `appended` (base64 or raw), optionally compressed with `vtkZLibDataCompressor`.
//!
//! Binary arrays start with a size header of `header_type` (UInt32 or UInt64) words: for plain data one
//! byte count; for compressed data `[blocks, block size, last block size, compressed sizes...]`. In
//! base64 the header and the data are encoded separately (VTK writes them that way); both cases are
//! handled. The array used is the one `PointData Scalars=` names, else the first.

use super::raw::Layout;
use super::{header, read_all, text, unzlib_limited, LoadError, Problem};
use crate::volume::{Endian, Volume, VoxelType};
use base64::Engine;
use std::path::Path;

pub(crate) fn load(path: &Path) -> Result<Volume, LoadError> {
    let bytes = read_all(path)?;
    parse(&bytes).map_err(|p| p.at(path))
}

/// The appended block, when present: its encoding and its payload after the `_` marker.
struct Appended<'a> {
    base64: bool,
    payload: &'a [u8],
}

fn split_appended(bytes: &[u8]) -> Result<(&[u8], Option<Appended<'_>>), Problem> {
    let Some(start) = find(bytes, b"<AppendedData") else { return Ok((bytes, None)) };
    let tag_end = find(&bytes[start..], b">").ok_or_else(|| header("unterminated <AppendedData> tag"))? + start;
    let tag = String::from_utf8_lossy(&bytes[start..tag_end]);
    let base64 = if tag.contains("encoding=\"raw\"") {
        false
    } else if tag.contains("encoding=\"base64\"") {
        true
    } else {
        return Err(header("AppendedData encoding must be raw or base64"));
    };
    let us = find(&bytes[tag_end..], b"_").ok_or_else(|| header("AppendedData has no '_' marker"))? + tag_end + 1;
    let end = rfind(bytes, b"</AppendedData>").filter(|&e| e >= us).unwrap_or(bytes.len());
    Ok((&bytes[..start], Some(Appended { base64, payload: &bytes[us..end] })))
}

fn find(h: &[u8], n: &[u8]) -> Option<usize> {
    h.windows(n.len()).position(|w| w == n)
}

fn rfind(h: &[u8], n: &[u8]) -> Option<usize> {
    h.windows(n.len()).rposition(|w| w == n)
}

fn parse(bytes: &[u8]) -> Result<Volume, Problem> {
    let (xml_part, appended) = split_appended(bytes)?;
    let mut xml = std::str::from_utf8(xml_part).map_err(|_| header("XML is not UTF-8"))?.to_string();
    if appended.is_some() {
        xml.push_str("</VTKFile>");
    }
    let doc = roxmltree::Document::parse(&xml).map_err(|e| header(format!("XML: {e}")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "VTKFile" || root.attribute("type") != Some("ImageData") {
        return Err(Problem::Unsupported("not a VTKFile of type ImageData".into()));
    }
    let endian = match root.attribute("byte_order").unwrap_or("LittleEndian") {
        "LittleEndian" => Endian::Little,
        "BigEndian" => Endian::Big,
        o => return Err(header(format!("byte_order '{o}'"))),
    };
    let word = match root.attribute("header_type").unwrap_or("UInt32") {
        "UInt32" => 4,
        "UInt64" => 8,
        h => return Err(Problem::Unsupported(format!("header_type {h}"))),
    };
    let compressed = match root.attribute("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(c) => return Err(Problem::Unsupported(format!("compressor {c} (only vtkZLibDataCompressor)"))),
    };
    let image = root.children().find(|n| n.has_tag_name("ImageData")).ok_or_else(|| header("no <ImageData>"))?;
    let extent = text::numbers::<i64>(
        image.attribute("WholeExtent").ok_or_else(|| header("no WholeExtent"))?,
        6,
        "WholeExtent",
    )?;
    let mut dims = [0usize; 3];
    for a in 0..3 {
        let n = extent[2 * a + 1] - extent[2 * a] + 1;
        dims[a] = usize::try_from(n).map_err(|_| header(format!("WholeExtent {extent:?} is inverted")))?;
    }
    let spacing = match image.attribute("Spacing") {
        Some(s) => text::spacing(&text::numbers::<f64>(s, 3, "Spacing")?, "Spacing")?,
        None => [1.0; 3],
    };
    let pieces: Vec<_> = image.children().filter(|n| n.has_tag_name("Piece")).collect();
    if pieces.len() != 1 {
        return Err(Problem::Unsupported(format!("{} pieces (bonvol reads single-piece files)", pieces.len())));
    }
    let pd = pieces[0].children().find(|n| n.has_tag_name("PointData")).ok_or_else(|| header("no <PointData>"))?;
    let arrays: Vec<_> = pd.children().filter(|n| n.has_tag_name("DataArray")).collect();
    let array = match pd.attribute("Scalars") {
        Some(name) => arrays.iter().find(|a| a.attribute("Name") == Some(name)),
        None => arrays.first(),
    }
    .ok_or_else(|| header("no point-data DataArray"))?;
    let tname = array.attribute("type").ok_or_else(|| header("DataArray has no type"))?;
    let voxel_type = VoxelType::parse(tname).ok_or_else(|| Problem::Unsupported(format!("DataArray type {tname}")))?;
    if array.attribute("NumberOfComponents").is_some_and(|c| c != "1") {
        return Err(Problem::Unsupported("DataArray with more than one component".into()));
    }
    let layout = Layout { dims, time_steps: 1, voxel_type, endian, spacing };
    let need = layout.byte_len()?;
    let body = array.text().unwrap_or("");
    let data = match array.attribute("format").unwrap_or("ascii") {
        "ascii" => {
            let samples = text::ascii_samples(body, need / voxel_type.size(), false)?;
            return Ok(Volume::new(dims, 1, spacing, voxel_type, samples)?);
        }
        "binary" => {
            let text: Vec<u8> = body.bytes().filter(|c| !c.is_ascii_whitespace()).collect();
            binary_block(&Source::Base64(&text), word, endian, compressed, need)?
        }
        "appended" => {
            let app = appended.ok_or_else(|| header("format=\"appended\" but no <AppendedData>"))?;
            let off: usize = text::number(array.attribute("offset").unwrap_or("0"), "offset")?;
            let payload =
                app.payload.get(off..).ok_or_else(|| header(format!("offset {off} is past the appended data")))?;
            if app.base64 {
                let text: Vec<u8> = payload.iter().copied().filter(|c| !c.is_ascii_whitespace()).collect();
                binary_block(&Source::Base64(&text), word, endian, compressed, need)?
            } else {
                binary_block(&Source::Raw(payload), word, endian, compressed, need)?
            }
        }
        f => return Err(header(format!("DataArray format '{f}'"))),
    };
    layout.decode(&data, false)
}

enum Source<'a> {
    Base64(&'a [u8]),
    Raw(&'a [u8]),
}

impl Source<'_> {
    /// The first `n` bytes of the stream, decoded.
    fn head(&self, n: usize) -> Result<Vec<u8>, Problem> {
        let bytes = match self {
            Source::Raw(b) => b.get(..n).map(<[u8]>::to_vec),
            // Whole quads decode the same whether the header was encoded alone or with the data.
            Source::Base64(text) => b64(text.get(..n.div_ceil(3) * 4).unwrap_or(text))?.get(..n).map(<[u8]>::to_vec),
        };
        bytes.ok_or_else(|| header(format!("binary array shorter than its {n}-byte size header")))
    }

    /// Up to `len` bytes after the first `n` (header) bytes, decoded; later arrays are not touched.
    fn rest(&self, n: usize, len: usize) -> Result<Vec<u8>, Problem> {
        let take = |b: &[u8]| b.get(n..).unwrap_or(&[]).iter().take(len).copied().collect();
        match self {
            Source::Raw(b) => Ok(take(b)),
            Source::Base64(text) => {
                let enc = n.div_ceil(3) * 4;
                // A separately encoded header ends in padding (or on a quad boundary).
                if text.len() >= enc && (n.is_multiple_of(3) || text[enc - 1] == b'=') {
                    let end = text.len().min(enc.saturating_add(len.div_ceil(3).saturating_mul(4)));
                    b64(&text[enc..end])
                } else {
                    let end = text.len().min((n.saturating_add(len)).div_ceil(3).saturating_mul(4));
                    Ok(take(&b64(&text[..end])?))
                }
            }
        }
    }
}

fn b64(text: &[u8]) -> Result<Vec<u8>, Problem> {
    let clean: Vec<u8> = text.iter().copied().filter(|c| !c.is_ascii_whitespace()).collect();
    base64::engine::general_purpose::STANDARD.decode(clean).map_err(|e| Problem::Corrupt(format!("base64: {e}")))
}

fn words(bytes: &[u8], word: usize, endian: Endian) -> Vec<u64> {
    bytes
        .chunks_exact(word)
        .map(|c| {
            let mut a = [0u8; 8];
            match endian {
                Endian::Little => {
                    a[..word].copy_from_slice(c);
                    u64::from_le_bytes(a)
                }
                Endian::Big => {
                    a[8 - word..].copy_from_slice(c);
                    u64::from_be_bytes(a)
                }
            }
        })
        .collect()
}

/// Decodes one binary array (header + data) to exactly `need` bytes.
fn binary_block(src: &Source, word: usize, endian: Endian, compressed: bool, need: usize) -> Result<Vec<u8>, Problem> {
    if !compressed {
        let n = words(&src.head(word)?, word, endian)[0];
        let body = src.rest(word, need)?;
        if n != need as u64 {
            return Err(Problem::SizeMismatch { need: need as u64, have: n });
        }
        if body.len() < need {
            return Err(Problem::Truncated { need: need as u64, have: body.len() as u64 });
        }
        return Ok(body[..need].to_vec());
    }
    // Compressed: first the block count, then the rest of the header.
    let nb = words(&src.head(3 * word)?, word, endian)[0];
    if nb == 0 || nb > (need as u64 / 1024 + 1) * 64 + 1024 {
        return Err(header(format!("compressed array claims {nb} blocks")));
    }
    let hlen = (3 + nb as usize) * word;
    let w = words(&src.head(hlen)?, word, endian);
    let body = src.rest(hlen, w[3..].iter().fold(0usize, |a, &c| a.saturating_add(c as usize)))?;
    let (bs, last) = (w[1], w[2]);
    let total = (nb - 1).saturating_mul(bs).saturating_add(if last == 0 { bs } else { last });
    if total != need as u64 {
        return Err(Problem::SizeMismatch { need: need as u64, have: total });
    }
    let mut out = Vec::new();
    let mut at = 0usize;
    for (i, &cs) in w[3..].iter().enumerate() {
        let end = at
            .checked_add(cs as usize)
            .filter(|&e| e <= body.len())
            .ok_or(Problem::Truncated { need: at as u64 + cs, have: body.len() as u64 })?;
        let expect = if i as u64 == nb - 1 && last != 0 { last } else { bs };
        let block = unzlib_limited(&body[at..end], expect)?;
        if block.len() as u64 != expect {
            return Err(Problem::Corrupt(format!("block {i} inflates to {} bytes, not {expect}", block.len())));
        }
        out.extend(block);
        at = end;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vti(format: &str, body: &str, extra: &str) -> String {
        format!(
            "<?xml version=\"1.0\"?><VTKFile type=\"ImageData\" byte_order=\"LittleEndian\" header_type=\"UInt32\"{extra}>\
             <ImageData WholeExtent=\"0 1 0 1 0 1\" Spacing=\"1 1 2\"><Piece Extent=\"0 1 0 1 0 1\"><PointData Scalars=\"s\">\
             <DataArray type=\"UInt8\" Name=\"s\" format=\"{format}\">{body}</DataArray></PointData></Piece></ImageData></VTKFile>"
        )
    }

    #[test]
    fn inline_ascii_and_base64() {
        assert_eq!(parse(vti("ascii", "0 1 2 3 4 5 6 7", "").as_bytes()).unwrap().data().get(5), 5.0);
        let e = base64::engine::general_purpose::STANDARD;
        let mut raw = 8u32.to_le_bytes().to_vec();
        raw.extend(0u8..8);
        let joint = e.encode(&raw);
        assert_eq!(parse(vti("binary", &joint, "").as_bytes()).unwrap().data().get(7), 7.0);
        let split = format!("{}{}", e.encode(8u32.to_le_bytes()), e.encode((0u8..8).collect::<Vec<_>>()));
        assert_eq!(parse(vti("binary", &split, "").as_bytes()).unwrap().data().get(2), 2.0);
        assert!(parse(vti("binary", "!!!notbase64", "").as_bytes()).is_err());
    }

    #[test]
    fn appended_raw_with_zlib() {
        let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        std::io::Write::write_all(&mut z, &(10u8..18).collect::<Vec<_>>()).unwrap();
        let c = z.finish().unwrap();
        let head = vti("appended\" offset=\"0", "", " compressor=\"vtkZLibDataCompressor\"").replace("</VTKFile>", "");
        let mut f = format!("{head}<AppendedData encoding=\"raw\">_").into_bytes();
        for w in [1u32, 8, 8, c.len() as u32] {
            f.extend(w.to_le_bytes());
        }
        f.extend(&c);
        f.extend(b"</AppendedData></VTKFile>");
        assert_eq!(parse(&f).unwrap().data().get(0), 10.0);
    }
}
