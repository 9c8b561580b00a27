//! `bonvol render --distributed`: run under `mpirun`, each process renders its part of the volume
//! with the method asked for and rank 0 writes the composited image ([`bonvol::distributed`]).
//! Built only with the `mpi` feature; without it the flag says how to get it.

use super::render::{Method, RenderArgs};
use super::InputError;
use anyhow::Result;

pub fn run(a: &RenderArgs) -> Result<()> {
    if a.method == Method::Slicing {
        // Its slices are spaced from each part's own box, so the parts' slabs would not meet.
        return Err(InputError(
            "--distributed: slicing places its slices per part (seams where parts meet): use cpu, gpu or projection"
                .into(),
        )
        .into());
    }
    with_ranks(a)
}

#[cfg(not(feature = "mpi"))]
fn with_ranks(_: &RenderArgs) -> Result<()> {
    Err(InputError(
        "--distributed needs bonvol built with MPI: install Open MPI and libclang (apt: openmpi-bin libopenmpi-dev \
         libclang-dev), build with `cargo build --release --features mpi` and start it with mpirun"
            .into(),
    )
    .into())
}

#[cfg(feature = "mpi")]
fn with_ranks(a: &RenderArgs) -> Result<()> {
    use bonvol::distributed::comm::Communicator;
    let ranks = bonvol::distributed::mpi_ranks::MpiRanks::init()
        .ok_or_else(|| InputError("MPI was initialised already in this process".into()))?;
    let result = render_on(a, &ranks);
    match result {
        Err(e) if ranks.size() > 1 => {
            // The other ranks would wait for this one for ever: end them all.
            eprintln!("bonvol: error: rank {}: {}", ranks.rank(), super::one_line(&e));
            ranks.abort(i32::from(super::exit_code(&e)))
        }
        r => r,
    }
}

#[cfg(feature = "mpi")]
fn render_on(a: &RenderArgs, ranks: &bonvol::distributed::mpi_ranks::MpiRanks) -> Result<()> {
    use bonvol::distributed::DistributedError;
    use serde_json::json;
    let scene = a.scene.scene()?;
    let method = a.method()?;
    let mut renderers = bonvol::render::Renderers::new(super::render::gpu_options(a)?, a.threads);
    let mut draw = |p: &bonvol::prepared::Prepared| {
        let f = renderers.render(p, &method).map_err(|e| DistributedError::Render(Box::new(e)))?;
        Ok((f.image, f.counts, f.seconds))
    };
    let f = bonvol::distributed::render(&scene, ranks, &mut draw);
    for m in renderers.validation_messages() {
        eprintln!("bonvol: validation: {m}");
    }
    let f = f?;
    let Some(image) = &f.image else { return Ok(()) };
    image.save(&a.out)?;
    let c = &f.counts;
    let out = json!({
        "method": a.method.name(),
        "distributed": true,
        "ranks": f.ranks,
        "width": image.width,
        "height": image.height,
        "error_model": scene.selection.error_model.name(),
        "tolerance": scene.selection.tolerance,
        "predicted_rms": f.predicted_rms,
        "regions": c.regions,
        "constant": c.constant,
        "trilinear": c.trilinear,
        "cells": c.cells,
        "skipped": c.skipped,
        "drawn_cells": c.drawn_cells,
        "coarse_cells": c.coarse_cells,
        "segments": f.work.segments,
        "rays": f.work.rays,
        "seconds": f.seconds,
        "render_seconds": f.render_seconds,
        "wait_seconds": f.wait_seconds,
        "composite_seconds": f.composite_seconds,
        "tree_seconds": f.tree_seconds,
        "load_seconds": f.load_seconds,
        "peak_rss_bytes": bonvol::memory::peak_rss(),
        "out": a.out.display().to_string(),
        "data": f.label,
    });
    if a.json {
        println!("{out}");
    } else {
        eprintln!(
            "{}: {}x{} {} on {} ranks in {:.3} s ({:.3} s rays, {:.3} s waiting, {:.3} s compositing; +{:.3} s tree, {:.3} s load), {} regions -> {}",
            f.label,
            image.width,
            image.height,
            a.method.name(),
            f.ranks,
            f.seconds,
            f.render_seconds,
            f.wait_seconds,
            f.composite_seconds,
            f.tree_seconds,
            f.load_seconds,
            c.regions,
            a.out.display()
        );
    }
    Ok(())
}
