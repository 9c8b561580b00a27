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
        self.extreme_over(lo, hi, f32::max)
    }

    /// The minimum of `f` over `[lo, hi]` (exact; both sides of a jump inside count).
    pub fn min_over(&self, lo: f32, hi: f32) -> f32 {
        self.extreme_over(lo, hi, f32::min)
    }

    /// `pick` folded over `f` at the ends of `[lo, hi]` and at the points inside: `f` is linear
    /// between points, so its extremes are there.
    fn extreme_over(&self, lo: f32, hi: f32, pick: fn(f32, f32) -> f32) -> f32 {
        let inner = self.points.iter().filter(|q| q[0] >= lo && q[0] <= hi).map(|q| q[1]);
        inner.fold(pick(self.eval(lo), self.eval(hi)), pick)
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

/// "Is `f` zero over `[lo, hi]`?" as [`PiecewiseLinear::is_zero_over`] answers it, in constant time
/// for most of the many queries over one value range: the range is cut into bins, and a bin is
/// *zero* when `f` is zero on it and on its two neighbours, *visible* when `f` is positive on all
/// three (both by the exact [`PiecewiseLinear::max_over`] and `min_over`), else *mixed*. A query
/// whose bins hold a visible one is visible and one whose bins are all zero is zero — both exact,
/// the neighbours covering a value that rounding puts one bin off — and only the few that touch a
/// mixed bin, where `f` turns to or from zero, ask the function itself.
#[derive(Debug, Clone)]
pub struct ZeroTable {
    lo: f32,
    inv_width: f32,
    /// `not_zero[k]` = number of bins among the first `k` that are not zero.
    not_zero: Vec<u32>,
    /// `visible[k]` = number of visible bins among the first `k`.
    visible: Vec<u32>,
    f: PiecewiseLinear,
}

impl ZeroTable {
    /// A table for queries within `[lo, hi]` (values outside fall in the end bins, which also
    /// cover everything beyond the range).
    pub fn new(f: &PiecewiseLinear, lo: f32, hi: f32, bins: usize) -> ZeroTable {
        let bins = bins.max(1);
        let width = if hi > lo { (hi - lo) / bins as f32 } else { 1.0 };
        // Bin `b`'s span widened by its neighbours (the end ones to everything beyond), its edges
        // worked out in f64 and rounded outwards, so that they hold the bin however large the
        // values are against its width.
        let edge = |k: usize| lo as f64 + k as f64 * width as f64;
        let reach = |b: usize| {
            let a = if b <= 1 { -f32::MAX } else { round_down(edge(b - 1)) };
            let z = if b + 2 >= bins { f32::MAX } else { round_up(edge(b + 2)) };
            (a, z)
        };
        let (mut not_zero, mut visible) = (vec![0], vec![0]);
        for b in 0..bins {
            let (a, z) = reach(b);
            not_zero.push(not_zero[b] + u32::from(f.max_over(a, z) > 0.0));
            visible.push(visible[b] + u32::from(f.min_over(a, z) > 0.0));
        }
        ZeroTable { lo, inv_width: 1.0 / width, not_zero, visible, f: f.clone() }
    }

    /// A table over the span of `f`'s points (beyond them `f` holds its end values, which the end
    /// bins cover).
    pub fn of(f: &PiecewiseLinear) -> ZeroTable {
        let xs = f.points();
        ZeroTable::new(f, xs[0][0], xs[xs.len() - 1][0], 4096)
    }

    #[inline]
    fn bin(&self, v: f32) -> usize {
        let last = self.visible.len() - 2;
        let b = (v - self.lo) * self.inv_width;
        if b <= 0.0 {
            0
        } else {
            (b as usize).min(last)
        }
    }

    /// True when `f` is zero everywhere on `[lo, hi]` (`lo ≤ hi`).
    #[inline]
    pub fn is_zero_over(&self, lo: f32, hi: f32) -> bool {
        let (a, b) = (self.bin(lo), self.bin(hi));
        if self.visible[b + 1] != self.visible[a] {
            false
        } else if self.not_zero[b + 1] == self.not_zero[a] {
            true
        } else {
            self.f.is_zero_over(lo, hi)
        }
    }
}

/// The largest f32 at or below `x`.
fn round_down(x: f64) -> f32 {
    let r = x as f32;
    if r as f64 > x {
        r.next_down()
    } else {
        r
    }
}

/// The smallest f32 at or above `x`.
fn round_up(x: f64) -> f32 {
    let r = x as f32;
    if (r as f64) < x {
        r.next_up()
    } else {
        r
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

    /// The table answers as the function does, on ranges at and between the points, across a
    /// jump, beyond the ends, and at bin edges (a coarse table: a few bins hold each turn).
    #[test]
    fn zero_table_answers_as_the_function() {
        let f = PiecewiseLinear::new(vec![[10.0, 0.0], [10.5, 0.3], [11.0, 0.0], [30.0, 0.0], [30.0, 1.0]]).unwrap();
        for bins in [1, 3, 64, 4096] {
            let t = ZeroTable::new(&f, 0.0, 40.0, bins);
            for i in 0..=500 {
                let lo = i as f32 * 0.1 - 5.0;
                for w in [0.0, 0.05, 0.625, 0.7, 3.0, 30.0] {
                    let hi = lo + w;
                    assert_eq!(t.is_zero_over(lo, hi), f.is_zero_over(lo, hi), "[{lo}, {hi}] with {bins} bins");
                }
            }
            for x in [10.0, 10.5, 11.0, 30.0, 30.0f32.next_down()] {
                assert_eq!(t.is_zero_over(x, x), f.is_zero_over(x, x), "{x} with {bins} bins");
            }
            assert!(t.is_zero_over(0.0, 9.0) && t.is_zero_over(12.0, 29.0) && t.is_zero_over(11.0, 30.0 - 1e-3));
            assert!(!t.is_zero_over(29.0, 31.0) && !t.is_zero_over(29.0, 30.0));
            assert!(!t.is_zero_over(50.0, 60.0), "beyond the range the end value 1 holds");
        }
    }

    /// Where a bin is far narrower than an ulp of the values (a table over a short range of
    /// large values), the answers are still the function's.
    #[test]
    fn zero_table_answers_as_the_function_on_large_values() {
        let x0 = 1.0e6f32;
        let f = PiecewiseLinear::new(vec![[x0 + 1.0, 0.0], [x0 + 1.5, 0.5], [x0 + 2.0, 0.0]]).unwrap();
        let t = ZeroTable::new(&f, x0, x0 + 4.0, 4096);
        for i in 0..=64 {
            let lo = x0 + i as f32 * 0.0625;
            for w in [0.0, 0.0625, 0.5] {
                assert_eq!(t.is_zero_over(lo, lo + w), f.is_zero_over(lo, lo + w), "[{lo}, {}]", lo + w);
            }
        }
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
