//! The optical error model and its image-space target (`selection.max_error`): the predicted image
//! RMS bounds the measured one on every shared dataset, the selection is monotone in the target,
//! coarse regions cost one segment, the exact image is unchanged, and the paper's rule still selects
//! what it always did.

mod common;

use bonvol::compare::compare;
use bonvol::cpu::{render, CpuMethod};
use bonvol::framebuffer::Framebuffer;
use bonvol::scene::{Prepared, Scene};
use bonvol::selection::{Decision, Selection, SelectionParams};
use bonvol::tree::BonTree;

/// Every shared volume the readers load, but `dicom_pcir`'s: its CT series (16×16×5) and dose grid
/// (10×10×15) are too small for any region to be drawn coarser at these targets.
const DATASETS: [&str; 17] = [
    "anatomical_be",
    "blunt_fin",
    "bucky",
    "cthead",
    "embryo",
    "fmri_example4d",
    "frog",
    "fuel",
    "head_mr",
    "headsq",
    "hipip",
    "hydrogen_atom",
    "hydrogen_orbital",
    "marschner_lobb",
    "neghip",
    "nucleon",
    "silicium",
];

fn data_scene(name: &str, size: u32) -> Scene {
    let mut s = Scene::default();
    s.data.dataset = Some(common::dataset(name).display().to_string());
    s.image.width = size;
    s.image.height = size;
    s
}

fn image(p: &Prepared) -> Framebuffer {
    render(p, CpuMethod::Tree, None).0
}

/// Measured RMS against the exact image ≤ predicted ≤ target, at every target, on every dataset
/// (the default transfer function) and on the preset scenes (their sharp ones, shaded too); and every
/// target really coarsens the selection.
#[test]
fn measured_error_stays_within_the_target() {
    let mut scenes: Vec<(String, Scene)> = DATASETS.iter().map(|d| (d.to_string(), data_scene(d, 96))).collect();
    for name in ["neghip", "hipip", "cthead-bone"] {
        scenes.push((name.into(), common::preset(name, 96)));
    }
    let mut shaded = common::preset("hipip", 96);
    shaded.shading.enabled = true;
    scenes.push(("hipip shaded".into(), shaded));
    let mut failures = Vec::new();
    for (what, scene) in &scenes {
        let mut p = scene.reference().prepare().unwrap_or_else(|e| panic!("{what}: {e}"));
        let exact = image(&p);
        let exact_coarse = p.selection.counts().coarse_cells;
        for target in [0.001, 0.003, 0.01] {
            let mut spec = p.scene.selection.clone();
            spec.use_optical_target(target);
            p.set_selection(spec);
            let predicted = p.selection.predicted_rms().unwrap();
            let measured = compare(&exact, &image(&p)).unwrap().rms;
            let c = p.selection.counts();
            eprintln!(
                "{what} E = {target}: measured {measured:.2e} predicted {predicted:.2e}, {:.0} % coarse, {} regions",
                100.0 * c.coarse_cells as f64 / c.drawn_cells.max(1) as f64,
                c.regions
            );
            if c.coarse_cells <= exact_coarse {
                failures.push(format!("{what} E = {target}: the selection is no coarser than the exact one"));
            }
            if predicted > target as f64 * (1.0 + 1e-6) || measured > predicted {
                failures.push(format!("{what} E = {target}: measured {measured:.2e}, predicted {predicted:.2e}"));
            }
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// How far down the tree a decision goes: a looser target must never go further.
fn depth(d: Decision) -> u8 {
    match d {
        Decision::Unreached | Decision::Empty | Decision::Clipped | Decision::Cell => 0,
        Decision::Constant => 1,
        Decision::Trilinear => 2,
        Decision::Descend => 3,
    }
}

#[test]
fn a_looser_target_never_draws_finer() {
    for name in ["neghip", "cthead-bone"] {
        let mut p = common::preset(name, 64).prepare().unwrap();
        let mut previous: Option<Vec<Decision>> = None;
        let mut previous_rms = f64::INFINITY;
        for target in [1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001, 1e-4, 0.0] {
            let mut spec = p.scene.selection.clone();
            spec.use_optical_target(target);
            p.set_selection(spec);
            let d = p.selection.decisions().to_vec();
            if let Some(looser) = &previous {
                let coarser =
                    looser.iter().zip(&d).filter(|(l, t)| depth(**l) > depth(**t) && **t != Decision::Unreached);
                assert_eq!(coarser.count(), 0, "{name}: E = {target} draws coarser than a looser target");
                assert!(
                    d.iter().zip(looser).any(|(t, l)| t != l) || target == 0.0,
                    "{name}: E = {target} changed nothing"
                );
            }
            let rms = p.selection.predicted_rms().unwrap();
            assert!(rms <= previous_rms, "{name}: predicted {rms} rose above {previous_rms} at E = {target}");
            previous_rms = rms;
            previous = Some(d);
        }
        assert_eq!(previous_rms, 0.0, "{name}: E = 0 predicts no error");
    }
}

/// At E = 0 only regions whose error the transfer function cannot show are coarse: the image is the
/// exact one (to rounding), shaded or not.
#[test]
fn a_zero_target_keeps_the_exact_image() {
    for (name, shaded) in [("neghip", false), ("hipip", true), ("cthead-bone", false)] {
        let mut s = common::preset(name, 64);
        s.shading.enabled = shaded;
        // The reference's integrator and termination, with the optical rule instead of the paper's.
        let mut s = s.reference();
        let exact = image(&s.prepare().unwrap());
        s.selection.use_optical_target(0.0);
        let m = compare(&exact, &image(&s.prepare().unwrap())).unwrap();
        assert!(m.rms < 1e-6 && m.max < 1e-5, "{name}: rms {} max {}", m.rms, m.max);
    }
}

/// A region drawn with its model is one segment per ray: with the whole volume one region, every ray
/// that hits it integrates exactly one segment and enters no cell.
#[test]
fn a_coarse_region_is_one_segment() {
    let mut s = common::preset("neghip", 64);
    s.selection.use_optical_target(1.0);
    let p = s.prepare().unwrap();
    assert_eq!(p.selection.counts().regions, 1);
    let (_, counts, _) = render(&p, CpuMethod::Tree, None);
    assert!(counts.segments > 0 && counts.segments <= counts.rays, "{counts:?}");
    assert_eq!(counts.cells, 0, "{counts:?}");
}

/// `error_model = "paper"` selects exactly what the paper's rule selected before the optical model
/// (counts measured on main before the change: with the scenes' transfer functions, and as `bonvol
/// info` selects, with no transfer function). Since the level-1 nodes keep their errors in 16 bits
/// rounded up (`tree::narrow`), two of neghip's at τ = 0.7, whose trilinear error lies within that
/// rounding under the bound, are refined into their cells: 91 904 cells and 288 trilinear regions
/// before, 91 920 and 286 after — the rule unchanged, its input never below the error.
#[test]
fn the_paper_rule_is_unchanged() {
    for (name, tolerance, regions) in [("neghip", 0.0, 61_201), ("neghip", 0.1, 61_201), ("hipip", 0.1, 52_962)] {
        let mut s = common::preset(name, 16);
        s.selection.use_paper_rule(tolerance);
        let c = s.prepare().unwrap().selection.counts().clone();
        assert_eq!(c.regions, regions, "{name} τ = {tolerance}: {c:?}");
    }
    let v = bonvol::io::load(&common::dataset("neghip")).unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    let params = SelectionParams { tolerance: 0.7, ..Default::default() };
    let c = Selection::new(&tree, v.frame(0).unwrap(), v.dims(), params).counts().clone();
    assert_eq!((c.cells, c.constant, c.trilinear), (91_920, 1_864, 286), "{c:?}");
}
