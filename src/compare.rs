//! Pixel-by-pixel comparison of framebuffers, as the paper measures (§7.2): each channel's difference
//! lies in [−1, 1]; RMS over all pixels and channels (colour only when one image has no alpha), the maximum absolute difference, PSNR, per-channel
//! figures, and a false-colour image of where the images differ.

use crate::framebuffer::Framebuffer;
use thiserror::Error;

/// Differences between two images.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Metrics {
    /// RMS over all pixels and the four channels.
    pub rms: f64,
    /// Largest absolute difference of any channel.
    pub max: f64,
    /// 20·log10(1 / rms) in dB (infinite for identical images).
    pub psnr: f64,
    /// RMS per channel (r, g, b, a).
    pub rms_channel: [f64; 4],
    /// Max per channel.
    pub max_channel: [f64; 4],
}

#[derive(Debug, Error, PartialEq)]
#[error("images differ in size: {0}x{1} and {2}x{3}")]
pub struct SizeMismatch(pub u32, pub u32, pub u32, pub u32);

/// Compares `a` and `b` (same size), all four channels.
pub fn compare(a: &Framebuffer, b: &Framebuffer) -> Result<Metrics, SizeMismatch> {
    compare_channels(a, b, 4)
}

/// Compares colour only (r, g, b; alpha's figures are 0): for an image that has no alpha, such as
/// a PNG, whose alpha reads back as 1 everywhere.
pub fn compare_colour(a: &Framebuffer, b: &Framebuffer) -> Result<Metrics, SizeMismatch> {
    compare_channels(a, b, 3)
}

fn compare_channels(a: &Framebuffer, b: &Framebuffer, channels: usize) -> Result<Metrics, SizeMismatch> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(SizeMismatch(a.width, a.height, b.width, b.height));
    }
    let mut ss = [0.0f64; 4];
    let mut mx = [0.0f64; 4];
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..channels {
            let d = (p[c] as f64 - q[c] as f64).abs();
            ss[c] += d * d;
            mx[c] = mx[c].max(d);
        }
    }
    let n = a.pixels.len().max(1) as f64;
    let rms_channel = ss.map(|s| (s / n).sqrt());
    let rms = (ss.iter().sum::<f64>() / (channels as f64 * n)).sqrt();
    let max = mx.iter().cloned().fold(0.0, f64::max);
    let psnr = if rms > 0.0 { -20.0 * rms.log10() } else { f64::INFINITY };
    Ok(Metrics { rms, max, psnr, rms_channel, max_channel: mx })
}

/// A false-colour image of the largest channel difference per pixel, `scale` mapping to white
/// (black → blue → red → yellow → white).
pub fn diff_image(a: &Framebuffer, b: &Framebuffer, scale: f32) -> Result<Framebuffer, SizeMismatch> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(SizeMismatch(a.width, a.height, b.width, b.height));
    }
    const RAMP: [[f32; 3]; 5] = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, 1.0, 1.0]];
    let pixels = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            let d = (0..4).map(|c| (p[c] - q[c]).abs()).fold(0.0, f32::max);
            let t = if scale > 0.0 { (d / scale).clamp(0.0, 1.0) * 4.0 } else { 0.0 };
            let i = (t.floor() as usize).min(3);
            let f = t - i as f32;
            let c = [0, 1, 2].map(|k| RAMP[i][k] + f * (RAMP[i + 1][k] - RAMP[i][k]));
            [c[0], c[1], c[2], 1.0]
        })
        .collect();
    Ok(Framebuffer { width: a.width, height: a.height, pixels })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metrics_of_a_known_difference() {
        let a = Framebuffer::new(2, 1);
        let mut b = a.clone();
        b.pixels[0] = [0.5, 0.0, 0.0, 0.0];
        let m = compare(&a, &b).unwrap();
        // One channel of eight differs by 0.5: rms = sqrt(0.25 / 8).
        assert!((m.rms - (0.25f64 / 8.0).sqrt()).abs() < 1e-12);
        assert_eq!(m.max, 0.5);
        assert!((m.psnr - (-20.0 * m.rms.log10())).abs() < 1e-12);
        assert_eq!(compare(&a, &a).unwrap().psnr, f64::INFINITY);
        assert!(compare(&a, &Framebuffer::new(1, 2)).is_err());
        let d = diff_image(&a, &b, 0.5).unwrap();
        assert_eq!(d.pixels[0], [1.0, 1.0, 1.0, 1.0]);
        assert_eq!(d.pixels[1], [0.0, 0.0, 0.0, 1.0]);
    }
}
