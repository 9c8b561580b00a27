//! Selection with controlled error: monotone in τ, exact data drawn as the root, σ = 0 and zero
//! importance handled, skipping and front-to-back order.

mod common;

use bonvol::piecewise::{PiecewiseLinear, ZeroTable};
use bonvol::selection::{ClipBox, Decision, Region, Selection, SelectionParams, ViewOrder};
use bonvol::tree::BonTree;
use bonvol::volume::synthetic::Synthetic;
use bonvol::volume::Volume;
use glam::Vec3;

fn select(v: &Volume, tree: &BonTree, params: SelectionParams) -> Selection {
    Selection::new(tree, v.frame(tree.time_step()).unwrap(), v.dims(), params)
}

fn tol(t: f32, use_importance: bool) -> SelectionParams {
    SelectionParams { tolerance: t, use_importance, ..Default::default() }
}

fn assert_monotone(v: &Volume, importance: Option<&PiecewiseLinear>, what: &str) {
    let tree = BonTree::build(v, 0, importance).unwrap();
    let mut last = u64::MAX;
    for t in [0.0, 0.01, 0.05, 0.1, 0.15, 0.3, 0.7, 1.0, 3.0] {
        let n = select(v, &tree, tol(t, importance.is_some())).counts().regions;
        assert!(n <= last, "{what}: {n} regions at τ = {t}, {last} before");
        last = n;
    }
    assert!(last < select(v, &tree, tol(0.0, importance.is_some())).counts().regions, "{what}: τ changes nothing");
}

#[test]
fn monotone_in_tolerance_on_neghip_and_cthead() {
    let neghip = bonvol::io::load(&common::dataset("neghip")).unwrap();
    assert_monotone(&neghip, None, "neghip");
    let low = PiecewiseLinear::non_negative(vec![[0.0, 0.1], [40.0, 0.1], [80.0, 1.0]]).unwrap();
    assert_monotone(&neghip, Some(&low), "neghip with importance");
    let cthead = bonvol::io::load(&common::dataset("cthead")).unwrap();
    let air = PiecewiseLinear::non_negative(vec![[0.0, 0.0], [300.0, 0.0], [600.0, 0.3], [1100.0, 1.0]]).unwrap();
    assert_monotone(&cthead, None, "cthead");
    assert_monotone(&cthead, Some(&air), "cthead with importance");
}

#[test]
fn exact_data_selects_the_root_at_zero_tolerance() {
    for spec in ["trilinear:40x20x10", "linear-ramp:17x5x129", "constant:16x16x16"] {
        let v = Synthetic::parse(spec).unwrap().generate().unwrap();
        let tree = BonTree::build(&v, 0, None).unwrap();
        let s = select(&v, &tree, tol(0.0, false));
        assert_eq!(s.counts().regions, 1, "{spec}");
        assert!(matches!(s.decisions()[0], Decision::Constant | Decision::Trilinear), "{spec}");
    }
    // σ = 0: the constant model, no NaN anywhere.
    let v = Synthetic::parse("constant:9x9x9").unwrap().generate().unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    assert_eq!(tree.stats().std, 0.0);
    assert!((0..tree.node_count()).map(|i| tree.fit(i)).all(|f| f
        .corners
        .iter()
        .chain([&f.err_trilinear, &f.werr_constant])
        .all(|x| x.is_finite())));
    assert_eq!(select(&v, &tree, tol(0.5, false)).decisions()[0], Decision::Constant);
}

#[test]
fn zero_importance_everywhere_selects_the_root() {
    let v = Synthetic::parse("hipip-like:33").unwrap().generate().unwrap();
    let zero = PiecewiseLinear::constant(0.0);
    let tree = BonTree::build(&v, 0, Some(&zero)).unwrap();
    let s = select(&v, &tree, tol(0.0, true));
    assert_eq!(s.counts().regions, 1);
    assert_eq!(s.decisions()[0], Decision::Constant);
    // Without importance the same tolerance refines.
    assert!(select(&v, &tree, tol(0.0, false)).counts().regions > 1000);
}

#[test]
fn transparent_and_clipped_regions_are_skipped() {
    let v = Synthetic::parse("sphere:33").unwrap().generate().unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    let all = select(&v, &tree, tol(0.0, false));
    // Opacity only above 0.5: the shell outside radius 0.5 is invisible.
    let opacity = PiecewiseLinear::non_negative(vec![[0.5, 0.0], [0.6, 1.0]]).unwrap();
    let vis = select(&v, &tree, SelectionParams { opacity: Some(ZeroTable::of(&opacity)), ..tol(0.0, false) });
    assert!(vis.counts().skipped > 0 && vis.counts().regions < all.counts().regions);
    // Every drawn region really has some opacity, and every cell with some is drawn.
    let frame = v.frame(0).unwrap();
    let mut drawn_cells = 0u64;
    vis.visit_front_to_back(&tree, frame, v.dims(), ViewOrder::Direction(Vec3::new(0.3, -0.5, 0.8)), |r| match r {
        Region::Cell { cell } => {
            assert!(!vis.skips_cell(cell, frame, v.dims()));
            drawn_cells += 1;
        }
        Region::Node { index, .. } => {
            let f = tree.fit(index as usize);
            assert!(opacity.max_over(f.min, f.max) > 0.0);
        }
    });
    assert_eq!(drawn_cells, vis.counts().cells);
    // A clip box around one octant keeps about an eighth.
    let clip = ClipBox { lo: [0.0; 3], hi: [15.5; 3] };
    let clipped = select(&v, &tree, SelectionParams { clip: Some(clip), ..tol(0.0, false) });
    let ratio = clipped.counts().regions as f64 / all.counts().regions as f64;
    assert!((0.1..0.2).contains(&ratio), "clipped ratio {ratio}");
}

/// The selection's bit per drawn cell is set for exactly the cells it draws one by one (what the
/// CPU ray caster's cell walk skips by), with a transfer function, a clip box, and dims that leave
/// lone cells.
#[test]
fn drawn_cells_are_the_cells_drawn() {
    let opacity = PiecewiseLinear::non_negative(vec![[0.5, 0.0], [0.6, 1.0]]).unwrap();
    let clip = ClipBox { lo: [2.5, 0.0, 1.0], hi: [15.5, 14.0, 30.0] };
    for (spec, clip) in [("sphere:33", None), ("sphere:33", Some(clip)), ("hipip-like:21x18x25", Some(clip))] {
        let v = Synthetic::parse(spec).unwrap().generate().unwrap();
        let tree = BonTree::build(&v, 0, None).unwrap();
        let s = select(&v, &tree, SelectionParams { opacity: Some(ZeroTable::of(&opacity)), clip, ..tol(0.0, false) });
        let frame = v.frame(0).unwrap();
        let mut cells = 0;
        s.visit_front_to_back(&tree, frame, v.dims(), ViewOrder::Direction(Vec3::ONE), |r| {
            if let Region::Cell { cell } = r {
                // The index by hand, not by `DrawnCells::index_of`: the test pins the layout.
                let [nx, ny, _] = v.dims();
                let index = cell[0] as usize + nx * (cell[1] as usize + ny * cell[2] as usize);
                assert!(s.drawn_cells().contains(index), "{spec}: cell {cell:?} drawn, its bit clear");
                cells += 1;
            }
        });
        assert!(cells > 0 && cells == s.counts().cells, "{spec}: {cells} cells visited");
        assert_eq!(s.drawn_cells().count(), cells, "{spec}: bits set beyond the cells drawn");
    }
}

/// Regions come front to back: along the view direction, no drawn region is entirely behind a later one.
#[test]
fn front_to_back_order_is_valid() {
    let v = Synthetic::parse("hipip-like:21x18x25").unwrap().generate().unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    let s = select(&v, &tree, tol(0.05, false));
    let frame = v.frame(0).unwrap();
    let boxes = |order: ViewOrder| {
        let mut out = Vec::new();
        s.visit_front_to_back(&tree, frame, v.dims(), order, |r| {
            out.push(match r {
                Region::Cell { cell } => (cell.map(|c| c as f32), cell.map(|c| c as f32 + 1.0)),
                Region::Node { index, .. } => {
                    let n = tree.node(index as usize);
                    (n.lo().map(|c| c as f32), n.hi().map(|c| c as f32))
                }
            })
        });
        out
    };
    for d in [Vec3::new(1.0, 0.2, -0.3), Vec3::new(-0.1, -1.0, 0.5), Vec3::new(0.0, 0.0, 1.0)] {
        let b = boxes(ViewOrder::Direction(d));
        assert_eq!(b.len() as u64, s.counts().regions);
        // For boxes that touch or are separated along one axis only, the earlier must be on the near side.
        for i in 0..b.len() {
            for j in i + 1..b.len().min(i + 400) {
                let (a, c) = (b[i], b[j]);
                for ax in 0..3 {
                    let others_overlap = (0..3).filter(|&o| o != ax).all(|o| a.0[o] < c.1[o] && c.0[o] < a.1[o]);
                    if others_overlap {
                        if d[ax] > 0.0 {
                            assert!(a.0[ax] < c.1[ax], "box {i} behind box {j} along axis {ax}");
                        } else if d[ax] < 0.0 {
                            assert!(a.1[ax] > c.0[ax], "box {i} behind box {j} along axis {ax}");
                        }
                    }
                }
            }
        }
    }
    // An eye at the centre: the first region contains (or touches) the eye.
    let centre = Vec3::new(10.0, 8.5, 12.0);
    let b = boxes(ViewOrder::Eye(centre));
    let (lo, hi) = b[0];
    assert!((0..3).all(|a| lo[a] <= centre[a] && centre[a] <= hi[a]), "first box {lo:?}..{hi:?}");
}

/// `drawn_by_cells` is what a walk of the subtree finds: no constant or trilinear region below, on
/// a selection that has both kinds of subtree at the levels the CPU ray caster walks cell by cell.
#[test]
fn drawn_by_cells_matches_the_subtree() {
    let v = bonvol::io::load(&common::dataset("neghip")).unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    let s = select(&v, &tree, tol(0.15, false));
    fn coarse_below(tree: &BonTree, s: &Selection, i: usize) -> bool {
        match s.decisions()[i] {
            Decision::Constant | Decision::Trilinear => true,
            Decision::Descend => tree.children(i).any(|c| coarse_below(tree, s, c)),
            _ => false,
        }
    }
    let (mut by_cells, mut mixed) = (0, 0);
    for (i, n) in tree.nodes().enumerate() {
        let want = !coarse_below(&tree, &s, i);
        assert_eq!(s.drawn_by_cells(i), want, "node {i} at level {}", n.level());
        if (2..=3).contains(&n.level()) && s.decisions()[i] == Decision::Descend {
            if want {
                by_cells += 1;
            } else {
                mixed += 1;
            }
        }
    }
    assert!(by_cells > 0 && mixed > 0, "{by_cells} refined subtrees drawn by cells, {mixed} with coarse regions");
}
