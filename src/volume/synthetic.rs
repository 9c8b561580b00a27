//! Datasets generated in code: the embedded defaults (no files needed) and the hard cases tests use.
//!
//! Each is a function sampled on a grid of any size, named on the command line as `NAME[:DIMS][:u8]`
//! (`hipip-like`, `marschner-lobb:64x64x64`, `odd:17x5x129`, `sphere:48`, `hipip-like:1024:u8`). Random
//! ones use a fixed seed, so a name and size always give the same samples. `u8` scales the values onto
//! 0..=255 and rounds them, as an 8-bit scanner stores its data (held in a byte a sample): the size
//! tests of large volumes use it.

use super::{Volume, VolumeError, VoxelType};
use std::f64::consts::PI;
use std::fmt;

/// A generated dataset kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyntheticKind {
    /// Electrostatic potential of a few dozen signed point charges, soft-clamped to (−1, 1) with tanh:
    /// positive and negative lobes like the paper's Hipip.
    HipipLike,
    /// Marschner & Lobb's test signal (f_M = 6, α = 0.25 on [−1, 1]³), values in [0, 1].
    MarschnerLobb,
    /// A ball: 1 at the centre falling linearly to 0 at the inscribed sphere, 0 outside.
    Sphere,
    /// An exactly linear function of the sample index.
    LinearRamp,
    /// A random exact trilinear function of position: every node's fit is exact.
    Trilinear,
    /// The same value everywhere (σ = 0).
    Constant,
    /// A smooth field one cell thick along z.
    Slab,
    /// A smooth field on non-power-of-two dims (default 17×5×129).
    Odd,
    /// A unit step across the plane between the middle two x samples.
    Step,
}

/// A synthetic dataset request: kind, sample dims, and whether to quantise to 8 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Synthetic {
    pub kind: SyntheticKind,
    pub dims: [usize; 3],
    pub bytes: bool,
}

const KINDS: [(&str, SyntheticKind, [usize; 3]); 9] = [
    ("hipip-like", SyntheticKind::HipipLike, [64, 64, 64]),
    ("marschner-lobb", SyntheticKind::MarschnerLobb, [41, 41, 41]),
    ("sphere", SyntheticKind::Sphere, [64, 64, 64]),
    ("linear-ramp", SyntheticKind::LinearRamp, [32, 32, 32]),
    ("trilinear", SyntheticKind::Trilinear, [32, 32, 32]),
    ("constant", SyntheticKind::Constant, [16, 16, 16]),
    ("slab", SyntheticKind::Slab, [32, 32, 2]),
    ("odd", SyntheticKind::Odd, [17, 5, 129]),
    ("step", SyntheticKind::Step, [32, 32, 32]),
];

/// The names `parse` accepts, for help texts and errors.
pub fn names() -> Vec<&'static str> {
    KINDS.iter().map(|k| k.0).collect()
}

/// Why a synthetic spec could not be parsed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SyntheticError {
    #[error("unknown synthetic dataset '{0}' (known: {known})", known = names().join(", "))]
    UnknownName(String),
    #[error("bad dims '{0}': expected N or NXxNYxNZ with positive integers, e.g. 64 or 17x5x129")]
    BadDims(String),
    #[error("{0}")]
    Volume(#[from] VolumeError),
}

impl Synthetic {
    /// Parses `NAME[:DIMS][:u8]`, DIMS being `N` (a cube) or `NXxNYxNZ`.
    pub fn parse(spec: &str) -> Result<Synthetic, SyntheticError> {
        let mut parts = spec.split(':');
        let name = parts.next().unwrap_or_default();
        let mut rest: Vec<&str> = parts.collect();
        let bytes = rest.last().is_some_and(|p| p.trim() == "u8");
        if bytes {
            rest.pop();
        }
        let &(_, kind, default) =
            KINDS.iter().find(|k| k.0 == name.trim()).ok_or_else(|| SyntheticError::UnknownName(name.to_string()))?;
        let dims = match rest[..] {
            [] => default,
            [d] => parse_dims(d).ok_or_else(|| SyntheticError::BadDims(d.to_string()))?,
            _ => return Err(SyntheticError::BadDims(rest.join(":"))),
        };
        Ok(Synthetic { kind, dims, bytes })
    }

    /// The request's name (as `parse` accepts it).
    pub fn name(&self) -> &'static str {
        KINDS.iter().find(|k| k.1 == self.kind).map(|k| k.0).unwrap_or("synthetic")
    }

    /// Samples the function on the grid (a slice of z at a time, in parallel).
    pub fn generate(&self) -> Result<Volume, SyntheticError> {
        use rayon::prelude::*;
        let n = super::check_dims(self.dims, 1)?;
        crate::memory::check(self.dims, 1, 0)?;
        let [nx, ny, _] = self.dims;
        let field = Field::new(self.kind, self.dims);
        let mut data = vec![0.0f32; n];
        data.par_chunks_mut(nx * ny).enumerate().for_each(|(z, slice)| {
            for (k, v) in slice.iter_mut().enumerate() {
                *v = field.at(k % nx, k / nx, z) as f32;
            }
        });
        if !self.bytes {
            return Ok(Volume::new(self.dims, 1, [1.0; 3], VoxelType::F32, data)?);
        }
        let (lo, hi) = data.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        let scale = if hi > lo { 255.0 / (hi - lo) } else { 0.0 };
        data.par_iter_mut().for_each(|v| *v = ((*v - lo) * scale).round());
        Ok(Volume::new(self.dims, 1, [1.0; 3], VoxelType::U8, data)?)
    }
}

impl fmt::Display for Synthetic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [x, y, z] = self.dims;
        write!(f, "{}:{x}x{y}x{z}{}", self.name(), if self.bytes { ":u8" } else { "" })
    }
}

/// Parses `N` or `NXxNYxNZ` as positive sample counts.
pub fn parse_dims(s: &str) -> Option<[usize; 3]> {
    let parts: Vec<usize> = s.split(['x', 'X']).map(|p| p.trim().parse().ok()).collect::<Option<_>>()?;
    match parts[..] {
        [n] if n > 0 => Some([n; 3]),
        [a, b, c] if a > 0 && b > 0 && c > 0 => Some([a, b, c]),
        _ => None,
    }
}

/// A deterministic generator (SplitMix64) so synthetic data needs no dependency and never changes.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The function behind a kind, with whatever it precomputes (charges, coefficients).
struct Field {
    kind: SyntheticKind,
    dims: [usize; 3],
    charges: Vec<([f64; 3], f64)>,
    coeffs: [f64; 8],
}

impl Field {
    fn new(kind: SyntheticKind, dims: [usize; 3]) -> Field {
        let mut rng = SplitMix(0x5EED_B0B0 + kind as u64);
        let mut charges = Vec::new();
        if kind == SyntheticKind::HipipLike {
            for _ in 0..36 {
                // Charges inside a ball of radius 0.6, like atoms of a compact molecule.
                let p = loop {
                    let p = [rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6)];
                    if p.iter().map(|c| c * c).sum::<f64>() <= 0.36 {
                        break p;
                    }
                };
                // Alternating signs, so both lobes appear.
                let q = rng.uniform(0.3, 1.0) * if charges.len() % 2 == 0 { 1.0 } else { -1.0 };
                charges.push((p, q));
            }
            // Net charge zero: the far field decays to the "white" low potential.
            let net = charges.iter().map(|c| c.1).sum::<f64>() / charges.len() as f64;
            charges.iter_mut().for_each(|c| c.1 -= net);
        }
        let mut coeffs = [0.0; 8];
        for c in &mut coeffs {
            *c = rng.uniform(-1.0, 1.0);
        }
        Field { kind, dims, charges, coeffs }
    }

    /// Position of a sample in [−1, 1] per axis (any axis of two samples maps to −1 and 1).
    fn centred(&self, i: usize, axis: usize) -> f64 {
        2.0 * i as f64 / (self.dims[axis] - 1) as f64 - 1.0
    }

    fn at(&self, x: usize, y: usize, z: usize) -> f64 {
        let (u, v, w) = (self.centred(x, 0), self.centred(y, 1), self.centred(z, 2));
        match self.kind {
            SyntheticKind::HipipLike => {
                let phi: f64 = self
                    .charges
                    .iter()
                    .map(|(c, q)| q / ((u - c[0]).powi(2) + (v - c[1]).powi(2) + (w - c[2]).powi(2) + 0.004).sqrt())
                    .sum();
                (phi / 6.0).tanh()
            }
            SyntheticKind::MarschnerLobb => {
                let (fm, alpha) = (6.0, 0.25);
                let r = (u * u + v * v).sqrt();
                let rho_r = (2.0 * PI * fm * (PI * r / 2.0).cos()).cos();
                (1.0 - (PI * w / 2.0).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
            }
            SyntheticKind::Sphere => (1.0 - (u * u + v * v + w * w).sqrt()).max(0.0),
            SyntheticKind::LinearRamp => x as f64 + 2.0 * y as f64 + 3.0 * z as f64,
            SyntheticKind::Trilinear => {
                let (a, b, c) = ((u + 1.0) / 2.0, (v + 1.0) / 2.0, (w + 1.0) / 2.0);
                let k = &self.coeffs;
                k[0] + k[1] * a + k[2] * b + k[3] * c + k[4] * a * b + k[5] * a * c + k[6] * b * c + k[7] * a * b * c
            }
            SyntheticKind::Constant => 0.5,
            SyntheticKind::Slab | SyntheticKind::Odd => {
                (PI * u).sin() * (1.5 * PI * v).cos() + 0.5 * (2.0 * PI * w).sin() + 0.25 * u * v * w
            }
            SyntheticKind::Step => {
                if 2 * x < self.dims[0] {
                    0.0
                } else {
                    1.0
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_and_dims() {
        assert_eq!(Synthetic::parse("odd").unwrap().dims, [17, 5, 129]);
        assert_eq!(Synthetic::parse("sphere:9").unwrap().dims, [9, 9, 9]);
        assert_eq!(Synthetic::parse("step:4x5x6").unwrap().dims, [4, 5, 6]);
        assert!(matches!(Synthetic::parse("nope"), Err(SyntheticError::UnknownName(_))));
        assert!(matches!(Synthetic::parse("sphere:4x"), Err(SyntheticError::BadDims(_))));
        assert!(matches!(Synthetic::parse("sphere:0"), Err(SyntheticError::BadDims(_))));
        assert!(Synthetic::parse("sphere:1x8x8").unwrap().generate().is_err());
        assert!(matches!(Synthetic::parse("sphere:8:u16"), Err(SyntheticError::BadDims(_))));
        for spec in ["hipip-like:u8", "hipip-like:12x10x9:u8"] {
            let s = Synthetic::parse(spec).unwrap();
            assert!(s.bytes);
            assert_eq!(Synthetic::parse(&s.to_string()).unwrap(), s, "{spec}");
        }
    }

    /// `u8` spreads the function over every byte value and is held in one byte a sample.
    #[test]
    fn bytes_quantise_onto_0_to_255() {
        let exact = Synthetic::parse("hipip-like:24").unwrap().generate().unwrap();
        let v = Synthetic::parse("hipip-like:24:u8").unwrap().generate().unwrap();
        assert_eq!((v.range(), v.voxel_type(), v.data().bytes_per_sample()), ((0.0, 255.0), VoxelType::U8, 1));
        let (lo, hi) = exact.range();
        for (a, b) in exact.data().values().zip(v.data().values()) {
            assert_eq!(b, ((a - lo) * (255.0 / (hi - lo))).round());
        }
    }

    #[test]
    fn marschner_lobb_matches_its_definition() {
        // At the centre (0,0,0): r = 0, ρ_r = cos(2π·6·cos 0) = 1, so ρ = (1 − 0 + 0.25·2)/2.5 = 0.6.
        let v = Synthetic::parse("marschner-lobb:41").unwrap().generate().unwrap();
        let c = v.data().get(v.index(20, 20, 20));
        assert!((c - 0.6).abs() < 1e-6, "{c}");
        let (lo, hi) = v.range();
        assert!(lo >= 0.0 && hi <= 1.0);
    }

    #[test]
    fn hipip_like_has_both_signs() {
        let v = Synthetic::parse("hipip-like:32").unwrap().generate().unwrap();
        let (lo, hi) = v.range();
        assert!(lo < -0.5 && hi > 0.5, "range {lo}..{hi}");
        assert!(lo > -1.0 && hi < 1.0);
    }

    #[test]
    fn generation_is_deterministic() {
        let a = Synthetic::parse("trilinear:5").unwrap().generate().unwrap();
        let b = Synthetic::parse("trilinear:5").unwrap().generate().unwrap();
        assert_eq!(a.data().to_vec(), b.data().to_vec());
    }
}
