//! The transfer function: data value → colour and opacity per unit length.
//!
//! Piecewise linear over RGBA control points `[value, r, g, b, a]` in the data's own units (jumps are
//! two points at one value). **Unit of length**: one voxel of the volume's finest spacing — `a` is the
//! opacity of a slab that thick ("voxel units"; world space is sample index × spacing ÷ the smallest
//! spacing). Every renderer uses this one unit. The opacity channel is handed to the selection as a
//! [`PiecewiseLinear`] so fully transparent regions are skipped.
//!
//! [`TransferFunction::default_for`] derives a transfer function from the data's range and histogram.
//! When the most common value (the background) lies in the lowest quarter of the range — air around
//! a CT, noise around an MR head — the object is separated by Otsu's threshold and shaped by its own
//! value distribution (`object_above_background`: a haze, denser tissue, a nearly opaque top percent,
//! inferno colours by rank), in the spirit of histogram-driven transfer functions (Kindlmann & Durkin
//! 1998) without their gradient axis. Otherwise, as ParaView does for a new volume: a cool-to-warm
//! colour map over the range, opacity zero at the most common value (solvent, zero potential) rising
//! linearly towards the far end of the range (both ends when the background is in the middle), scaled
//! so that a ray across the volume's diagonal gathers an optical depth of about 2 on average.

use crate::piecewise::{locate, validate_xs, PiecewiseError, PiecewiseLinear};
use crate::volume::{SampleSlice, Volume};
use thiserror::Error;

/// A piecewise-linear RGBA transfer function.
#[derive(Debug, Clone, PartialEq)]
pub struct TransferFunction {
    xs: Vec<f32>,
    rgba: Vec<[f32; 4]>,
}

/// Why control points do not make a transfer function.
#[derive(Debug, Error, PartialEq)]
pub enum TransferError {
    #[error("transfer function: {0}")]
    Points(#[from] PiecewiseError),
    #[error("transfer function point {index}: {what} {value} is outside [0, 1]")]
    OutOfRange { index: usize, what: &'static str, value: f32 },
}

impl TransferFunction {
    /// Validates points `[value, r, g, b, a]`: finite, values non-decreasing, colour and opacity in [0, 1].
    pub fn new(points: &[[f32; 5]]) -> Result<Self, TransferError> {
        if points.is_empty() {
            return Err(PiecewiseError::Empty.into());
        }
        for (index, p) in points.iter().enumerate() {
            if let Some(v) = p.iter().find(|v| !v.is_finite()) {
                return Err(PiecewiseError::NotFinite { index, x: p[0], y: *v }.into());
            }
            for (k, what) in [(1, "red"), (2, "green"), (3, "blue"), (4, "opacity")] {
                if !(0.0..=1.0).contains(&p[k]) {
                    return Err(TransferError::OutOfRange { index, what, value: p[k] });
                }
            }
        }
        let xs: Vec<f32> = points.iter().map(|p| p[0]).collect();
        validate_xs(&xs)?;
        Ok(TransferFunction { xs, rgba: points.iter().map(|p| [p[1], p[2], p[3], p[4]]).collect() })
    }

    /// Colour and opacity per unit length at data value `s`.
    #[inline]
    pub fn eval(&self, s: f32) -> [f32; 4] {
        let (i, t) = locate(self.xs.len(), |k| self.xs[k], s);
        let a = self.rgba[i];
        if t == 0.0 {
            return a;
        }
        let b = self.rgba[i + 1];
        [0, 1, 2, 3].map(|c| a[c] + t * (b[c] - a[c]))
    }

    /// The linear segment `s` falls in: `j` = number of breakpoints `≤ s` (0 = below the first,
    /// `n` = at or above the last; otherwise between breakpoints `j−1` and `j`).
    #[inline]
    pub fn segment_of(&self, s: f32) -> usize {
        self.xs.partition_point(|&x| x <= s)
    }

    /// Evaluates segment `j`'s linear formula at `s` (clamped to the segment): the value a piece of
    /// ray lying in that segment sees, including the left limit at a jump.
    #[inline]
    pub fn eval_segment(&self, j: usize, s: f32) -> [f32; 4] {
        let n = self.xs.len();
        if j == 0 {
            return self.rgba[0];
        }
        if j >= n {
            return self.rgba[n - 1];
        }
        let (x0, x1) = (self.xs[j - 1], self.xs[j]);
        if x1 <= x0 {
            return self.rgba[j];
        }
        let t = ((s - x0) / (x1 - x0)).clamp(0.0, 1.0);
        let (a, b) = (self.rgba[j - 1], self.rgba[j]);
        [0, 1, 2, 3].map(|c| a[c] + t * (b[c] - a[c]))
    }

    /// True when segment `j` has the same colour and opacity at both ends.
    pub fn segment_is_flat(&self, j: usize) -> bool {
        j == 0 || j >= self.xs.len() || self.rgba[j - 1] == self.rgba[j]
    }

    /// The control-point values, where the function's slope may change (the accurate integrator
    /// splits segments there).
    pub fn breakpoints(&self) -> &[f32] {
        &self.xs
    }

    /// The control points as `[value, r, g, b, a]`.
    pub fn points(&self) -> Vec<[f32; 5]> {
        self.xs.iter().zip(&self.rgba).map(|(&x, c)| [x, c[0], c[1], c[2], c[3]]).collect()
    }

    /// The opacity channel alone.
    pub fn opacity(&self) -> PiecewiseLinear {
        PiecewiseLinear::non_negative(self.xs.iter().zip(&self.rgba).map(|(&x, c)| [x, c[3]]).collect())
            .expect("validated points")
    }

    /// Maps control points given on [0, 1] onto the data range `[lo, hi]`.
    pub fn rescaled(&self, lo: f32, hi: f32) -> Self {
        let span = if hi > lo { hi - lo } else { 1.0 };
        TransferFunction { xs: self.xs.iter().map(|x| lo + x * span).collect(), rgba: self.rgba.clone() }
    }

    /// A transfer function that shows any dataset sensibly (see the module docs).
    pub fn default_for(volume: &Volume, step: usize) -> Self {
        let frame = volume.frame(step).unwrap_or(volume.data());
        let s = crate::volume::stats_of(frame);
        let grid = (volume.dims(), volume.spacing());
        TransferFunction::default_from(&frame, (s.min, s.max), frame.len(), grid)
    }

    /// [`TransferFunction::default_for`] from passes over the samples, whose range is `(lo, hi)`
    /// and count `count`, on a grid of `dims` samples spaced `spacing`: one volume's, or a
    /// distributed volume's added up over its ranks.
    pub fn default_from(
        samples: &dyn SamplePasses,
        (lo, hi): (f32, f32),
        count: usize,
        (dims, spacing): ([usize; 3], [f32; 3]),
    ) -> Self {
        if hi <= lo {
            return TransferFunction::new(&[[lo, 1.0, 1.0, 1.0, 0.05]]).expect("valid constant function");
        }
        // Histogram mode = background.
        const BINS: usize = 256;
        let bin = |v: f32| (((v - lo) / (hi - lo)) * BINS as f32).clamp(0.0, BINS as f32 - 1.0) as usize;
        let hist = samples.histogram(BINS, &bin);
        let mode = (0..BINS).max_by_key(|&b| hist[b]).unwrap_or(0);
        let width = (hi - lo) / BINS as f32;
        if mode < BINS / 4 {
            return Self::object_above_background((dims, spacing), count, &hist, (lo, hi));
        }
        let (b_lo, b_hi) = (lo + mode as f32 * width, lo + (mode + 1) as f32 * width);
        let ramp = |v: f32| -> f32 {
            if v >= b_hi && hi > b_hi {
                (v - b_hi) / (hi - b_hi)
            } else if v <= b_lo && b_lo > lo {
                (b_lo - v) / (b_lo - lo)
            } else {
                0.0
            }
        };
        // Scale so the mean optical depth across the diagonal is about 2.
        let mean_ramp = samples.sum(&|v| ramp(v) as f64) / count as f64;
        let diag = {
            let sp = spacing;
            let m = sp.iter().cloned().fold(f32::INFINITY, f32::min);
            let e: Vec<f64> = (0..3).map(|a| (dims[a] - 1) as f64 * (sp[a] / m) as f64).collect();
            (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
        };
        let kappa = 2.0 / (diag * mean_ramp.max(1e-6));
        let top = (1.0 - (-kappa).exp()).clamp(0.002, 0.9) as f32;
        let cool_warm = |v: f32| -> [f32; 3] {
            // Moreland's cool-to-warm end points and white middle, linear in RGB.
            let t = (v - lo) / (hi - lo);
            let (a, m, b) = ([0.23, 0.299, 0.754], [0.865, 0.865, 0.865], [0.706, 0.016, 0.150]);
            if t < 0.5 {
                [0, 1, 2].map(|c| a[c] + (m[c] - a[c]) * t * 2.0)
            } else {
                [0, 1, 2].map(|c| m[c] + (b[c] - m[c]) * (t - 0.5) * 2.0)
            }
        };
        let mut xs: Vec<f32> = vec![lo, b_lo, b_hi, hi];
        xs.dedup();
        let points: Vec<[f32; 5]> = xs
            .iter()
            .map(|&x| {
                let c = cool_warm(x);
                [x, c[0], c[1], c[2], ramp(x) * top]
            })
            .collect();
        TransferFunction::new(&points).expect("default points are valid")
    }

    /// The default where the background is the low end (air in CT, noise around an MR head): Otsu's
    /// threshold on the histogram separates it from the object; over the object's own value
    /// distribution, the common half (skin, soft tissue) is a thin haze, the next 40 % denser and
    /// the top percent (bone, vessels) nearly opaque, scaled to the object's size; colours follow
    /// inferno (a perceptually uniform map) from its 40 % point (below, it is too dark to read on
    /// black), by rank within the object, so the rarer, denser structure is the brighter colour.
    fn object_above_background(
        (dims, sp): ([usize; 3], [f32; 3]),
        count: usize,
        hist: &[u64],
        (lo, hi): (f32, f32),
    ) -> Self {
        let bins = hist.len();
        let width = (hi - lo) / bins as f32;
        let split = otsu_split(hist);
        let threshold = lo + split as f32 * width;
        let object: u64 = hist[split..].iter().sum();
        // The object's value at a fraction of its own distribution.
        let quantile = |q: f64| -> f32 {
            let target = (q * object as f64).ceil() as u64;
            let mut seen = 0;
            for (b, &n) in hist.iter().enumerate().skip(split) {
                seen += n;
                if seen >= target.max(1) {
                    return lo + (b + 1) as f32 * width;
                }
            }
            hi
        };
        // The object's size in voxel units: its share of the volume's diagonal.
        let m = sp.iter().cloned().fold(f32::INFINITY, f32::min);
        let extent: Vec<f64> = (0..3).map(|a| (dims[a] - 1) as f64 * (sp[a] / m) as f64).collect();
        let diag = extent.iter().map(|e| e * e).sum::<f64>().sqrt();
        let chord = (diag * (object as f64 / count.max(1) as f64).cbrt() / 3f64.sqrt()).max(1.0);
        let alpha = |depth: f64| (1.0 - (-depth / chord).exp()) as f32;
        // (object fraction, optical depth across the object's chord) at each control point.
        let stops = [(0.0, 0.0), (0.5, 4.0), (0.9, 8.0), (0.99, 40.0), (1.0, 40.0)];
        let mut points: Vec<[f32; 5]> = vec![];
        let mut last = f32::NEG_INFINITY;
        for (q, depth) in stops {
            let x = if q == 0.0 {
                threshold
            } else if q == 1.0 {
                hi
            } else {
                quantile(q)
            };
            if x <= last {
                continue;
            }
            let c = inferno(q as f32);
            points.push([x, c[0], c[1], c[2], alpha(depth)]);
            last = x;
        }
        if points.len() < 2 {
            let c = inferno(1.0);
            points = vec![[threshold.min(hi), c[0], c[1], c[2], alpha(2.0)]];
        }
        // Below the threshold: transparent, in the first colour.
        let first = points[0];
        points.insert(0, [lo.min(first[0]), first[1], first[2], first[3], 0.0]);
        points.dedup_by(|b, a| b[0] == a[0] && b[4] == a[4]);
        TransferFunction::new(&points).expect("default points are valid")
    }
}

/// The passes over a volume's samples the derived transfer function makes: what one volume's samples
/// answer alone, and the ranks of a distributed volume answer together.
pub trait SamplePasses {
    /// How many samples fall in each of `bins` bins, `bin` giving a sample's.
    fn histogram(&self, bins: usize, bin: &dyn Fn(f32) -> usize) -> Vec<u64>;
    /// `Σ f(v)` over the samples, in their order.
    fn sum(&self, f: &dyn Fn(f32) -> f64) -> f64;
}

impl SamplePasses for SampleSlice<'_> {
    fn histogram(&self, bins: usize, bin: &dyn Fn(f32) -> usize) -> Vec<u64> {
        let mut hist = vec![0u64; bins];
        self.for_each(|v| hist[bin(v)] += 1);
        hist
    }

    fn sum(&self, f: &dyn Fn(f32) -> f64) -> f64 {
        self.values().map(f).sum()
    }
}

/// Otsu's split of a histogram: the first bin of the upper class, chosen to maximise the variance
/// between the two classes.
fn otsu_split(hist: &[u64]) -> usize {
    let total: u64 = hist.iter().sum();
    let sum_all: f64 = hist.iter().enumerate().map(|(b, &n)| b as f64 * n as f64).sum();
    let (mut best, mut split) = (-1.0f64, 1);
    let (mut w0, mut sum0) = (0u64, 0.0f64);
    for (b, &n) in hist.iter().enumerate().take(hist.len() - 1) {
        w0 += n;
        sum0 += b as f64 * n as f64;
        let w1 = total - w0;
        if w0 == 0 || w1 == 0 {
            continue;
        }
        let (m0, m1) = (sum0 / w0 as f64, (sum_all - sum0) / w1 as f64);
        let between = w0 as f64 * w1 as f64 * (m0 - m1).powi(2);
        if between > best {
            (best, split) = (between, b + 1);
        }
    }
    split
}

/// Inferno (matplotlib's perceptually uniform map) from its 40 % point to its end, at `rank` in
/// [0, 1], linear between samples a tenth apart.
fn inferno(rank: f32) -> [f32; 3] {
    const INFERNO: [[f32; 3]; 7] = [
        [0.578, 0.148, 0.404],
        [0.735, 0.216, 0.330],
        [0.865, 0.317, 0.226],
        [0.955, 0.445, 0.098],
        [0.988, 0.645, 0.040],
        [0.964, 0.843, 0.273],
        [0.988, 0.998, 0.645],
    ];
    let x = rank.clamp(0.0, 1.0) * (INFERNO.len() - 1) as f32;
    let k = (x as usize).min(INFERNO.len() - 2);
    let f = x - k as f32;
    [0, 1, 2].map(|c| INFERNO[k][c] + (INFERNO[k + 1][c] - INFERNO[k][c]) * f)
}

/// Extinction coefficient from opacity per unit length: `κ = −ln(1 − α₁)`; below 1/64 a 5-term series
/// (relative error < 1e−11), above it the f64 logarithm of `1 − α₁`, which is exact in f64 there, so
/// the result is f32's rounding of the true value (`ln_1p` on f32, glibc's `log1pf`, is 1.5× as slow
/// and a sixth of the reference integrator's frame on the neghip view). Opacity 1 is clamped to
/// [`ALPHA_MAX`] so κ stays finite.
#[inline]
pub fn extinction(alpha: f32) -> f32 {
    let a = alpha.clamp(0.0, ALPHA_MAX);
    if a < 1.0 / 64.0 {
        a * (1.0 + a * (0.5 + a * (1.0 / 3.0 + a * (0.25 + a * 0.2))))
    } else {
        -(1.0 - a as f64).ln() as f32
    }
}

/// The largest opacity per unit length used (1 − 2⁻²⁰): κ ≤ 13.86.
pub const ALPHA_MAX: f32 = 1.0 - 1.0 / 1_048_576.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::synthetic::Synthetic;

    #[test]
    fn evaluates_rgba_with_jumps() {
        let tf =
            TransferFunction::new(&[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.0, 0.2], [1.0, 0.0, 0.0, 1.0, 1.0]])
                .unwrap();
        assert_eq!(tf.eval(0.5), [0.5, 0.25, 0.0, 0.1]);
        assert_eq!(tf.eval(1.0), [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(tf.eval(7.0), [0.0, 0.0, 1.0, 1.0]);
        assert!(TransferFunction::new(&[[0.0, 1.5, 0.0, 0.0, 0.0]]).is_err());
        assert!(TransferFunction::new(&[[0.0, 0.0, 0.0, 0.0, -0.1]]).is_err());
        assert!(TransferFunction::new(&[[f32::NAN, 0.0, 0.0, 0.0, 0.0]]).is_err());
    }

    /// Both are f32's rounding of the true value, within an ulp, over the whole range: the series
    /// below 1/64 and the f64 library functions above it, on both sides of the switch.
    #[test]
    fn extinction_and_opacity_are_within_an_ulp() {
        let ulp = |x: f64| 2f64.powi(-23) * x;
        for k in 0..=100_000 {
            let a = (k as f32 / 100_000.0).min(ALPHA_MAX);
            let want = -(-(a as f64)).ln_1p();
            assert!((extinction(a) as f64 - want).abs() <= ulp(want), "extinction({a})");
            let t = a * 16.0;
            let want = -(-(t as f64)).exp_m1();
            assert!((crate::optics::segment_opacity(t) as f64 - want).abs() <= ulp(want), "opacity({t})");
        }
    }

    #[test]
    fn extinction_is_finite_and_inverts_opacity() {
        assert_eq!(extinction(0.0), 0.0);
        assert!(extinction(1.0).is_finite() && extinction(1.0) > 13.0);
        let k = extinction(0.3);
        assert!((1.0 - (-k).exp() - 0.3).abs() < 1e-6);
    }

    #[test]
    fn default_is_transparent_at_the_background() {
        let v = Synthetic::parse("sphere:24").unwrap().generate().unwrap();
        let tf = TransferFunction::default_for(&v, 0);
        assert_eq!(tf.eval(0.0)[3], 0.0, "the most common value (0 outside the ball) is transparent");
        assert!(tf.eval(1.0)[3] > 0.0);
        let c = Synthetic::parse("constant:4").unwrap().generate().unwrap();
        assert!(TransferFunction::default_for(&c, 0).eval(0.5)[3] > 0.0);
    }
}
