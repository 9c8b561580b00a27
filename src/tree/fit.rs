//! Least-squares models of the samples a node covers, and their errors.
//!
//! A node over cells `[lo, hi)` covers the samples `lo..=hi` on each axis. The trilinear basis
//! `{1, u}⊗{1, v}⊗{1, w}` is a tensor product and so is the sample grid, so the least-squares fit is
//! separable: with centred coordinates (`u = i − (n−1)/2`) the 1-D basis `{1, u}` is orthogonal and each
//! of the 8 coefficients is one moment `Σ f·u^a·v^b·w^c` divided by the matching product of
//! `Σ 1 = n` and `Σ u² = n(n²−1)/12`. The fit is stored as its values at the box's 8 corners, the form
//! a cell's model already has, so every renderer evaluates nodes and cells the same way.
//!
//! Errors are RMS residuals over the node's samples, for the trilinear fit and for the constant
//! (mean) fit. Without importance they come from the same single pass as the moments, through the
//! basis's orthogonality, on samples shifted by the box's first one so nothing cancels but the box's
//! own variation ([`fit_unweighted`]); with importance each squared residual is weighted by the
//! importance of its sample's value, in a second pass ([`fit_weighted`]).

use super::NodeFit;
use crate::piecewise::PiecewiseLinear;
use crate::volume::{Sample, SampleSlice};
use crate::with_samples;

/// A read-only view of one time step's samples.
#[derive(Clone, Copy)]
pub(crate) struct Grid<'a> {
    pub samples: SampleSlice<'a>,
    /// Per-sample importance weights (`importance(value)`), when an importance function is in use.
    pub weights: Option<&'a [f32]>,
    pub dims: [usize; 3],
}

impl Grid<'_> {
    #[inline]
    pub(super) fn row_start(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// The sample at linear index `i`.
    #[inline]
    pub(super) fn at(&self, i: usize) -> f32 {
        self.samples.get(i)
    }

    /// [`RowSums`] of the `n` samples from index `start`.
    #[inline]
    pub(super) fn row_sums(&self, start: usize, n: usize, f0: f32, u0: f64) -> RowSums {
        with_samples!(self.samples, s => RowSums::of(&s[start..start + n], f0, u0))
    }
}

/// The 3×3×3 box of a level-1 node (most of the tree's nodes, refitted whenever asked): its
/// constants without the divisions (`1/3` rounds as `1.0 / 3` does; `Σu² = 2`).
const CUBE3: BoxGrid = BoxGrid { lo: [0; 3], n: [3; 3], m: [1.0; 3], inv: [[1.0 / 3.0, 0.5]; 3] };

/// Σu² over `n` centred sample positions.
fn sum_sq(n: usize) -> f64 {
    let n = n as f64;
    n * (n * n - 1.0) / 12.0
}

/// The least and the greatest sample of the box of cells `[lo, hi)` (its samples `lo..=hi`, as a
/// fit's `min` and `max` are taken).
pub(crate) fn range_of(g: &Grid, lo: [u32; 3], hi: [u32; 3]) -> (f32, f32) {
    let (sy, sz) = (g.dims[0], g.dims[0] * g.dims[1]);
    let (x0, x1) = (lo[0] as usize, hi[0] as usize);
    with_samples!(g.samples, s => {
        let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
        for z in lo[2] as usize..=hi[2] as usize {
            for y in lo[1] as usize..=hi[1] as usize {
                let start = sy * y + sz * z;
                for v in &s[start + x0..=start + x1] {
                    let f = v.value();
                    min = if f < min { f } else { min };
                    max = if f > max { f } else { max };
                }
            }
        }
        (min, max)
    })
}

/// Fits the samples of the box of cells `[lo, hi)`.
pub(crate) fn fit_box(g: &Grid, lo: [u32; 3], hi: [u32; 3]) -> NodeFit {
    match g.weights {
        None => fit_unweighted(g, lo, hi),
        Some(w) => fit_weighted(g, w, lo, hi),
    }
}

/// A box's sample grid: samples per axis, the centre offsets `(n−1)/2`, and per axis the inverses
/// of `Σ1 = n` and `Σu² = n(n²−1)/12` the fit divides its moments by.
struct BoxGrid {
    lo: [usize; 3],
    n: [usize; 3],
    m: [f64; 3],
    inv: [[f64; 2]; 3],
}

impl BoxGrid {
    fn new(lo: [u32; 3], hi: [u32; 3]) -> BoxGrid {
        let n = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1);
        if n == [3; 3] {
            return BoxGrid { lo: lo.map(|v| v as usize), ..CUBE3 };
        }
        let inv = n.map(|n| [1.0 / n as f64, 1.0 / sum_sq(n)]);
        BoxGrid { lo: lo.map(|v| v as usize), n, m: n.map(|n| (n as f64 - 1.0) / 2.0), inv }
    }

    fn count(&self) -> f64 {
        (self.n[0] * self.n[1] * self.n[2]) as f64
    }

    /// Calls `row(v, w, samples)` for each x-row of the box.
    #[inline]
    fn rows<'a>(&self, g: &Grid<'a>, mut row: impl FnMut(f64, f64, usize)) {
        for k in 0..self.n[2] {
            let w = k as f64 - self.m[2];
            for j in 0..self.n[1] {
                let v = j as f64 - self.m[1];
                row(v, w, g.row_start(self.lo[0], self.lo[1] + j, self.lo[2] + k));
            }
        }
    }

    /// The fit's coefficients from the 8 moments (bit 0 = u, bit 1 = v, bit 2 = w): each moment over
    /// the product of its axes' `Σ1 = n` or `Σu² = n(n²−1)/12`.
    fn coefficients(&self, mom: &[f64; 8]) -> [f64; 8] {
        let inv = &self.inv;
        std::array::from_fn(|b| mom[b] * inv[0][b & 1] * inv[1][(b >> 1) & 1] * inv[2][(b >> 2) & 1])
    }

    /// The fit's values at the box's 8 corners, plus `offset`: at `u = ±m` each term is its
    /// coefficient times `Π m` with the corner's signs, so the corners are the Walsh–Hadamard
    /// transform of the scaled coefficients.
    fn corners(&self, c: &[f64; 8], offset: f64) -> [f32; 8] {
        let mut t: [f64; 8] =
            std::array::from_fn(|b| c[b] * (0..3).filter(|a| b & (1 << a) != 0).map(|a| self.m[a]).product::<f64>());
        // Butterflies on each bit: a corner on the high side of an axis adds a term with that bit,
        // the low side subtracts it.
        for bit in [1, 2, 4] {
            for i in 0..8 {
                if i & bit == 0 {
                    let (lo, hi) = (t[i] - t[i | bit], t[i] + t[i | bit]);
                    (t[i], t[i | bit]) = (lo, hi);
                }
            }
        }
        t.map(|v| (offset + v) as f32)
    }
}

/// Adds one row's sums `Σf` and `Σf·u` to the 8 moments at `(v, w)`.
#[inline]
pub(super) fn add_row(mom: &mut [f64; 8], s0: f64, s1: f64, v: f64, w: f64) {
    for (b, (r, fac)) in
        [(s0, 1.0), (s1, 1.0), (s0, v), (s1, v), (s0, w), (s1, w), (s0, v * w), (s1, v * w)].iter().enumerate()
    {
        mom[b] += r * fac;
    }
}

/// One row's `Σg`, `Σg·u`, `Σg²` (`g = f − f₀`, `u` from `u0` in steps of 1), min and max.
pub(super) struct RowSums {
    pub s0: f64,
    pub s1: f64,
    pub s2: f64,
    pub min: f32,
    pub max: f32,
}

impl RowSums {
    /// In four lanes, so no sum or extreme waits on the one before it (samples are finite: plain
    /// comparisons, not NaN-aware `min`, which is a longer chain).
    #[inline]
    pub(super) fn of<S: Sample>(row: &[S], f0: f32, u0: f64) -> RowSums {
        const LANES: usize = 4;
        // In f64: the difference of two f32 samples is exact there, not always in f32.
        let f0 = f0 as f64;
        let (mut s0, mut s1, mut s2) = ([0.0f64; LANES], [0.0f64; LANES], [0.0f64; LANES]);
        let (mut lo, mut hi) = ([f32::INFINITY; LANES], [f32::NEG_INFINITY; LANES]);
        let mut u: [f64; LANES] = std::array::from_fn(|l| u0 + l as f64);
        let chunks = row.chunks_exact(LANES);
        let tail = chunks.remainder();
        for c in chunks {
            let c: [f32; LANES] = std::array::from_fn(|l| c[l].value());
            for l in 0..LANES {
                let d = c[l] as f64 - f0;
                s0[l] += d;
                s1[l] += d * u[l];
                s2[l] += d * d;
                u[l] += LANES as f64;
                lo[l] = if c[l] < lo[l] { c[l] } else { lo[l] };
                hi[l] = if c[l] > hi[l] { c[l] } else { hi[l] };
            }
        }
        for (l, &f) in tail.iter().enumerate() {
            let f = f.value();
            let d = f as f64 - f0;
            s0[l] += d;
            s1[l] += d * u[l];
            s2[l] += d * d;
            lo[l] = if f < lo[l] { f } else { lo[l] };
            hi[l] = if f > hi[l] { f } else { hi[l] };
        }
        let sum = |a: [f64; LANES]| (a[0] + a[1]) + (a[2] + a[3]);
        let min = lo.iter().fold(f32::INFINITY, |m, &v| if v < m { v } else { m });
        let max = hi.iter().fold(f32::NEG_INFINITY, |m, &v| if v > m { v } else { m });
        RowSums { s0: sum(s0), s1: sum(s1), s2: sum(s2), min, max }
    }
}

/// One pass: moments and `Σg²` of `g = f − f₀` (`f₀` the box's first sample), so the residuals follow
/// from the orthogonality of the basis, `Σ(g − p)² = Σg² − Σ c_b·m_b` and `Σ(g − ḡ)² = Σg² − m₀²/N`.
/// The shift makes these differences of sums of the box's own variation, not of its values: they
/// lose digits only against the variation, not against the mean, and a constant box is exactly 0.
pub(super) fn fit_unweighted(g: &Grid, lo: [u32; 3], hi: [u32; 3]) -> NodeFit {
    if (0..3).all(|a| hi[a] - lo[a] == 2) {
        return fit_level1(g, lo);
    }
    let bx = BoxGrid::new(lo, hi);
    let f0 = g.at(g.row_start(bx.lo[0], bx.lo[1], bx.lo[2]));
    let mut sums = Sums::new();
    bx.rows(g, |v, w, start| {
        let r = g.row_sums(start, bx.n[0], f0, -bx.m[0]);
        sums.add(r, v, w);
    });
    sums.fit_box(&bx, f0)
}

/// [`fit_unweighted`] for the 3×3×3 samples of a level-1 node (most of the tree's nodes). With
/// `u, v, w ∈ {−1, 0, 1}` each moment is a sum or a difference of the rows' sums, taken along y and
/// then z.
fn fit_level1(g: &Grid, lo: [u32; 3]) -> NodeFit {
    let base = g.row_start(lo[0] as usize, lo[1] as usize, lo[2] as usize);
    let (sy, sz) = (g.dims[0], g.dims[0] * g.dims[1]);
    // The 27 samples, x fastest, read in their stored type at once.
    let v: [f32; 27] = with_samples!(g.samples, s => std::array::from_fn(|k| s[base + k % 3 + (k / 3 % 3) * sy + (k / 9) * sz].value()));
    let f0 = v[0];
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    let mut sq = 0.0f64;
    // Per row (j, k): Σg and Σg·u.
    let mut s = [[[0.0f64; 2]; 3]; 3];
    for (k, plane) in s.iter_mut().enumerate() {
        for (j, row_sums) in plane.iter_mut().enumerate() {
            let at = 3 * j + 9 * k;
            let row = [v[at], v[at + 1], v[at + 2]];
            for f in row {
                min = if f < min { f } else { min };
                max = if f > max { f } else { max };
            }
            let d = row.map(|f| f as f64 - f0 as f64);
            sq += d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            *row_sums = [d[0] + d[1] + d[2], d[2] - d[0]];
        }
    }
    let mut mom = [0.0f64; 8];
    for bu in 0..2 {
        // Along y: the sum and the difference of the outer rows, per plane.
        let t: [[f64; 2]; 3] =
            std::array::from_fn(|k| [s[k][0][bu] + s[k][1][bu] + s[k][2][bu], s[k][2][bu] - s[k][0][bu]]);
        for bv in 0..2 {
            mom[bu | bv << 1] = t[0][bv] + t[1][bv] + t[2][bv];
            mom[bu | bv << 1 | 4] = t[2][bv] - t[0][bv];
        }
    }
    Sums { mom, sq, min, max }.fit_box(&CUBE3, f0)
}

/// A box's running sums in the single pass: the 8 moments, `Σg²`, min and max.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sums {
    /// The 8 moments in the box's centred coordinates.
    pub mom: [f64; 8],
    pub sq: f64,
    pub min: f32,
    pub max: f32,
}

impl Sums {
    pub(crate) fn new() -> Sums {
        Sums { mom: [0.0; 8], sq: 0.0, min: f32::INFINITY, max: f32::NEG_INFINITY }
    }

    #[inline]
    fn add(&mut self, r: RowSums, v: f64, w: f64) {
        self.sq += r.s2;
        self.min = if r.min < self.min { r.min } else { self.min };
        self.max = if r.max > self.max { r.max } else { self.max };
        add_row(&mut self.mom, r.s0, r.s1, v, w);
    }

    /// The fits and their residuals, the samples having been shifted by `f0`.
    pub(crate) fn fit(&self, lo: [u32; 3], hi: [u32; 3], f0: f32) -> NodeFit {
        self.fit_box(&BoxGrid::new(lo, hi), f0)
    }

    /// [`Sums::fit`] over the box `bx`.
    fn fit_box(&self, bx: &BoxGrid, f0: f32) -> NodeFit {
        let c = bx.coefficients(&self.mom);
        let count = bx.count();
        let e_lin = self.sq - c.iter().zip(&self.mom).map(|(c, m)| c * m).sum::<f64>();
        let e_const = self.sq - self.mom[0] * self.mom[0] / count;
        let rms = |s: f64| (s.max(0.0) / count).sqrt() as f32;
        let (err_trilinear, err_constant) = (rms(e_lin), rms(e_const));
        NodeFit {
            corners: bx.corners(&c, f0 as f64),
            mean: (f0 as f64 + c[0]) as f32,
            min: self.min,
            max: self.max,
            err_trilinear,
            err_constant,
            werr_trilinear: err_trilinear,
            werr_constant: err_constant,
            _pad: 0.0,
        }
    }
}

/// The part of a node's sample box held by a grid that covers only some of it (a rank's part of a
/// distributed volume): the node's first sample is at grid coordinates `origin` (negative where the
/// node starts before the grid) and it has `n` samples per axis; the part is the grid's samples
/// `take_lo..take_hi`, inside the node's.
#[derive(Debug, Clone, Copy)]
pub(crate) struct NodePart {
    pub origin: [i64; 3],
    pub n: [usize; 3],
    pub take_lo: [usize; 3],
    pub take_hi: [usize; 3],
}

impl NodePart {
    /// Centred coordinates of grid sample `i` along `axis` in the node's box.
    fn centred(&self, axis: usize, i: usize) -> f64 {
        (i as i64 - self.origin[axis]) as f64 - (self.n[axis] as f64 - 1.0) / 2.0
    }

    /// Calls `row(v, w, start, u0)` for each x-row of the part: its centred `y`, `z`, first sample
    /// and first centred `x`.
    fn rows(&self, g: &Grid, mut row: impl FnMut(f64, f64, usize, f64)) {
        for z in self.take_lo[2]..self.take_hi[2] {
            for y in self.take_lo[1]..self.take_hi[1] {
                row(
                    self.centred(1, y),
                    self.centred(2, z),
                    g.row_start(self.take_lo[0], y, z),
                    self.centred(0, self.take_lo[0]),
                );
            }
        }
    }

    fn row_len(&self) -> usize {
        self.take_hi[0] - self.take_lo[0]
    }
}

/// [`fit_unweighted`]'s sums over one part of a node's box, shifted by `f0`: the parts' sums add
/// up to the node's (moments and `Σg²` by addition, the range by min and max).
pub(crate) fn part_sums(g: &Grid, part: &NodePart, f0: f32) -> Sums {
    let mut sums = Sums::new();
    if part.row_len() == 0 {
        return sums;
    }
    part.rows(g, |v, w, start, u0| sums.add(g.row_sums(start, part.row_len(), f0, u0), v, w));
    sums
}

/// `[Σ w·(f − p)², Σ w·(f − mean)²]` over one part of a node's box for its fit (`p` the trilinear
/// model, from its corners), `w` the importance of each sample's value: what [`fit_weighted`]'s
/// second pass sums, part by part.
pub(crate) fn part_weighted_residuals(
    g: &Grid,
    part: &NodePart,
    fit: &NodeFit,
    importance: &PiecewiseLinear,
) -> [f64; 2] {
    let (mut lin, mut constant) = (0.0f64, 0.0f64);
    let c = fit.corners.map(f64::from);
    let t = |axis: usize, centred: f64| {
        let m = (part.n[axis] as f64 - 1.0) / 2.0;
        if m > 0.0 {
            (centred + m) / (2.0 * m)
        } else {
            0.0
        }
    };
    let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
    part.rows(g, |v, w, start, u0| {
        let (ty, tz) = (t(1, v), t(2, w));
        // Along the row the model is linear in x: its values at the node's x ends on this row.
        let end = |hi: usize| lerp(lerp(c[hi], c[hi | 2], ty), lerp(c[hi | 4], c[hi | 6], ty), tz);
        let (p0, p1) = (end(0), end(1));
        let mut u = u0;
        g.samples.sub(start..start + part.row_len()).for_each(|f| {
            let p = lerp(p0, p1, t(0, u));
            let wt = importance.eval(f) as f64;
            let f = f as f64;
            lin += wt * (f - p) * (f - p);
            constant += wt * (f - fit.mean as f64) * (f - fit.mean as f64);
            u += 1.0;
        });
    });
    [lin, constant]
}

/// Two passes: the moments, then each squared residual weighted by its sample's importance.
fn fit_weighted(g: &Grid, weights: &[f32], lo: [u32; 3], hi: [u32; 3]) -> NodeFit {
    let bx = BoxGrid::new(lo, hi);
    let mut mom = [0.0f64; 8];
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    bx.rows(g, |v, w, start| {
        let (mut s0, mut s1) = (0.0f64, 0.0f64);
        let mut u = -bx.m[0];
        g.samples.sub(start..start + bx.n[0]).for_each(|f| {
            s0 += f as f64;
            s1 += f as f64 * u;
            u += 1.0;
            min = min.min(f);
            max = max.max(f);
        });
        add_row(&mut mom, s0, s1, v, w);
    });
    let c = bx.coefficients(&mom);
    let mean = c[0];
    let (mut e_lin, mut e_const, mut we_lin, mut we_const) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    bx.rows(g, |v, w, start| {
        // Along a row the fit is linear in u: p = a + b·u.
        let a = c[0] + c[2] * v + c[4] * w + c[6] * v * w;
        let b = c[1] + c[3] * v + c[5] * w + c[7] * v * w;
        let mut u = -bx.m[0];
        let mut wts = weights[start..start + bx.n[0]].iter();
        g.samples.sub(start..start + bx.n[0]).for_each(|f| {
            let (f, wt) = (f as f64, wts.next().copied().unwrap_or(0.0) as f64);
            let (rl, rc) = ((f - (a + b * u)).powi(2), (f - mean).powi(2));
            e_lin += rl;
            e_const += rc;
            we_lin += wt * rl;
            we_const += wt * rc;
            u += 1.0;
        });
    });
    let count = bx.count();
    let rms = |s: f64| (s / count).sqrt() as f32;
    NodeFit {
        corners: bx.corners(&c, 0.0),
        mean: mean as f32,
        min,
        max,
        err_trilinear: rms(e_lin),
        err_constant: rms(e_const),
        werr_trilinear: rms(we_lin),
        werr_constant: rms(we_const),
        _pad: 0.0,
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops read like the linear algebra they do
mod tests {
    use super::*;

    /// Solves the 8×8 normal equations of the trilinear fit directly (Gaussian elimination, f64).
    fn brute_force(samples: &[f32], dims: [usize; 3], lo: [usize; 3], n: [usize; 3]) -> [f64; 8] {
        let mut ata = [[0.0f64; 8]; 8];
        let mut atb = [0.0f64; 8];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    // Basis in local corner form: values at the 8 corners (trilinear hat functions).
                    let (x, y, z) =
                        (i as f64 / (n[0] - 1) as f64, j as f64 / (n[1] - 1) as f64, k as f64 / (n[2] - 1) as f64);
                    let mut phi = [0.0; 8];
                    for (c, p) in phi.iter_mut().enumerate() {
                        let fx = if c & 1 != 0 { x } else { 1.0 - x };
                        let fy = if c & 2 != 0 { y } else { 1.0 - y };
                        let fz = if c & 4 != 0 { z } else { 1.0 - z };
                        *p = fx * fy * fz;
                    }
                    let f = samples[(lo[0] + i) + dims[0] * ((lo[1] + j) + dims[1] * (lo[2] + k))] as f64;
                    for r in 0..8 {
                        atb[r] += phi[r] * f;
                        for s in 0..8 {
                            ata[r][s] += phi[r] * phi[s];
                        }
                    }
                }
            }
        }
        // Gaussian elimination with partial pivoting.
        for col in 0..8 {
            let p = (col..8).max_by(|&a, &b| ata[a][col].abs().total_cmp(&ata[b][col].abs())).unwrap();
            ata.swap(col, p);
            atb.swap(col, p);
            for r in col + 1..8 {
                let f = ata[r][col] / ata[col][col];
                for s in col..8 {
                    ata[r][s] -= f * ata[col][s];
                }
                atb[r] -= f * atb[col];
            }
        }
        let mut x = [0.0f64; 8];
        for r in (0..8).rev() {
            let s: f64 = (r + 1..8).map(|s| ata[r][s] * x[s]).sum();
            x[r] = (atb[r] - s) / ata[r][r];
        }
        x
    }

    #[test]
    fn matches_normal_equations_on_random_data() {
        let dims = [9, 7, 6];
        let mut state = 12345u64;
        let samples: Vec<f32> = (0..dims.iter().product::<usize>())
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((state >> 33) as f64 / (1u64 << 31) as f64 * 100.0 - 50.0) as f32
            })
            .collect();
        let g = Grid { samples: (&samples).into(), weights: None, dims };
        for (lo, hi) in [([0, 0, 0], [8, 6, 5]), ([2, 1, 0], [6, 3, 1]), ([3, 3, 3], [4, 5, 4])] {
            let fit = fit_box(&g, lo, hi);
            let n = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1);
            let want = brute_force(&samples, dims, lo.map(|v| v as usize), n);
            for c in 0..8 {
                assert!(
                    (fit.corners[c] as f64 - want[c]).abs() < 1e-5 * 50.0,
                    "corner {c}: {} vs {}",
                    fit.corners[c],
                    want[c]
                );
            }
            // The constant fit is the mean.
            let mut sum = 0.0f64;
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        sum += samples[x as usize + dims[0] * (y as usize + dims[1] * z as usize)] as f64;
                    }
                }
            }
            let mean = sum / (n[0] * n[1] * n[2]) as f64;
            assert!((fit.mean as f64 - mean).abs() < 1e-5, "{} vs {mean}", fit.mean);
            assert!(fit.err_trilinear <= fit.err_constant + 1e-6, "the trilinear fit is never worse");
        }
    }

    #[test]
    fn weights_scale_the_error() {
        let dims = [3, 3, 3];
        let samples: Vec<f32> = (0..27).map(|i| ((i * 7) % 5) as f32).collect();
        let half = vec![0.5f32; 27];
        let plain = fit_box(&Grid { samples: (&samples).into(), weights: None, dims }, [0; 3], [2; 3]);
        let w = fit_box(&Grid { samples: (&samples).into(), weights: Some(&half), dims }, [0; 3], [2; 3]);
        // A uniform weight of 1/2 scales the RMS by sqrt(1/2).
        assert!((w.werr_trilinear - plain.err_trilinear * 0.5f32.sqrt()).abs() < 1e-6);
        assert!((w.werr_constant - plain.err_constant * 0.5f32.sqrt()).abs() < 1e-6);
        assert_eq!(w.err_trilinear, plain.err_trilinear);
    }
}
