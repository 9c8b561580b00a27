//! The front-to-back order of a node's children (or a level-1 node's cells) for a view.

use crate::tree::BonNode;
use glam::Vec3;

/// The viewing geometry that fixes a front-to-back order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ViewOrder {
    /// Parallel rays along this direction (index space): one order for every ray.
    Direction(Vec3),
    /// Rays from this eye point, in cell coordinates (cell `i` spans `[i, i+1]`).
    Eye(Vec3),
}

impl ViewOrder {
    /// Per axis, whether the upper half comes first across the plane at `split`.
    fn upper_first(&self, axis: usize, split: f32) -> bool {
        match *self {
            ViewOrder::Direction(d) => d[axis] < 0.0,
            ViewOrder::Eye(e) => e[axis] > split,
        }
    }

    /// XOR mask over octant bits that puts the near octants first (for the node's split planes).
    fn flip(&self, n: &BonNode) -> u32 {
        let half = 1u32 << (n.level().max(1) - 1);
        let mut flip = 0;
        for a in 0..3 {
            if n.split_mask() & (1 << a) != 0 && self.upper_first(a, (n.lo()[a] + half) as f32) {
                flip |= 1 << a;
            }
        }
        flip
    }

    /// The node's children as ranks into its child list, nearest first. Visiting octants in the order
    /// `k XOR flip` is a valid front-to-back order: two octants that one ray can cross in turn differ
    /// only in axes where the nearer one has the near bit.
    pub fn child_ranks(&self, n: &BonNode) -> Vec<usize> {
        let mask = n.split_mask();
        let flip = self.flip(n);
        (0u32..8).map(|k| k ^ flip).filter(|o| o & !mask == 0).map(|o| octant_rank(o, mask)).collect()
    }

    /// The cells of a level-1 node, nearest first.
    pub fn cells_in(&self, n: &BonNode) -> Vec<[u32; 3]> {
        let mask = n.split_mask();
        let flip = self.flip(n);
        (0u32..8)
            .map(|k| k ^ flip)
            .filter(|o| o & !mask == 0)
            .map(|o| [0, 1, 2].map(|a| n.lo()[a] + ((o >> a) & 1)))
            .collect()
    }
}

/// Position of octant `o` among the octants allowed by `mask`, in increasing octant order.
fn octant_rank(o: u32, mask: u32) -> usize {
    (0..o).filter(|p| p & !mask == 0).count()
}
