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
//! `BINS` uniform bins, and in each bin extinction and emission run linearly between the segment's
//! values at the bin's edges; flat and transparent segments are one bin. The sums are exact
//! integrals of that binned transfer function (polynomials in the value within a bin), so a lookup
//! is one bin's closed form and both ends of a segment see one consistent function — which is what
//! keeps the first moment, a small difference of large sums, meaningful for short segments. Sums
//! are global and f64: nearby ends cancel digits, which f64 has to spare; a segment inside one bin
//! is computed from the bin's own coefficients instead, so it cancels nothing.

use super::bin_grid::BinGrid;
use super::segment_colour::Segment;
use super::{Breakpoints, Rgba};
use crate::transfer::{extinction, TransferFunction};

/// Bins per non-flat transfer-function segment. The table integrates the binned transfer function
/// exactly, so binning is its error floor where a ray sees little of a value range (the front of an
/// opaque region); with extinction and emission linear in each bin that floor falls with the
/// square of the bin's width. By how much the lookup's error bound is exceeded on random cells (the
/// two bound tests below, worst of three transfer functions): 2048 constant bins (the table before,
/// 1.5 MB for the CT head's transfer function) 1.4e−5; linear bins, 32: 2.4e−6, 64: 3.5e−7, 128:
/// 4.4e−8 (64: 2.2e−7 once the colour change between two values in one bin was counted, which the
/// tests hold under 1e−6) — and the segments' own error against `accurate` is then the
/// integrator's, not the table's (random cubic cells 7.1e−5 RMS at every count, 7.3e−5 before).
/// 64 bins keep a transfer function's table within a core's second-level cache and the few bins a
/// ray is using in its first (260 bins for the CT head's, 280 bytes each with their [`Poly`] laid
/// out for vector registers: 73 KB, where it was 28 KB without polynomials and 62 KB with them a
/// channel at a time; each step took instructions off the frame all the same).
const BINS: usize = 64;

/// One bin of the binned transfer function: from `x0`, extinction `κ = κ₀ + κ₁·(s − x0)` and
/// emission `c·κ = e₀ + e₁·(s − x0)` (the segment's own values at the bin's edges, joined linearly,
/// rounded to f32); the running sums at `x0` and their polynomials in `s − x0`. The sums are built
/// from the f32 coefficients, so they integrate exactly what a lookup evaluates.
#[derive(Debug, Clone, Copy, Default)]
struct Bin {
    x0: f64,
    sums: Sums,
    poly: Poly,
    /// The largest change of extinction or emission per unit value in the bin (`|κ₁|`, `|e₁|`).
    slope: f32,
    /// The largest change of a colour channel per unit value on the bin's transfer-function
    /// segment, where colour is linear (defined where `κ` is 0 too): between two values of one
    /// segment, colour changes by this times their distance, exactly.
    colour_rate: f32,
    /// The bin's transfer-function segment (its index among the pieces).
    piece: u32,
}

/// The running sums' growth over a bin as polynomials in `d = s − x0`, each coefficient worked out
/// once from the bin's f32 `κ₀, κ₁, e₀, e₁` (exact in f64) in the order a lookup would multiply
/// them, so a lookup is a few Horner steps and gives bit for bit what evaluating the integrals
/// from the coefficients gives (half the segment formula's arithmetic, which was a fifth of a frame):
/// `T = t + d·(κ₀ + d·κ₁/2)`, `K = k + d·(e₀ + d·e₁/2)`, and, with `T` inside,
/// `M = m + d·(e₀t + d·((e₀κ₀ + e₁t)/2 + d·((e₀κ₁/2 + e₁κ₀)/3 + d·e₁κ₁/8)))`.
/// Stored a power at a time across the sums (`K`'s channels with `T`, `M`'s channels with a zero),
/// so that a lookup evaluates them side by side in vector registers.
#[derive(Debug, Clone, Copy, Default)]
struct Poly {
    /// Per channel `e₀` and `κ₀`, then per channel `e₁/2` and `κ₁/2`.
    tk: [[f64; 4]; 2],
    /// The four coefficients of `M`'s growth, lowest first, per channel.
    m: [[f64; 4]; 4],
}

impl Poly {
    fn new(kappa: f32, kappa_slope: f32, kc: [f32; 3], kc_slope: [f32; 3], t: f64) -> Poly {
        let (k0, k1) = (kappa as f64, kappa_slope as f64);
        let mut p = Poly::default();
        (p.tk[0][3], p.tk[1][3]) = (k0, 0.5 * k1);
        for i in 0..3 {
            let (e0, e1) = (kc[i] as f64, kc_slope[i] as f64);
            (p.tk[0][i], p.tk[1][i]) = (e0, 0.5 * e1);
            let m = [e0 * t, 0.5 * (e0 * k0 + e1 * t), (0.5 * e0 * k1 + e1 * k0) * (1.0 / 3.0), 0.125 * e1 * k1];
            for (j, c) in m.into_iter().enumerate() {
                p.m[j][i] = c;
            }
        }
        p
    }

    /// Extinction at `d`, and its slope.
    #[inline]
    fn kappa(&self, d: f64) -> (f64, f64) {
        let k1 = 2.0 * self.tk[1][3];
        (self.tk[0][3] + k1 * d, k1)
    }

    /// Emission of channel `i` at `d`, and its slope.
    #[inline]
    fn emission(&self, i: usize, d: f64) -> (f64, f64) {
        let e1 = 2.0 * self.tk[1][i];
        (self.tk[0][i] + e1 * d, e1)
    }
}

/// The running sums at one value: `T`, `K` and `M`.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    /// `K` per channel, then `T`.
    tk: [f64; 4],
    /// `M` per channel, and a zero.
    m: [f64; 4],
}

/// One transfer-function segment: `bins` bins from `first`, `1 / width` of a bin (0 when one bin);
/// what a piece of ray that crosses it may miss: the largest change of extinction or emission per
/// unit value, and of a colour channel across it; and how far each steps at its lower breakpoint.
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
    /// The bin of a value in one load ([`SegmentTable::bin_of`] where it cannot say).
    grid: BinGrid,
}

/// A value looked up: the value and the bin it fell in (the running sums there follow from the
/// bin); two fields so that it is returned in registers — a larger one went back through memory,
/// its fields stored one by one and loaded together, a load stalled behind the stores (a quarter of
/// the integrator's own time).
#[derive(Debug, Clone, Copy, Default)]
pub struct Lookup {
    value: f64,
    bin: u32,
}

impl Lookup {
    /// The value looked up.
    #[inline]
    pub fn value(&self) -> f32 {
        self.value as f32
    }
}

/// A lookup with the running sums at its value: how a cell's back is handed to the cell after it,
/// whose front it is, so that the sums there are evaluated once for both. Evaluated at each end of
/// every segment they were a seventh of the integrator's instructions; handed on, the VTK views'
/// frames take 0.89–0.95× the instructions, their time within this machine's noise (README).
#[derive(Debug, Clone, Copy, Default)]
pub struct Carried {
    pub lookup: Lookup,
    sums: Sums,
}

impl SegmentTable {
    pub fn new(tf: &TransferFunction) -> SegmentTable {
        let xs = tf.breakpoints().to_vec();
        let n = xs.len();
        let mut pieces = Vec::with_capacity(n + 1);
        let mut bins: Vec<Bin> = Vec::new();
        // Sums are zero at the first breakpoint; piece 0 extends below it, piece n above the last.
        let mut sums = Sums::default();
        for j in 0..=n {
            let x0 = if j == 0 { xs[0] as f64 } else { xs[j - 1] as f64 };
            let x1 = if j == n { x0 } else { xs[j] as f64 };
            // A segment transparent at both ends is transparent throughout (opacity is linear on
            // it): its sums are constant, so one bin holds it exactly.
            let transparent = tf.eval_segment(j, x0 as f32)[3] == 0.0 && tf.eval_segment(j, x1 as f32)[3] == 0.0;
            let count = if tf.segment_is_flat(j) || transparent || x1 <= x0 { 1 } else { BINS };
            let h = (x1 - x0) / count as f64;
            let (c0, c1) = (tf.eval_segment(j, x0 as f32), tf.eval_segment(j, x1 as f32));
            let colour_range = (0..3).fold(0.0f32, |m, i| m.max((c1[i] - c0[i]).abs()));
            let colour_rate = if x1 > x0 { (colour_range as f64 / (x1 - x0)) as f32 } else { 0.0 };
            let first = bins.len();
            for b in 0..count {
                let xa = x0 + h * b as f64;
                let (ka, ea) = point(tf, j, xa);
                // One bin is constant: flat, transparent, or the open ends below and above.
                let (kb, eb) =
                    if count == 1 { (ka, ea) } else { point(tf, j, if b + 1 == count { x1 } else { xa + h }) };
                let kappa_slope = if count == 1 { 0.0 } else { ((kb - ka) / h) as f32 };
                let kc_slope = [0, 1, 2].map(|i| if count == 1 { 0.0 } else { ((eb[i] - ea[i]) / h) as f32 });
                let poly = Poly::new(ka as f32, kappa_slope, ea.map(|e| e as f32), kc_slope, sums.tk[3]);
                let slope = kc_slope.iter().fold(kappa_slope.abs(), |m, e| m.max(e.abs()));
                let bin = Bin { x0: xa, sums, poly, slope, colour_rate, piece: j as u32 };
                sums = bin.sums_at(xa + h);
                bins.push(bin);
            }
            let own = &bins[first..];
            let slope = own.iter().fold(0.0f64, |m, b| m.max(b.slope as f64));
            // The step at the lower breakpoint: the segment below's value there against this one's.
            let (step, colour_step) = if j == 0 {
                (0.0, 0.0)
            } else {
                let (below, here) = (point(tf, j - 1, x0), point(tf, j, x0));
                let step = (0..3).fold((here.0 - below.0).abs(), |m, i| m.max((here.1[i] - below.1[i]).abs()));
                let (cb, ch) = (tf.eval_segment(j - 1, x0 as f32), tf.eval_segment(j, x0 as f32));
                (step, (0..3).fold(0.0f32, |m, i| m.max((ch[i] - cb[i]).abs())))
            };
            let inv_h = if count > 1 { 1.0 / h } else { 0.0 };
            pieces.push(Piece { x0, inv_h, bins: count, first, slope, colour_change: colour_range, step, colour_step });
        }
        let narrowest = pieces.iter().filter(|p| p.inv_h > 0.0).map(|p| 1.0 / p.inv_h).fold(f64::INFINITY, f64::min);
        let mut finite = xs.iter().copied().filter(|x| x.is_finite());
        let lo = finite.next().unwrap_or(0.0);
        let hi = finite.next_back().unwrap_or(lo);
        let xs = Breakpoints::new(xs);
        let grid = BinGrid::new(lo, hi, narrowest, |s| bin_of(&xs, &pieces, s));
        SegmentTable { xs, pieces, bins, grid }
    }

    /// The running sums at `s`.
    #[inline]
    pub fn lookup(&self, s: f32) -> Lookup {
        let bin = self.grid.bin(s).unwrap_or_else(|| self.bin_of(s));
        Lookup { value: s as f64, bin }
    }

    /// The bin of `s` by the exact rule ([`bin_of`]).
    fn bin_of(&self, s: f32) -> u32 {
        bin_of(&self.xs, &self.pieces, s)
    }

    /// True when a transfer-function breakpoint lies between two lookups' values.
    #[inline]
    pub fn crosses_breakpoints(&self, f: &Lookup, b: &Lookup) -> bool {
        self.bins[f.bin as usize].piece != self.bins[b.bin as usize].piece
    }

    /// How fast extinction or emission changes with value between two lookups, and how much colour
    /// changes between them. In one transfer-function segment: the larger slope of their two bins
    /// (extinction is convex in value on a segment, so its slope is largest at an end) and the
    /// change between the colours at their values (the segment's colour rate times their distance,
    /// so that two values in one bin count their change too). Across segments, where the transfer
    /// function has kinks or steps between the ends: the largest slope of each segment crossed, a
    /// step taken as a slope over the lookups' value change (the field's bend moves where it is
    /// crossed by up to the bend over that slope), and the sum of the colour changes.
    #[inline]
    fn variation(&self, f: &Lookup, b: &Lookup) -> (f32, f32) {
        let (x, y) = (&self.bins[f.bin as usize], &self.bins[b.bin as usize]);
        if x.piece == y.piece {
            return (x.slope.max(y.slope), x.colour_rate * (b.value - f.value).abs() as f32);
        }
        self.variation_across(x, y, (b.value - f.value).abs())
    }

    /// [`variation`](Self::variation) between bins `x` and `y` of different transfer-function
    /// segments, whose values are `dv` apart: out of line, so that the test most pieces stop at is
    /// made where it is asked.
    #[inline(never)]
    fn variation_across(&self, x: &Bin, y: &Bin, dv: f64) -> (f32, f32) {
        let (lo, hi) = (x.piece.min(y.piece) as usize, x.piece.max(y.piece) as usize);
        let mut slope = (x.slope.max(y.slope) as f64).max(self.pieces[lo].slope);
        let mut colour = self.pieces[lo].colour_change;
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
        bend * slope * length + colour_change * tau.powi(3) * (1.0 / 3.0)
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
            return self.bins[f.bin as usize].segment_within(f.value, b.value, length);
        }
        let (sf, sb) = (self.bins[f.bin as usize].sums_at(f.value), self.bins[b.bin as usize].sums_at(b.value));
        self.depth_from_sums(f, b, (&sf, &sb), length)
    }

    /// A lookup and the running sums at its value.
    #[inline]
    pub fn carried(&self, l: Lookup) -> Carried {
        Carried { lookup: l, sums: self.bins[l.bin as usize].sums_at(l.value) }
    }

    /// [`SegmentTable::segment_depth`] between two lookups that carry their sums: the same
    /// arithmetic, bit for bit, without evaluating the sums again.
    #[inline]
    pub fn segment_depth_carried(&self, f: &Carried, b: &Carried, length: f32) -> (Rgba, f32) {
        let (fl, bl) = (&f.lookup, &b.lookup);
        if fl.bin == bl.bin {
            return self.bins[fl.bin as usize].segment_within(fl.value, bl.value, length);
        }
        self.depth_from_sums(fl, bl, (&f.sums, &b.sums), length)
    }

    /// The segment between lookups in different bins from the running sums at both.
    #[inline]
    fn depth_from_sums(&self, f: &Lookup, b: &Lookup, (sf, sb): (&Sums, &Sums), length: f32) -> (Rgba, f32) {
        let length = length as f64;
        let dt = sb.tk[3] - sf.tk[3];
        if dt == 0.0 {
            return (Rgba::default(), 0.0);
        }
        // One division for both 1/ΔT and ΔT/Δs.
        let inv = 1.0 / (dt * (b.value - f.value));
        let inv_dt = inv * (b.value - f.value);
        let tau = (length * dt * dt * inv).max(0.0);
        let mut mean = [0.0; 3];
        let mut slope = [0.0; 3];
        for i in 0..3 {
            // The moment is a small difference of large sums: f64 up to here, f32 after.
            let dk = sb.tk[i] - sf.tk[i];
            let m = dk * inv_dt;
            let moment = (sb.m[i] - sf.m[i] - sf.tk[3] * dk) * inv_dt * inv_dt;
            mean[i] = m as f32;
            slope[i] = (12.0 * (moment - 0.5 * m)) as f32;
        }
        let tau = tau as f32;
        (Segment { tau, mean, slope }.rgba(), tau)
    }
}

impl Bin {
    /// The running sums at `s` (in this bin, or beyond it as if the bin went on).
    #[inline]
    fn sums_at(&self, s: f64) -> Sums {
        let (d, p, at) = (s - self.x0, &self.poly, &self.sums);
        let mut out = Sums::default();
        for l in 0..4 {
            out.tk[l] = at.tk[l] + d * (p.tk[0][l] + p.tk[1][l] * d);
            out.m[l] = at.m[l] + d * (p.m[0][l] + d * (p.m[1][l] + d * (p.m[2][l] + p.m[3][l] * d)));
        }
        out
    }

    /// A segment from value `f` to value `b`, both in this bin, `length` long: from the bin's own
    /// linear extinction and emission, relative to `f` (no running sums, so nothing cancels
    /// however short it is). With `Δ = b − f` and the values at `f`, `κ_f` and `e_f`: `ΔT/Δ` is the
    /// mean extinction `κ_f + κ'Δ/2`, and the moment `∫e·(T − T_f)/ΔT²` is a polynomial in `Δ`
    /// over its square.
    #[inline]
    fn segment_within(&self, f: f64, b: f64, length: f32) -> (Rgba, f32) {
        let (df, delta) = (f - self.x0, b - f);
        let (kf, k1) = self.poly.kappa(df);
        let kbar = kf + 0.5 * k1 * delta;
        if kbar <= 0.0 {
            return (Rgba::default(), 0.0);
        }
        let tau = (length as f64 * kbar) as f32;
        let inv = 1.0 / kbar;
        let mut mean = [0.0; 3];
        let mut slope = [0.0; 3];
        for i in 0..3 {
            let (ef, e1) = self.poly.emission(i, df);
            let m = (ef + 0.5 * e1 * delta) * inv;
            let moment = (0.5 * ef * kf + delta * ((0.5 * ef * k1 + e1 * kf) * (1.0 / 3.0) + 0.125 * e1 * k1 * delta))
                * inv
                * inv;
            mean[i] = m as f32;
            slope[i] = (12.0 * (moment - 0.5 * m)) as f32;
        }
        (Segment { tau, mean, slope }.rgba(), tau)
    }
}

/// The bin of `s`: of its transfer-function segment, the one whose span holds it (the first for
/// values below the segment's bins and for NaN, the last for those above).
fn bin_of(xs: &Breakpoints, pieces: &[Piece], s: f32) -> u32 {
    let p = &pieces[xs.count_at_or_below(s)];
    // Capped as a float (the same bin), converted to i32 (one instruction, unlike usize).
    let b = ((s as f64 - p.x0) * p.inv_h).max(0.0).min((p.bins - 1) as f64) as i32 as usize;
    (p.first + b) as u32
}

/// Extinction and emission of segment `j` at `x`.
fn point(tf: &TransferFunction, j: usize, x: f64) -> (f64, [f64; 3]) {
    let c = tf.eval_segment(j, x as f32);
    let kappa = extinction(c[3]) as f64;
    (kappa, [0, 1, 2].map(|i| c[i] as f64 * kappa))
}

#[cfg(test)]
mod tests {
    use super::super::{Eye, Integrator, Optics, Patch};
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

    /// A lookup's bin is one of its value's transfer-function segment, and the one that holds the
    /// value (to the rounding of its edges): the first or the last where the value lies below or
    /// above the segment's bins, and the first for NaN — at and one ulp beside every breakpoint,
    /// at random values over and beyond the range, and at the infinities and the largest floats.
    #[test]
    fn a_lookup_falls_in_the_bin_that_holds_its_value() {
        let tf = sharp();
        let t = SegmentTable::new(&tf);
        let mut rnd = Lcg(11);
        let mut values = vec![f32::NEG_INFINITY, f32::INFINITY, f32::NAN, f32::MAX, -f32::MAX, -1e-30];
        for &x in tf.breakpoints() {
            values.extend([x, x.next_down(), x.next_up()]);
        }
        values.extend((0..20_000).map(|_| rnd.next() * 400.0 - 60.0));
        for s in values {
            let l = t.lookup(s);
            let bin = &t.bins[l.bin as usize];
            let piece = &t.pieces[bin.piece as usize];
            assert_eq!(l.bin, t.bin_of(s), "{s}: the grid's bin against the rule's");
            assert_eq!(bin.piece as usize, t.xs.count_at_or_below(s), "{s}: the segment");
            let k = l.bin as usize - piece.first;
            assert!(k < piece.bins, "{s}: bin {k} of {}", piece.bins);
            if s.is_nan() {
                assert_eq!(k, 0, "NaN");
                continue;
            }
            let v = s as f64;
            let slack = 1e-9 * v.abs().max(1.0);
            if k > 0 {
                assert!(v >= bin.x0 - slack, "{s}: below bin {k}, which starts at {}", bin.x0);
            }
            if k + 1 < piece.bins {
                let next = t.bins[l.bin as usize + 1].x0;
                assert!(v <= next + slack, "{s}: above bin {k}, whose next starts at {next}");
            }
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
    /// the reference by no more than [`SegmentTable::lookup_error`], plus the binning's floor (see
    /// [`BINS`]).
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
                let err = one.max_diff(&exact.piece(&p, ta, tb, l, &Eye::unlit(Vec3::Z)));
                let bound = table.lookup_error(&f, &b, tau, p.cubic.bend(ta, tb), h * l);
                worst = worst.max(err - bound);
                pieces += 1;
                true
            });
        }
        assert!(pieces > 10000 && worst < 1e-6, "{pieces} pieces, exceeded by {worst:.2e}");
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
                    crossing += usize::from(table.crosses_breakpoints(&f, &b));
                    ta = tb;
                }
            }
            assert!(crossing > 1000 && worst < 1e-6, "{crossing} crossing pieces, exceeded by {worst:.2e}");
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

    /// A cell walk's carried lookups give what the general entry gives, bit for bit: chains of
    /// random cells, each continuing the one before (its field starts where the last one's ends),
    /// some starting afresh and some turning, integrated through [`Optics::integrate_carried`] with
    /// the sums handed on, and through [`Optics::integrate_tabulated`] with the lookup handed on —
    /// seen through every transmittance, refined or not.
    #[test]
    fn carried_cells_integrate_as_the_general_entry() {
        let (_, fast) = pair(sharp());
        let table = fast.segment_table();
        let mut rnd = Lcg(17);
        let (mut turning, mut fresh, mut refined) = (0, 0, 0);
        for _ in 0..400 {
            let mut carried = None;
            let mut front = None;
            let mut start = rnd.next() * 120.0;
            for _ in 0..20 {
                let mut c: [f32; 8] = std::array::from_fn(|_| rnd.next() * 120.0);
                let u0 = Vec3::new(rnd.next(), rnd.next(), 0.0);
                let du = Vec3::new(rnd.next() - u0.x, rnd.next() - u0.y, 1.0);
                // Corner 0 moved so the field at τ = 0 is where the chain left off (when it goes on).
                let at0 = Patch::new(c, u0, du, Vec3::ONE).cubic.eval(0.0);
                let w0 = (1.0 - u0.x) * (1.0 - u0.y);
                if w0 > 0.1 {
                    c[0] += (start - at0) / w0;
                }
                let cubic = Patch::new(c, u0, du, Vec3::ONE).cubic;
                if rnd.next() < 0.2 {
                    (carried, front) = (None, None);
                    fresh += 1;
                }
                let (l, visible) = (0.01 + rnd.next() * 1.7, rnd.next());
                let mut back = Carried::default();
                let got = fast.integrate_carried(&cubic, l, carried.as_ref(), &mut back, visible);
                let (want, b) = fast.integrate_tabulated(&cubic, l, front, visible);
                assert_eq!((got.rgb, got.alpha), (want.rgb, want.alpha), "a carried cell's colour");
                assert_eq!((back.lookup.value, back.lookup.bin), (b.value, b.bin), "the lookup handed on");
                let again = table.carried(b);
                assert_eq!((back.sums.tk, back.sums.m), (again.sums.tk, again.sums.m), "the sums handed on");
                turning += usize::from(cubic.extrema().1 > 0);
                refined += usize::from(got != fast.integrate_tabulated(&cubic, l, front, 0.0).0);
                (carried, front) = (Some(back), Some(b));
                start = b.value();
            }
        }
        assert!(turning > 100 && fresh > 1000 && refined > 100, "{turning} turning, {fresh} fresh, {refined} refined");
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
