//! The branch-on-need split rule: which boxes of cells the tree's nodes cover.
//!
//! Conceptually the root is the cube of side `2^K ≥` the largest cell extent, and a node at level `L`
//! is a dyadic cube of side `2^L` clipped to the cell grid. It splits along each axis whose clipped
//! extent exceeds `2^(L−1)`, into the non-empty clipped octants, so the lower child along a split axis is
//! always a power of two wide and nothing lies outside the data. A cube that would have a single child
//! *is* that child: the node keeps the lowest level at which its box is the same. Level-0 boxes are
//! single cells. [`bon_nodes_per_level`] counts the nodes in closed form, independently of the
//! construction, so tests can check one against the other.

use super::BonNode;

/// The level at which a box (aligned to `2^level`) actually splits: the lowest level whose half-size
/// some axis still exceeds. 0 means the box is one cell. The rule, as the tests hold
/// [`BonNode::level`] to it.
#[cfg(test)]
fn split_level(lo: [u32; 3], hi: [u32; 3], mut level: u32) -> u32 {
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    while level > 0 && ext.iter().all(|&e| e <= 1 << (level - 1)) {
        level -= 1;
    }
    level
}

/// The level of the root: the smallest `K` with `2^K ≥` every cell extent.
pub(crate) fn root_level(cells: [u32; 3]) -> u32 {
    let m = cells.iter().copied().max().unwrap_or(1).max(1);
    32 - (m - 1).leading_zeros()
}

/// The child boxes of a node, in octant order (x-high is bit 0, y-high bit 1, z-high bit 2), restricted
/// to the node's split axes. Each child box is aligned to `2^(level−1)`.
pub(crate) fn child_boxes(node: &BonNode) -> impl Iterator<Item = ([u32; 3], [u32; 3])> + '_ {
    let (half, mask) = (half_side(node), node.split_mask());
    (0u32..8).filter(move |o| o & !mask == 0).map(move |o| octant_box(node, (half, mask), o))
}

/// Half the side of a node's level: where it splits.
#[inline]
pub(crate) fn half_side(node: &BonNode) -> u32 {
    1u32 << (node.level().max(1) - 1)
}

/// The box of a node's child in `octant`, the node splitting at `half` along the axes of `mask`.
#[inline]
pub(crate) fn octant_box(node: &BonNode, (half, mask): (u32, u32), octant: u32) -> ([u32; 3], [u32; 3]) {
    let (mut lo, mut hi) = (node.lo(), node.hi());
    for a in 0..3 {
        if mask & (1 << a) != 0 {
            let mid = lo[a] + half;
            if octant & (1 << a) != 0 {
                lo[a] = mid;
            } else {
                hi[a] = mid;
            }
        }
    }
    (lo, hi)
}

/// A node's `k`-th child (children are stored in octant order, only the octants its split axes
/// allow), as a node.
#[inline]
pub(crate) fn child_box(node: &BonNode, k: usize) -> BonNode {
    let mask = node.split_mask();
    // The k-th octant whose bits lie within the mask: k's bits spread over the mask's.
    let (mut octant, mut bit) = (0u32, 0);
    for a in 0..3 {
        if mask & (1 << a) != 0 {
            octant |= ((k as u32 >> bit) & 1) << a;
            bit += 1;
        }
    }
    let (lo, hi) = octant_box(node, (half_side(node), mask), octant);
    BonNode::new(lo, hi)
}

/// Builds the node topology breadth first: the root at index 0, every node's children contiguous.
/// Children of level-1 nodes are cells and are not stored; a single cell that is the child of a
/// higher node is stored as a level-0 node. Returns the nodes and, for each node of level 2 and up
/// in node order (the nodes with node children), the index of its first child.
pub(crate) fn build_topology(cells: [u32; 3]) -> (Vec<BonNode>, Vec<u32>) {
    let root_lo = [0; 3];
    let mut nodes = Vec::with_capacity(bon_nodes_per_level(cells).iter().sum::<u64>() as usize + 1);
    let mut first_children = Vec::new();
    nodes.push(BonNode::new(root_lo, cells));
    let mut i = 0;
    while i < nodes.len() {
        let node = nodes[i];
        if node.level() >= 2 {
            first_children.push(nodes.len() as u32);
            for (lo, hi) in child_boxes(&node) {
                nodes.push(BonNode::new(lo, hi));
            }
        }
        i += 1;
    }
    (nodes, first_children)
}

/// The number of nodes that split at each level `1..=K` (index 0 holds level 0 and is left 0: cells
/// are not counted as nodes), in closed form. At level `L` an axis of `n` cells has `⌈n/2^L⌉` dyadic
/// intervals, and only the last can be short (`≤ 2^(L−1)`, when `n mod 2^L` is in `1..=2^(L−1)`); a
/// cube is collapsed into its single child exactly when it is short along every axis.
pub fn bon_nodes_per_level(cells: [u32; 3]) -> Vec<u64> {
    let k = root_level(cells);
    let mut out = vec![0u64; k as usize + 1];
    for (l, slot) in out.iter_mut().enumerate().skip(1) {
        let side = 1u64 << l;
        let half = side / 2;
        let total: u64 = cells.iter().map(|&n| (n as u64).div_ceil(side)).product();
        let short: u64 = cells
            .iter()
            .map(|&n| {
                let r = n as u64 % side;
                u64::from(r > 0 && r <= half)
            })
            .product();
        *slot = total - short;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn root_level_is_the_smallest_cover() {
        assert_eq!(root_level([1, 1, 1]), 0);
        assert_eq!(root_level([2, 1, 1]), 1);
        assert_eq!(root_level([255, 255, 112]), 8);
        assert_eq!(root_level([256, 3, 3]), 8);
        assert_eq!(root_level([257, 3, 3]), 9);
    }

    #[test]
    fn collapses_single_child_chains() {
        // 17 cells along x: the upper child [16, 17) of the root is one cell.
        let (nodes, first_children) = build_topology([17, 1, 1]);
        assert_eq!(nodes[0].level(), 5);
        let kids: Vec<_> = (0..nodes[0].child_count()).map(|c| nodes[first_children[0] as usize + c]).collect();
        assert_eq!(kids[0].lo, [0, 0, 0]);
        assert_eq!(kids[0].hi, [16, 1, 1]);
        assert_eq!(kids[1].level(), 0, "a lone cell");
        assert_eq!(kids[1].lo, [16, 0, 0]);
    }

    /// A node's level follows from its box ([`BonNode::level`]); it is the level the split rule
    /// gives it, from the root's down.
    #[test]
    fn levels_follow_from_boxes() {
        for cells in [[17, 1, 1], [255, 255, 112], [63, 20, 5], [2, 2, 2], [1, 1, 1], [33, 64, 7]] {
            let (nodes, first_children) = build_topology(cells);
            assert_eq!(nodes[0].level(), split_level([0; 3], cells, root_level(cells)), "{cells:?}");
            assert_eq!(first_children.len(), nodes.iter().filter(|n| n.level() >= 2).count());
            for (n, &first) in nodes.iter().filter(|n| n.level() >= 2).zip(&first_children) {
                let kids = &nodes[first as usize..][..n.child_count()];
                for ((lo, hi), kid) in child_boxes(n).zip(kids) {
                    assert_eq!((kid.lo(), kid.hi()), (lo, hi));
                    assert_eq!(kid.level(), split_level(lo, hi, n.level() - 1), "{cells:?} {lo:?}..{hi:?}");
                }
            }
        }
    }

    #[test]
    fn formula_matches_small_cases() {
        // 2x2x2 cells: one level-1 node. 3x1x1: root level 2 splits into [0,2) (level 1) and a cell.
        assert_eq!(bon_nodes_per_level([2, 2, 2]), vec![0, 1]);
        assert_eq!(bon_nodes_per_level([3, 1, 1]), vec![0, 1, 1]);
        assert_eq!(bon_nodes_per_level([1, 1, 1]), vec![0]);
    }
}
