//! `bonvol view`: the windowed viewer (see `bonvol::viewer`; the controls are in `--help`).

use super::render::{Method, SceneArgs};
use super::InputError;
use anyhow::Result;
use bonvol::viewer::{self, controls, ViewerOptions};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
#[command(after_help = controls_help())]
pub struct ViewArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The method shown first.
    #[arg(long, value_enum, default_value = "cpu")]
    pub method: Method,
    /// A file of scripted input, one step per line: key K, drag DX DY, wheel N, resize W H, wait MS,
    /// touch PATH, quit.
    #[arg(long, value_name = "FILE")]
    pub script: Option<PathBuf>,
    /// Where S saves framebuffers (bonvol-view-NNN.png, .exr and the scene as .toml).
    #[arg(long, value_name = "DIR", default_value = ".")]
    pub save_dir: PathBuf,
}

fn controls_help() -> String {
    format!("Controls:\n{}", controls::help())
}

pub fn run(a: &ViewArgs) -> Result<()> {
    let mut scene = a.scene.scene()?;
    if a.scene.size.is_none() {
        (scene.image.width, scene.image.height) = (640, 480);
    }
    let script = match &a.script {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| InputError(format!("cannot read the script {}: {e}", path.display())))?;
            controls::parse_script(&text).map_err(|e| InputError(format!("{}: {e}", path.display())))?
        }
        None => Vec::new(),
    };
    let name = a.method.name();
    let method = bonvol::render::Method::NAMES.iter().position(|m| *m == name).expect("every method is listed");
    // Check the scene loads before opening a window, so bad input is an input error.
    scene.prepare()?;
    let opts = ViewerOptions {
        scene,
        method,
        script,
        save_dir: a.save_dir.clone(),
        gpu: bonvol::gpu::ContextOptions::from_env(),
    };
    viewer::run(opts)?;
    Ok(())
}
