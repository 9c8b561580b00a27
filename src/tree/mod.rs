//! The branch-on-need (BON) octree over one time step of a volume (paper §2; Wilhelms & Van Gelder).
//!
//! [`BonTree`] owns the nodes, breadth first with children contiguous. A [`BonNode`] is a box of
//! cells (12 bytes; level and split axes follow from the box); the tree keeps the boxes of the root
//! and of the nodes of level 2 and up — the only ones with node children, one in eight — with the
//! index of their first child, and works any other's out from its parent's ([`BonTree::node`]).
//! Cells are the leaves and are not stored: the children of a level-1 node are its cells, modelled
//! exactly by their 8 samples (a lone cell under a higher node is stored as a level-0 node). Each
//! node has a [`NodeFit`] (trilinear fit as 8 corner values, mean, min/max, RMS errors plain and
//! importance-weighted; `#[repr(C)]`, the GPU renderers upload it as it is), which [`BonTree::fit`]
//! returns. Only nodes of level 2 and up keep theirs; the rest — seven in eight of all nodes, a box
//! of at most 2×2×2 cells — keep only their two fit errors, 16 bits each and rounded up
//! ([`narrow`]). Their range (with the errors, the [`NodeErrors`] the selection decides on)
//! is read, and their model refitted, from their at most 27 samples, which the tree shares with its
//! volume, when asked. Kept, those fits took 9 of the 13.7 bytes per sample the tree needed, and
//! their ranges another byte. A refit costs about 100 ns, about five times reading the record; only
//! the optical rule's trilinear bound and the regions a selection draws ask for one (the selection
//! keeps those); a range is one pass over the samples.
//!
//! The split rule is in [`layout`], the fits in [`fit`]. Without importance, fits are computed
//! bottom-up from the children's moments ([`bottom_up`]), a breadth-first layer at a time in
//! parallel; with importance each node reads its own samples (in parallel too).

mod bottom_up;
pub(crate) mod fit;
pub mod layout;
pub(crate) mod narrow;
mod subset;

pub(crate) use subset::NodeSubset;

use crate::piecewise::PiecewiseLinear;
use crate::volume::{Sample, SampleSlice, Samples, Stats, Volume, VolumeError};
use crate::with_samples;
use rayon::prelude::*;
use std::time::Instant;

/// A node's box (12 bytes): its level, split axes and children's boxes follow from it, and the tree
/// knows where its children are ([`BonTree::first_child`]). Cell indices fit `u16`:
/// [`crate::volume`] refuses an axis of more than [`MAX_AXIS`] samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BonNode {
    lo: [u16; 3],
    hi: [u16; 3],
}

/// Nodes per block of the parent search's starting points ([`BonTree::node`]): a block holds the
/// children of a few parents (each has 2 to 8), so the search steps over a few.
const PARENT_BLOCK: usize = 32;

/// Per block of [`PARENT_BLOCK`] nodes, the slot (among the nodes with node children) of its first
/// node's parent: the last whose first child is at or before it.
fn parent_hints(count: usize, first_children: &[u32]) -> Vec<u32> {
    let mut p = 0;
    (0..count.div_ceil(PARENT_BLOCK))
        .map(|b| {
            while first_children.get(p + 1).is_some_and(|&c| c as usize <= b * PARENT_BLOCK) {
                p += 1;
            }
            p as u32
        })
        .collect()
}

/// The most samples along one axis (cell indices are then `u16`).
pub const MAX_AXIS: usize = 1 << 16;

impl BonNode {
    /// The node over cells `[lo, hi)` (every axis below [`MAX_AXIS`]).
    pub(crate) fn new(lo: [u32; 3], hi: [u32; 3]) -> BonNode {
        BonNode { lo: lo.map(|v| v as u16), hi: hi.map(|v| v as u16) }
    }

    /// First cell of the box (inclusive).
    #[inline]
    pub fn lo(&self) -> [u32; 3] {
        self.lo.map(u32::from)
    }

    /// One past the last cell of the box.
    #[inline]
    pub fn hi(&self) -> [u32; 3] {
        self.hi.map(u32::from)
    }

    /// The level: 0 for a single cell, 1 when the children are cells. The box is aligned to
    /// `2^level` and splits at `2^(level−1)`; a node keeps the lowest level its box has
    /// ([`layout`]), which is the smallest `L` with `2^L` ≥ its longest side.
    #[inline]
    pub fn level(&self) -> u32 {
        let longest = (0..3).map(|a| u32::from(self.hi[a] - self.lo[a])).max().unwrap_or(1).max(1);
        32 - (longest - 1).leading_zeros()
    }

    /// Bit `a` set when the node splits along axis `a`: its side there is longer than half its
    /// level's.
    #[inline]
    pub fn split_mask(&self) -> u32 {
        let level = self.level();
        if level == 0 {
            return 0;
        }
        (0..3).fold(0, |m, a| m | (u32::from(u32::from(self.hi[a] - self.lo[a]) > 1 << (level - 1)) << a))
    }

    /// Number of children (nodes, or cells for level 1); 0 for a cell.
    pub fn child_count(&self) -> usize {
        if self.level() == 0 {
            0
        } else {
            1 << self.split_mask().count_ones()
        }
    }

    /// Cells in the box.
    pub fn cell_count(&self) -> u64 {
        (0..3).map(|a| (self.hi[a] - self.lo[a]) as u64).product()
    }

    /// Whether the tree keeps this node's fit (level 2 and up) rather than refitting it.
    #[inline]
    pub(crate) fn keeps_fit(&self) -> bool {
        self.level() >= 2
    }
}

/// A node's models and errors (64 bytes, `std430`-compatible).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeFit {
    /// The least-squares trilinear fit at the box's corners; corner `i` is at x-high if bit 0, y-high
    /// if bit 1, z-high if bit 2 (the order cells use).
    pub corners: [f32; 8],
    /// The constant fit: the mean of the samples.
    pub mean: f32,
    pub min: f32,
    pub max: f32,
    /// RMS residual of the trilinear fit.
    pub err_trilinear: f32,
    /// RMS residual of the constant fit.
    pub err_constant: f32,
    /// Importance-weighted RMS residual of the trilinear fit (= `err_trilinear` with no importance).
    pub werr_trilinear: f32,
    /// Importance-weighted RMS residual of the constant fit.
    pub werr_constant: f32,
    pub _pad: f32,
}

/// A node's value range and the RMS errors of its two fits (what [`NodeFit`] holds besides the
/// models).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NodeErrors {
    pub min: f32,
    pub max: f32,
    pub err_constant: f32,
    pub err_trilinear: f32,
}

impl NodeErrors {
    pub(crate) fn of(f: &NodeFit) -> NodeErrors {
        NodeErrors { min: f.min, max: f.max, err_constant: f.err_constant, err_trilinear: f.err_trilinear }
    }
}

/// Node count at one level, for reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct LevelCount {
    pub level: u32,
    pub nodes: u64,
}

/// The BON octree of one time step of a volume.
#[derive(Debug, Clone)]
pub struct BonTree {
    cells: [u32; 3],
    time_step: usize,
    /// The number of nodes: the root, then breadth first.
    node_count: usize,
    /// The root's box, and those of the nodes of level 2 and up in node order (slot `kept.rank(i)`):
    /// the others', seven in eight, follow from their parent's ([`BonTree::node`]).
    root: BonNode,
    boxes: Vec<BonNode>,
    /// The first child of each node of level 2 and up, in node order (their slot is `kept.rank(i)`).
    first_children: Vec<u32>,
    /// Per block of [`PARENT_BLOCK`] nodes, the slot of the parent of its first node (0 for the
    /// root's): where the search for a node's parent among `first_children` starts.
    parent_hints: Vec<u32>,
    /// The fits of the nodes of level 2 and up, in node order.
    fits: Vec<NodeFit>,
    kept: NodeSubset,
    /// The fit errors `[constant, trilinear]` of the other nodes, in node order (their slot is
    /// `i − kept.rank(i)`), in 16 bits rounded up ([`narrow`]): what the selection decides on
    /// besides their range, which is read from their samples, so it refits only the nodes whose
    /// corners it needs.
    refitted: Vec<[u16; 2]>,
    /// Their importance-weighted errors `[constant, trilinear]`, with an importance function.
    refitted_weighted: Option<Vec<[u16; 2]>>,
    /// The volume's samples (shared with it) and the range of them that is this time step, which
    /// the nodes that keep no fit refit from.
    samples: std::sync::Arc<Samples>,
    frame: std::ops::Range<usize>,
    dims: [usize; 3],
    stats: Stats,
    importance: Option<PiecewiseLinear>,
    build_seconds: f64,
}

impl BonTree {
    /// Builds the tree over time step `step`; with an importance function the weighted errors use it
    /// (otherwise they equal the plain errors).
    pub fn build(volume: &Volume, step: usize, importance: Option<&PiecewiseLinear>) -> Result<BonTree, VolumeError> {
        let start = Instant::now();
        let frame = volume.frame(step)?;
        let cells = volume.cells().map(|c| c as u32);
        let (nodes, first_children) = layout::build_topology(cells);
        let kept = NodeSubset::new(nodes.len(), |i| nodes[i].keeps_fit());
        let boxes = nodes.iter().filter(|n| n.keeps_fit()).copied().collect();
        let parent_hints = parent_hints(nodes.len(), &first_children);
        let stats = crate::volume::stats_of(frame);
        let n = frame.len();
        let mut tree = BonTree {
            cells,
            time_step: step,
            node_count: nodes.len(),
            root: nodes[0],
            boxes,
            first_children,
            parent_hints,
            fits: Vec::new(),
            kept,
            refitted: Vec::new(),
            refitted_weighted: None,
            samples: volume.shared_samples(),
            frame: step * n..(step + 1) * n,
            dims: volume.dims(),
            stats,
            importance: None,
            build_seconds: 0.0,
        };
        tree.fit_all_nodes(volume, importance, &nodes)?;
        tree.build_seconds = start.elapsed().as_secs_f64();
        Ok(tree)
    }

    /// Recomputes the fits and errors for another importance function (`None`: unweighted).
    pub fn set_importance(&mut self, volume: &Volume, importance: Option<&PiecewiseLinear>) -> Result<(), VolumeError> {
        // The fits read every node's box: the topology again, for as long as they take.
        let (nodes, _) = layout::build_topology(self.cells);
        self.fit_all_nodes(volume, importance, &nodes)
    }

    /// Fits every node, whose boxes are `nodes`.
    fn fit_all_nodes(
        &mut self,
        volume: &Volume,
        importance: Option<&PiecewiseLinear>,
        nodes: &[BonNode],
    ) -> Result<(), VolumeError> {
        let frame = volume.frame(self.time_step)?;
        let progress = crate::progress::Task::start(crate::progress::Step::Build, nodes.len());
        let weights: Option<Vec<f32>> =
            importance.map(|f| with_samples!(frame, s => s.par_iter().map(|&v| f.eval(v.value())).collect()));
        let grid = fit::Grid { samples: frame, weights: weights.as_deref(), dims: volume.dims() };
        if grid.weights.is_none() {
            (self.fits, self.refitted) =
                bottom_up::fit_tree(&grid, nodes, &self.first_children, &|n| progress.advance(n));
            self.refitted_weighted = None;
        } else {
            let fit = |n: &BonNode| fit::fit_box(&grid, n.lo(), n.hi());
            let all = || nodes.par_iter().with_min_len(64);
            self.fits = all().filter(|n| n.keeps_fit()).map(fit).collect();
            let (plain, weighted): (Vec<_>, Vec<_>) = all()
                .filter(|n| !n.keeps_fit())
                .map(|n| {
                    let f = fit(n);
                    let narrow = narrow::narrow;
                    (
                        [narrow(f.err_constant), narrow(f.err_trilinear)],
                        [narrow(f.werr_constant), narrow(f.werr_trilinear)],
                    )
                })
                .unzip();
            (self.refitted, self.refitted_weighted) = (plain, Some(weighted));
            progress.advance(nodes.len());
        }
        self.importance = importance.cloned();
        Ok(())
    }

    /// Node `i`'s value range and fit errors (plain, and importance-weighted when the tree has an
    /// importance function; else the plain ones again): everything of its fit but the model.
    #[inline]
    pub fn errors(&self, i: usize) -> (NodeErrors, [f32; 2]) {
        self.node_errors(i).1
    }

    /// Node `i`'s box and [`BonTree::errors`], the box worked out once for both (a small node's
    /// range is read over it).
    #[inline]
    pub fn node_errors(&self, i: usize) -> (BonNode, (NodeErrors, [f32; 2])) {
        let n = self.node(i);
        let ([err_constant, err_trilinear], weighted) = self.fit_errors(i);
        let (min, max) = self.box_range(i, &n);
        (n, (NodeErrors { min, max, err_constant, err_trilinear }, weighted))
    }

    /// Node `i`'s fit errors `[constant, trilinear]`, plain and importance-weighted (the plain ones
    /// again without an importance function): [`BonTree::errors`] without the range.
    #[inline]
    pub fn fit_errors(&self, i: usize) -> ([f32; 2], [f32; 2]) {
        if self.kept.contains(i) {
            let f = &self.fits[self.kept.rank(i)];
            return ([f.err_constant, f.err_trilinear], [f.werr_constant, f.werr_trilinear]);
        }
        let slot = i - self.kept.rank(i);
        let plain = self.refitted[slot].map(narrow::widen);
        (plain, self.refitted_weighted.as_ref().map_or(plain, |w| w[slot].map(narrow::widen)))
    }

    /// Node `i`'s value range over its samples (its closed box): kept with the fit for levels 2 and
    /// up, read from the at most 27 samples below.
    #[inline]
    pub fn range(&self, i: usize) -> (f32, f32) {
        self.box_range(i, &self.node(i))
    }

    /// [`BonTree::range`] of node `i`, whose box `n` the caller has.
    #[inline]
    pub fn box_range(&self, i: usize, n: &BonNode) -> (f32, f32) {
        if self.kept.contains(i) {
            let f = &self.fits[self.kept.rank(i)];
            return (f.min, f.max);
        }
        let grid = fit::Grid { samples: self.frame(), weights: None, dims: self.dims };
        fit::range_of(&grid, n.lo(), n.hi())
    }

    /// Node `i`'s fit: kept for levels 2 and up, refitted from the node's samples below (its
    /// model; its errors are kept, as they read back: a little above the refit's).
    #[inline]
    pub fn fit(&self, i: usize) -> NodeFit {
        if self.kept.contains(i) {
            return self.fits[self.kept.rank(i)];
        }
        let n = self.node(i);
        let grid = fit::Grid { samples: self.frame(), weights: None, dims: self.dims };
        let mut f = fit::fit_box(&grid, n.lo(), n.hi());
        let (plain, weighted) = self.fit_errors(i);
        ([f.err_constant, f.err_trilinear], [f.werr_constant, f.werr_trilinear]) = (plain, weighted);
        f
    }

    /// [`fit::part_sums`] over this tree's samples: a distributed volume's part of a node that
    /// several ranks share.
    pub(crate) fn part_sums(&self, part: &fit::NodePart, f0: f32) -> fit::Sums {
        fit::part_sums(&fit::Grid { samples: self.frame(), weights: None, dims: self.dims }, part, f0)
    }

    /// [`fit::part_weighted_residuals`] with the tree's importance function (`None` without one).
    pub(crate) fn part_weighted_residuals(&self, part: &fit::NodePart, fit: &NodeFit) -> Option<[f64; 2]> {
        let grid = fit::Grid { samples: self.frame(), weights: None, dims: self.dims };
        self.importance.as_ref().map(|f| fit::part_weighted_residuals(&grid, part, fit, f))
    }

    /// The samples of the tree's time step.
    pub fn frame(&self) -> SampleSlice<'_> {
        self.samples.as_slice().sub(self.frame.clone())
    }

    /// Cells per axis of the volume the tree covers.
    pub fn cells(&self) -> [u32; 3] {
        self.cells
    }

    /// The time step the tree was built over.
    pub fn time_step(&self) -> usize {
        self.time_step
    }

    /// The number of nodes.
    #[inline]
    pub fn node_count(&self) -> usize {
        self.node_count
    }

    /// Whether node `i` is of level 2 and up: it has node children and keeps its fit.
    #[inline]
    pub fn keeps_fit(&self, i: usize) -> bool {
        self.kept.contains(i)
    }

    /// Node `i`'s box: kept for the root and the nodes of level 2 and up, else its parent's child's
    /// (its parent is the last node whose first child is at or before it, breadth first).
    #[inline]
    pub fn node(&self, i: usize) -> BonNode {
        if i == 0 {
            return self.root;
        }
        if self.kept.contains(i) {
            return self.boxes[self.kept.rank(i)];
        }
        let mut p = self.parent_hints[i / PARENT_BLOCK] as usize;
        while self.first_children.get(p + 1).is_some_and(|&c| c as usize <= i) {
            p += 1;
        }
        layout::child_box(&self.boxes[p], i - self.first_children[p] as usize)
    }

    /// The nodes, root first, breadth first (each as [`BonTree::node`] works it out).
    pub fn nodes(&self) -> impl ExactSizeIterator<Item = BonNode> + '_ {
        (0..self.node_count).map(|i| self.node(i))
    }

    /// The children of a node as node indices (empty for cells and level-1 nodes).
    pub fn children(&self, i: usize) -> std::ops::Range<usize> {
        if !self.kept.contains(i) {
            return 0..0;
        }
        let first = self.first_child(i);
        first..first + self.boxes[self.kept.rank(i)].child_count()
    }

    /// The index of node `i`'s first child, for a node of level 2 and up (children are contiguous;
    /// a level-1 node's are cells).
    #[inline]
    pub fn first_child(&self, i: usize) -> usize {
        debug_assert!(self.kept.contains(i));
        self.first_children[self.kept.rank(i)] as usize
    }

    /// The child of node `i` (level ≥ 2) whose box holds index-space point `p` (on a split plane:
    /// the upper child). Children are stored in octant order, only those the split axes allow.
    pub fn child_containing(&self, i: usize, p: [f32; 3]) -> usize {
        let n = self.node(i);
        let (half, mask) = (1u32 << (n.level() - 1), n.split_mask());
        let lo = n.lo();
        let octant = (0..3).fold(0, |o, a| o | (((mask >> a) & 1 == 1 && p[a] >= (lo[a] + half) as f32) as u32) << a);
        let rank = (0..octant).filter(|o| o & !mask == 0).count();
        self.first_child(i) + rank
    }

    /// Min, max, mean and σ of the samples.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The importance function the weighted errors use, if any.
    pub fn importance(&self) -> Option<&PiecewiseLinear> {
        self.importance.as_ref()
    }

    /// Wall-clock seconds the last build took.
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }

    /// Nodes per level, lowest first (level 0 counts the lone cells stored as nodes).
    pub fn nodes_per_level(&self) -> Vec<LevelCount> {
        let top = self.root.level();
        let mut counts = vec![0u64; top as usize + 1];
        for n in self.nodes() {
            counts[n.level() as usize] += 1;
        }
        counts.into_iter().enumerate().map(|(l, nodes)| LevelCount { level: l as u32, nodes }).collect()
    }

    /// Bytes held by the nodes, the kept fits and their index (not the samples, which the volume
    /// holds).
    pub fn bytes(&self) -> usize {
        (self.boxes.len() + 1) * std::mem::size_of::<BonNode>()
            + self.first_children.len() * 4
            + self.parent_hints.len() * 4
            + self.fits.len() * std::mem::size_of::<NodeFit>()
            + self.kept.bytes()
            + self.refitted.len() * 4
            + self.refitted_weighted.as_ref().map_or(0, |w| w.len() * 4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_fit_is_its_boxs_fit() {
        use crate::volume::synthetic::Synthetic;
        // Odd sizes: boxes clipped at the borders, lone cells, level-1 boxes of fewer than 27 samples.
        let v = Synthetic::parse("odd:17x6x11").unwrap().generate().unwrap();
        let (lo, hi) = v.range();
        let weighting = PiecewiseLinear::non_negative(vec![[lo, 0.1], [hi, 2.0]]).unwrap();
        for importance in [None, Some(&weighting)] {
            let tree = BonTree::build(&v, 0, importance).unwrap();
            let frame = v.frame(0).unwrap();
            let weights: Option<Vec<f32>> = importance.map(|f| frame.values().map(|x| f.eval(x)).collect());
            let grid = fit::Grid { samples: frame, weights: weights.as_deref(), dims: v.dims() };
            let mut refitted = 0;
            for (i, n) in tree.nodes().enumerate() {
                let (got, want) = (tree.fit(i), fit::fit_box(&grid, n.lo(), n.hi()));
                if n.keeps_fit() {
                    // Bottom-up moments: the same fit to rounding.
                    let close = |a: f32, b: f32| (a - b).abs() <= 1e-4 * (hi - lo);
                    assert!(got.corners.iter().zip(&want.corners).all(|(a, b)| close(*a, *b)), "node {i}");
                    assert!(close(got.werr_trilinear, want.werr_trilinear) && close(got.mean, want.mean), "node {i}");
                } else {
                    // The model refitted from the samples, the errors (weighted too) as the build found
                    // them, kept in 16 bits rounded up.
                    let plain = fit::Grid { weights: None, ..grid };
                    let refit = fit::fit_box(&plain, n.lo(), n.hi());
                    let up = narrow::rounded;
                    let want = NodeFit {
                        err_constant: up(refit.err_constant),
                        err_trilinear: up(refit.err_trilinear),
                        werr_constant: up(want.werr_constant),
                        werr_trilinear: up(want.werr_trilinear),
                        ..refit
                    };
                    assert_eq!(got, want, "node {i} (level {}), importance {}", n.level(), importance.is_some());
                    assert_eq!(tree.errors(i), (NodeErrors::of(&want), [want.werr_constant, want.werr_trilinear]));
                    refitted += 1;
                }
            }
            assert!(refitted * 2 > tree.node_count(), "most nodes refit: {refitted} of {}", tree.node_count());
        }
    }

    /// Every node's box as the tree gives it — kept, or its parent's child — is the topology's, on
    /// sizes whose trees collapse chains and clip boxes at the borders, a lone cell and a line.
    #[test]
    fn implicit_boxes_are_the_topologys() {
        use crate::volume::synthetic::Synthetic;
        for spec in ["odd:17x6x11", "hipip-like:37x21x10", "hipip-like:2x2x2", "hipip-like:65x2x2", "sphere:33"] {
            let v = Synthetic::parse(spec).unwrap().generate().unwrap();
            let tree = BonTree::build(&v, 0, None).unwrap();
            let (nodes, _) = layout::build_topology(tree.cells());
            assert_eq!(tree.node_count(), nodes.len(), "{spec}");
            assert!(tree.nodes().eq(nodes.iter().copied()), "{spec}");
            for (i, n) in nodes.iter().enumerate() {
                assert_eq!(tree.keeps_fit(i), n.keeps_fit(), "{spec} node {i}");
            }
        }
    }

    #[test]
    fn layouts_have_fixed_sizes() {
        assert_eq!(std::mem::size_of::<BonNode>(), 12);
        assert_eq!(std::mem::size_of::<NodeFit>(), 64, "std430, as the GPU reads it");
    }
}
