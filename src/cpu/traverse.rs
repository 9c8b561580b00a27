//! The paper's Figure 2: recursive descent through the selection along one ray.
//!
//! `rayCastRegion` becomes [`node`]: an accepted region is integrated from entry to exit with its
//! model; a refined one is walked child by child. Children are found from the split planes the ray
//! crosses inside the node: each crossing's `t` is computed from the integer plane index
//! (`(plane − o)/d`), never accumulated, and the octant the ray starts in comes from comparing the
//! entry `t` with those crossings, so the segments of one node telescope exactly from entry to exit.
//! Level-1 nodes are walked the same way over their cells.

use super::ray::{Frame, RayState};
use crate::selection::Decision;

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

/// Walks node `i` of the tree from `ta` to `tb`.
pub(crate) fn node(f: &Frame, r: &mut RayState, i: usize, ta: f32, tb: f32) {
    if tb <= ta || r.done(f) {
        return;
    }
    r.counts.regions += 1;
    let tree = &f.p.tree;
    let n = tree.nodes()[i];
    let fit = &tree.fits()[i];
    match f.p.selection.decisions()[i] {
        Decision::Empty | Decision::Clipped | Decision::Unreached => r.leaf(ta, tb),
        Decision::Constant => {
            r.leaf(ta, tb);
            r.integrate(f, &crate::optics::Patch::constant(fit.mean), ta, tb)
        }
        Decision::Trilinear => {
            r.leaf(ta, tb);
            r.integrate_box(f, fit.corners, (n.lo, n.hi), (ta, tb), None)
        }
        Decision::Cell => {
            r.counts.regions -= 1;
            r.cell(f, n.lo, ta, tb)
        }
        Decision::Descend => {
            let half = 1u32 << (n.level() - 1);
            let mask = n.split_mask();
            // Split-plane crossings inside (ta, tb), and the octant at ta.
            let mut crossings = [(0.0f32, 0usize); 3];
            let mut nc = 0;
            let mut octant = 0u32;
            for a in 0..3 {
                if mask & (1 << a) == 0 {
                    continue;
                }
                let plane = n.lo[a] + half;
                let ts = r.t_plane(a, plane);
                let above = if r.d[a] > 0.0 {
                    ta >= ts
                } else if r.d[a] < 0.0 {
                    ta < ts
                } else {
                    r.o[a] >= plane as f32
                };
                if above {
                    octant |= 1 << a;
                }
                if ts > ta && ts < tb {
                    crossings[nc] = (ts, a);
                    nc += 1;
                }
            }
            crossings[..nc].sort_unstable_by(|x, y| x.0.total_cmp(&y.0));
            let mut t = ta;
            let ends = crossings[..nc].iter().map(|&(t, a)| (t, Some(a))).chain(std::iter::once((tb, None)));
            for (t_next, axis) in ends {
                if t_next > t {
                    if n.level() == 1 {
                        let c = [0, 1, 2].map(|a| n.lo[a] + ((octant >> a) & 1));
                        r.cell(f, c, t, t_next);
                    } else {
                        let child = n.first_child as usize + RANK[mask as usize][octant as usize] as usize;
                        node(f, r, child, t, t_next);
                    }
                    if r.done(f) {
                        return;
                    }
                }
                if let Some(a) = axis {
                    octant ^= 1 << a;
                }
                t = t_next;
            }
        }
    }
}
