//! The top of the global tree: the nodes that more than one rank's box meets, which no rank holds
//! the samples of, fitted from every rank's part of them so each rank decides them as one process
//! would.
//!
//! Each rank builds its own tree over its box. Below the shared nodes that tree's nodes are the
//! global tree's own (the box's corner lies on a split plane of the node it was cut from, so the
//! dyadic boxes inside it are the same); its top nodes are the shared nodes cut by the box, one per
//! shared node that meets it ([`SharedNode::local`]; a shared node whose cut is a whole child shares
//! that child's local node). A shared node's fit comes from sums over its samples that add up across
//! ranks ([`crate::tree::fit::part_sums`]: moments in the node's own coordinates, `Σg²`, range),
//! each sample counted by the one rank that owns it (the box's cells' lower samples, and the
//! volume's last plane on the ranks at its end), combined with [`Communicator::all_reduce`]; with an
//! importance function a second pass sums the weighted residuals of that fit the same way. The
//! selection ([`crate::selection`]) decides the shared nodes first, with the global σ and cell
//! count, then each rank's subtrees below them.

use super::comm::{Communicator, Reduce};
use super::partition::{PartBox, Partition, PartitionError};
use crate::tree::fit::{NodePart, Sums};
use crate::tree::{layout, BonNode, BonTree, NodeFit};
use crate::volume::Stats;

/// A box of cells `[lo, hi)`.
type CellBox = ([u32; 3], [u32; 3]);

/// A child of a shared node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Child {
    /// Another shared node (index into [`SharedTop::nodes`]).
    Shared(u32),
    /// A node inside this rank's box: its index in this rank's tree.
    Local(u32),
    /// Inside another rank's box.
    Elsewhere,
}

/// A node of the global tree that several ranks' boxes meet.
#[derive(Debug, Clone)]
pub struct SharedNode {
    /// Its box of cells in the whole volume.
    pub lo: [u32; 3],
    pub hi: [u32; 3],
    /// Its fit over all its samples (corners at the box's corners).
    pub fit: NodeFit,
    pub children: Vec<Child>,
    /// The rank whose box holds the node's first cell: the one that counts it when it is drawn.
    pub owner: usize,
    /// This rank's tree's node over the node's cut by the box, when the box meets it.
    pub local: Option<u32>,
}

impl SharedNode {
    pub fn node(&self) -> BonNode {
        BonNode::new(self.lo, self.hi)
    }

    /// The node's trilinear model restricted to the box of cells `[lo, hi)` inside it (whole-volume
    /// coordinates): the same function, with the sub-box's corners (exact for a trilinear).
    pub fn fit_on(&self, lo: [u32; 3], hi: [u32; 3]) -> NodeFit {
        let c = self.fit.corners.map(f64::from);
        let t = |a: usize, x: u32| {
            let span = (self.hi[a] - self.lo[a]) as f64;
            (x - self.lo[a]) as f64 / span
        };
        let lerp = |a: f64, b: f64, t: f64| a + (b - a) * t;
        let at = |x: [u32; 3]| {
            let (tx, ty, tz) = (t(0, x[0]), t(1, x[1]), t(2, x[2]));
            let face = |z: usize| lerp(lerp(c[z], c[z | 1], tx), lerp(c[z | 2], c[z | 3], tx), ty);
            lerp(face(0), face(4), tz) as f32
        };
        let corners = std::array::from_fn(|i| at([0, 1, 2].map(|a| if i >> a & 1 == 1 { hi[a] } else { lo[a] })));
        NodeFit { corners, ..self.fit }
    }
}

/// The shared nodes, as one rank sees them, and the whole volume's numbers the selection needs.
#[derive(Debug, Clone)]
pub struct SharedTop {
    /// Root first (empty with one rank: the rank's tree is the whole tree).
    pub nodes: Vec<SharedNode>,
    /// This rank's box's first cell: local cell `c` is cell `c + offset` of the volume.
    pub offset: [u32; 3],
    /// Cells of the whole volume.
    pub total_cells: u64,
    /// The whole volume's statistics (σ, range).
    pub stats: Stats,
    pub rank: usize,
}

impl SharedTop {
    /// Finds the shared nodes of `partition`, fits them from every rank's `tree` (this rank's, over
    /// its box) and maps them onto this rank's tree. Collective: every rank calls it.
    pub fn build(
        partition: &Partition,
        comm: &dyn Communicator,
        tree: &BonTree,
        stats: Stats,
    ) -> Result<SharedTop, PartitionError> {
        let rank = comm.rank();
        let cells = partition.cells();
        let me = partition.part(rank);
        let meets =
            |lo: [u32; 3], hi: [u32; 3]| (0..partition.ranks()).filter(|&r| partition.part(r).meets(lo, hi)).count();
        // The shared nodes breadth first, each with its children's boxes.
        let mut boxes: Vec<CellBox> = Vec::new();
        // Per shared node, its children's boxes and, for the shared ones, their index.
        let mut children: Vec<Vec<(CellBox, Option<u32>)>> = Vec::new();
        if meets([0; 3], cells) > 1 {
            boxes.push(([0; 3], cells));
        }
        let mut next = 0;
        while next < boxes.len() {
            let (lo, hi) = boxes[next];
            let node = BonNode::new(lo, hi);
            let mut kids = Vec::new();
            for (clo, chi) in layout::child_boxes(&node) {
                let shared = meets(clo, chi) > 1;
                kids.push(((clo, chi), shared.then_some(boxes.len() as u32)));
                if shared {
                    boxes.push((clo, chi));
                }
            }
            children.push(kids);
            next += 1;
        }
        let fits = fit_shared(&boxes, me, cells, comm, tree, stats);
        let local_of = |lo: [u32; 3], hi: [u32; 3]| -> Result<Option<u32>, PartitionError> {
            if !me.meets(lo, hi) {
                return Ok(None);
            }
            let cut = |a: usize| (lo[a].max(me.lo[a]) - me.lo[a], hi[a].min(me.hi[a]) - me.lo[a]);
            let (clo, chi) = ([cut(0).0, cut(1).0, cut(2).0], [cut(0).1, cut(1).1, cut(2).1]);
            find_local(tree, clo, chi).map(Some).ok_or_else(|| {
                PartitionError(format!("rank {rank}: no node of its tree covers cells {clo:?}–{chi:?} of its part"))
            })
        };
        let mut nodes = Vec::with_capacity(boxes.len());
        for (i, (&(lo, hi), kids)) in boxes.iter().zip(&children).enumerate() {
            let local = local_of(lo, hi)?;
            let mut mapped = Vec::with_capacity(kids.len());
            for &((clo, chi), shared) in kids {
                mapped.push(match shared {
                    Some(s) => Child::Shared(s),
                    None if me.holds(clo, chi) => local_of(clo, chi)?.map_or(Child::Elsewhere, Child::Local),
                    None => Child::Elsewhere,
                });
            }
            let owner = (0..partition.ranks()).find(|&r| partition.part(r).holds(lo, lo.map(|v| v + 1))).unwrap_or(0);
            let n = SharedNode { lo, hi, fit: fits[i], children: mapped, owner, local };
            check_structure(tree, &n, &|lo, hi| local_of(lo, hi))?;
            nodes.push(n);
        }
        let total_cells = cells.iter().map(|&c| c as u64).product();
        Ok(SharedTop { nodes, offset: me.lo, total_cells, stats, rank })
    }
}

/// Each shared node's fit: this rank's sums over the samples it owns, combined over all ranks.
fn fit_shared(
    boxes: &[CellBox],
    me: PartBox,
    cells: [u32; 3],
    comm: &dyn Communicator,
    tree: &BonTree,
    stats: Stats,
) -> Vec<NodeFit> {
    // Every shared node's sums are shifted by the one value every rank knows.
    let f0 = stats.mean as f32;
    let parts: Vec<NodePart> = boxes.iter().map(|&(lo, hi)| node_part(lo, hi, me, cells)).collect();
    let sums: Vec<Sums> = parts.iter().map(|p| tree.part_sums(p, f0)).collect();
    let mut add: Vec<f64> = sums.iter().flat_map(|s| s.mom.iter().copied().chain([s.sq])).collect();
    let mut min: Vec<f64> = sums.iter().map(|s| s.min as f64).collect();
    let mut max: Vec<f64> = sums.iter().map(|s| s.max as f64).collect();
    comm.all_reduce(&mut add, Reduce::Sum);
    comm.all_reduce(&mut min, Reduce::Min);
    comm.all_reduce(&mut max, Reduce::Max);
    let mut fits: Vec<NodeFit> = boxes
        .iter()
        .enumerate()
        .map(|(i, &(lo, hi))| {
            let s = Sums {
                mom: std::array::from_fn(|b| add[9 * i + b]),
                sq: add[9 * i + 8],
                min: min[i] as f32,
                max: max[i] as f32,
            };
            s.fit(lo, hi, f0)
        })
        .collect();
    // With importance, the weighted residuals of those fits, summed the same way.
    if tree.importance().is_some() {
        let mut w: Vec<f64> =
            parts.iter().zip(&fits).flat_map(|(p, f)| tree.part_weighted_residuals(p, f).unwrap_or_default()).collect();
        comm.all_reduce(&mut w, Reduce::Sum);
        for (i, (f, &(lo, hi))) in fits.iter_mut().zip(boxes).enumerate() {
            let count: f64 = (0..3).map(|a| (hi[a] - lo[a] + 1) as f64).product();
            f.werr_trilinear = (w[2 * i].max(0.0) / count).sqrt() as f32;
            f.werr_constant = (w[2 * i + 1].max(0.0) / count).sqrt() as f32;
        }
    }
    // A node below level 2 keeps its errors narrowed in one process's tree: the same here, so the
    // ranks decide on what one process decides on.
    for (f, &(lo, hi)) in fits.iter_mut().zip(boxes) {
        if !BonNode::new(lo, hi).keeps_fit() {
            for e in [&mut f.err_constant, &mut f.err_trilinear, &mut f.werr_constant, &mut f.werr_trilinear] {
                *e = crate::tree::narrow::rounded(*e);
            }
        }
    }
    fits
}

/// The samples of the node over cells `[lo, hi)` that rank box `me` owns, in the coordinates of its
/// part's samples (which start at `me.lo`): its cells' lower samples, and the volume's last sample
/// plane where the box ends at the volume's end.
fn node_part(lo: [u32; 3], hi: [u32; 3], me: PartBox, cells: [u32; 3]) -> NodePart {
    let owned_hi = |a: usize| me.hi[a] + u32::from(me.hi[a] == cells[a]);
    let take = |a: usize| {
        let from = lo[a].max(me.lo[a]);
        let to = (hi[a] + 1).min(owned_hi(a)).max(from);
        ((from - me.lo[a]) as usize, (to - me.lo[a]) as usize)
    };
    let (x, y, z) = (take(0), take(1), take(2));
    let empty = x.0 == x.1 || y.0 == y.1 || z.0 == z.1;
    NodePart {
        origin: [0, 1, 2].map(|a| lo[a] as i64 - me.lo[a] as i64),
        n: [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize),
        take_lo: [x.0, y.0, z.0],
        take_hi: if empty { [x.0, y.0, z.0] } else { [x.1, y.1, z.1] },
    }
}

/// The node of `tree` over exactly the cells `[lo, hi)`.
fn find_local(tree: &BonTree, lo: [u32; 3], hi: [u32; 3]) -> Option<u32> {
    let mut i = 0;
    loop {
        let n = tree.node(i);
        if (n.lo(), n.hi()) == (lo, hi) {
            return Some(i as u32);
        }
        i = tree.children(i).find(|&c| {
            let n = tree.node(c);
            (0..3).all(|a| n.lo()[a] <= lo[a] && hi[a] <= n.hi()[a])
        })?;
    }
}

/// A shared node's local node has as children exactly the local nodes of its children's cuts (or
/// is itself the one child's cut): what lets the selection walk from one to the other.
fn check_structure(
    tree: &BonTree,
    n: &SharedNode,
    local_of: &dyn Fn([u32; 3], [u32; 3]) -> Result<Option<u32>, PartitionError>,
) -> Result<(), PartitionError> {
    let Some(me) = n.local else { return Ok(()) };
    let mut want = Vec::new();
    for (lo, hi) in layout::child_boxes(&n.node()) {
        if let Some(l) = local_of(lo, hi)? {
            want.push(l as usize);
        }
    }
    want.sort_unstable();
    let have: Vec<usize> = tree.children(me as usize).collect();
    if want == [me as usize] || want == have {
        return Ok(());
    }
    Err(PartitionError(format!(
        "the part's tree does not follow the volume's below the shared node {:?}–{:?} (children {want:?}, tree's {have:?})",
        n.lo, n.hi
    )))
}

#[cfg(test)]
mod tests {
    use super::super::comm::run_threads;
    use super::*;
    use crate::piecewise::PiecewiseLinear;
    use crate::volume::synthetic::Synthetic;

    /// Every shared node's fit, made from the ranks' parts, is the fit one process's tree has for
    /// that node — model, range and errors, plain and importance-weighted — and its local node
    /// covers the node's cut by the rank's box. (The sums are f64 either way: the two agree bit for
    /// bit in f32 here.)
    #[test]
    fn shared_fits_are_the_whole_trees_fits() {
        let v = Synthetic::parse("hipip-like:40x23x65").unwrap().generate().unwrap();
        let (lo, hi) = v.range();
        let importance = PiecewiseLinear::non_negative(vec![[lo, 0.2], [hi, 1.5]]).unwrap();
        let whole = BonTree::build(&v, 0, Some(&importance)).unwrap();
        let stats = whole.stats();
        let cells = v.cells().map(|c| c as u32);
        let mut worst = 0.0f32;
        for ranks in [2, 3, 4] {
            let partition = Partition::new(cells, ranks).unwrap();
            let tops = run_threads(ranks, |c| {
                let me = partition.part(c.rank());
                let part = v.part(0, me.lo.map(|x| x as usize), me.cells().map(|x| x as usize + 1)).unwrap();
                let tree = BonTree::build(&part, 0, Some(&importance)).unwrap();
                let top = SharedTop::build(&partition, c, &tree, stats).unwrap();
                let box_of = |l: u32| {
                    let n = tree.node(l as usize);
                    (n.lo(), n.hi())
                };
                let covered: Vec<Option<CellBox>> = top.nodes.iter().map(|n| n.local.map(box_of)).collect();
                (top, covered)
            });
            assert!(!tops[0].0.nodes.is_empty(), "{ranks} ranks share the root at least");
            for (rank, (top, covered)) in tops.iter().enumerate() {
                let me = partition.part(rank);
                for (n, cover) in top.nodes.iter().zip(covered) {
                    let i = whole.nodes().position(|w| (w.lo(), w.hi()) == (n.lo, n.hi)).expect("a whole tree's node");
                    let (got, want) = (n.fit, whole.fit(i));
                    let pairs = got.corners.iter().zip(&want.corners).map(|(a, b)| (*a, *b)).chain([
                        (got.min, want.min),
                        (got.max, want.max),
                        (got.mean, want.mean),
                        (got.err_constant, want.err_constant),
                        (got.err_trilinear, want.err_trilinear),
                        (got.werr_constant, want.werr_constant),
                        (got.werr_trilinear, want.werr_trilinear),
                    ]);
                    for (a, b) in pairs {
                        worst = worst.max((a - b).abs() / (hi - lo));
                    }
                    assert!(got.err_trilinear > 0.0 && got.werr_trilinear != got.err_trilinear, "node {i}: a real fit");
                    // The local node is the cut, in the part's cells.
                    let cut = me.meets(n.lo, n.hi).then(|| {
                        let c = |a: usize| (n.lo[a].max(me.lo[a]) - me.lo[a], n.hi[a].min(me.hi[a]) - me.lo[a]);
                        ([c(0).0, c(1).0, c(2).0], [c(0).1, c(1).1, c(2).1])
                    });
                    assert_eq!(*cover, cut, "{ranks} ranks, rank {rank}, node {i}");
                }
            }
        }
        assert!(worst <= 1e-5, "off by {worst} of the range");
    }
}
