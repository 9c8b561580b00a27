//! The paper's Figure 2: recursive descent through the selection along one ray — from the root
//! (`CpuMethod::Descent`), or from the node of each brick the ray enters ([`super::bricks`]).
//!
//! `rayCastRegion` becomes [`node`]: an accepted region is integrated from entry to exit with its
//! model; a refined one is walked child by child. Children are found from the split planes the ray
//! crosses inside the node: each crossing's `t` is computed from the integer plane index
//! (`(plane − o)/d`), never accumulated, and the octant the ray starts in comes from comparing the
//! entry `t` with those crossings, so the segments of one node telescope exactly from entry to exit.
//! Level-1 nodes are walked the same way over their cells. A node of level ≤ [`CELL_WALK_LEVEL`]
//! that the selection draws wholly as cells is walked cell to cell instead ([`grid::walk_selected`]):
//! its transparent cells are skipped one by one rather than as nodes, which costs less than
//! descending through up to three levels per cell (the CT head's VTK view: 2.9 M node visits for 7.3 M,
//! 0.75× the frame).

use super::grid;
use super::ray::{first_crossing, Frame, RayState};
use crate::selection::Decision;
use crate::tree::{layout, BonNode};

/// Rank of each octant among the octants a split mask allows (`RANK[mask][octant]`).
const RANK: [[u8; 8]; 8] = {
    let mut t = [[0u8; 8]; 8];
    let mut mask = 0;
    while mask < 8 {
        let mut o = 0;
        let mut r = 0;
        while o < 8 {
            if o & !mask == 0 {
                t[mask][o] = r;
                r += 1;
            }
            o += 1;
        }
        mask += 1;
    }
    t
};

/// The highest level whose nodes a ray walks cell by cell when the selection draws them so.
pub(crate) const CELL_WALK_LEVEL: u32 = 3;

/// Walks the tree from `ta` to `tb`, from the root.
pub(crate) fn root(f: &Frame, r: &mut RayState, ta: f32, tb: f32) {
    node(f, r, 0, &f.p.tree.node(0), ta, tb)
}

/// Walks node `i` of the tree, whose box is `n`, from `ta` to `tb`.
pub(crate) fn node(f: &Frame, r: &mut RayState, i: usize, n: &BonNode, ta: f32, tb: f32) {
    if tb <= ta || r.done(f) {
        return;
    }
    r.counts.regions += 1;
    let tree = &f.p.tree;
    match f.p.selection.decisions()[i] {
        Decision::Empty | Decision::Clipped | Decision::Unreached => r.leaf(ta, tb),
        Decision::Constant => {
            r.leaf(ta, tb);
            r.integrate(f, &crate::optics::Patch::constant(f.p.selection.fit(tree, i).mean), ta, tb)
        }
        Decision::Trilinear => {
            r.leaf(ta, tb);
            r.integrate_box(f, f.p.selection.fit(tree, i).corners, (n.lo(), n.hi()), (ta, tb), None)
        }
        Decision::Cell => {
            r.counts.regions -= 1;
            r.selected_cell(f, n.lo(), ta, tb)
        }
        // A small subtree drawn cell by cell: stepping from cell to cell costs less than the descent.
        Decision::Descend if n.level() <= CELL_WALK_LEVEL && f.p.selection.drawn_by_cells(i) => {
            grid::walk_selected(f, r, n.lo(), n.hi(), ta, tb)
        }
        Decision::Descend => descend(f, r, i, n, ta, tb),
    }
}

/// A refined node: its children (or, at level 1, its cells) in the order the ray meets them.
#[inline]
fn descend(f: &Frame, r: &mut RayState, i: usize, n: &BonNode, ta: f32, tb: f32) {
    // The level and box follow from the node's record: worked out once, not per child.
    let (level, lo) = (n.level(), n.lo());
    // Where its children are (a level-1 node's are cells).
    let first_child = if level >= 2 { f.p.tree.first_child(i) } else { 0 };
    let half = 1u32 << (level - 1);
    let mask = n.split_mask();
    // Where the ray crosses each split plane inside (ta, tb) (∞ if it does not), and the octant at ta.
    let mut cross = [f32::INFINITY; 3];
    let mut octant = 0u32;
    for (a, cross_a) in cross.iter_mut().enumerate() {
        if mask & (1 << a) == 0 {
            continue;
        }
        let plane = lo[a] + half;
        let ts = r.t_plane(a, plane);
        let above = if r.d[a] > 0.0 {
            ta >= ts
        } else if r.d[a] < 0.0 {
            ta < ts
        } else {
            r.o[a] >= plane as f32
        };
        octant |= (above as u32) << a;
        if ts > ta && ts < tb {
            *cross_a = ts;
        }
    }
    let decisions = f.p.selection.decisions();
    let mut t = ta;
    loop {
        // The nearest crossing left.
        let a = first_crossing(cross);
        let t_next = cross[a].min(tb);
        if t_next > t {
            if level == 1 {
                let c = [0, 1, 2].map(|k| lo[k] + ((octant >> k) & 1));
                r.selected_cell(f, c, t, t_next);
            } else {
                let child = first_child + RANK[mask as usize][octant as usize] as usize;
                if matches!(decisions[child], Decision::Empty | Decision::Clipped | Decision::Unreached) {
                    // Skipped without the call: the same count and record as `node` would leave.
                    r.counts.regions += 1;
                    r.leaf(t, t_next);
                } else {
                    // Its box from this one's: the tree would find it through the parent again.
                    let (child_lo, child_hi) = layout::octant_box(n, (half, mask), octant);
                    node(f, r, child, &BonNode::new(child_lo, child_hi), t, t_next);
                }
            }
            if r.done(f) {
                return;
            }
        }
        if t_next >= tb {
            return;
        }
        octant ^= 1 << a;
        cross[a] = f32::INFINITY;
        t = t_next;
    }
}
