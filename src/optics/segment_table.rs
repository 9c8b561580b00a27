//! Running integrals of the transfer function, so that a segment whose value runs linearly from `s_f`
//! to `s_b` gets its colour and opacity from a few lookups, at any length — pre-integration made
//! independent of the segment's thickness (the idea of Lum, Ma & Clyne 2004, carried one moment
//! further here so colour, not only opacity, is right on thick segments).
//!
//! With `T(s) = ∫κ ds`, `K(s) = ∫c·κ ds` and `M(s) = ∫c·κ·T ds` (per colour channel), a segment of
//! length `L` with `s` linear along it has, exactly, optical depth `τ = L·ΔT/Δs`, mean emitted colour
//! (weighted by optical depth) `c̄ = ΔK/ΔT`, and first moment `∫c·u` over `u = τ(x)/τ ∈ [0, 1]` equal to
//! `(ΔM − T(s_f)·ΔK)/ΔT²`. A colour linear in `u` with that mean and moment integrates in closed form
//! through `e^{−τ}` ([`Segment::rgba`]): exact when colour is linear in optical depth, and in general
//! the self-attenuation of the segment to second order (the first order is what the one-table
//! "average colour × opacity" approximation misses on thick segments).
//!
//! Each transfer-function segment (breakpoints are bin edges, so opacity steps are exact) is cut into
//! `BINS` uniform bins, and in each bin extinction and colour are replaced by their averages (from
//! f64 quadrature); flat segments are one bin. The sums are exact integrals of that binned transfer
//! function, so a lookup is one bin's closed form and both ends of a segment see one consistent
//! function — which is what keeps the first moment, a small difference of large sums, meaningful for
//! short segments. Sums are global and f64: nearby ends cancel digits, which f64 has to spare.

use super::{Breakpoints, Rgba};
use crate::transfer::{extinction, TransferFunction};

/// Bins per non-flat transfer-function segment. The table integrates the binned transfer function
/// exactly, so binning is its error floor where a ray sees little of a value range (the front of an
/// opaque region). 512 left Marschner–Lobb drawn as one region under the derived default transfer
/// function 1.3e−3 RMS (max 4e−3) from `accurate` at 32²; 2048: 8.4e−5 (4096: 1.4e−4, 8192: 2.8e−5
/// — not monotone, the floor depends on where values fall in their bins), and the presets and VTK
/// views 2–4× closer to `accurate` than at 512, for 1.11–1.13× the frame time (a larger table).
const BINS: usize = 2048;

/// One bin of the binned transfer function: from `x0`, extinction `kappa` and emission `kc = c·κ`;
/// the running sums at `x0`.
#[derive(Debug, Clone, Copy, Default)]
struct Bin {
    x0: f64,
    kappa: f64,
    kc: [f64; 3],
    /// The transfer function's colour at the bin's centre (defined where `kappa` is 0 too).
    rgb: [f32; 3],
    /// Emitted colour over the bin, `kc / kappa` (0 where `kappa` is).
    mean: [f32; 3],
    t: f64,
    k: [f64; 3],
    m: [f64; 3],
}

/// One transfer-function segment: `bins` bins from `first`, `1 / width` of a bin (0 when one bin);
/// what a piece of ray that crosses it may miss: the largest change of extinction or emission per
/// unit value between its bins, and of a colour channel across it (each from the last bin of the
/// segment below too, where the transfer function may step).
#[derive(Debug, Clone, Copy)]
struct Piece {
    x0: f64,
    inv_h: f64,
    bins: usize,
    first: usize,
    slope: f64,
    colour_change: f32,
    step: f64,
    colour_step: f32,
}

/// The transfer function's running integrals.
#[derive(Debug, Clone)]
pub struct SegmentTable {
    xs: Breakpoints,
    pieces: Vec<Piece>,
    bins: Vec<Bin>,
}

/// A value looked up: the value and the bin it fell in (the running sums there follow from the
/// bin; kept this small because a ray carries one from cell to cell).
#[derive(Debug, Clone, Copy)]
pub struct Lookup {
    value: f64,
    bin: usize,
    piece: usize,
}

impl Lookup {
    /// The value looked up.
    #[inline]
    pub fn value(&self) -> f32 {
        self.value as f32
    }
}

impl SegmentTable {
    pub fn new(tf: &TransferFunction) -> SegmentTable {
        let xs = tf.breakpoints().to_vec();
        let n = xs.len();
        let mut pieces = Vec::with_capacity(n + 1);
        let mut bins: Vec<Bin> = Vec::new();
        // Sums are zero at the first breakpoint; piece 0 extends below it, piece n above the last.
        let mut end = Bin { x0: xs[0] as f64, ..Default::default() };
        for j in 0..=n {
            let x0 = if j == 0 { xs[0] as f64 } else { xs[j - 1] as f64 };
            let x1 = if j == n { x0 } else { xs[j] as f64 };
            // A segment transparent at both ends is transparent throughout (opacity is linear on
            // it): its sums are constant, so one bin holds it exactly.
            let transparent = tf.eval_segment(j, x0 as f32)[3] == 0.0 && tf.eval_segment(j, x1 as f32)[3] == 0.0;
            let count = if tf.segment_is_flat(j) || transparent || x1 <= x0 { 1 } else { BINS };
            let h = (x1 - x0) / count as f64;
            let first = bins.len();
            for b in 0..count {
                let (kappa, kc) = if count == 1 { point(tf, j, x0) } else { average(tf, j, x0 + h * b as f64, h) };
                let c = tf.eval_segment(j, (x0 + h * (b as f64 + 0.5)) as f32);
                let mean = if kappa > 0.0 { kc.map(|e| (e / kappa) as f32) } else { [0.0; 3] };
                let bin = Bin { x0: x0 + h * b as f64, kappa, kc, rgb: [c[0], c[1], c[2]], mean, ..end };
                end = bin.sums_at(x0 + h * (b + 1) as f64);
                bins.push(bin);
            }
            let own = &bins[first..];
            let slope = own.windows(2).fold(0.0f64, |m, w| m.max(change(&w[0], &w[1]) / h));
            let colour_range = own.iter().fold(0.0f32, |m, b| m.max(colour_change(&own[0], b)));
            let below = if first > 0 { bins[first - 1] } else { own[0] };
            let (step, colour_step) = (change(&below, &own[0]), colour_change(&below, &own[0]));
            let inv_h = if count > 1 { 1.0 / h } else { 0.0 };
            pieces.push(Piece { x0, inv_h, bins: count, first, slope, colour_change: colour_range, step, colour_step });
        }
        SegmentTable { xs: Breakpoints::new(xs), pieces, bins }
    }

    /// The running sums at `s`.
    #[inline]
    pub fn lookup(&self, s: f32) -> Lookup {
        let piece = self.xs.count_at_or_below(s);
        let p = &self.pieces[piece];
        let s = s as f64;
        let b = (((s - p.x0) * p.inv_h).max(0.0) as usize).min(p.bins - 1);
        Lookup { value: s, bin: p.first + b, piece }
    }

    /// True when a transfer-function breakpoint lies between two lookups' values.
    #[inline]
    pub fn crosses_breakpoints(&self, f: &Lookup, b: &Lookup) -> bool {
        f.piece != b.piece
    }

    /// How fast extinction or emission changes with value between two lookups, and how much colour
    /// changes between them. In one transfer-function segment: the change between their bins
    /// (per unit value; 0 within one bin) and between their colours. Across segments, where the
    /// transfer function has kinks or steps between the ends: the largest slope of each segment
    /// crossed, a step taken as a slope over the lookups' value change (the field's bend moves
    /// where it is crossed by up to the bend over that slope), and the sum of the colour changes.
    #[inline]
    fn variation(&self, f: &Lookup, b: &Lookup) -> (f32, f32) {
        let (x, y) = (&self.bins[f.bin], &self.bins[b.bin]);
        let dv = (b.value - f.value).abs();
        let slope = if f.bin == b.bin || dv == 0.0 { 0.0 } else { change(x, y) / dv };
        if f.piece == b.piece {
            return (slope as f32, colour_change(x, y));
        }
        let (lo, hi) = (f.piece.min(b.piece), f.piece.max(b.piece));
        let (mut slope, mut colour) = (slope.max(self.pieces[lo].slope), self.pieces[lo].colour_change);
        for p in &self.pieces[lo + 1..=hi] {
            slope = slope.max(p.slope).max(p.step / dv);
            colour += p.colour_step + p.colour_change;
        }
        (slope as f32, colour)
    }

    /// A bound on what [`SegmentTable::segment`] gets wrong on a piece from `f` to `b` (the field
    /// monotone) of optical depth `tau`, `length` long, whose field strays from its chord by up to
    /// `bend`. Two terms: extinction and emission are off by up to the table's slope times the
    /// bend, along the piece; colour, exact in its mean and first moment over optical depth, is off
    /// only where e^{−x} departs from its tangent — by at most its change over the piece times
    /// 2∫₀^τ x²/2 dx = τ³/3. The table integrates the binned transfer function along the chord
    /// exactly across its breakpoints, so a piece need not be cut there: crossing them only
    /// widens the slope and the colour change ([`SegmentTable::variation`]).
    #[inline]
    pub fn lookup_error(&self, f: &Lookup, b: &Lookup, tau: f32, bend: f32, length: f32) -> f32 {
        let (slope, colour_change) = self.variation(f, b);
        bend * slope * length + colour_change * tau.powi(3) / 3.0
    }

    /// The segment from front value `f` to back value `b` (value linear along it), `length` long.
    #[inline]
    pub fn segment(&self, f: &Lookup, b: &Lookup, length: f32) -> Rgba {
        self.segment_depth(f, b, length).0
    }

    /// [`SegmentTable::segment`] and the segment's optical depth.
    #[inline]
    pub fn segment_depth(&self, f: &Lookup, b: &Lookup, length: f32) -> (Rgba, f32) {
        if f.bin == b.bin {
            let bin = &self.bins[f.bin];
            let tau = bin.kappa as f32 * length;
            return (Segment { tau, mean: bin.mean, slope: [0.0; 3] }.rgba(), tau);
        }
        let length = length as f64;
        let (f, b) = (self.bins[f.bin].sums_at(f.value), self.bins[b.bin].sums_at(b.value));
        let dt = b.t - f.t;
        if dt == 0.0 {
            return (Rgba::default(), 0.0);
        }
        let tau = (length * dt / (b.x0 - f.x0)).max(0.0);
        let inv_dt = 1.0 / dt;
        let mut mean = [0.0; 3];
        let mut slope = [0.0; 3];
        for i in 0..3 {
            // The moment is a small difference of large sums: f64 up to here, f32 after.
            let dk = b.k[i] - f.k[i];
            let m = dk * inv_dt;
            let moment = (b.m[i] - f.m[i] - f.t * dk) * inv_dt * inv_dt;
            mean[i] = m as f32;
            slope[i] = (12.0 * (moment - 0.5 * m)) as f32;
        }
        let tau = tau as f32;
        (Segment { tau, mean, slope }.rgba(), tau)
    }
}

impl Bin {
    /// The running sums at `s` (in this bin, or beyond it as if the bin went on), as a bin that
    /// starts at `s`.
    #[inline]
    fn sums_at(&self, s: f64) -> Bin {
        let d = s - self.x0;
        let dt = self.kappa * d;
        let mut out = *self;
        out.x0 = s;
        out.t += dt;
        for i in 0..3 {
            out.k[i] += self.kc[i] * d;
            // ∫ c·κ·T over [x0, s], with T = t + κ·(x − x0).
            out.m[i] += self.kc[i] * (self.t * d + 0.5 * dt * d);
        }
        out
    }
}

/// The largest change of extinction or emission from bin `x` to bin `y`.
#[inline]
fn change(x: &Bin, y: &Bin) -> f64 {
    (0..3).fold((y.kappa - x.kappa).abs(), |m, i| m.max((y.kc[i] - x.kc[i]).abs()))
}

/// The largest change of a colour channel from bin `x` to bin `y`.
#[inline]
fn colour_change(x: &Bin, y: &Bin) -> f32 {
    (0..3).fold(0.0f32, |m, i| m.max((y.rgb[i] - x.rgb[i]).abs()))
}

/// Extinction and emission of segment `j` at `x`.
fn point(tf: &TransferFunction, j: usize, x: f64) -> (f64, [f64; 3]) {
    let c = tf.eval_segment(j, x as f32);
    let kappa = extinction(c[3]) as f64;
    (kappa, [0, 1, 2].map(|i| c[i] as f64 * kappa))
}

/// Average extinction and emission of segment `j` over `[x, x + h]` (composite Simpson, 8 steps: the
/// integrands are smooth inside a segment).
fn average(tf: &TransferFunction, j: usize, x: f64, h: f64) -> (f64, [f64; 3]) {
    const STEPS: usize = 8;
    let (mut kappa, mut kc) = (0.0, [0.0; 3]);
    for k in 0..=2 * STEPS {
        let w = if k == 0 || k == 2 * STEPS {
            1.0
        } else if k % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let (a, e) = point(tf, j, x + h * k as f64 / (2 * STEPS) as f64);
        kappa += w * a;
        for i in 0..3 {
            kc[i] += w * e[i];
        }
    }
    let norm = 1.0 / (6.0 * STEPS as f64);
    (kappa * norm, kc.map(|e| e * norm))
}

/// A segment of optical depth `tau` whose colour runs linearly in optical depth, with mean `mean` and
/// change `slope` from front to back.
struct Segment {
    tau: f32,
    mean: [f32; 3],
    slope: [f32; 3],
}

impl Segment {
    /// `∫₀^τ (mean + slope·(x/τ − ½))·e^{−x} dx` and `1 − e^{−τ}`.
    fn rgba(&self) -> Rgba {
        let tau = self.tau;
        // φ(τ) = (1 − e^{−τ}(1 + τ))/τ − (1 − e^{−τ})/2 = Σ_{m≥2} (−1)^{m+1}(m−1)τ^m / (2(m+1)!): by
        // that series (truncated below 2e−9) where the closed form cancels away f32's digits; α there
        // by its own (below 3e−10), which also spares the library call on the hot path.
        let (alpha, phi) = if tau < 1.0 / 16.0 {
            // The same series, shorter where τ is small (most segments): truncated below 2e−10.
            let t = tau;
            let alpha = t * (1.0 - t * (1.0 / 2.0 - t * (1.0 / 6.0 - t * (1.0 / 24.0 - t / 120.0))));
            let phi = t * t * (-1.0 / 12.0 + t * (1.0 / 24.0 + t * (-1.0 / 80.0 + t / 360.0)));
            (alpha, phi)
        } else if tau < 0.5 {
            let t = tau;
            let alpha = t
                * (1.0
                    - t * (1.0 / 2.0
                        - t * (1.0 / 6.0
                            - t * (1.0 / 24.0
                                - t * (1.0 / 120.0
                                    - t * (1.0 / 720.0 - t * (1.0 / 5040.0 - t * (1.0 / 40320.0 - t / 362880.0))))))));
            let phi = t
                * t
                * (-1.0 / 12.0
                    + t * (1.0 / 24.0
                        + t * (-1.0 / 80.0
                            + t * (1.0 / 360.0 + t * (-1.0 / 2016.0 + t * (1.0 / 13440.0 - t / 103680.0))))));
            (alpha, phi)
        } else {
            let alpha = super::segment_opacity(tau);
            (alpha, (1.0 - (1.0 - alpha) * (1.0 + tau)) / tau - 0.5 * alpha)
        };
        let mut rgb = [0.0f32; 3];
        for (i, c) in rgb.iter_mut().enumerate() {
            *c = (self.mean[i] * alpha + self.slope[i] * phi).clamp(0.0, alpha);
        }
        Rgba { rgb, alpha }
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Integrator, Optics, Patch};
    use super::*;
    use glam::Vec3;

    /// The neghip preset's transfer function: a faint haze, a 4-unit ramp to a dense shell.
    fn sharp() -> TransferFunction {
        TransferFunction::new(&[
            [0.0, 1.0, 1.0, 1.0, 0.0],
            [20.0, 1.0, 1.0, 1.0, 0.0],
            [24.0, 0.9, 0.9, 1.0, 0.03],
            [60.0, 0.5, 0.6, 1.0, 0.03],
            [64.0, 0.1, 0.25, 1.0, 0.5],
            [255.0, 0.05, 0.1, 1.0, 0.6],
        ])
        .unwrap()
    }

    fn pair(tf: TransferFunction) -> (Optics, Optics) {
        let mut exact = Optics::new(tf.clone(), Integrator::Accurate, None);
        exact.termination = 1.0;
        exact.tolerance = 1e-7;
        let mut fast = Optics::new(tf, Integrator::Fast, None);
        fast.termination = 1.0;
        (exact, fast)
    }

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    /// The colour's closed form in f32 against the same in f64, across the switch to the series.
    #[test]
    fn the_colour_closed_form_holds_in_f32() {
        for k in 0..400 {
            let tau = 1e-4 * 1.04f64.powi(k);
            let alpha = -(-tau).exp_m1();
            let phi = (1.0 - (1.0 - alpha) * (1.0 + tau)) / tau - 0.5 * alpha;
            let got = Segment { tau: tau as f32, mean: [0.0; 3], slope: [1.0, 0.0, 0.0] }.rgba();
            assert!((got.alpha as f64 - alpha).abs() < 1e-7 * alpha.max(0.1), "τ = {tau}: α {} vs {alpha}", got.alpha);
            // With mean 0 and slope 1 the red channel is φ, clamped to [0, α].
            let want = phi.clamp(0.0, alpha) as f32;
            assert!((got.rgb[0] - want).abs() < 2e-7, "τ = {tau}: {} vs {want}", got.rgb[0]);
            let s = Segment { tau: tau as f32, mean: [0.5; 3], slope: [0.3, -0.3, 0.0] }.rgba();
            let want = (0.5 * alpha - 0.3 * phi) as f32;
            assert!((s.rgb[1] - want).abs() < 2e-7 * want.max(1.0), "τ = {tau}: {} vs {want}", s.rgb[1]);
        }
    }

    /// Running sums of a constant transfer function are exact linear functions, and a segment of
    /// it is the closed-form slab at any length.
    #[test]
    fn constant_transfer_function_is_exact() {
        let tf = TransferFunction::new(&[[0.0, 0.2, 0.5, 0.9, 0.4], [1.0, 0.2, 0.5, 0.9, 0.4]]).unwrap();
        let t = SegmentTable::new(&tf);
        for (a, b, l) in [(0.1f32, 0.9f32, 3.0f32), (0.5, 0.5, 0.25), (-2.0, 5.0, 40.0)] {
            let r = t.segment(&t.lookup(a), &t.lookup(b), l);
            let alpha = 1.0 - 0.6f64.powf(l as f64);
            assert!((r.alpha as f64 - alpha).abs() < 1e-6, "{a} {b} {l}: {} vs {alpha}", r.alpha);
            for (c, want) in r.rgb.iter().zip([0.2, 0.5, 0.9]) {
                assert!((*c as f64 - want * alpha).abs() < 1e-6);
            }
        }
    }

    /// A linear ramp through a colour and opacity ramp, against the accurate integrator at 1e−7, at
    /// lengths from 1e−3 to 64 voxels: within 1e−3 (halving is accepted per unit length, so long
    /// segments keep the most).
    #[test]
    fn linear_segments_match_the_reference() {
        let (exact, fast) = pair(sharp());
        let mut rnd = Lcg(7);
        let mut worst = 0.0f32;
        for _ in 0..5000 {
            let (a, b) = (rnd.next() * 260.0 - 2.0, rnd.next() * 260.0 - 2.0);
            let l = 10f32.powf(rnd.next() * 4.8 - 3.0);
            let p = Patch::new([a, b, a, b, a, b, a, b], Vec3::new(0.0, 0.5, 0.5), Vec3::X, Vec3::ONE);
            worst = worst.max(exact.integrate(&p, l, Vec3::Z).max_diff(&fast.integrate(&p, l, Vec3::Z)));
        }
        assert!(worst < 1e-3, "worst {worst}");
    }

    /// The refinement gate's bound holds: on every piece of random cells, one lookup is off from
    /// the reference by no more than [`SegmentTable::lookup_error`], plus the binning's floor (a
    /// bin holds colour at its average: the 24–60 segment's 0.4 colour change over 512 bins).
    #[test]
    fn the_lookup_error_bound_holds() {
        let (exact, _) = pair(sharp());
        let table = SegmentTable::new(&sharp());
        let mut rnd = Lcg(3);
        let (mut pieces, mut worst) = (0, 0.0f32);
        for _ in 0..5000 {
            let c: [f32; 8] = std::array::from_fn(|_| rnd.next() * 120.0);
            let u0 = Vec3::new(rnd.next(), rnd.next(), 0.0);
            let p = Patch::new(c, u0, Vec3::new(rnd.next() - u0.x, rnd.next() - u0.y, 1.0), Vec3::ONE);
            let l = 10f32.powf(rnd.next() * 2.0 - 1.0);
            exact.for_each_piece(&p.cubic, |ta, tb| {
                let (f, b, h) = (table.lookup(p.value(ta)), table.lookup(p.value(tb)), tb - ta);
                let (one, tau) = table.segment_depth(&f, &b, h * l);
                let err = one.max_diff(&exact.piece(&p, ta, tb, l, Vec3::Z));
                let bound = table.lookup_error(&f, &b, tau, p.cubic.bend(ta, tb), h * l);
                worst = worst.max(err - bound);
                pieces += 1;
                true
            });
        }
        assert!(pieces > 10000 && worst < 1e-4, "{pieces} pieces, exceeded by {worst:.2e}");
    }

    /// The bound holds across breakpoints too: on every monotone piece of random cells (cut only
    /// where the field turns, as the fast integrator cuts), one lookup is off from the reference by
    /// no more than the bound plus the binning's floor — on the sharp ramp and on a step.
    #[test]
    fn the_lookup_error_bound_holds_across_breakpoints() {
        let stepped = TransferFunction::new(&[
            [0.0, 1.0, 1.0, 1.0, 0.0],
            [40.0, 1.0, 0.5, 0.2, 0.05],
            [40.0, 0.2, 0.5, 1.0, 0.4],
            [120.0, 0.1, 0.9, 0.3, 0.5],
        ])
        .unwrap();
        for tf in [sharp(), stepped] {
            let (exact, _) = pair(tf.clone());
            let table = SegmentTable::new(&tf);
            let mut rnd = Lcg(11);
            let (mut crossing, mut worst) = (0, 0.0f32);
            for _ in 0..5000 {
                let c: [f32; 8] = std::array::from_fn(|_| rnd.next() * 120.0);
                let u0 = Vec3::new(rnd.next(), rnd.next(), 0.0);
                let du = Vec3::new(rnd.next() - u0.x, rnd.next() - u0.y, 1.0);
                let p = Patch::new(c, u0, du, Vec3::ONE);
                let l = 10f32.powf(rnd.next() * 2.0 - 1.0);
                let (ext, n) = p.cubic.extrema();
                let mut ta = 0.0;
                for tb in ext[..n].iter().copied().chain([1.0]) {
                    let (f, b, h) = (table.lookup(p.value(ta)), table.lookup(p.value(tb)), tb - ta);
                    let (one, tau) = table.segment_depth(&f, &b, h * l);
                    let piece = Patch::new(c, u0 + du * ta, du * h, Vec3::ONE);
                    let err = one.max_diff(&exact.integrate(&piece, h * l, Vec3::Z));
                    let bound = table.lookup_error(&f, &b, tau, p.cubic.bend(ta, tb), h * l);
                    worst = worst.max(err - bound);
                    crossing += usize::from(f.piece != b.piece);
                    ta = tb;
                }
            }
            assert!(crossing > 1000 && worst < 1e-4, "{crossing} crossing pieces, exceeded by {worst:.2e}");
        }
    }

    /// Random cells (cubic fields, turning points, crossings of the ramp): within 1e−4 RMS and 2e−3
    /// worst of the reference per segment (the one-step-per-piece rule `fast` was before: 1.6e−4).
    #[test]
    fn cubic_segments_match_the_reference() {
        let (exact, fast) = pair(sharp());
        let mut rnd = Lcg(1);
        let (mut sum, mut worst) = (0.0f64, 0.0f32);
        let n = 20000;
        for _ in 0..n {
            let c: [f32; 8] = std::array::from_fn(|_| rnd.next() * 120.0);
            let u0 = Vec3::new(rnd.next(), rnd.next(), 0.0);
            let du = Vec3::new(rnd.next() - u0.x, rnd.next() - u0.y, 1.0);
            let p = Patch::new(c, u0, du, Vec3::ONE);
            let l = 0.01 + rnd.next() * 1.7;
            let x = exact.integrate(&p, l, Vec3::Z);
            let d = x.max_diff(&fast.integrate(&p, l, Vec3::Z));
            sum += (d as f64).powi(2);
            worst = worst.max(d);
        }
        let rms = (sum / n as f64).sqrt();
        assert!(rms < 1e-4 && worst < 2e-3, "rms {rms:.2e} worst {worst:.2e}");
    }

    /// Behind part-opaque material the fast integrator refines less, and what reaches the pixel (the
    /// segment times the transmittance in front of it) stays within the bounds it meets in front:
    /// thick cells of the sharp transfer function, seen through 1, 0.3, 0.03 and 0.003.
    #[test]
    fn segments_behind_are_judged_as_they_show() {
        let (exact, fast) = pair(sharp());
        let mut rnd = Lcg(5);
        let cells: Vec<(Patch, f32)> = (0..5000)
            .map(|_| {
                let c: [f32; 8] = std::array::from_fn(|_| 40.0 + rnd.next() * 200.0);
                let u0 = Vec3::new(rnd.next(), rnd.next(), 0.0);
                let p = Patch::new(c, u0, Vec3::new(rnd.next() - u0.x, rnd.next() - u0.y, 1.0), Vec3::ONE);
                (p, 0.5 + rnd.next() * 1.2)
            })
            .collect();
        let mut changed = 0;
        for visible in [1.0f32, 0.3, 0.03, 0.003] {
            let (mut sum, mut worst) = (0.0f64, 0.0f32);
            for (p, l) in &cells {
                let x = exact.integrate(p, *l, Vec3::Z);
                let (seen, _) = fast.integrate_tabulated(&p.cubic, *l, None, visible);
                let d = visible * x.max_diff(&seen);
                sum += (d as f64).powi(2);
                worst = worst.max(d);
                changed += usize::from(seen.max_diff(&fast.integrate_tabulated(&p.cubic, *l, None, 1.0).0) > 0.0);
            }
            let rms = (sum / cells.len() as f64).sqrt();
            eprintln!("visible {visible}: seen error rms {rms:.2e} worst {worst:.2e}");
            assert!(rms < 1e-4 && worst < 2e-3, "visible {visible}: rms {rms:.2e} worst {worst:.2e}");
        }
        eprintln!("{changed} of {} results differ from those at full view", 3 * cells.len());
        assert!(changed > 1000, "the transmittance changed only {changed} results");
    }
}
