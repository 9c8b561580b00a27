//! `bonvol info`: the volume's statistics, its tree, and optionally a selection's region counts.

use super::{load_importance, InputError, SourceArgs};
use anyhow::Result;
use bonvol::selection::{Selection, SelectionParams};
use bonvol::tree::BonTree;
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct InfoArgs {
    #[command(flatten)]
    source: SourceArgs,
    /// Selection tolerance as a fraction of the data's standard deviation (0.15 = 15 %).
    #[arg(long, allow_negative_numbers = true)]
    tolerance: Option<f32>,
    /// Importance function file (TOML: points = [[value, weight], ...]); the selection then uses the
    /// importance-weighted errors.
    #[arg(long, value_name = "FILE")]
    importance: Option<PathBuf>,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &InfoArgs) -> Result<()> {
    if let Some(t) = a.tolerance {
        if !t.is_finite() || t < 0.0 {
            return Err(InputError(format!("--tolerance {t}: must be a finite number ≥ 0")).into());
        }
    }
    let importance = load_importance(&a.importance)?;
    let series = a.source.dicom_series()?;
    if let Some(list) = series.as_ref().filter(|l| l.len() > 1 && a.source.series.is_none()) {
        // Several series and none chosen: what is here, so the user can pick one.
        if a.json {
            println!("{}", json!({ "series": list }));
        } else {
            print_series(list);
            println!("(several series: pick one with --series UID)");
        }
        return Ok(());
    }
    let (volume, label) = a.source.load()?;
    let tree = BonTree::build(&volume, a.source.time_step, importance.as_ref())?;
    let stats = tree.stats();
    let samples = volume.dims().iter().product::<usize>();
    let selection = a.tolerance.map(|tolerance| {
        let start = Instant::now();
        let params = SelectionParams { tolerance, use_importance: importance.is_some(), ..Default::default() };
        let frame = volume.frame(a.source.time_step).expect("time step checked by the tree build");
        let sel = Selection::new(&tree, frame, volume.dims(), params);
        (sel, start.elapsed().as_secs_f64())
    });
    let memory_estimate = if volume.is_mapped() {
        bonvol::memory::needed_in_place(volume.dims())
    } else {
        bonvol::memory::needed(volume.dims(), volume.time_steps(), volume.voxel_type().size())
    };
    let out = json!({
        "source": label,
        "dims": volume.dims(),
        "time_steps": volume.time_steps(),
        "time_step": a.source.time_step,
        "spacing": volume.spacing(),
        "voxel_type": volume.voxel_type().name(),
        // Whether the file placed the volume in the patient (its samples are then on the LPS axes).
        "patient_oriented": volume.patient_axes().is_some(),
        "min": stats.min,
        "max": stats.max,
        "mean": stats.mean,
        "std": stats.std,
        "cells": tree.cells().iter().map(|&c| c as u64).product::<u64>(),
        "nodes": tree.node_count(),
        "bytes": tree.bytes(),
        "bytes_per_sample": tree.bytes() as f64 / samples as f64,
        // What rendering holds per sample of the rendered step: its samples as stored plus the tree.
        "sample_bytes": volume.frame(a.source.time_step)?.bytes_per_sample(),
        "total_bytes_per_sample": (volume.frame(a.source.time_step)?.bytes() + tree.bytes()) as f64
            / samples as f64,
        "build_seconds": tree.build_seconds(),
        // Read in place from the file (memory-mapped) rather than copied.
        "samples_mapped": volume.is_mapped(),
        "scratch_peak_bytes": bonvol::scratch_heap::mapped_bytes().1,
        "peak_rss_bytes": bonvol::memory::peak_rss(),
        // What the check before loading estimated (samples, octree, file bytes; bonvol::memory).
        "memory_estimate_bytes": memory_estimate,
        "levels": tree.nodes_per_level(),
        "series": series,
        "selection": selection.as_ref().map(|(s, secs)| {
            let c = s.counts();
            json!({
                "tolerance": s.params().tolerance,
                "importance": s.params().use_importance,
                "regions": c.regions,
                "constant": c.constant,
                "trilinear": c.trilinear,
                "cells": c.cells,
                "skipped": c.skipped,
                "by_level": c.by_level,
                "seconds": secs,
            })
        }),
    });
    if a.json {
        println!("{out}");
        return Ok(());
    }
    println!("source       {label}");
    if let Some(list) = &series {
        print_series(list);
    }
    println!(
        "dims         {:?} x {} time step(s), spacing {:?}, {}",
        volume.dims(),
        volume.time_steps(),
        volume.spacing(),
        volume.voxel_type()
    );
    println!(
        "orientation  {}",
        if volume.patient_axes().is_some() {
            "from the file: x, y, z reordered to run toward the patient's left, back and head"
        } else {
            "none in the file: x, y, z as stored"
        }
    );
    println!("values       min {} max {} mean {:.6} std {:.6}", stats.min, stats.max, stats.mean, stats.std);
    if volume.is_mapped() {
        println!("samples      read in place from the file (memory-mapped), {}", volume.voxel_type());
    }
    println!(
        "tree         {} nodes, {:.1} MiB ({:.2} bytes/sample; with the samples as held {:.2}), built in {:.3} s",
        tree.node_count(),
        tree.bytes() as f64 / (1 << 20) as f64,
        tree.bytes() as f64 / samples as f64,
        tree.bytes() as f64 / samples as f64 + volume.frame(a.source.time_step)?.bytes_per_sample() as f64,
        tree.build_seconds()
    );
    for l in tree.nodes_per_level().iter().rev() {
        println!("  level {:2}   {} nodes", l.level, l.nodes);
    }
    println!(
        "memory       about {} to hold and render (checked before loading)",
        bonvol::memory::human(memory_estimate)
    );
    if let Some(dir) = bonvol::scratch_heap::folder() {
        let peak = bonvol::scratch_heap::mapped_bytes().1;
        println!("out of core  {} at most in scratch files in {}", bonvol::memory::human(peak), dir.display());
    }
    if let Some((s, secs)) = &selection {
        let c = s.counts();
        println!(
            "selection    tolerance {} importance {}: {} regions ({} constant, {} trilinear, {} cells), {} skipped, {:.3} s",
            s.params().tolerance,
            if s.params().use_importance { "on" } else { "off" },
            c.regions,
            c.constant,
            c.trilinear,
            c.cells,
            c.skipped,
            secs
        );
        for l in c.by_level.iter().rev().filter(|l| l.constant + l.trilinear + l.cells + l.skipped > 0) {
            println!(
                "  level {:2}   {} constant, {} trilinear, {} cells, {} skipped",
                l.level, l.constant, l.trilinear, l.cells, l.skipped
            );
        }
    }
    Ok(())
}

/// The DICOM series found, one line each.
fn print_series(list: &[bonvol::io::SeriesSummary]) {
    for s in list {
        println!("series       {s}, {} file(s)", s.images);
    }
}
