//! A segment's colour and opacity in closed form from its optical depth and the mean and change of
//! its colour over optical depth — what the running integrals ([`super::SegmentTable`]) give per
//! segment. One formula, written so that f32 keeps its digits at every depth: series where the
//! closed form cancels, the library's exponential beyond.

use super::Rgba;

/// A segment of optical depth `tau` whose colour runs linearly in optical depth, with mean `mean` and
/// change `slope` from front to back.
pub(super) struct Segment {
    pub tau: f32,
    pub mean: [f32; 3],
    pub slope: [f32; 3],
}

impl Segment {
    /// `∫₀^τ (mean + slope·(x/τ − ½))·e^{−x} dx` and `1 − e^{−τ}`.
    pub fn rgba(&self) -> Rgba {
        let tau = self.tau;
        // φ(τ) = (1 − e^{−τ}(1 + τ))/τ − (1 − e^{−τ})/2 = Σ_{m≥2} (−1)^{m+1}(m−1)τ^m / (2(m+1)!): by
        // that series (truncated below 2e−9) where the closed form cancels away f32's digits; α there
        // by its own (below 3e−10), which also spares the library call on the hot path.
        let (alpha, phi) = if tau < 1.0 / 16.0 {
            // The same series, shorter where τ is small (most segments): truncated below 2e−10.
            let t = tau;
            let alpha = t * (1.0 - t * (1.0 / 2.0 - t * (1.0 / 6.0 - t * (1.0 / 24.0 - t * (1.0 / 120.0)))));
            let phi = t * t * (-1.0 / 12.0 + t * (1.0 / 24.0 + t * (-1.0 / 80.0 + t * (1.0 / 360.0))));
            (alpha, phi)
        } else if tau < 0.5 {
            let t = tau;
            let alpha = t
                * (1.0
                    - t * (1.0 / 2.0
                        - t * (1.0 / 6.0
                            - t * (1.0 / 24.0
                                - t * (1.0 / 120.0
                                    - t * (1.0 / 720.0
                                        - t * (1.0 / 5040.0 - t * (1.0 / 40320.0 - t * (1.0 / 362880.0)))))))));
            let phi = t
                * t
                * (-1.0 / 12.0
                    + t * (1.0 / 24.0
                        + t * (-1.0 / 80.0
                            + t * (1.0 / 360.0 + t * (-1.0 / 2016.0 + t * (1.0 / 13440.0 - t * (1.0 / 103680.0)))))));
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
    use super::*;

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
}
