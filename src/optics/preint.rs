//! Pre-integration (Engel, Kraus & Ertl 2001): the colour and opacity of a segment whose value runs
//! linearly from a front value to a back value, tabulated over both, so a raster method can look a
//! segment up per fragment instead of interpolating colour (the error the paper's §7.1 blames).
//! Slicing tables a quarter slab; projection one voxel of thickness. The entries come from the
//! integrator the caller names: `accurate` is as exact as the reference along each segment; `fast`
//! (the transfer function's running integrals, of which a linear segment is a difference) is off by
//! its binning — up to a few 1e−4 on a segment at an opacity kink — and builds a table fine enough
//! for a sharp transfer function (slicing's 1024²) in a tenth of a second, where `accurate` takes
//! seconds.

use super::{Integrator, Optics, Patch};
use glam::Vec3;
use rayon::prelude::*;

impl Optics {
    /// An `n × n` table, row `j` = back value, column `i` = front value, values `lo + span·k/(n−1)`;
    /// each entry is the premultiplied RGBA of a segment `length` voxel units long, unshaded,
    /// integrated with `integrator`.
    pub fn preintegrated_table(
        &self,
        lo: f32,
        span: f32,
        length: f32,
        n: usize,
        integrator: Integrator,
    ) -> Vec<[f32; 4]> {
        let mut o = self.clone();
        o.integrator = integrator;
        o.shading = None;
        o.termination = 1.0;
        (0..n * n)
            .into_par_iter()
            .map(|k| {
                let (j, i) = (k / n, k % n);
                let sf = lo + span * i as f32 / (n - 1) as f32;
                let sb = lo + span * j as f32 / (n - 1) as f32;
                let patch = Patch::new([sf, sb, sf, sb, sf, sb, sf, sb], Vec3::new(0.0, 0.5, 0.5), Vec3::X, Vec3::ONE);
                let r = o.integrate(&patch, length, Vec3::Z);
                [r.rgb[0], r.rgb[1], r.rgb[2], r.alpha]
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::TransferFunction;

    /// A diagonal entry (front = back) is a constant slab: exact with `accurate`, within the binning
    /// with `fast` (its first bin averages the opacity ramp's start: 2.4e−4 here).
    #[test]
    fn diagonal_entries_are_constant_slabs() {
        let tf = TransferFunction::new(&[[0.0, 1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0, 0.5]]).unwrap();
        let o = Optics::new(tf.clone(), Integrator::Paper, None);
        let n = 9;
        for (integrator, bound) in [(Integrator::Accurate, 1e-4), (Integrator::Fast, 5e-4)] {
            let t = o.preintegrated_table(0.0, 1.0, 2.0, n, integrator);
            for i in 0..n {
                let s = i as f32 / (n - 1) as f32;
                let c = tf.eval(s);
                let alpha = 1.0 - (1.0 - c[3]).powf(2.0);
                let e = t[i * n + i];
                assert!((e[3] - alpha).abs() < bound, "{integrator:?} {s}: {} vs {alpha}", e[3]);
                assert!((e[0] - c[0] * alpha).abs() < bound && (e[2] - c[2] * alpha).abs() < bound);
            }
        }
    }
}
