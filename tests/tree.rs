//! BON tree invariants: coverage, tiling, the closed-form node count, exact fits on exact data.

mod common;

use bonvol::tree::layout::bon_nodes_per_level;
use bonvol::tree::BonTree;
use bonvol::volume::synthetic::Synthetic;
use bonvol::volume::Volume;

fn synthetic(spec: &str) -> Volume {
    Synthetic::parse(spec).unwrap().generate().unwrap()
}

/// Every cell is covered by exactly one leaf (a level-0 node or a cell of a level-1 node), children
/// tile their parent, and no box leaves the data.
fn check_invariants(tree: &BonTree) {
    let [cx, cy, cz] = tree.cells().map(|c| c as usize);
    let mut cover = vec![0u8; cx * cy * cz];
    for (i, n) in tree.nodes().enumerate() {
        for a in 0..3 {
            assert!(n.lo()[a] < n.hi()[a] && n.hi()[a] <= tree.cells()[a], "node {i} {n:?} outside the data");
            assert_eq!(n.lo()[a] % (1 << n.level()), 0, "node {i} not aligned to its level");
        }
        match n.level() {
            0 => {
                assert_eq!(n.cell_count(), 1);
                cover[n.lo()[0] as usize + cx * (n.lo()[1] as usize + cy * n.lo()[2] as usize)] += 1;
            }
            1 => {
                for z in n.lo()[2]..n.hi()[2] {
                    for y in n.lo()[1]..n.hi()[1] {
                        for x in n.lo()[0]..n.hi()[0] {
                            cover[x as usize + cx * (y as usize + cy * z as usize)] += 1;
                        }
                    }
                }
            }
            _ => {
                let kids: Vec<_> = tree.children(i).map(|c| tree.node(c)).collect();
                assert!(kids.len() >= 2, "node {i} has a single child: chains must collapse");
                assert_eq!(
                    kids.iter().map(|k| k.cell_count()).sum::<u64>(),
                    n.cell_count(),
                    "children of {i} do not tile it"
                );
                for k in &kids {
                    assert!(k.level() < n.level());
                    for a in 0..3 {
                        assert!(k.lo()[a] >= n.lo()[a] && k.hi()[a] <= n.hi()[a], "child of {i} leaves its box");
                    }
                }
                // Disjoint: the cell counts add up and each child is inside, so overlaps would over-count.
            }
        }
    }
    assert!(cover.iter().all(|&c| c == 1), "some cell is covered {} times", cover.iter().find(|&&c| c != 1).unwrap());
}

fn check_formula(tree: &BonTree) {
    let want = bon_nodes_per_level(tree.cells());
    let got: Vec<u64> = tree.nodes_per_level().iter().map(|l| l.nodes).collect();
    assert_eq!(&got[1..], &want[1..], "nodes per level (levels ≥ 1) for cells {:?}", tree.cells());
}

#[test]
fn invariants_and_node_count_on_odd_dims() {
    for spec in ["odd:17x5x129", "constant:68x68x68", "step:3x2x2", "slab:33x9x2", "sphere:2x2x2", "sphere:5x70x3"] {
        let v = synthetic(spec);
        let tree = BonTree::build(&v, 0, None).unwrap();
        check_invariants(&tree);
        check_formula(&tree);
    }
}

#[test]
fn node_count_on_cthead_dims() {
    let v = bonvol::io::load(&common::dataset("cthead")).unwrap();
    let tree = BonTree::build(&v, 0, None).unwrap();
    check_formula(&tree);
    check_invariants(&tree);
    assert_eq!(tree.node_count(), 1_048_613);
    assert!(tree.bytes() < 16 * v.data().len(), "{} bytes for {} samples", tree.bytes(), v.data().len());
}

/// Fits are exact (≤ 1e−6 relative) at every node of data that is itself trilinear or linear.
#[test]
fn fits_are_exact_on_exact_data() {
    for spec in ["trilinear:33x17x9", "linear-ramp:20x31x12", "trilinear:2x2x2"] {
        let v = synthetic(spec);
        let tree = BonTree::build(&v, 0, None).unwrap();
        let s = tree.stats();
        let scale = s.min.abs().max(s.max.abs());
        let d = v.dims();
        for (n, f) in tree.nodes().zip((0..).map(|i| tree.fit(i))) {
            assert!(f.err_trilinear <= 1e-6 * scale, "{spec}: node {n:?} error {}", f.err_trilinear);
            for (c, &corner) in f.corners.iter().enumerate() {
                let x = if c & 1 != 0 { n.hi()[0] } else { n.lo()[0] } as usize;
                let y = if c & 2 != 0 { n.hi()[1] } else { n.lo()[1] } as usize;
                let z = if c & 4 != 0 { n.hi()[2] } else { n.lo()[2] } as usize;
                let want = v.data().get(x + d[0] * (y + d[1] * z));
                assert!((corner - want).abs() <= 1e-6 * scale, "{spec}: corner {c} {corner} vs {want}");
            }
        }
    }
}

/// Every seventh node's mean, range and constant fit's error against its samples (a level-1 node's
/// error as it is kept, rounded up to 16 bits).
#[test]
fn constant_fit_and_min_max_agree_with_the_samples() {
    let v = synthetic("hipip-like:19x23x17");
    let tree = BonTree::build(&v, 0, None).unwrap();
    let d = v.dims();
    for (n, f) in tree.nodes().zip((0..).map(|i| tree.fit(i))).step_by(7) {
        let mut vals = Vec::new();
        for z in n.lo()[2]..=n.hi()[2] {
            for y in n.lo()[1]..=n.hi()[1] {
                for x in n.lo()[0]..=n.hi()[0] {
                    vals.push(v.data().get(x as usize + d[0] * (y as usize + d[1] * z as usize)) as f64);
                }
            }
        }
        let mean = vals.iter().sum::<f64>() / vals.len() as f64;
        let rms = (vals.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / vals.len() as f64).sqrt();
        assert!((f.mean as f64 - mean).abs() < 1e-6);
        if n.level() >= 2 {
            assert!((f.err_constant as f64 - rms).abs() < 1e-6);
        } else {
            // Kept in 16 bits, rounded up: never below the error, at most 2⁻⁷ above.
            let e = f.err_constant as f64;
            assert!(e >= rms - 1e-6 && e <= rms * (1.0 + 1.0 / 128.0) + 1e-6, "{e} against {rms}");
        }
        assert_eq!(f.min as f64, vals.iter().cloned().fold(f64::INFINITY, f64::min));
        assert_eq!(f.max as f64, vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    }
}

#[test]
fn time_steps_build_separately() {
    let v = bonvol::io::load(&common::dataset("fmri_example4d")).unwrap();
    let t0 = BonTree::build(&v, 0, None).unwrap();
    let t1 = BonTree::build(&v, 1, None).unwrap();
    assert_eq!(t1.time_step(), 1);
    assert_ne!(t0.fit(0).mean, t1.fit(0).mean);
    assert!(BonTree::build(&v, 2, None).is_err());
}
