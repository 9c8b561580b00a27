//! The check a DICOM file gets before the `dicom` crates parse it: every element, item and fragment
//! length it claims fits in the bytes that follow.
//!
//! The crates' parser reserves and zero-fills the buffer an element's length claims before reading
//! it, so one lying length (0xFFFFFFF0 on a 200-byte file) would cost 4 GB and seconds before the
//! read fails. This walk only follows the encoding's framing — tag, VR, length; sequences, items and
//! encapsulated fragments — and never interprets a value; the crates still do all the parsing.

use dicom_core::dictionary::{DataDictionary, DataDictionaryEntry, VirtualVr};
use dicom_core::{Tag, VR};
use dicom_dictionary_std::StandardDataDictionary;

/// Undefined length: the element runs to its delimiter.
const UNDEFINED: u32 = 0xFFFF_FFFF;

/// How deep sequences may nest before the file is refused (real files nest a handful).
const MAX_DEPTH: u32 = 64;

/// Checks a Part-10 file's bytes (preamble and marker included), or says what is wrong.
pub(crate) fn check(bytes: &[u8]) -> Result<(), String> {
    let mut w = Walk { b: bytes, pos: 132, explicit: true, big: false };
    // The meta group is always explicit VR little endian; it names the data set's encoding.
    let mut syntax = String::new();
    while w.pos + 8 <= bytes.len() && w.u16(w.pos) == 0x0002 {
        let (tag, vr, len, at) = w.header()?;
        if len == UNDEFINED || at + len as usize > bytes.len() {
            return Err(format!(
                "file meta element {tag} claims {len} bytes, the file has {} after it",
                bytes.len() - at
            ));
        }
        whole_values(tag, vr, len)?;
        if tag == Tag(0x0002, 0x0010) {
            syntax = String::from_utf8_lossy(&bytes[at..at + len as usize]).trim_end_matches(['\0', ' ']).to_string();
        }
        w.pos = at + len as usize;
    }
    match syntax.as_str() {
        "1.2.840.10008.1.2" => w.explicit = false,
        "1.2.840.10008.1.2.2" => w.big = true,
        // Deflated data sets are inflated by the parser, so their lengths are not the file's.
        "1.2.840.10008.1.2.1.99" => return Err("a deflated data set (transfer syntax 1.2.840.10008.1.2.1.99)".into()),
        _ => {}
    }
    w.data_set(bytes.len(), 0, false).map(|_| ())
}

/// The parser reads whole numbers of a binary VR's values and would take the rest of a ragged
/// length for the next element's header.
fn whole_values(tag: Tag, vr: Option<VR>, len: u32) -> Result<(), String> {
    let Some(vr) = vr else { return Ok(()) };
    let size = match vr {
        VR::US | VR::SS | VR::OW => 2,
        VR::UL | VR::SL | VR::FL | VR::AT | VR::OL | VR::OF => 4,
        VR::FD | VR::SV | VR::UV | VR::OD | VR::OV => 8,
        _ => 1,
    };
    if !len.is_multiple_of(size) {
        return Err(format!("element {tag} ({vr}) is {len} bytes long, not a whole number of its {size}-byte values"));
    }
    Ok(())
}

struct Walk<'a> {
    b: &'a [u8],
    pos: usize,
    explicit: bool,
    big: bool,
}

impl Walk<'_> {
    fn u16(&self, at: usize) -> u16 {
        let v = [self.b[at], self.b[at + 1]];
        if self.big {
            u16::from_be_bytes(v)
        } else {
            u16::from_le_bytes(v)
        }
    }

    fn u32(&self, at: usize) -> u32 {
        let v = [self.b[at], self.b[at + 1], self.b[at + 2], self.b[at + 3]];
        if self.big {
            u32::from_be_bytes(v)
        } else {
            u32::from_le_bytes(v)
        }
    }

    /// Reads an element header at `pos`: tag, VR (from the dictionary when implicit), length and
    /// where the value starts.
    fn header(&self) -> Result<(Tag, Option<VR>, u32, usize), String> {
        let p = self.pos;
        let need = |n: usize| {
            if p + n <= self.b.len() {
                Ok(())
            } else {
                Err("the file ends inside an element header".to_string())
            }
        };
        need(8)?;
        let tag = Tag(self.u16(p), self.u16(p + 2));
        // Items and delimiters have no VR in any encoding; nor has anything in implicit VR.
        let meta = tag.group() == 0x0002;
        if tag.group() == 0xFFFE || !(self.explicit || meta) {
            let vr = StandardDataDictionary.by_tag(tag).and_then(|e| match e.vr() {
                VirtualVr::Exact(vr) => Some(vr),
                _ => None,
            });
            return Ok((tag, vr, self.u32(p + 4), p + 8));
        }
        // Explicit VR: without a valid VR the parser falls back to a framing of its own; refused.
        let Some(vr) = VR::from_binary([self.b[p + 4], self.b[p + 5]]) else {
            return Err(format!("element {tag} has no valid value representation"));
        };
        use VR::*;
        let long = matches!(vr, OB | OD | OF | OL | OV | OW | SQ | SV | UC | UN | UR | UT | UV);
        let vr = Some(vr);
        if long {
            need(12)?;
            Ok((tag, vr, self.u32(p + 8), p + 12))
        } else {
            Ok((tag, vr, self.u16(p + 6) as u32, p + 8))
        }
    }

    /// Walks elements until `end`, or (`delimited`: an item of undefined length) its delimiter.
    /// Items and delimiters anywhere else are refused: the parser would read them as elements.
    fn data_set(&mut self, end: usize, depth: u32, delimited: bool) -> Result<usize, String> {
        if depth > MAX_DEPTH {
            return Err(format!("sequences nested more than {MAX_DEPTH} deep"));
        }
        while self.pos + 8 <= end {
            let (tag, vr, len, at) = self.header()?;
            self.pos = at;
            if tag.group() == 0xFFFE {
                if delimited && tag == Tag(0xFFFE, 0xE00D) && len == 0 {
                    return Ok(self.pos);
                }
                return Err(format!("{tag} (length {len}) where a data element belongs"));
            }
            if len == UNDEFINED {
                // Encapsulated pixel data holds fragments of raw bytes; anything else of undefined
                // length is a sequence of data sets (the parser reads it as one whatever its VR).
                self.items(end, depth, tag == Tag(0x7FE0, 0x0010))?;
                continue;
            }
            if at + len as usize > end {
                return Err(format!("element {tag} claims {len} bytes, {} are left there", end.saturating_sub(at)));
            }
            whole_values(tag, vr, len)?;
            if vr == Some(VR::SQ) {
                self.items(at + len as usize, depth, false)?;
            }
            self.pos = at + len as usize;
        }
        Ok(self.pos)
    }

    /// Walks the items of a sequence (data sets) or of encapsulated pixel data (raw fragments) up to
    /// `end` or their delimiter.
    fn items(&mut self, end: usize, depth: u32, fragments: bool) -> Result<(), String> {
        while self.pos + 8 <= end {
            let (tag, _, len, at) = self.header()?;
            self.pos = at;
            match tag {
                Tag(0xFFFE, 0xE0DD) if len == 0 => return Ok(()),
                Tag(0xFFFE, 0xE000) if len == UNDEFINED && !fragments => {
                    self.data_set(end, depth + 1, true)?;
                }
                Tag(0xFFFE, 0xE000) if len != UNDEFINED => {
                    if at + len as usize > end {
                        return Err(format!("an item claims {len} bytes, {} are left there", end.saturating_sub(at)));
                    }
                    if !fragments {
                        self.data_set(at + len as usize, depth + 1, false)?;
                    }
                    self.pos = at + len as usize;
                }
                _ => return Err(format!("{tag} (length {len}) where an item belongs")),
            }
        }
        Ok(())
    }
}
