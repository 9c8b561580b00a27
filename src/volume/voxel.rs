//! Stored sample types and byte orders: decoding file bytes to `f32` and encoding them back.
//!
//! Every reader funnels its voxel bytes through [`VoxelType::decode`], so byte order and type handling
//! live in one place. Types wider than `f32`'s 24-bit mantissa (`i32`, `u32`, `f64`) are rounded to the
//! nearest `f32`; [`VoxelType::is_exact_in_f32`] says which types survive the round trip.

use std::fmt;

/// Byte order of multi-byte samples in a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endian {
    Little,
    Big,
}

impl Endian {
    /// This machine's byte order.
    pub fn native() -> Endian {
        if cfg!(target_endian = "big") {
            Endian::Big
        } else {
            Endian::Little
        }
    }
}

/// The type samples were stored in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VoxelType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl VoxelType {
    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            VoxelType::U8 | VoxelType::I8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::U32 | VoxelType::I32 | VoxelType::F32 => 4,
            VoxelType::F64 => 8,
        }
    }

    /// The short name used in descriptors and file names (`u8`, `i16`, `f32`, ...).
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::I8 => "i8",
            VoxelType::U16 => "u16",
            VoxelType::I16 => "i16",
            VoxelType::U32 => "u32",
            VoxelType::I32 => "i32",
            VoxelType::F32 => "f32",
            VoxelType::F64 => "f64",
        }
    }

    /// Parses the names the common formats use for the same types (`u8`, `uint8`, `uchar`,
    /// `unsigned char`, `short`, `float32`, ...), case-insensitively.
    pub fn parse(name: &str) -> Option<VoxelType> {
        let n = name.trim().to_ascii_lowercase();
        Some(match n.as_str() {
            "u8" | "uint8" | "uint8_t" | "uchar" | "unsigned char" | "unsigned_char" => VoxelType::U8,
            "i8" | "int8" | "int8_t" | "char" | "signed char" => VoxelType::I8,
            "u16" | "uint16" | "uint16_t" | "ushort" | "unsigned short" | "unsigned short int" | "unsigned_short" => {
                VoxelType::U16
            }
            "i16" | "int16" | "int16_t" | "short" | "short int" | "signed short" | "signed short int" => VoxelType::I16,
            "u32" | "uint32" | "uint32_t" | "uint" | "unsigned int" | "unsigned_int" => VoxelType::U32,
            "i32" | "int32" | "int32_t" | "int" | "signed int" => VoxelType::I32,
            "f32" | "float" | "float32" => VoxelType::F32,
            "f64" | "double" | "float64" => VoxelType::F64,
            _ => return None,
        })
    }

    /// True when every stored value is exactly representable as `f32`.
    pub fn is_exact_in_f32(self) -> bool {
        !matches!(self, VoxelType::U32 | VoxelType::I32 | VoxelType::F64)
    }

    /// Decodes `bytes` (a whole number of samples) to `f32`.
    pub fn decode(self, bytes: &[u8], endian: Endian) -> Vec<f32> {
        macro_rules! conv {
            ($t:ty, $n:expr) => {
                bytes
                    .chunks_exact($n)
                    .map(|c| {
                        let mut a = [0u8; $n];
                        a.copy_from_slice(c);
                        (match endian {
                            Endian::Little => <$t>::from_le_bytes(a),
                            Endian::Big => <$t>::from_be_bytes(a),
                        }) as f32
                    })
                    .collect()
            };
        }
        match self {
            VoxelType::U8 => bytes.iter().map(|&b| b as f32).collect(),
            VoxelType::I8 => bytes.iter().map(|&b| b as i8 as f32).collect(),
            VoxelType::U16 => conv!(u16, 2),
            VoxelType::I16 => conv!(i16, 2),
            VoxelType::U32 => conv!(u32, 4),
            VoxelType::I32 => conv!(i32, 4),
            VoxelType::F32 => conv!(f32, 4),
            VoxelType::F64 => conv!(f64, 8),
        }
    }

    /// Encodes samples back to this type, little-endian.
    pub fn encode_le(self, samples: &[f32]) -> Vec<u8> {
        let mut out = Vec::with_capacity(samples.len() * self.size());
        for &v in samples {
            match self {
                VoxelType::U8 => out.push(v as u8),
                VoxelType::I8 => out.push(v as i8 as u8),
                VoxelType::U16 => out.extend((v as u16).to_le_bytes()),
                VoxelType::I16 => out.extend((v as i16).to_le_bytes()),
                VoxelType::U32 => out.extend((v as u32).to_le_bytes()),
                VoxelType::I32 => out.extend((v as i32).to_le_bytes()),
                VoxelType::F32 => out.extend(v.to_le_bytes()),
                VoxelType::F64 => out.extend((v as f64).to_le_bytes()),
            }
        }
        out
    }
}

impl fmt::Display for VoxelType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_both_byte_orders() {
        let be = [0x01u8, 0x02, 0xff, 0xfe];
        assert_eq!(VoxelType::I16.decode(&be, Endian::Big), vec![258.0, -2.0]);
        assert_eq!(VoxelType::U16.decode(&be, Endian::Little), vec![513.0, 65279.0]);
        let v = VoxelType::I16.decode(&be, Endian::Big);
        assert_eq!(VoxelType::I16.encode_le(&v), vec![0x02, 0x01, 0xfe, 0xff]);
        let f = 1.5f32.to_be_bytes();
        assert_eq!(VoxelType::F32.decode(&f, Endian::Big), vec![1.5]);
    }

    #[test]
    fn parses_format_aliases() {
        assert_eq!(VoxelType::parse("unsigned char"), Some(VoxelType::U8));
        assert_eq!(VoxelType::parse("SHORT"), Some(VoxelType::I16));
        assert_eq!(VoxelType::parse("float"), Some(VoxelType::F32));
        assert_eq!(VoxelType::parse("complex"), None);
    }
}
