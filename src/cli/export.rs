//! `bonvol export`: a volume from any source written as raw samples and a descriptor toml, which
//! bonvol then reads in place (memory-mapped) when it is large.

use super::{InputError, SourceArgs};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ExportArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// The descriptor to write (`.toml`); the raw file goes beside it, named NAME_XxYxZ_TYPE.raw.
    #[arg(long, value_name = "FILE.toml")]
    out: PathBuf,
}

pub fn run(a: &ExportArgs) -> Result<()> {
    if a.out.extension().and_then(|e| e.to_str()) != Some("toml") {
        return Err(InputError(format!("--out {}: name the descriptor to write, a .toml file", a.out.display())).into());
    }
    let (volume, label) = a.source.load()?;
    let raw = bonvol::io::raw::export(&volume, &a.out).with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!("{label} -> {} ({} samples) and {}", raw.display(), volume.data().len(), a.out.display());
    Ok(())
}
