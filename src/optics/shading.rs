//! Blinn–Phong shading of volume samples (paper §5).
//!
//! Diffuse reflectivity is the transfer function's colour, specular is white; a coloured directional
//! light. Only samples whose value lies in the shaded range and whose gradient magnitude reaches the
//! minimum are shaded. Lighting is two-sided (the normal is flipped to face the viewer), as volume
//! "surfaces" have no inside. `opacity` blends the unshaded and shaded colours (the paper's "opacity of
//! the shading contribution").

use super::Patch;
use crate::transfer::TransferFunction;
use glam::Vec3;

/// Where shading gradients come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GradientSource {
    /// The derivative of the region's trilinear model (the paper's choice; discontinuous across faces).
    Trilinear,
    /// Central differences of the samples, interpolated trilinearly within a cell (coarse regions use
    /// their model's derivative).
    CentralDifference,
}

/// Shading parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Shading {
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    /// 0 = unshaded colour, 1 = fully shaded.
    pub opacity: f32,
    /// Data values that are shaded.
    pub range: [f32; 2],
    /// Gradients weaker than this (data units per voxel unit) are not shaded.
    pub min_gradient: f32,
    pub gradient: GradientSource,
    /// Unit vector toward the light, world space.
    pub light_dir: Vec3,
    pub light_colour: [f32; 3],
}

/// The eye as one segment's lighting sees it: the unit vector toward it, and the Blinn–Phong half
/// vector between it and the light — worked out once for the segment, not at every point lit.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Eye {
    view: Vec3,
    half: Vec3,
}

impl Eye {
    /// The eye of an unshaded segment, which lights nothing.
    pub(crate) fn unlit(view: Vec3) -> Eye {
        Eye { view, half: Vec3::ZERO }
    }
}

impl Shading {
    fn in_range(&self, s: f32) -> bool {
        s >= self.range[0] && s <= self.range[1]
    }

    /// The lit colour for reflectivity `rgb`, gradient `g` (world) and unit `view` toward the eye.
    pub fn light(&self, rgb: [f32; 3], g: Vec3, view: Vec3) -> [f32; 3] {
        self.lit(rgb, g.normalize_or_zero(), &self.eye(view))
    }

    /// The eye as the lighting needs it ([`Eye`]).
    pub(crate) fn eye(&self, view: Vec3) -> Eye {
        Eye { view, half: (self.light_dir + view).normalize_or_zero() }
    }

    /// [`light`](Self::light) for the unit normal `n` (zero where the gradient is).
    fn lit(&self, rgb: [f32; 3], mut n: Vec3, eye: &Eye) -> [f32; 3] {
        if n.dot(eye.view) < 0.0 {
            n = -n;
        }
        let diff = n.dot(self.light_dir).max(0.0);
        let spec = if diff > 0.0 { n.dot(eye.half).max(0.0).powf(self.shininess) } else { 0.0 };
        let lc = self.light_colour;
        [0, 1, 2].map(|c| {
            let lit = rgb[c] * (self.ambient + self.diffuse * diff) * lc[c] + self.specular * spec * lc[c];
            (1.0 - self.opacity) * rgb[c] + self.opacity * lit
        })
    }

    /// Shading of one point (the accurate integrator): shaded when in range and steep enough. The
    /// gradient's length is taken once, for the test and the normal.
    pub(crate) fn shade_point(&self, rgb: [f32; 3], s: f32, g: Vec3, eye: &Eye) -> [f32; 3] {
        let length = g.length();
        if !(self.in_range(s) && length >= self.min_gradient) {
            return rgb;
        }
        // As `normalize_or_zero` divides: by the reciprocal, zero where that is not finite.
        let rcp = 1.0 / length;
        self.lit(rgb, if rcp.is_finite() && rcp > 0.0 { g * rcp } else { Vec3::ZERO }, eye)
    }

    /// The paper's rule for a whole segment from its entry and exit: shade if either value is in
    /// range and either gradient is steep enough; reflectivity from the average value; gradient the
    /// average of both, or the one that is steep enough. `None`: not shaded.
    pub fn paper_rule(&self, tf: &TransferFunction, p: &Patch, s0: f32, s1: f32, view: Vec3) -> Option<[f32; 3]> {
        if !self.in_range(s0) && !self.in_range(s1) {
            return None;
        }
        let (g0, g1) = (p.gradient(0.0), p.gradient(1.0));
        let (ok0, ok1) = (g0.length() >= self.min_gradient, g1.length() >= self.min_gradient);
        let g = match (ok0, ok1) {
            (true, true) => 0.5 * (g0 + g1),
            (true, false) => g0,
            (false, true) => g1,
            (false, false) => return None,
        };
        let c = tf.eval(0.5 * (s0 + s1));
        Some(self.light([c[0], c[1], c[2]], g, view))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shading() -> Shading {
        Shading {
            ambient: 0.2,
            diffuse: 0.7,
            specular: 0.5,
            shininess: 20.0,
            opacity: 1.0,
            range: [0.0, 1.0],
            min_gradient: 0.01,
            gradient: GradientSource::Trilinear,
            light_dir: Vec3::Z,
            light_colour: [1.0, 1.0, 1.0],
        }
    }

    #[test]
    fn blinn_phong_head_on_and_grazing() {
        let s = shading();
        // Normal, light and view aligned: ambient + diffuse + full specular.
        let c = s.light([0.5, 0.5, 0.5], Vec3::Z, Vec3::Z);
        assert!((c[0] - (0.5 * 0.9 + 0.5)).abs() < 1e-6);
        // Normal perpendicular to the light: ambient only.
        let c = s.light([0.5, 0.5, 0.5], Vec3::X, Vec3::X);
        assert!((c[0] - 0.5 * 0.2).abs() < 1e-6);
        // Two-sided: a gradient pointing away from the viewer lights the same.
        assert_eq!(s.light([0.5; 3], -Vec3::Z, Vec3::Z), s.light([0.5; 3], Vec3::Z, Vec3::Z));
    }

    #[test]
    fn range_and_gradient_limits() {
        let s = shading();
        let eye = s.eye(Vec3::Z);
        assert_eq!(s.shade_point([0.5; 3], 2.0, Vec3::Z, &eye), [0.5; 3]);
        assert_eq!(s.shade_point([0.5; 3], 0.5, Vec3::Z * 0.001, &eye), [0.5; 3]);
        assert_ne!(s.shade_point([0.5; 3], 0.5, Vec3::Z, &eye), [0.5; 3]);
    }
}
