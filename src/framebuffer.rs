//! The image every renderer returns: linear RGBA `f32`, row 0 at the top, background composited
//! under the colour (alpha keeps the accumulated opacity). Saved as 8-bit PNG (RGB; what a person
//! looks at) or float EXR (RGBA; what comparisons read back exactly).

use std::path::Path;
use thiserror::Error;

/// A rendered image.
#[derive(Debug, Clone, PartialEq)]
pub struct Framebuffer {
    pub width: u32,
    pub height: u32,
    /// Row-major from the top-left pixel.
    pub pixels: Vec<[f32; 4]>,
}

/// Why an image could not be written or read.
#[derive(Debug, Error)]
#[error("{path}: {msg}")]
pub struct ImageError {
    pub path: String,
    pub msg: String,
}

impl Framebuffer {
    pub fn new(width: u32, height: u32) -> Framebuffer {
        Framebuffer { width, height, pixels: vec![[0.0; 4]; width as usize * height as usize] }
    }

    #[inline]
    pub fn get(&self, i: u32, j: u32) -> [f32; 4] {
        self.pixels[(j * self.width + i) as usize]
    }

    /// Writes PNG (8-bit RGB) or EXR (32-bit float RGBA), chosen by the extension.
    pub fn save(&self, path: &Path) -> Result<(), ImageError> {
        let err = |msg: String| ImageError { path: path.display().to_string(), msg };
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => {
                let bytes = self.to_rgb8().into_iter().flatten().collect();
                let img = image::RgbImage::from_raw(self.width, self.height, bytes).expect("sized to the image");
                img.save(path).map_err(|e| err(e.to_string()))
            }
            Some("exr") => {
                let img = image::Rgba32FImage::from_fn(self.width, self.height, |i, j| image::Rgba(self.get(i, j)));
                img.save(path).map_err(|e| err(e.to_string()))
            }
            _ => Err(err("unknown image type: use .png or .exr".into())),
        }
    }

    /// Undoes what blending's rounding pushes past the physical range of premultiplied colour:
    /// opacity into [0, 1], colour ≥ 0 and, when `unshaded` (emitted colour ≤ 1, so premultiplied
    /// colour ≤ opacity), colour ≤ opacity. Shading's highlights may exceed that, so are left alone.
    pub fn clamp_blending(&mut self, unshaded: bool) {
        for px in &mut self.pixels {
            px[3] = px[3].clamp(0.0, 1.0);
            let top = if unshaded { px[3] } else { f32::INFINITY };
            for c in px.iter_mut().take(3) {
                *c = c.clamp(0.0, top);
            }
        }
    }

    /// Puts a background colour under the premultiplied colour: `rgb += (1 − α)·background`.
    pub fn composite_over(&mut self, background: [f32; 3]) {
        for px in &mut self.pixels {
            for c in 0..3 {
                px[c] += (1.0 - px[3]) * background[c];
            }
        }
    }

    /// The 8-bit RGB a PNG stores (and the viewer puts on screen): each channel clamped to [0, 1],
    /// scaled and rounded, no transfer curve.
    pub fn to_rgb8(&self) -> Vec<[u8; 3]> {
        self.pixels.iter().map(|p| [0, 1, 2].map(|c| (p[c].clamp(0.0, 1.0) * 255.0).round() as u8)).collect()
    }

    /// Reads a PNG or EXR written by [`save`](Self::save) or any other tool, and whether the file
    /// stores alpha (when not, alpha reads as 1 everywhere).
    pub fn load(path: &Path) -> Result<(Framebuffer, bool), ImageError> {
        let img = image::open(path).map_err(|e| ImageError { path: path.display().to_string(), msg: e.to_string() })?;
        let has_alpha = img.color().has_alpha();
        let float = img.to_rgba32f();
        let (width, height) = float.dimensions();
        Ok((Framebuffer { width, height, pixels: float.pixels().map(|p| p.0).collect() }, has_alpha))
    }

    /// True when every channel of every pixel is finite.
    pub fn all_finite(&self) -> bool {
        self.pixels.iter().all(|p| p.iter().all(|c| c.is_finite()))
    }
}
