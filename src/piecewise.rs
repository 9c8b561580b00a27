//! Piecewise-linear functions of the data value: the data-importance function (paper §7), and the
//! opacity channel a transfer function hands to the selection to find invisible regions.
//!
//! Control points are non-decreasing in `x`; two points may share an `x` to make a jump (a step
//! function), and the function is right-continuous there. Outside the points it holds its end values
//! (as VTK's piecewise functions clamp). [`PiecewiseLinear::max_over`] is exact, not sampled: the maximum
//! of a piecewise-linear function over an interval is at an end or a control point inside it.
//! [`locate`] is the one lookup both this type and the transfer function use.

use serde::Deserialize;
use std::path::Path;
use thiserror::Error;

/// A piecewise-linear function `f(x)` given by control points `(x, y)`.
#[derive(Debug, Clone, PartialEq)]
pub struct PiecewiseLinear {
    points: Vec<[f32; 2]>,
}

/// Why a list of control points is not a valid function.
#[derive(Debug, Error, PartialEq)]
pub enum PiecewiseError {
    #[error("no control points")]
    Empty,
    #[error("control point {index} ({x}, {y}) is not finite")]
    NotFinite { index: usize, x: f32, y: f32 },
    #[error("control points must be increasing in x: point {index} has x = {x} after {prev}")]
    Unsorted { index: usize, x: f32, prev: f32 },
    #[error("more than two control points at x = {x} (two make a jump)")]
    TripleJump { x: f32 },
    #[error("control point {index} has negative value {y}")]
    Negative { index: usize, y: f32 },
    #[error("{path}: {msg}")]
    File { path: String, msg: String },
}

impl PiecewiseLinear {
    /// Validates and builds a function from `(x, y)` control points.
    pub fn new(points: Vec<[f32; 2]>) -> Result<Self, PiecewiseError> {
        if points.is_empty() {
            return Err(PiecewiseError::Empty);
        }
        for (index, p) in points.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return Err(PiecewiseError::NotFinite { index, x: p[0], y: p[1] });
            }
        }
        validate_xs(&points.iter().map(|p| p[0]).collect::<Vec<_>>())?;
        Ok(PiecewiseLinear { points })
    }

    /// Like [`new`](Self::new) but also rejects negative values (importance and opacity).
    pub fn non_negative(points: Vec<[f32; 2]>) -> Result<Self, PiecewiseError> {
        let f = Self::new(points)?;
        if let Some((index, p)) = f.points.iter().enumerate().find(|(_, p)| p[1] < 0.0) {
            return Err(PiecewiseError::Negative { index, y: p[1] });
        }
        Ok(f)
    }

    /// The same value everywhere.
    pub fn constant(y: f32) -> Self {
        PiecewiseLinear { points: vec![[0.0, y]] }
    }

    /// The control points.
    pub fn points(&self) -> &[[f32; 2]] {
        &self.points
    }

    /// Evaluates `f(x)`, holding the end values outside the control points.
    pub fn eval(&self, x: f32) -> f32 {
        let p = &self.points;
        let (i, t) = locate(p.len(), |k| p[k][0], x);
        if t == 0.0 {
            p[i][1]
        } else {
            p[i][1] + t * (p[i + 1][1] - p[i][1])
        }
    }

    /// The maximum of `f` over `[lo, hi]` (exact; both sides of a jump inside count).
    pub fn max_over(&self, lo: f32, hi: f32) -> f32 {
        let inner = self.points.iter().filter(|q| q[0] >= lo && q[0] <= hi).map(|q| q[1]);
        inner.fold(self.eval(lo).max(self.eval(hi)), f32::max)
    }

    /// True when `f` is zero everywhere on `[lo, hi]`.
    pub fn is_zero_over(&self, lo: f32, hi: f32) -> bool {
        self.max_over(lo, hi) <= 0.0
    }

    /// Reads `points = [[x, y], ...]` from a TOML file (an importance function file).
    pub fn from_toml_file(path: &Path) -> Result<Self, PiecewiseError> {
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct File {
            points: Vec<[f32; 2]>,
        }
        let err = |msg: String| PiecewiseError::File { path: path.display().to_string(), msg };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let f: File = toml::from_str(&text).map_err(|e| err(e.message().to_string()))?;
        Self::non_negative(f.points).map_err(|e| err(e.to_string()))
    }
}

/// A constant-time, conservative "is `f` zero over `[lo, hi]`?" for many queries over one value
/// range: the range is cut into bins and a bin counts as non-zero when `f` is non-zero anywhere on it
/// (exact [`PiecewiseLinear::max_over`]). A `true` answer is therefore always right; a `false` one may
/// be a near miss, which only costs the caller the work it would have done anyway.
#[derive(Debug, Clone)]
pub struct ZeroTable {
    lo: f32,
    inv_width: f32,
    /// `prefix[k]` = number of non-zero bins among the first `k`.
    prefix: Vec<u32>,
}

impl ZeroTable {
    /// A table for queries within `[lo, hi]` (values outside are clamped into the end bins).
    pub fn new(f: &PiecewiseLinear, lo: f32, hi: f32, bins: usize) -> ZeroTable {
        let bins = bins.max(1);
        let width = if hi > lo { (hi - lo) / bins as f32 } else { 1.0 };
        let mut prefix = Vec::with_capacity(bins + 1);
        prefix.push(0);
        for b in 0..bins {
            let a = lo + b as f32 * width;
            // The end bins also cover everything beyond the range.
            let a = if b == 0 { f32::NEG_INFINITY } else { a };
            let z = if b + 1 == bins { f32::INFINITY } else { lo + (b + 1) as f32 * width };
            let nonzero = f.max_over(a.max(-f32::MAX), z.min(f32::MAX)) > 0.0;
            prefix.push(prefix[b] + u32::from(nonzero));
        }
        ZeroTable { lo, inv_width: 1.0 / width, prefix }
    }

    #[inline]
    fn bin(&self, v: f32) -> usize {
        let last = self.prefix.len() - 2;
        let b = (v - self.lo) * self.inv_width;
        if b <= 0.0 {
            0
        } else {
            (b as usize).min(last)
        }
    }

    /// True only when `f` is zero everywhere on `[lo, hi]`.
    #[inline]
    pub fn is_zero_over(&self, lo: f32, hi: f32) -> bool {
        let (a, b) = (self.bin(lo), self.bin(hi));
        self.prefix[b + 1] == self.prefix[a]
    }
}

/// Checks control-point positions: non-decreasing, at most two equal (a jump).
pub(crate) fn validate_xs(xs: &[f32]) -> Result<(), PiecewiseError> {
    for i in 1..xs.len() {
        if xs[i] < xs[i - 1] {
            return Err(PiecewiseError::Unsorted { index: i, x: xs[i], prev: xs[i - 1] });
        }
        if i >= 2 && xs[i] == xs[i - 2] {
            return Err(PiecewiseError::TripleJump { x: xs[i] });
        }
    }
    Ok(())
}

/// Finds where `x` falls among `n ≥ 1` sorted positions `xs(k)`: returns `(i, t)` with the value
/// `v(i) + t·(v(i+1) − v(i))`; `t = 0` exactly at and beyond the ends. Right-continuous at jumps.
#[inline]
pub fn locate(n: usize, xs: impl Fn(usize) -> f32, x: f32) -> (usize, f32) {
    // First index whose position is > x (binary search).
    let (mut lo, mut hi) = (0, n);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if xs(mid) <= x {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    match lo {
        0 => (0, 0.0),
        i if i == n => (n - 1, 0.0),
        i => {
            let (x0, x1) = (xs(i - 1), xs(i));
            (i - 1, ((x - x0) / (x1 - x0)).clamp(0.0, 1.0))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_and_clamps() {
        let f = PiecewiseLinear::new(vec![[0.0, 0.0], [10.0, 1.0], [20.0, 0.5]]).unwrap();
        assert_eq!(f.eval(-5.0), 0.0);
        assert_eq!(f.eval(5.0), 0.5);
        assert_eq!(f.eval(15.0), 0.75);
        assert_eq!(f.eval(99.0), 0.5);
        assert_eq!(f.eval(10.0), 1.0);
    }

    #[test]
    fn max_over_sees_interior_peaks() {
        let f = PiecewiseLinear::new(vec![[0.0, 0.0], [10.0, 1.0], [20.0, 0.0]]).unwrap();
        assert_eq!(f.max_over(2.0, 18.0), 1.0);
        assert_eq!(f.max_over(12.0, 14.0), f.eval(12.0));
        let g = PiecewiseLinear::new(vec![[0.0, 0.0], [10.0, 0.0], [11.0, 1.0]]).unwrap();
        assert!(g.is_zero_over(-3.0, 10.0));
        assert!(!g.is_zero_over(-3.0, 10.001));
    }

    #[test]
    fn jumps_are_right_continuous() {
        let f = PiecewiseLinear::new(vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]]).unwrap();
        assert_eq!(f.eval(0.999), 0.0);
        assert_eq!(f.eval(1.0), 1.0);
        assert_eq!(f.max_over(0.0, 1.0), 1.0);
        assert_eq!(f.max_over(0.0, 0.99), 0.0);
    }

    #[test]
    fn zero_table_never_claims_a_visible_range() {
        let f = PiecewiseLinear::new(vec![[10.0, 0.0], [10.5, 0.3], [11.0, 0.0], [30.0, 0.0], [30.0, 1.0]]).unwrap();
        let t = ZeroTable::new(&f, 0.0, 40.0, 64);
        for i in 0..400 {
            let lo = i as f32 * 0.1;
            for w in [0.0, 0.05, 0.7, 3.0] {
                if t.is_zero_over(lo, lo + w) {
                    assert_eq!(f.max_over(lo, lo + w), 0.0, "[{lo}, {}]", lo + w);
                }
            }
        }
        assert!(t.is_zero_over(0.0, 9.0));
        assert!(t.is_zero_over(12.0, 29.0));
        assert!(!t.is_zero_over(29.0, 31.0));
        assert!(!t.is_zero_over(50.0, 60.0), "beyond the range the end value 1 holds");
    }

    #[test]
    fn rejects_bad_points() {
        assert_eq!(PiecewiseLinear::new(vec![]), Err(PiecewiseError::Empty));
        assert!(matches!(PiecewiseLinear::new(vec![[1.0, 0.0], [0.5, 1.0]]), Err(PiecewiseError::Unsorted { .. })));
        assert!(matches!(
            PiecewiseLinear::new(vec![[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]]),
            Err(PiecewiseError::TripleJump { .. })
        ));
        assert!(matches!(PiecewiseLinear::new(vec![[f32::NAN, 0.0]]), Err(PiecewiseError::NotFinite { .. })));
        assert!(matches!(PiecewiseLinear::non_negative(vec![[0.0, -0.1]]), Err(PiecewiseError::Negative { .. })));
    }
}
