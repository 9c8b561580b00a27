//! Least-squares models of the samples a node covers, and their errors.
//!
//! A node over cells `[lo, hi)` covers the samples `lo..=hi` on each axis. The trilinear basis
//! `{1, u}⊗{1, v}⊗{1, w}` is a tensor product and so is the sample grid, so the least-squares fit is
//! separable: with centred coordinates (`u = i − (n−1)/2`) the 1-D basis `{1, u}` is orthogonal and each
//! of the 8 coefficients is one moment `Σ f·u^a·v^b·w^c` divided by the matching product of
//! `Σ 1 = n` and `Σ u² = n(n²−1)/12`. The fit is stored as its values at the box's 8 corners, the form
//! a cell's model already has, so every renderer evaluates nodes and cells the same way.
//!
//! Errors are RMS residuals over the node's samples, computed in a second exact pass (not from
//! `Σf² − Σp²`, which cancels): for the trilinear fit, for the constant (mean) fit, and the same two
//! with each squared residual weighted by the importance of the sample's value.

use super::NodeFit;

/// A read-only view of one time step's samples.
#[derive(Clone, Copy)]
pub(crate) struct Grid<'a> {
    pub samples: &'a [f32],
    /// Per-sample importance weights (`importance(value)`), when an importance function is in use.
    pub weights: Option<&'a [f32]>,
    pub dims: [usize; 3],
}

impl Grid<'_> {
    #[inline]
    fn row_start(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }
}

/// Σu² over `n` centred sample positions.
fn sum_sq(n: usize) -> f64 {
    let n = n as f64;
    n * (n * n - 1.0) / 12.0
}

/// Fits the samples of the box of cells `[lo, hi)`.
pub(crate) fn fit_box(g: &Grid, lo: [u32; 3], hi: [u32; 3]) -> NodeFit {
    let n = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1);
    let m = n.map(|n| (n as f64 - 1.0) / 2.0);
    let ux: Vec<f64> = (0..n[0]).map(|i| i as f64 - m[0]).collect();

    // Pass 1: the 8 moments (index bit 0 = u, bit 1 = v, bit 2 = w), min and max.
    let mut mom = [0.0f64; 8];
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    for k in 0..n[2] {
        let w = k as f64 - m[2];
        for j in 0..n[1] {
            let v = j as f64 - m[1];
            let s = g.row_start(lo[0] as usize, lo[1] as usize + j, lo[2] as usize + k);
            let row = &g.samples[s..s + n[0]];
            let (mut s0, mut s1) = (0.0f64, 0.0f64);
            for (&f, &u) in row.iter().zip(&ux) {
                s0 += f as f64;
                s1 += f as f64 * u;
                min = min.min(f);
                max = max.max(f);
            }
            for (b, (r, fac)) in
                [(s0, 1.0), (s1, 1.0), (s0, v), (s1, v), (s0, w), (s1, w), (s0, v * w), (s1, v * w)].iter().enumerate()
            {
                mom[b] += r * fac;
            }
        }
    }
    let d = |axis: usize, bit: usize| if bit == 0 { n[axis] as f64 } else { sum_sq(n[axis]) };
    let mut c = [0.0f64; 8];
    for (b, cb) in c.iter_mut().enumerate() {
        *cb = mom[b] / (d(0, b & 1) * d(1, (b >> 1) & 1) * d(2, (b >> 2) & 1));
    }
    let eval = |u: f64, v: f64, w: f64| {
        c[0] + c[1] * u + c[2] * v + c[3] * u * v + c[4] * w + c[5] * u * w + c[6] * v * w + c[7] * u * v * w
    };
    let mut corners = [0.0f32; 8];
    for (i, corner) in corners.iter_mut().enumerate() {
        let s = |bit: usize, axis: usize| if i & bit != 0 { m[axis] } else { -m[axis] };
        *corner = eval(s(1, 0), s(2, 1), s(4, 2)) as f32;
    }
    let mean = c[0];

    // Pass 2: residuals of both models, plain and importance-weighted.
    let (mut e_lin, mut e_const, mut we_lin, mut we_const) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..n[2] {
        let w = k as f64 - m[2];
        for j in 0..n[1] {
            let v = j as f64 - m[1];
            // Along a row the fit is linear in u: p = a + b·u.
            let a = c[0] + c[2] * v + c[4] * w + c[6] * v * w;
            let b = c[1] + c[3] * v + c[5] * w + c[7] * v * w;
            let s = g.row_start(lo[0] as usize, lo[1] as usize + j, lo[2] as usize + k);
            let row = &g.samples[s..s + n[0]];
            match g.weights {
                None => {
                    for (&f, &u) in row.iter().zip(&ux) {
                        let f = f as f64;
                        e_lin += (f - (a + b * u)).powi(2);
                        e_const += (f - mean).powi(2);
                    }
                }
                Some(wts) => {
                    for ((&f, &u), &wt) in row.iter().zip(&ux).zip(&wts[s..s + n[0]]) {
                        let (f, wt) = (f as f64, wt as f64);
                        let (rl, rc) = ((f - (a + b * u)).powi(2), (f - mean).powi(2));
                        e_lin += rl;
                        e_const += rc;
                        we_lin += wt * rl;
                        we_const += wt * rc;
                    }
                }
            }
        }
    }
    let count = (n[0] * n[1] * n[2]) as f64;
    let rms = |s: f64| (s / count).sqrt() as f32;
    let (werr_trilinear, werr_constant) = match g.weights {
        None => (rms(e_lin), rms(e_const)),
        Some(_) => (rms(we_lin), rms(we_const)),
    };
    NodeFit {
        corners,
        mean: mean as f32,
        min,
        max,
        err_trilinear: rms(e_lin),
        err_constant: rms(e_const),
        werr_trilinear,
        werr_constant,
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
        let g = Grid { samples: &samples, weights: None, dims };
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
        let plain = fit_box(&Grid { samples: &samples, weights: None, dims }, [0; 3], [2; 3]);
        let w = fit_box(&Grid { samples: &samples, weights: Some(&half), dims }, [0; 3], [2; 3]);
        // A uniform weight of 1/2 scales the RMS by sqrt(1/2).
        assert!((w.werr_trilinear - plain.err_trilinear * 0.5f32.sqrt()).abs() < 1e-6);
        assert!((w.werr_constant - plain.err_constant * 0.5f32.sqrt()).abs() < 1e-6);
        assert_eq!(w.err_trilinear, plain.err_trilinear);
    }
}
