//! `bonvol compare A B`: RMS, max and PSNR between two saved framebuffers (EXR for exact values;
//! colour only, and said so, when one of them has no alpha, as a PNG has not).

use anyhow::Result;
use bonvol::compare::{compare, compare_colour, diff_image};
use bonvol::framebuffer::Framebuffer;
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CompareArgs {
    pub a: PathBuf,
    pub b: PathBuf,
    /// Write a false-colour image of the differences (white = the largest difference).
    #[arg(long, value_name = "FILE.png")]
    pub diff: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run(a: &CompareArgs) -> Result<()> {
    let ((fa, alpha_a), (fb, alpha_b)) = (Framebuffer::load(&a.a)?, Framebuffer::load(&a.b)?);
    // A PNG has no alpha (it reads back as 1), so against it only colour is comparable.
    let colour_only = !(alpha_a && alpha_b);
    let m = if colour_only { compare_colour(&fa, &fb) } else { compare(&fa, &fb) }
        .map_err(|e| super::InputError(e.to_string()))?;
    if let Some(d) = &a.diff {
        diff_image(&fa, &fb, m.max as f32).map_err(|e| super::InputError(e.to_string()))?.save(d)?;
    }
    if a.json {
        let mut v = serde_json::to_value(m)?;
        v["channels"] = if colour_only { "rgb" } else { "rgba" }.into();
        println!("{v}");
    } else {
        let which = if colour_only { "  (colour only: no alpha in one image)" } else { "" };
        println!("rms {:.6}  max {:.6}  psnr {:.2} dB{which}", m.rms, m.max, m.psnr);
    }
    Ok(())
}
