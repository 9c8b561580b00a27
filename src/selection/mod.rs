//! Choosing the regions to draw: the coarsest nodes whose model is good enough, by one of two rules.
//!
//! The paper's rule (§7): the tolerance `τ` is a fraction of the data's standard deviation `σ`,
//! scaled by the square-root rule: a node covering the fraction `f` of the cells is good enough when
//! its (importance-weighted) RMS error is `≤ τ·σ·√f`. A node is tried with the constant model first,
//! then the trilinear fit; cells are always exact. At `τ = 0` fits that are exact up to `f32` rounding
//! (error within [`EXACT_EPS`] of the data's magnitude) are still accepted, so homogeneous data is
//! drawn coarsely with no error, and `σ = 0` needs no special case.
//!
//! The optical rule (with [`SelectionParams::max_error`] and an [`ImageErrorModel`]): every node's
//! model has a bound on the image error it causes ([`crate::error_model`]); starting from the root,
//! the region with the largest bound is refined until the bounds sum to the target's budget. Its
//! order of refinement does not depend on the target, so the selection is monotone in it.
//!
//! Under both, regions whose value range is fully transparent under the transfer function's opacity
//! are skipped (exact: the trilinear interpolant never leaves the range of its samples), as are
//! regions outside the clip box, and every renderer sees the same regions.
//!
//! For a rank of a distributed volume ([`SelectionParams::part`]) the tree is the rank's part: the
//! shared nodes above it are decided first, then the part's subtrees, each node alone — the paper's
//! rule, or the optical rule at a zero target (the coarsest model whose bound is zero) — with the
//! whole volume's σ and size, so every rank makes the decisions one process would
//! ([`distributed`]).
//!
//! The optical rule's refinement is in [`optical`], the distributed decisions in [`distributed`],
//! the front-to-back order of a node's children in [`view_order`].

mod distributed;
mod drawn_cells;
mod optical;
mod view_order;

use distributed::distributed_decisions;
pub use drawn_cells::DrawnCells;
use drawn_cells::DrawnCellsBuilder;
use optical::{optical_decisions, FoundBounds};
pub use view_order::ViewOrder;

use crate::distributed::shared::SharedTop;
use crate::error_model::ImageErrorModel;
use crate::piecewise::ZeroTable;
use crate::tree::{BonNode, BonTree, NodeErrors, NodeFit, NodeSubset};
use crate::volume::SampleSlice;

/// Fits whose RMS error is below this fraction of the data's largest magnitude count as exact.
pub const EXACT_EPS: f32 = 1e-6;

/// What the selection decided for a node.
#[repr(u8)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Not reached: an ancestor was accepted or skipped.
    Unreached = 0,
    /// Refine: draw the children (cells, for a level-1 node).
    Descend = 1,
    /// Draw with the constant (mean) model.
    Constant = 2,
    /// Draw with the least-squares trilinear fit.
    Trilinear = 3,
    /// A lone cell stored as a node: draw exactly.
    Cell = 4,
    /// Transparent over its whole value range: skip.
    Empty = 5,
    /// Outside the clip box: skip.
    Clipped = 6,
}

/// The model a drawn region is evaluated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    Constant,
    Trilinear,
    /// The 8 samples at the cell's corners.
    Cell,
}

/// One region to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    /// A node drawn with its constant or trilinear model, or a lone cell node.
    Node { index: u32, model: Model },
    /// A cell of a refined level-1 node, by its lowest corner.
    Cell { cell: [u32; 3] },
}

/// An axis-aligned box in sample-index coordinates (sample `i` at `i`), `lo ≤ hi`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClipBox {
    pub lo: [f32; 3],
    pub hi: [f32; 3],
}

impl ClipBox {
    fn misses(&self, lo: [u32; 3], hi: [u32; 3]) -> bool {
        (0..3).any(|a| (hi[a] as f32) < self.lo[a] || (lo[a] as f32) > self.hi[a])
    }
}

/// What to select for.
#[derive(Debug, Clone, Default)]
pub struct SelectionParams {
    /// The paper's rule: tolerance as a fraction of σ (0.15 = 15 %).
    pub tolerance: f32,
    /// The optical error model's target, the largest predicted image RMS; it replaces the paper's
    /// rule when `image_error` is given.
    pub max_error: Option<f32>,
    /// Judge nodes by their importance-weighted errors.
    pub use_importance: bool,
    /// Skip regions outside this box.
    pub clip: Option<ClipBox>,
    /// The transfer function's opacity: regions it maps to zero everywhere are skipped (asked of
    /// a table, since every node and every cell of a refined level-1 node asks).
    pub opacity: Option<ZeroTable>,
    /// How data error shows in the image; with it the selection predicts its image RMS.
    pub image_error: Option<ImageErrorModel>,
    /// With a distributed volume ([`crate::distributed`]): the tree is one rank's part, and the
    /// nodes above it that ranks share are decided first, with the whole volume's σ and size.
    pub part: Option<std::sync::Arc<SharedTop>>,
}

/// Counts of one level's drawn and skipped regions.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct LevelRegions {
    pub level: u32,
    pub constant: u64,
    pub trilinear: u64,
    pub cells: u64,
    pub skipped: u64,
}

/// How many regions of each kind the selection draws.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize)]
pub struct SelectionCounts {
    /// Drawn regions: constant + trilinear + cells.
    pub regions: u64,
    pub constant: u64,
    pub trilinear: u64,
    pub cells: u64,
    /// Regions (nodes or cells) skipped as transparent or clipped.
    pub skipped: u64,
    /// Cells inside the drawn regions, and those of them drawn with a constant or trilinear model.
    pub drawn_cells: u64,
    pub coarse_cells: u64,
    pub by_level: Vec<LevelRegions>,
}

/// The cut through the tree that the renderers draw.
#[derive(Debug, Clone)]
pub struct Selection {
    /// Unique per selection made (clones share it): what the GPU methods key their uploads on.
    id: u64,
    params: SelectionParams,
    decisions: Vec<Decision>,
    /// The fits of the drawn regions the tree refits when asked (levels 0 and 1), made once here
    /// instead of once per ray that crosses them.
    small: NodeSubset,
    small_fits: Vec<NodeFit>,
    /// Per node: every region drawn inside it is a cell (no constant or trilinear model below), so a
    /// ray may walk it cell by cell instead of node by node.
    by_cells: Vec<bool>,
    /// The cells drawn one by one, for rays that walk them.
    drawn_cells: DrawnCells,
    /// With a distributed volume: the local nodes drawn with a shared node's model (sorted by
    /// index), and one past the largest index.
    shared_fits: Vec<(u32, NodeFit)>,
    shared_end: u32,
    counts: SelectionCounts,
    /// The drawn regions' summed bound on integrated squared image error (see
    /// [`ImageErrorModel::rms`]), with an image error model.
    predicted_total: Option<f64>,
}

impl Selection {
    /// Selects regions of `tree` (whose samples are `samples`, the tree's time step of the volume).
    pub fn new(tree: &BonTree, samples: SampleSlice, dims: [usize; 3], params: SelectionParams) -> Selection {
        let stats = params.part.as_ref().map_or(tree.stats(), |p| p.stats);
        let exact = EXACT_EPS * stats.min.abs().max(stats.max.abs());
        // The optical rule has every drawn region's bound already (each, or all zero); the paper's
        // gets them here.
        let (decisions, bounds, shared) = match (&params.part, params.max_error, &params.image_error) {
            (Some(part), _, _) => {
                let (d, shared) = distributed_decisions(tree, part, &params, exact);
                (d, None, shared)
            }
            (None, Some(target), Some(model)) => {
                let (d, b) = optical_decisions(tree, &params, model, target, exact);
                (d, Some(b), Vec::new())
            }
            _ => (paper_decisions(tree, &params, exact), None, Vec::new()),
        };
        let marks = DrawnCellsBuilder::new(dims);
        let mut counts = tally(tree, samples, dims, &params, &decisions, &marks);
        let drawn_cells = marks.finish();
        let predicted_total = params.image_error.as_ref().map(|m| {
            let bound = |i: usize, model| match &bounds {
                Some(FoundBounds::Each(b)) => b[i],
                Some(FoundBounds::Zero) => 0.0,
                None => {
                    let (n, e) = tree.node_errors(i);
                    node_error(tree, (i, &n), &e, model, (&params, m, exact))
                }
            };
            let drawn = |i: usize| shared.binary_search_by_key(&(i as u32), |s| s.local).is_err();
            let local: f64 = (0..decisions.len())
                .filter(|&i| drawn(i))
                .filter_map(|i| model_of(decisions[i]).map(|model| bound(i, model)))
                .sum();
            let shared: f64 = shared.iter().filter(|s| s.owned).filter_map(|s| s.bound(&params, m, exact)).sum();
            local + shared
        });
        for s in &shared {
            s.recount(&mut counts, &tree.node(s.local as usize));
        }
        counts.finish();
        let small = NodeSubset::new(tree.node_count(), |i| model_of(decisions[i]).is_some() && !tree.keeps_fit(i));
        let small_fits = {
            use rayon::prelude::*;
            (0..tree.node_count())
                .into_par_iter()
                .with_min_len(4096)
                .filter(|&i| small.contains(i))
                .map(|i| tree.fit(i))
                .collect()
        };
        let by_cells = drawn_by_cells(tree, &decisions);
        let shared_fits: Vec<(u32, NodeFit)> = shared.iter().map(|s| (s.local, s.fit)).collect();
        let shared_end = shared_fits.last().map_or(0, |s| s.0 + 1);
        static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
        let id = NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        Selection {
            id,
            params,
            decisions,
            small,
            small_fits,
            by_cells,
            drawn_cells,
            shared_fits,
            shared_end,
            counts,
            predicted_total,
        }
    }

    /// Node `i`'s fit, as [`BonTree::fit`] gives it; a drawn region's without refitting it.
    #[inline]
    pub fn fit(&self, tree: &BonTree, i: usize) -> NodeFit {
        if (i as u32) < self.shared_end {
            if let Ok(k) = self.shared_fits.binary_search_by_key(&(i as u32), |s| s.0) {
                return self.shared_fits[k].1;
            }
        }
        if self.small.contains(i) {
            return self.small_fits[self.small.rank(i)];
        }
        tree.fit(i)
    }

    /// This selection's identity: equal only for it and its clones. Every change of data, tree or
    /// cut makes a new selection, so a renderer may keep what it uploaded while the id stays.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The image RMS the optical error model predicts for this selection against the exact one
    /// (when the parameters had an image error model).
    pub fn predicted_rms(&self) -> Option<f64> {
        Some(self.params.image_error.as_ref()?.rms(self.predicted_total?))
    }

    /// What [`Selection::predicted_rms`] is made from: the drawn regions' summed bound, which adds
    /// up over the ranks of a distributed volume.
    pub fn predicted_total(&self) -> Option<f64> {
        self.predicted_total
    }

    /// The parameters it was made with.
    pub fn params(&self) -> &SelectionParams {
        &self.params
    }

    /// The decision per node, indexed like the tree's nodes (what the GPU renderers upload).
    pub fn decisions(&self) -> &[Decision] {
        &self.decisions
    }

    /// Whether every region drawn inside node `i` is a cell.
    #[inline]
    pub fn drawn_by_cells(&self, i: usize) -> bool {
        self.by_cells[i]
    }

    /// The cells drawn one by one (indexed by their lower corner's sample index).
    #[inline]
    pub fn drawn_cells(&self) -> &DrawnCells {
        &self.drawn_cells
    }

    /// Region counts by model and level.
    pub fn counts(&self) -> &SelectionCounts {
        &self.counts
    }

    /// Whether a cell of a refined level-1 node is skipped (clipped or transparent).
    pub fn skips_cell(&self, cell: [u32; 3], samples: SampleSlice, dims: [usize; 3]) -> bool {
        cell_skipped(cell, samples, dims, &self.params)
    }

    /// Calls `visit` for every drawn region, front to back for `order` (skipped regions are left out).
    pub fn visit_front_to_back(
        &self,
        tree: &BonTree,
        samples: SampleSlice,
        dims: [usize; 3],
        order: ViewOrder,
        mut visit: impl FnMut(Region),
    ) {
        // Explicit stack; children are pushed in reverse so the nearest is popped first.
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            let n = &tree.node(i);
            match self.decisions[i] {
                Decision::Constant => visit(Region::Node { index: i as u32, model: Model::Constant }),
                Decision::Trilinear => visit(Region::Node { index: i as u32, model: Model::Trilinear }),
                Decision::Cell => visit(Region::Node { index: i as u32, model: Model::Cell }),
                Decision::Descend if n.level() == 1 => {
                    for cell in order.cells_in(n) {
                        if !self.skips_cell(cell, samples, dims) {
                            visit(Region::Cell { cell });
                        }
                    }
                }
                Decision::Descend => {
                    let first = tree.first_child(i);
                    let rank = order.child_ranks(n);
                    stack.extend(rank.iter().rev().map(|&r| first + r));
                }
                Decision::Empty | Decision::Clipped | Decision::Unreached => {}
            }
        }
    }
}

/// The decision no error rule is needed for: clipped, transparent, or a lone cell.
fn fixed_decision(n: &BonNode, range: impl FnOnce() -> (f32, f32), params: &SelectionParams) -> Option<Decision> {
    if params.clip.as_ref().is_some_and(|c| c.misses(n.lo(), n.hi())) {
        Some(Decision::Clipped)
    } else if params.opacity.as_ref().is_some_and(|o| {
        let (lo, hi) = range();
        o.is_zero_over(lo, hi)
    }) {
        Some(Decision::Empty)
    } else if n.level() == 0 {
        Some(Decision::Cell)
    } else {
        None
    }
}

/// A node's RMS errors `(constant, trilinear)` as the rule sees them (from
/// [`BonTree::fit_errors`]: plain and weighted); fits exact up to `f32` rounding count as exact.
fn rule_errors((plain, weighted): ([f32; 2], [f32; 2]), use_importance: bool, exact: f32) -> (f32, f32) {
    let [c, l] = if use_importance { weighted } else { plain };
    let zero_if_exact = |e: f32| if e <= exact { 0.0 } else { e };
    (zero_if_exact(c), zero_if_exact(l))
}

fn model_of(d: Decision) -> Option<Model> {
    match d {
        Decision::Constant => Some(Model::Constant),
        Decision::Trilinear => Some(Model::Trilinear),
        _ => None,
    }
}

/// The paper's rule, top down: the first model within `τ·σ·√f`, constant before trilinear.
fn paper_decisions(tree: &BonTree, params: &SelectionParams, exact: f32) -> Vec<Decision> {
    let total_cells = tree.node(0).cell_count().max(1) as f64;
    let tau_sigma = params.tolerance.max(0.0) as f64 * tree.stats().std;
    decide_top_down(tree, |i| {
        let n = &tree.node(i);
        // The range only where the transfer function asks: a small node's is a pass over its samples.
        fixed_decision(n, || tree.box_range(i, n), params).unwrap_or_else(|| {
            paper_rule(n.cell_count() as f64 / total_cells, tree.fit_errors(i), tau_sigma, params, exact)
        })
    })
}

/// Parents a thread takes at once in [`decide_top_down`].
const SWEEP_CHUNK: usize = 1024;

/// Every node reached, decided by `decide` (each node alone): the root, then depth by depth the
/// children of the nodes that descend. The tree is breadth first, so a depth's nodes follow the one
/// above and its children follow it; its parents are shared among the threads in runs of
/// [`SWEEP_CHUNK`], each run deciding the run of the next depth that holds its children, in storage
/// order — which a tree paged from scratch files ([`crate::scratch_heap`]) needs — and with nothing
/// kept beside the decisions. The decisions are the same as one thread's, in any order.
fn decide_top_down(tree: &BonTree, decide: impl Fn(usize) -> Decision + Sync) -> Vec<Decision> {
    use rayon::prelude::*;
    let mut decisions = vec![Decision::Unreached; tree.node_count()];
    let Some(root) = decisions.first_mut() else { return decisions };
    *root = decide(0);
    let progress = crate::progress::Task::start(crate::progress::Step::Select, tree.node_count());
    // The end of the children of the nodes `run` (where the run before's end: none have any).
    let children_end = |run: std::ops::Range<usize>, before: usize| {
        run.rev().find(|&i| tree.keeps_fit(i)).map_or(before, |i| tree.children(i).end)
    };
    let mut depth = 0..1;
    while !depth.is_empty() {
        let next = depth.end..children_end(depth.clone(), depth.end);
        let (above, below) = decisions.split_at_mut(depth.end);
        let (above, mut rest) = (&*above, &mut below[..next.len()]);
        let mut runs = Vec::with_capacity(depth.len().div_ceil(SWEEP_CHUNK));
        let mut at = next.start;
        for start in depth.clone().step_by(SWEEP_CHUNK) {
            let run = start..(start + SWEEP_CHUNK).min(depth.end);
            let end = children_end(run.clone(), at);
            let (share, tail) = std::mem::take(&mut rest).split_at_mut(end - at);
            runs.push((run, at, share));
            (rest, at) = (tail, end);
        }
        runs.into_par_iter().for_each(|(run, first, share)| {
            for i in run.filter(|&i| above[i] == Decision::Descend) {
                for c in tree.children(i) {
                    share[c - first] = decide(c);
                }
            }
        });
        progress.advance(depth.len());
        depth = next;
    }
    decisions
}

/// The paper's rule for a node covering the fraction `f` of the cells, with errors `e`.
fn paper_rule(f: f64, e: ([f32; 2], [f32; 2]), tau_sigma: f64, params: &SelectionParams, exact: f32) -> Decision {
    let thr = ((tau_sigma * f.sqrt()) as f32).max(exact);
    let (ec, el) = rule_errors(e, params.use_importance, exact);
    if ec <= thr {
        Decision::Constant
    } else if el <= thr {
        Decision::Trilinear
    } else {
        Decision::Descend
    }
}

/// Node `i`'s bound on integrated squared image error when drawn with `model` (see
/// [`crate::error_model`]), from its errors `e` ([`BonTree::errors`], which callers read once per
/// node: a small node's range is a pass over its samples): its value range covers the data and the
/// model's values (the trilinear model's corners: the one part of the fit the bound needs that a
/// refitted node does not keep).
fn node_error(
    tree: &BonTree,
    (i, n): (usize, &BonNode),
    e: &(NodeErrors, [f32; 2]),
    model: Model,
    (p, m, exact): (&SelectionParams, &ImageErrorModel, f32),
) -> f64 {
    region_error((n.lo(), n.hi()), e, || tree.fit(i).corners, model, p, m, exact)
}

/// [`node_error`] of the box of cells `[lo, hi)` with errors `e` and, for the trilinear model, the
/// corners `corners` gives.
fn region_error(
    (lo, hi): ([u32; 3], [u32; 3]),
    e: &(NodeErrors, [f32; 2]),
    corners: impl FnOnce() -> [f32; 8],
    model: Model,
    p: &SelectionParams,
    m: &ImageErrorModel,
    exact: f32,
) -> f64 {
    let (ec, el) = rule_errors(([e.0.err_constant, e.0.err_trilinear], e.1), p.use_importance, exact);
    match model {
        Model::Constant => m.region(lo, hi, ec, e.0.min, e.0.max),
        Model::Trilinear => {
            let corners = corners();
            let vlo = corners.iter().fold(e.0.min, |a, &c| a.min(c));
            let vhi = corners.iter().fold(e.0.max, |a, &c| a.max(c));
            m.region(lo, hi, el, vlo, vhi)
        }
        Model::Cell => 0.0,
    }
}

/// A lower bound of the trilinear model's [`region_error`] that needs no fit: the bound with the
/// fit's error over the samples' value range alone, which the fit's corners only widen. Over a
/// wider range the largest slope, the oscillation and the shading term can only grow and the
/// smallest extinction only fall, so a bound positive here is positive there.
fn trilinear_floor(
    (lo, hi): ([u32; 3], [u32; 3]),
    e: &(NodeErrors, [f32; 2]),
    p: &SelectionParams,
    m: &ImageErrorModel,
    exact: f32,
) -> f64 {
    let (_, el) = rule_errors(([e.0.err_constant, e.0.err_trilinear], e.1), p.use_importance, exact);
    m.region(lo, hi, el, e.0.min, e.0.max)
}

/// Region counts by model and level of a finished cut.
fn tally(
    tree: &BonTree,
    samples: SampleSlice,
    dims: [usize; 3],
    params: &SelectionParams,
    decisions: &[Decision],
    marks: &DrawnCellsBuilder,
) -> SelectionCounts {
    use rayon::prelude::*;
    let levels = tree.node(0).level() as usize + 1;
    let empty = || {
        let by_level = (0..levels).map(|l| LevelRegions { level: l as u32, ..Default::default() }).collect();
        SelectionCounts { by_level, ..Default::default() }
    };
    // Per node in parallel (a refined level-1 node tests each of its cells, marking those drawn),
    // summed per level.
    let mut counts = (0..tree.node_count())
        .into_par_iter()
        .zip(decisions.par_iter())
        .fold(empty, |mut counts, (i, &d)| {
            let n = tree.node(i);
            let lvl = &mut counts.by_level[n.level() as usize];
            if matches!(d, Decision::Constant | Decision::Trilinear) {
                counts.coarse_cells += n.cell_count();
            }
            match d {
                Decision::Constant => lvl.constant += 1,
                Decision::Trilinear => lvl.trilinear += 1,
                Decision::Cell => {
                    lvl.cells += 1;
                    marks.mark(n.lo());
                }
                Decision::Empty | Decision::Clipped => lvl.skipped += 1,
                Decision::Descend if n.level() == 1 => {
                    let (drawn, skipped) = count_cells(&n, samples, dims, params, marks);
                    let l0 = &mut counts.by_level[0];
                    l0.cells += drawn;
                    l0.skipped += skipped;
                }
                Decision::Descend | Decision::Unreached => {}
            }
            counts
        })
        .reduce(empty, |mut a, b| {
            a.coarse_cells += b.coarse_cells;
            for (x, y) in a.by_level.iter_mut().zip(&b.by_level) {
                x.constant += y.constant;
                x.trilinear += y.trilinear;
                x.cells += y.cells;
                x.skipped += y.skipped;
            }
            a
        });
    counts.finish();
    counts
}

impl SelectionCounts {
    /// The totals from the per-level counts.
    pub(crate) fn finish(&mut self) {
        let sum = |f: fn(&LevelRegions) -> u64| self.by_level.iter().map(f).sum::<u64>();
        (self.constant, self.trilinear, self.cells, self.skipped) =
            (sum(|l| l.constant), sum(|l| l.trilinear), sum(|l| l.cells), sum(|l| l.skipped));
        self.regions = self.constant + self.trilinear + self.cells;
        self.drawn_cells = self.coarse_cells + self.cells;
    }
}

/// Whether a cell draws nothing: outside the clip box, or its 8 samples' range transparent (the
/// selection's count and the GPU ray caster's flattened selection both ask).
pub(crate) fn cell_skipped(cell: [u32; 3], samples: SampleSlice, dims: [usize; 3], params: &SelectionParams) -> bool {
    let hi = cell.map(|c| c + 1);
    if params.clip.as_ref().is_some_and(|c| c.misses(cell, hi)) {
        return true;
    }
    let Some(op) = &params.opacity else { return false };
    let corners = samples.cell(dims, cell);
    let (lo, hi) = corners.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    op.is_zero_over(lo, hi)
}

/// Per node, whether no region drawn inside it has a constant or trilinear model. Children follow
/// their parents in the tree's order, so one backward pass decides every node from its children.
fn drawn_by_cells(tree: &BonTree, decisions: &[Decision]) -> Vec<bool> {
    let mut by_cells = vec![false; tree.node_count()];
    for i in (0..tree.node_count()).rev() {
        by_cells[i] = match decisions[i] {
            Decision::Constant | Decision::Trilinear => false,
            Decision::Descend if tree.keeps_fit(i) => tree.children(i).all(|c| by_cells[c]),
            _ => true,
        };
    }
    by_cells
}

/// Drawn and skipped cells of a refined level-1 node; the drawn ones marked.
fn count_cells(
    n: &BonNode,
    samples: SampleSlice,
    dims: [usize; 3],
    params: &SelectionParams,
    marks: &DrawnCellsBuilder,
) -> (u64, u64) {
    let test = params.clip.is_some() || params.opacity.is_some();
    let mut skipped = 0;
    // In octant order (no view's: only the counts and marks are wanted), without a list.
    let (lo, mask) = (n.lo(), n.split_mask());
    for o in (0u32..8).filter(|o| o & !mask == 0) {
        let cell = [0, 1, 2].map(|a| lo[a] + ((o >> a) & 1));
        if test && cell_skipped(cell, samples, dims, params) {
            skipped += 1;
        } else {
            marks.mark(cell);
        }
    }
    (n.cell_count() - skipped, skipped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::synthetic::Synthetic;

    /// The depth-by-depth sweep decides the nodes one thread's sweep in storage order decides,
    /// on trees whose depths are ragged (sides of different powers of two, and odd ones), and calls
    /// `decide` once for each node reached.
    #[test]
    fn the_sweep_decides_as_one_thread_does() {
        for dims in ["37x20x9", "64x3x17", "5x2x33", "2x2x2"] {
            let v = Synthetic::parse(&format!("sphere:{dims}")).unwrap().generate().unwrap();
            let tree = BonTree::build(&v, 0, None).unwrap();
            // The root descends; below it, descend or not by a hash of the index.
            let decide = |i: usize| {
                let n = tree.node(i);
                let h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 61;
                match (n.level(), h) {
                    (0, _) => Decision::Cell,
                    _ if i == 0 => Decision::Descend,
                    (_, 0) => Decision::Constant,
                    (_, 1) => Decision::Empty,
                    _ => Decision::Descend,
                }
            };
            let mut want = vec![Decision::Unreached; tree.node_count()];
            want[0] = decide(0);
            for i in 0..tree.node_count() {
                if want[i] == Decision::Descend {
                    for c in tree.children(i) {
                        want[c] = decide(c);
                    }
                }
            }
            let calls = std::sync::atomic::AtomicUsize::new(0);
            let got = decide_top_down(&tree, |i| {
                calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                decide(i)
            });
            assert_eq!(got, want, "{dims}");
            let reached = want.iter().filter(|&&d| d != Decision::Unreached).count();
            assert_eq!(calls.into_inner(), reached, "{dims}");
            assert!(reached > 1 || tree.node_count() == 1, "{dims}: the test descends");
        }
    }
}
