//! The branch-on-need (BON) octree over one time step of a volume (paper §2; Wilhelms & Van Gelder).
//!
//! [`BonTree`] owns two flat arrays indexed alike: [`BonNode`] (box, level, split axes, first child;
//! breadth first, children contiguous) and [`NodeFit`] (trilinear fit as 8 corner values, mean, min/max,
//! RMS errors plain and importance-weighted). Both are `#[repr(C)]` so the GPU renderers upload them as
//! they are. Cells are the leaves and are not stored: the children of a level-1 node are its cells,
//! modelled exactly by their 8 samples (a lone cell under a higher node is stored as a level-0 node).
//! The split rule is in [`layout`], the fits in [`fit`]. Without importance, fits are computed
//! bottom-up from the children's moments ([`bottom_up`]), a breadth-first layer at a time in parallel;
//! with importance each node reads its own samples (in parallel too).

mod bottom_up;
pub(crate) mod fit;
pub mod layout;

use crate::piecewise::PiecewiseLinear;
use crate::volume::{Stats, Volume, VolumeError};
use rayon::prelude::*;
use std::time::Instant;

/// A node's box and place in the tree (32 bytes, `std430`-compatible).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BonNode {
    /// First cell of the box (inclusive).
    pub lo: [u32; 3],
    /// Index of the first child node; children are contiguous. 0 when the children are cells.
    pub first_child: u32,
    /// One past the last cell of the box.
    pub hi: [u32; 3],
    /// Bits 0–7: level (the box is aligned to `2^level` and splits at `2^(level−1)`); bits 8–10: the
    /// axes it splits (x, y, z).
    pub info: u32,
}

impl BonNode {
    pub(crate) fn new(lo: [u32; 3], hi: [u32; 3], level: u32) -> BonNode {
        let mut mask = 0;
        if level > 0 {
            for a in 0..3 {
                if hi[a] - lo[a] > 1 << (level - 1) {
                    mask |= 1 << a;
                }
            }
        }
        BonNode { lo, first_child: 0, hi, info: level | (mask << 8) }
    }

    /// The level: 0 for a single cell, 1 when the children are cells.
    pub fn level(&self) -> u32 {
        self.info & 0xff
    }

    /// Bit `a` set when the node splits along axis `a`.
    pub fn split_mask(&self) -> u32 {
        (self.info >> 8) & 7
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
    nodes: Vec<BonNode>,
    fits: Vec<NodeFit>,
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
        let nodes = layout::build_topology(cells);
        let stats = crate::volume::stats_of(frame);
        let mut tree =
            BonTree { cells, time_step: step, nodes, fits: Vec::new(), stats, importance: None, build_seconds: 0.0 };
        tree.fit(volume, importance)?;
        tree.build_seconds = start.elapsed().as_secs_f64();
        Ok(tree)
    }

    /// Recomputes the fits and errors for another importance function (`None`: unweighted).
    pub fn set_importance(&mut self, volume: &Volume, importance: Option<&PiecewiseLinear>) -> Result<(), VolumeError> {
        self.fit(volume, importance)
    }

    fn fit(&mut self, volume: &Volume, importance: Option<&PiecewiseLinear>) -> Result<(), VolumeError> {
        let frame = volume.frame(self.time_step)?;
        let weights: Option<Vec<f32>> = importance.map(|f| frame.par_iter().map(|&v| f.eval(v)).collect());
        let grid = fit::Grid { samples: frame, weights: weights.as_deref(), dims: volume.dims() };
        self.fits = match grid.weights {
            None => bottom_up::fit_tree(&grid, &self.nodes),
            Some(_) => self.nodes.par_iter().with_min_len(64).map(|n| fit::fit_box(&grid, n.lo, n.hi)).collect(),
        };
        self.importance = importance.cloned();
        Ok(())
    }

    /// Cells per axis of the volume the tree covers.
    pub fn cells(&self) -> [u32; 3] {
        self.cells
    }

    /// The time step the tree was built over.
    pub fn time_step(&self) -> usize {
        self.time_step
    }

    /// The nodes, root first, breadth first.
    pub fn nodes(&self) -> &[BonNode] {
        &self.nodes
    }

    /// The fits, indexed like [`nodes`](Self::nodes).
    pub fn fits(&self) -> &[NodeFit] {
        &self.fits
    }

    /// The children of a node as node indices (empty for cells and level-1 nodes).
    pub fn children(&self, i: usize) -> std::ops::Range<usize> {
        let n = &self.nodes[i];
        if n.level() < 2 {
            return 0..0;
        }
        n.first_child as usize..n.first_child as usize + n.child_count()
    }

    /// The child of node `i` (level ≥ 2) whose box holds index-space point `p` (on a split plane:
    /// the upper child). Children are stored in octant order, only those the split axes allow.
    pub fn child_containing(&self, i: usize, p: [f32; 3]) -> usize {
        let n = &self.nodes[i];
        let (half, mask) = (1u32 << (n.level() - 1), n.split_mask());
        let octant = (0..3).fold(0, |o, a| o | (((mask >> a) & 1 == 1 && p[a] >= (n.lo[a] + half) as f32) as u32) << a);
        let rank = (0..octant).filter(|o| o & !mask == 0).count();
        n.first_child as usize + rank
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
        let top = self.nodes.first().map_or(0, |n| n.level());
        let mut counts = vec![0u64; top as usize + 1];
        for n in &self.nodes {
            counts[n.level() as usize] += 1;
        }
        counts.into_iter().enumerate().map(|(l, nodes)| LevelCount { level: l as u32, nodes }).collect()
    }

    /// Bytes held by the node arrays.
    pub fn bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<BonNode>() + self.fits.len() * std::mem::size_of::<NodeFit>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gpu_layouts_have_fixed_sizes() {
        assert_eq!(std::mem::size_of::<BonNode>(), 32);
        assert_eq!(std::mem::size_of::<NodeFit>(), 64);
    }
}
