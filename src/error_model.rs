//! The optical error model: how much a region's data error can change the image.
//!
//! The paper judges a region by its RMS data error against `τ·σ·√f`. But a data error matters only as
//! far as the transfer function turns value changes into emission and extinction along the region's
//! extent: error in a flat part of the transfer function is invisible (the paper's own §7.1 finding),
//! error on a sharp opacity edge is not (the argument of transfer-function-driven level of detail,
//! Ljung, Lundström, Ynnerman & Museth 2004). This module bounds a region's effect on the image.
//!
//! Along a ray, emission–absorption gives colour `C = ∫ T(t) κ(s) c(s) dt` and opacity
//! `1 − exp(−∫ κ(s) dt)`. Replacing the data `s` by a model `s + δs` over a piece of length `ℓ`
//! changes each channel by at most `∫ T (|δ(κc_k)| + |δκ|) dt` (the second term: what lies behind
//! is attenuated differently, and it is at most 1). Per unit length the change is bounded by
//! `g = min(S·ε, R)`: `S` is the largest slope of `κc_k` plus that of `κ` over the region's value
//! range (data and model values alike), `ε` the region's RMS data error, `R` the oscillation of
//! those quantities over the range (a bound that holds across a transfer-function jump, where the
//! slope does not). Inside the region `T(t) ≤ exp(−κ_min t)`, so the effective length is
//! `ℓ_eff = (1 − e^{−κ_min ℓ})/κ_min ≤ ℓ`: the inside of an opaque region does not show.
//!
//! With shading, colour also follows the model's gradient, which the data error does not bound: a
//! region with any fit error over the shaded range may be lit differently by up to the lighting's
//! span times its extinction, and is charged that.
//!
//! A pixel whose ray crosses the region along a chord `ℓ ≤ d` (the box diagonal) is off by at most
//! `g·ℓ_eff(ℓ)`, so the region adds at most `q = g²·ℓ_eff(d)·V` to the integral of squared pixel error
//! over the image plane (`∫ℓ dA = V`, the region's volume), and never more than its largest projected
//! area (`|pixel error| ≤ 1`). Summing `q` over the drawn regions and dividing by the area the image
//! covers (world units², at the volume) predicts the image's mean squared error as `compare` measures
//! it. The sum treats errors of regions along one ray as independent; the per-region bound is loose
//! by the factors that make that safe in practice (RMS error against the error of a chord's average,
//! the largest slope against the typical one, no attenuation by what lies in front), and the tests
//! hold measured RMS to the prediction on every shared dataset.

use crate::transfer::{extinction, TransferFunction};
use std::sync::Arc;

/// Bins of the sensitivity table over the value domain.
const BINS: usize = 2048;

/// The transfer function's sensitivity over value ranges: per bin of the value domain, the largest
/// slope and the extremes of `κ·r, κ·g, κ·b, κ`, with O(1) range queries (sparse tables).
#[derive(Debug)]
pub struct Sensitivity {
    lo: f32,
    inv_width: f32,
    slope: RangeMax,
    /// Largest and (negated) smallest value of each of `κ·r, κ·g, κ·b, κ` per bin.
    highest: [RangeMax; 4],
    lowest: [RangeMax; 4],
}

impl Sensitivity {
    /// The table for `tf` over values `[lo, hi]` (the data range; beyond the transfer function's
    /// outer points it is constant, so values outside are clamped exactly when `[lo, hi]` covers them).
    pub fn new(tf: &TransferFunction, lo: f32, hi: f32) -> Sensitivity {
        let points = tf.points();
        let (lo, hi) = (lo.min(points[0][0]), hi.max(points[points.len() - 1][0]));
        let width = if hi > lo { (hi - lo) / BINS as f32 } else { 1.0 };
        let optical = |c: [f32; 4]| {
            let k = extinction(c[3]);
            [k * c[0], k * c[1], k * c[2], k]
        };
        let mut slope = vec![0.0f32; BINS];
        let mut highest = [(); 4].map(|_| vec![f32::NEG_INFINITY; BINS]);
        let mut lowest = [(); 4].map(|_| vec![f32::NEG_INFINITY; BINS]);
        let mut next_point = 0;
        for b in 0..BINS {
            let (x0, x1) = (lo + b as f32 * width, lo + (b + 1) as f32 * width);
            // The bin's knots: its edges and every control point inside (both sides of a jump).
            let mut knots: Vec<(f32, [f32; 4])> = vec![(x0, optical(tf.eval(x0)))];
            while next_point < points.len() && points[next_point][0] < x0 {
                next_point += 1;
            }
            let mut k = next_point;
            while k < points.len() && points[k][0] <= x1 {
                let p = points[k];
                knots.push((p[0], optical([p[1], p[2], p[3], p[4]])));
                k += 1;
            }
            knots.push((x1, optical(tf.eval(x1))));
            for (_, q) in &knots {
                for c in 0..4 {
                    highest[c][b] = highest[c][b].max(q[c]);
                    lowest[c][b] = lowest[c][b].max(-q[c]);
                }
            }
            for w in knots.windows(2) {
                let ((xa, qa), (xb, qb)) = (w[0], w[1]);
                let rise = (0..3).map(|c| (qb[c] - qa[c]).abs()).fold(0.0f32, f32::max) + (qb[3] - qa[3]).abs();
                if rise > 0.0 {
                    let s = if xb > xa { rise / (xb - xa) } else { f32::INFINITY };
                    slope[b] = slope[b].max(s);
                }
            }
        }
        Sensitivity {
            lo,
            inv_width: 1.0 / width,
            slope: RangeMax::new(slope),
            highest: highest.map(RangeMax::new),
            lowest: lowest.map(RangeMax::new),
        }
    }

    fn bins(&self, lo: f32, hi: f32) -> (usize, usize) {
        let bin = |v: f32| (((v - self.lo) * self.inv_width).floor().max(0.0) as usize).min(BINS - 1);
        (bin(lo), bin(hi.max(lo)))
    }

    /// Over values `[lo, hi]`: the largest slope `S`, the oscillation `R` and the smallest extinction.
    pub fn over(&self, lo: f32, hi: f32) -> RangeSensitivity {
        let (a, b) = self.bins(lo, hi);
        let spread = |c: usize| self.highest[c].max(a, b) + self.lowest[c].max(a, b);
        let oscillation = (0..3).map(spread).fold(0.0f32, f32::max) + spread(3);
        RangeSensitivity {
            slope: self.slope.max(a, b),
            oscillation,
            min_extinction: -self.lowest[3].max(a, b),
            max_extinction: self.highest[3].max(a, b),
        }
    }
}

/// What [`Sensitivity::over`] finds for one value range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeSensitivity {
    /// Largest `|d(κc_k)/ds| + |dκ/ds|` (per voxel unit per data unit; ∞ across a jump).
    pub slope: f32,
    /// Largest change of `κc_k` plus that of `κ` over the range (per voxel unit).
    pub oscillation: f32,
    /// Smallest and largest extinction over the range (per voxel unit).
    pub min_extinction: f32,
    pub max_extinction: f32,
}

/// What shading can do to emitted colour: over the shaded value range, lighting (which follows the
/// model's gradient, not its value) moves a channel by at most `span` times the colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShadingBound {
    pub range: [f32; 2],
    /// The most lighting changes a unit colour: diffuse plus specular.
    pub span: f32,
}

/// What the selection needs to predict image error: the sensitivity table and the view.
#[derive(Debug, Clone)]
pub struct ImageErrorModel {
    pub sensitivity: Arc<Sensitivity>,
    /// Area of the image plane the image covers, in world units² at the volume.
    pub view_area: f64,
    /// World units per index step, per axis.
    pub scale: [f32; 3],
    /// With shading on: a model with any error may light its shaded part differently.
    pub shading: Option<ShadingBound>,
}

impl ImageErrorModel {
    /// A region's bound `q` on the integral of squared pixel error over the image plane (world
    /// units²): the box `[lo, hi)` of cells, modelled with RMS data error `rms` and model and data
    /// values in `[vmin, vmax]`.
    pub fn region(&self, lo: [u32; 3], hi: [u32; 3], rms: f32, vmin: f32, vmax: f32) -> f64 {
        if rms <= 0.0 {
            return 0.0;
        }
        let s = self.sensitivity.over(vmin, vmax);
        let mut g = (s.slope * rms).min(s.oscillation) as f64;
        if let Some(sh) = self.shading.filter(|sh| vmax >= sh.range[0] && vmin <= sh.range[1]) {
            g = g.max((s.max_extinction * sh.span) as f64);
        }
        if g <= 0.0 {
            return 0.0;
        }
        let e = [0, 1, 2].map(|a| (hi[a] - lo[a]) as f64 * self.scale[a] as f64);
        let volume = e[0] * e[1] * e[2];
        let diagonal = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        let k = s.min_extinction as f64;
        let effective = if k * diagonal > 1e-6 { -(-k * diagonal).exp_m1() / k } else { diagonal };
        let largest_shadow = e[0] * e[1] + e[1] * e[2] + e[0] * e[2];
        (g * g * effective * volume).min(largest_shadow)
    }

    /// The predicted image RMS of a total `q`.
    pub fn rms(&self, total: f64) -> f64 {
        (total.max(0.0) / self.view_area.max(f64::MIN_POSITIVE)).sqrt()
    }

    /// The total `q` an image RMS of `e` allows.
    pub fn budget(&self, e: f32) -> f64 {
        (e as f64).powi(2) * self.view_area
    }
}

/// Range maxima over a fixed array in O(1): `levels[j][i]` is the max of `[i, i + 2^j)`.
#[derive(Debug)]
struct RangeMax {
    levels: Vec<Vec<f32>>,
}

impl RangeMax {
    fn new(base: Vec<f32>) -> RangeMax {
        let mut levels = vec![base];
        let mut span = 1;
        while 2 * span <= levels[0].len() {
            let prev = levels.last().expect("level 0 exists");
            let next: Vec<f32> = (0..prev.len() - span).map(|i| prev[i].max(prev[i + span])).collect();
            levels.push(next);
            span *= 2;
        }
        RangeMax { levels }
    }

    /// The max over `[a, b]`, inclusive.
    fn max(&self, a: usize, b: usize) -> f32 {
        let j = (usize::BITS - 1 - (b - a + 1).leading_zeros()) as usize;
        let l = &self.levels[j];
        l[a].max(l[b + 1 - (1 << j)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(tf: &TransferFunction) -> ImageErrorModel {
        ImageErrorModel {
            sensitivity: Arc::new(Sensitivity::new(tf, 0.0, 1.0)),
            view_area: 1.0,
            scale: [1.0; 3],
            shading: None,
        }
    }

    #[test]
    fn range_max_matches_a_scan() {
        let v: Vec<f32> = (0..37).map(|i| ((i * 7919) % 101) as f32).collect();
        let r = RangeMax::new(v.clone());
        for a in 0..v.len() {
            for b in a..v.len() {
                assert_eq!(r.max(a, b), v[a..=b].iter().cloned().fold(f32::MIN, f32::max));
            }
        }
    }

    /// A linear opacity ramp with constant colour: κ = −ln(1 − s/2) has slope 1/(2 − s), largest at
    /// the top of the range; colour 1 doubles it (κ·c plus κ).
    #[test]
    fn slope_of_a_ramp_is_analytic() {
        let tf = TransferFunction::new(&[[0.0, 1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0, 0.5]]).unwrap();
        let s = Sensitivity::new(&tf, 0.0, 1.0);
        let r = s.over(0.45, 0.55);
        let exact = 2.0 / (2.0 - 0.55);
        assert!((r.slope - exact).abs() < 2e-3 * exact, "{} vs {exact}", r.slope);
        let osc = 2.0 * ((-(1.0f32 - 0.275).ln()) - (-(1.0f32 - 0.225).ln()));
        assert!((r.oscillation - osc).abs() < 2e-3, "{} vs {osc}", r.oscillation);
        assert!((r.min_extinction - -(1.0f32 - 0.225).ln()).abs() < 1e-3);
    }

    /// Error where the transfer function is flat is invisible; a jump is bounded by its height.
    #[test]
    fn flat_ranges_cost_nothing_and_jumps_are_capped() {
        let tf = TransferFunction::new(&[
            [0.0, 1.0, 0.0, 0.0, 0.2],
            [0.5, 1.0, 0.0, 0.0, 0.2],
            [0.5, 1.0, 0.0, 0.0, 0.3],
            [1.0, 1.0, 0.0, 0.0, 0.3],
        ])
        .unwrap();
        let m = model(&tf);
        assert_eq!(m.region([0; 3], [4; 3], 0.1, 0.1, 0.4), 0.0, "flat");
        let s = m.sensitivity.over(0.4, 0.6);
        assert_eq!(s.slope, f32::INFINITY);
        let jump = 2.0 * (extinction(0.3) - extinction(0.2));
        assert!((s.oscillation - jump).abs() < 1e-5, "{} vs {jump}", s.oscillation);
        // Opaque inside: the effective length is about 1/κ_min, not the diagonal.
        let q = m.region([0; 3], [4; 3], 0.1, 0.4, 0.6);
        let keff = (1.0 - (-extinction(0.2) as f64 * 48f64.sqrt()).exp()) / extinction(0.2) as f64;
        assert!((q - (jump as f64).powi(2) * keff * 64.0).abs() < 1e-3 * q, "{q}");
        // A pixel is never off by more than 1: no more than the box's largest shadow (3 faces).
        assert_eq!(m.region([0; 3], [32; 3], 0.1, 0.4, 0.6), 3.0 * 32.0 * 32.0);
    }

    /// Shrinking a region never raises its bound (what makes refinement converge).
    #[test]
    fn a_sub_box_with_less_error_costs_less() {
        let tf = TransferFunction::new(&[[0.0, 0.2, 0.5, 1.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.3]]).unwrap();
        let m = model(&tf);
        let whole = m.region([0; 3], [8; 3], 0.05, 0.2, 0.8);
        let part: f64 = (0..8).map(|_| m.region([0; 3], [4; 3], 0.05, 0.2, 0.8)).sum();
        assert!(part <= whole, "{part} > {whole}");
        assert!(m.region([0; 3], [4; 3], 0.02, 0.3, 0.5) < m.region([0; 3], [4; 3], 0.05, 0.2, 0.8));
    }
}
