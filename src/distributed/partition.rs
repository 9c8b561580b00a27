//! How the volume is divided among ranks: a k-d tree whose planes are the BON tree's own split
//! planes, so each rank's box is a union of whole subtrees and every region the tree can draw lies
//! either inside one rank's box or is one of the few shared nodes above them ([`super::shared`]).
//!
//! A box with more than one rank is cut at a split plane of the smallest BON node that holds it —
//! the plane among that node's splits that crosses the box along its longest side — and its ranks
//! are halved (the lower half of the rank numbers takes the lower side). With a power-of-two rank
//! count the cut at depth `d` of the k-d tree therefore separates ranks that differ in bit
//! `log₂n − 1 − d`, which is what binary swap pairs on ([`Partition::rounds`]).
//!
//! The boxes are convex and separated by planes, so the front-to-back order of the ranks' images
//! for a view is the k-d tree's traversal with the viewer's side of each plane first
//! ([`Partition::front_to_back`]).

use crate::tree::{layout, BonNode};
use glam::Vec3;

/// A rank's box of cells `[lo, hi)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PartBox {
    pub lo: [u32; 3],
    pub hi: [u32; 3],
}

impl PartBox {
    /// Whether the box of cells `[lo, hi)` lies inside this one.
    pub fn holds(&self, lo: [u32; 3], hi: [u32; 3]) -> bool {
        (0..3).all(|a| self.lo[a] <= lo[a] && hi[a] <= self.hi[a])
    }

    /// Whether the box of cells `[lo, hi)` shares a cell with this one.
    pub fn meets(&self, lo: [u32; 3], hi: [u32; 3]) -> bool {
        (0..3).all(|a| lo[a] < self.hi[a] && self.lo[a] < hi[a])
    }

    pub fn cells(&self) -> [u32; 3] {
        [0, 1, 2].map(|a| self.hi[a] - self.lo[a])
    }
}

#[derive(Debug, Clone, Copy)]
enum Kd {
    Rank(usize),
    Split(usize),
}

#[derive(Debug, Clone, Copy)]
struct Split {
    axis: usize,
    plane: u32,
    low: Kd,
    high: Kd,
}

/// The ranks' boxes and the k-d tree of planes between them.
#[derive(Debug, Clone)]
pub struct Partition {
    cells: [u32; 3],
    boxes: Vec<PartBox>,
    splits: Vec<Split>,
    root: Kd,
}

/// Why a volume cannot be divided among the ranks asked for.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PartitionError(pub(super) String);

impl Partition {
    /// Divides a volume of `cells` among `ranks` ranks (at least 1).
    pub fn new(cells: [u32; 3], ranks: usize) -> Result<Partition, PartitionError> {
        let mut p = Partition {
            cells,
            boxes: vec![PartBox { lo: [0; 3], hi: [0; 3] }; ranks.max(1)],
            splits: Vec::new(),
            root: Kd::Rank(0),
        };
        p.root = p.divide(PartBox { lo: [0; 3], hi: cells }, 0..ranks.max(1))?;
        Ok(p)
    }

    fn divide(&mut self, b: PartBox, ranks: std::ops::Range<usize>) -> Result<Kd, PartitionError> {
        if ranks.len() == 1 {
            self.boxes[ranks.start] = b;
            return Ok(Kd::Rank(ranks.start));
        }
        let node = smallest_node_holding(self.cells, b);
        // A level-1 node's children are cells: no subtree is left to give a rank.
        let half = 1u32 << (node.level().max(2) - 1);
        let crossing = |a: usize| {
            let plane = node.lo()[a] + half;
            (node.split_mask() >> a & 1 == 1 && b.lo[a] < plane && plane < b.hi[a]).then_some(plane)
        };
        let cut = (0..3).filter_map(|a| crossing(a).map(|p| (a, p))).max_by_key(|&(a, _)| (b.hi[a] - b.lo[a], 2 - a));
        let Some((axis, plane)) = cut.filter(|_| node.level() >= 2) else {
            return Err(PartitionError(format!(
                "a volume of {:?} cells cannot be divided among {} ranks along its tree's split planes: a box of {:?} cells is left for {} ranks",
                self.cells,
                self.boxes.len(),
                b.cells(),
                ranks.len()
            )));
        };
        let mid = ranks.start + ranks.len() / 2;
        let (mut low, mut high) = (b, b);
        low.hi[axis] = plane;
        high.lo[axis] = plane;
        let low = self.divide(low, ranks.start..mid)?;
        let high = self.divide(high, mid..ranks.end)?;
        self.splits.push(Split { axis, plane, low, high });
        Ok(Kd::Split(self.splits.len() - 1))
    }

    pub fn ranks(&self) -> usize {
        self.boxes.len()
    }

    /// Cells per axis of the whole volume.
    pub fn cells(&self) -> [u32; 3] {
        self.cells
    }

    /// Rank `r`'s box of cells.
    pub fn part(&self, r: usize) -> PartBox {
        self.boxes[r]
    }

    /// The ranks front to back for a view: with `low_first(axis, plane)` saying whether the low
    /// side of a plane is nearer the viewer.
    pub fn front_to_back(&self, low_first: impl Fn(usize, u32) -> bool) -> Vec<usize> {
        let mut order = Vec::with_capacity(self.boxes.len());
        let mut stack = vec![self.root];
        while let Some(k) = stack.pop() {
            match k {
                Kd::Rank(r) => order.push(r),
                Kd::Split(s) => {
                    let s = self.splits[s];
                    let (near, far) = if low_first(s.axis, s.plane) { (s.low, s.high) } else { (s.high, s.low) };
                    stack.push(far);
                    stack.push(near);
                }
            }
        }
        order
    }

    /// The compositing rounds, each a list of groups of ranks that exchange image pieces: binary
    /// swap (pairs across one k-d level per round, deepest first) for a power-of-two count, else one
    /// round of direct send among all ranks — radix-k with `k = 2` or `k = n`.
    pub fn rounds(&self) -> Vec<Vec<Vec<usize>>> {
        let n = self.boxes.len();
        if n == 1 {
            return Vec::new();
        }
        if !n.is_power_of_two() {
            return vec![vec![(0..n).collect()]];
        }
        (0..n.trailing_zeros())
            .map(|bit| (0..n).filter(|r| r >> bit & 1 == 0).map(|r| vec![r, r | 1 << bit]).collect())
            .collect()
    }
}

/// Whether the low side of the plane `index[axis] = plane` meets the rays of a camera first, in
/// sample-index space: for an orthographic view, when the rays run toward +axis; for a perspective
/// one, when the eye is on the low side.
pub fn low_side_first(perspective_eye: Option<Vec3>, forward: Vec3, axis: usize, plane: u32) -> bool {
    match perspective_eye {
        Some(eye) => eye[axis] < plane as f32,
        None => forward[axis] > 0.0,
    }
}

/// The smallest BON node of a volume of `cells` whose box holds `b`.
pub(super) fn smallest_node_holding(cells: [u32; 3], b: PartBox) -> BonNode {
    let mut node = BonNode::new([0; 3], cells);
    loop {
        if node.level() < 1 {
            return node;
        }
        let inner = layout::child_boxes(&node).find(|&(lo, hi)| PartBox { lo, hi }.holds(b.lo, b.hi));
        match inner {
            Some((lo, hi)) if (lo, hi) != (node.lo(), node.hi()) => node = BonNode::new(lo, hi),
            _ => return node,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_tiles(p: &Partition) {
        let c = p.cells();
        let total: u64 = (0..p.ranks()).map(|r| p.part(r).cells().iter().map(|&v| v as u64).product::<u64>()).sum();
        assert_eq!(total, c.iter().map(|&v| v as u64).product::<u64>(), "the boxes tile the volume");
        for r in 0..p.ranks() {
            for s in r + 1..p.ranks() {
                let (a, b) = (p.part(r), p.part(s));
                assert!(!a.meets(b.lo, b.hi), "ranks {r} and {s} overlap: {a:?} {b:?}");
            }
        }
    }

    #[test]
    fn boxes_are_unions_of_whole_subtrees() {
        for (cells, ranks) in
            [([255, 255, 112], 4), ([255, 255, 112], 8), ([63; 3], 3), ([98, 40, 17], 5), ([31; 3], 16)]
        {
            let p = Partition::new(cells, ranks).unwrap();
            check_tiles(&p);
            for r in 0..ranks {
                let b = p.part(r);
                // Every cut is a BON split plane: each box's lower corner lies on a multiple of the
                // size of the node the cut was in, so the box is a union of that node's children.
                let node = smallest_node_holding(cells, b);
                assert!(node.level() >= 1, "rank {r}: {b:?}");
                for (lo, hi) in layout::child_boxes(&node) {
                    let child = PartBox { lo, hi };
                    assert!(
                        b.holds(lo, hi) || !b.meets(lo, hi) || child.holds(b.lo, b.hi),
                        "rank {r} cuts child {child:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_cube_splits_into_its_octants() {
        let p = Partition::new([64; 3], 8).unwrap();
        let mut boxes: Vec<_> = (0..8).map(|r| p.part(r)).collect();
        boxes.sort_by_key(|b| b.lo);
        let mut octants: Vec<_> =
            layout::child_boxes(&BonNode::new([0; 3], [64; 3])).map(|(lo, hi)| PartBox { lo, hi }).collect();
        octants.sort_by_key(|b| b.lo);
        assert_eq!(boxes, octants);
    }

    #[test]
    fn front_to_back_follows_the_view() {
        let p = Partition::new([64; 3], 4).unwrap();
        let dir = Vec3::new(1.0, -1.0, 0.5);
        let order = p.front_to_back(|a, plane| low_side_first(None, dir, a, plane));
        // Along the view, each box's lower corner projected on the direction never decreases
        // (boxes equal in size and separated by planes).
        let key = |r: usize| Vec3::from(p.part(r).lo.map(|v| v as f32)).dot(dir);
        assert!(order.windows(2).all(|w| key(w[0]) <= key(w[1])), "{order:?}");
        // A perspective eye inside the volume puts its own box first.
        let eye = Vec3::new(40.0, 10.0, 10.0);
        let first = p.front_to_back(|a, plane| low_side_first(Some(eye), dir, a, plane))[0];
        let b = p.part(first);
        assert!((0..3).all(|a| (b.lo[a] as f32) <= eye[a] && eye[a] <= b.hi[a] as f32), "{b:?}");
    }

    #[test]
    fn binary_swap_pairs_are_kd_siblings() {
        // Power of two: each round's pairs are separated by one plane (the rounds' groups merge
        // boxes into larger boxes), so the union of a group after each round is a box.
        let p = Partition::new([64, 64, 32], 8).unwrap();
        let mut merged: Vec<PartBox> = (0..8).map(|r| p.part(r)).collect();
        for round in p.rounds() {
            for g in &round {
                let (a, b) = (merged[g[0]], merged[g[1]]);
                let lo = [0, 1, 2].map(|i| a.lo[i].min(b.lo[i]));
                let hi = [0, 1, 2].map(|i| a.hi[i].max(b.hi[i]));
                let vol = |x: PartBox| x.cells().iter().map(|&v| v as u64).product::<u64>();
                let u = PartBox { lo, hi };
                assert_eq!(vol(u), vol(a) + vol(b), "round pairs {g:?} form a box");
                merged[g[0]] = u;
                merged[g[1]] = u;
            }
        }
        assert!(merged.iter().all(|b| *b == PartBox { lo: [0; 3], hi: [64, 64, 32] }));
        assert_eq!(Partition::new([64; 3], 3).unwrap().rounds(), vec![vec![vec![0, 1, 2]]]);
    }

    #[test]
    fn too_many_ranks_is_an_error() {
        let e = Partition::new([3, 3, 3], 64).unwrap_err();
        assert!(e.to_string().contains("cannot be divided among 64 ranks"), "{e}");
    }
}
