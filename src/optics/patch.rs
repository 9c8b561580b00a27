//! A trilinear model seen along a ray: the field is a cubic in the ray parameter.
//!
//! A region's model is 8 corner values over a box (cells: their samples; nodes: the least-squares fit;
//! the constant model: 8 equal values). Along the segment where a ray crosses the box, the local
//! coordinates are linear in `τ ∈ [0, 1]`, so the trilinear interpolant is a cubic in `τ`. [`Patch`]
//! holds that cubic's coefficients and evaluates the model's gradient (in world units) for shading.

use glam::Vec3;

/// A cubic `c0 + c1·τ + c2·τ² + c3·τ³`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cubic(pub [f32; 4]);

impl Cubic {
    /// The trilinear interpolant of `corners` along `u0 + du·τ` (local coordinates): interpolated
    /// along x (4 linear functions of τ), then y (2 quadratics), then z (a cubic).
    #[inline]
    pub fn along(corners: &[f32; 8], u0: Vec3, du: Vec3) -> Cubic {
        let lin = |a: f32, b: f32, p: f32, q: f32| -> [f32; 2] {
            // a + (b − a)(p + qτ)
            [a + (b - a) * p, (b - a) * q]
        };
        let e: [[f32; 2]; 4] = [0, 1, 2, 3].map(|k| lin(corners[2 * k], corners[2 * k + 1], u0.x, du.x));
        // along y: f = e0 + (e1 − e0)(y0 + y1 τ), polynomial product of degree 2
        let quad = |a: [f32; 2], b: [f32; 2], p: f32, q: f32| -> [f32; 3] {
            let d = [b[0] - a[0], b[1] - a[1]];
            [a[0] + d[0] * p, a[1] + d[0] * q + d[1] * p, d[1] * q]
        };
        let f0 = quad(e[0], e[1], u0.y, du.y);
        let f1 = quad(e[2], e[3], u0.y, du.y);
        let d = [f1[0] - f0[0], f1[1] - f0[1], f1[2] - f0[2]];
        let (p, q) = (u0.z, du.z);
        Cubic([f0[0] + d[0] * p, f0[1] + d[0] * q + d[1] * p, f0[2] + d[1] * q + d[2] * p, d[2] * q])
    }

    #[inline]
    pub fn eval(&self, t: f32) -> f32 {
        let c = &self.0;
        c[0] + t * (c[1] + t * (c[2] + t * c[3]))
    }

    #[inline]
    fn deriv(&self, t: f32) -> f32 {
        let c = &self.0;
        c[1] + t * (2.0 * c[2] + t * 3.0 * c[3])
    }

    /// How far the cubic strays from its chord over `[ta, tb]`, at most: `max|s''|·h²/8`, where
    /// `s''` is linear, so its largest magnitude on the piece is at one end.
    #[inline]
    pub fn bend(&self, ta: f32, tb: f32) -> f32 {
        let [_, _, c, d] = self.0;
        let s2 = |t: f32| (2.0 * c + 6.0 * d * t).abs();
        let h = tb - ta;
        0.125 * s2(ta).max(s2(tb)) * h * h
    }

    /// Roots of the derivative strictly inside (0, 1), ascending: where the field turns.
    pub fn extrema(&self) -> ([f32; 2], usize) {
        let [_, b, c, d] = self.0;
        // s'(τ) = 3d·τ² + 2c·τ + b
        let (qa, qb, qc) = (3.0 * d, 2.0 * c, b);
        let mut out = [0.0f32; 2];
        // |s'(τ) − b| ≤ |2c| + |3d| on [0, 1]: no root when b outweighs that (most cells, along a ray).
        if qc.abs() > qa.abs() + qb.abs() {
            return (out, 0);
        }
        let mut n = 0;
        let mut push = |r: f32| {
            if r > 0.0 && r < 1.0 {
                out[n] = r;
                n += 1;
            }
        };
        let scale = qa.abs().max(qb.abs()).max(qc.abs());
        if scale == 0.0 {
            return (out, 0);
        }
        if qa.abs() <= 1e-7 * scale {
            if qb != 0.0 {
                push(-qc / qb);
            }
        } else {
            let disc = qb * qb - 4.0 * qa * qc;
            if disc > 0.0 {
                // Numerically stable quadratic roots.
                let q = -0.5 * (qb + qb.signum() * disc.sqrt());
                let (r1, r2) = (q / qa, if q != 0.0 { qc / q } else { -qb / qa });
                push(r1.min(r2));
                push(r1.max(r2));
                if n == 2 && out[0] > out[1] {
                    out.swap(0, 1);
                }
            }
        }
        (out, n)
    }

    /// The `τ` in `[a, b]` where the cubic, monotone there, equals `v` (`v` between its end values).
    /// Bisection safeguarded Newton: always converges, to f32 precision.
    pub fn solve_monotone(&self, v: f32, mut a: f32, mut b: f32) -> f32 {
        let increasing = self.eval(b) >= self.eval(a);
        let mut t = 0.5 * (a + b);
        for _ in 0..40 {
            let f = self.eval(t) - v;
            if f == 0.0 {
                return t;
            }
            if (f > 0.0) == increasing {
                b = t;
            } else {
                a = t;
            }
            let d = self.deriv(t);
            let newton = t - f / d;
            t = if d != 0.0 && newton > a && newton < b { newton } else { 0.5 * (a + b) };
            if b - a <= 1e-7 {
                break;
            }
        }
        t.clamp(a, b)
    }
}

/// A trilinear model along one ray segment.
#[derive(Debug, Clone, Copy)]
pub struct Patch {
    /// Corner values, x-high = bit 0, y-high = bit 1, z-high = bit 2.
    pub corners: [f32; 8],
    /// Local coordinates (0..1 across the box) at the segment's start.
    pub u0: Vec3,
    /// Change of local coordinates over the segment.
    pub du: Vec3,
    /// 1 / (box extent in world units) per axis: local derivative → world gradient.
    pub inv_extent: Vec3,
    /// The field along the segment.
    pub cubic: Cubic,
    /// Central-difference gradients (world units) at the corners, when shading asks for them.
    pub corner_gradients: Option<[Vec3; 8]>,
}

impl Patch {
    /// The model over a box seen from `u0` to `u0 + du` (local coordinates).
    pub fn new(corners: [f32; 8], u0: Vec3, du: Vec3, inv_extent: Vec3) -> Patch {
        let cubic = Cubic::along(&corners, u0, du);
        Patch { corners, u0, du, inv_extent, cubic, corner_gradients: None }
    }

    /// A constant model.
    pub fn constant(v: f32) -> Patch {
        Patch {
            corners: [v; 8],
            u0: Vec3::ZERO,
            du: Vec3::ZERO,
            inv_extent: Vec3::ZERO,
            cubic: Cubic([v, 0.0, 0.0, 0.0]),
            corner_gradients: None,
        }
    }

    /// The field value at `τ`.
    #[inline]
    pub fn value(&self, t: f32) -> f32 {
        self.cubic.eval(t)
    }

    /// The gradient at `τ`, in world units (data per voxel unit): the model's derivative (the paper's
    /// choice), or the corner central differences interpolated trilinearly when present.
    pub fn gradient(&self, t: f32) -> Vec3 {
        let u = (self.u0 + self.du * t).clamp(Vec3::ZERO, Vec3::ONE);
        if let Some(g) = &self.corner_gradients {
            let axis = |a: usize| trilinear(&g.map(|v| v[a]), u);
            return Vec3::new(axis(0), axis(1), axis(2));
        }
        let c = &self.corners;
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        // ∂/∂x: difference of the x-edges, interpolated in y and z; likewise for y and z.
        let dx = lerp(lerp(c[1] - c[0], c[3] - c[2], u.y), lerp(c[5] - c[4], c[7] - c[6], u.y), u.z);
        let dy = lerp(lerp(c[2] - c[0], c[3] - c[1], u.x), lerp(c[6] - c[4], c[7] - c[5], u.x), u.z);
        let dz = lerp(lerp(c[4] - c[0], c[5] - c[1], u.x), lerp(c[6] - c[2], c[7] - c[3], u.x), u.y);
        Vec3::new(dx, dy, dz) * self.inv_extent
    }
}

/// Trilinear interpolation of 8 corner values at local coordinates `u` (the reference evaluation).
pub fn trilinear(c: &[f32; 8], u: Vec3) -> f32 {
    let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
    let x00 = lerp(c[0], c[1], u.x);
    let x10 = lerp(c[2], c[3], u.x);
    let x01 = lerp(c[4], c[5], u.x);
    let x11 = lerp(c[6], c[7], u.x);
    lerp(lerp(x00, x10, u.y), lerp(x01, x11, u.y), u.z)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_matches_trilinear_interpolation() {
        let c = [0.3, -1.2, 2.5, 0.7, 1.1, -0.4, 3.3, 0.05];
        let (u0, du) = (Vec3::new(0.1, 0.9, 0.0), Vec3::new(0.8, -0.7, 1.0));
        let p = Patch::new(c, u0, du, Vec3::ONE);
        for k in 0..=10 {
            let t = k as f32 / 10.0;
            let want = trilinear(&c, u0 + du * t);
            assert!((p.value(t) - want).abs() < 1e-5, "τ = {t}: {} vs {want}", p.value(t));
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let c = [0.3, -1.2, 2.5, 0.7, 1.1, -0.4, 3.3, 0.05];
        let p = Patch::new(c, Vec3::new(0.2, 0.3, 0.4), Vec3::ZERO, Vec3::new(0.5, 0.25, 1.0));
        let g = p.gradient(0.0);
        let h = 1e-3;
        let u = Vec3::new(0.2, 0.3, 0.4);
        let fd = |e: Vec3| (trilinear(&c, u + e * h) - trilinear(&c, u - e * h)) / (2.0 * h);
        assert!((g.x - fd(Vec3::X) * 0.5).abs() < 1e-3);
        assert!((g.y - fd(Vec3::Y) * 0.25).abs() < 1e-3);
        assert!((g.z - fd(Vec3::Z)).abs() < 1e-3);
    }

    #[test]
    fn extrema_and_monotone_roots() {
        // (τ − 0.25)(τ − 0.75)·τ has turning points inside (0, 1).
        let c = Cubic([0.0, 0.1875, -1.0, 1.0]);
        let (r, n) = c.extrema();
        assert_eq!(n, 2);
        for &t in &r[..n] {
            assert!(c.deriv(t).abs() < 1e-5);
        }
        let line = Cubic([1.0, 2.0, 0.0, 0.0]);
        assert!((line.solve_monotone(2.0, 0.0, 1.0) - 0.5).abs() < 1e-6);
        assert_eq!(line.extrema().1, 0);
    }
}
