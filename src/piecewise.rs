//! Piecewise-linear functions of the data value: the data-importance function (paper §7), and the
//! opacity channel a transfer function hands to the selection to find invisible regions.
//!
//! Control points are strictly increasing in `x`; outside them the function holds its end values
//! (as VTK's piecewise functions clamp). [`PiecewiseLinear::max_over`] is exact, not sampled: the maximum
//! of a piecewise-linear function over an interval is at an end or a control point inside it.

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
    #[error("control points must be strictly increasing in x: point {index} has x = {x} after {prev}")]
    Unsorted { index: usize, x: f32, prev: f32 },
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
            if index > 0 && p[0] <= points[index - 1][0] {
                return Err(PiecewiseError::Unsorted { index, x: p[0], prev: points[index - 1][0] });
            }
        }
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
        let i = p.partition_point(|q| q[0] <= x);
        if i == 0 {
            return p[0][1];
        }
        if i == p.len() {
            return p[p.len() - 1][1];
        }
        let ([x0, y0], [x1, y1]) = (p[i - 1], p[i]);
        let t = (x - x0) / (x1 - x0);
        y0 + t * (y1 - y0)
    }

    /// The maximum of `f` over `[lo, hi]` (exact).
    pub fn max_over(&self, lo: f32, hi: f32) -> f32 {
        let inner = self.points.iter().filter(|q| q[0] > lo && q[0] < hi).map(|q| q[1]);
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
    fn rejects_bad_points() {
        assert_eq!(PiecewiseLinear::new(vec![]), Err(PiecewiseError::Empty));
        assert!(matches!(PiecewiseLinear::new(vec![[1.0, 0.0], [1.0, 1.0]]), Err(PiecewiseError::Unsorted { .. })));
        assert!(matches!(PiecewiseLinear::new(vec![[f32::NAN, 0.0]]), Err(PiecewiseError::NotFinite { .. })));
        assert!(matches!(PiecewiseLinear::non_negative(vec![[0.0, -0.1]]), Err(PiecewiseError::Negative { .. })));
    }
}
