//! `bonvol compare A B`: RMS, max and PSNR between two saved framebuffers (EXR for exact values).

use anyhow::Result;
use bonvol::compare::{compare, diff_image};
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
    let (fa, fb) = (Framebuffer::load(&a.a)?, Framebuffer::load(&a.b)?);
    let m = compare(&fa, &fb).map_err(|e| super::InputError(e.to_string()))?;
    if let Some(d) = &a.diff {
        diff_image(&fa, &fb, m.max as f32).map_err(|e| super::InputError(e.to_string()))?.save(d)?;
    }
    if a.json {
        println!("{}", serde_json::to_string(&m)?);
    } else {
        println!("rms {:.6}  max {:.6}  psnr {:.2} dB", m.rms, m.max, m.psnr);
    }
    Ok(())
}
