//! The selection seen through a grid of bricks — the tree's boxes of level 3, 8³ cells aligned to 8
//! — so that a ray steps brick to brick across the volume instead of descending from the root
//! through every level above them, and the paper's descent ([`traverse`]) starts at a brick.
//!
//! Above level 3 a node's box is a whole number of bricks, so what the selection decides there is
//! one of three things for each brick in it: skipped (the node is transparent, clipped or not
//! reached), part of one region drawn whole by its model, or handed to the node of level ≤ 3 that
//! covers the brick. The map records that per brick once per frame (a pass over the nodes above
//! level 3 and one entry per brick); the ray then walks bricks as the cell walk walks cells
//! (Amanatides & Woo, crossings from the integer plane, ties one axis at a time), which is the
//! order the descent meets them in: a brick's planes are split planes of its ancestors, crossed at
//! the same `t` by the same formula, so the segments — and the image — are the descent's bit for
//! bit. Bricks drawn as cells one after another are walked as one run of cells, whose crossings of
//! the brick planes are those same `t`s.
//!
//! What that saves is the descent's work above the bricks and the cell walk's entries: on the VTK
//! comparison views a ray entered 4.8 (neghip) and 10.9 (CT head) nodes, each a few hundred
//! instructions of split planes, octants and recursion, where a brick step is a few dozen. The
//! frames took 0.82× and 0.84× the instructions (callgrind, one thread) and 0.84–0.98× the time.

use super::grid;
use super::ray::{first_crossing, Frame, RayState};
use super::traverse;
use crate::selection::{Decision, Selection};
use crate::tree::{layout, BonNode, BonTree};

/// The level of a brick's node.
const BRICK_LEVEL: u32 = 3;

/// A brick's side in cells.
const SIDE: u32 = 1 << BRICK_LEVEL;

/// What the selection draws in one brick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Brick {
    /// Nothing: transparent, clipped, or inside a region skipped whole.
    Skip,
    /// The brick's node, drawn wholly as cells: walked cell by cell ([`grid::walk_selected`]).
    Cells,
    /// The brick's node, walked by the descent from it ([`traverse::node`]).
    Node(u32),
    /// Part of the node of a higher level that is drawn whole by its model.
    Region(u32),
}

impl Brick {
    /// The brick whose node (of level ≤ 3) is node `i`, box `n`: as the descent would draw it
    /// ([`traverse::node`]).
    fn of_node(selection: &Selection, i: usize, n: &BonNode) -> Brick {
        match selection.decisions()[i] {
            Decision::Empty | Decision::Clipped | Decision::Unreached => Brick::Skip,
            Decision::Descend if n.level() <= traverse::CELL_WALK_LEVEL && selection.drawn_by_cells(i) => Brick::Cells,
            _ => Brick::Node(i as u32),
        }
    }
}

/// Per brick, what the selection draws there; bricks x fastest.
pub(crate) struct BrickMap {
    cells: [u32; 3],
    bricks: [u32; 3],
    drawn: Vec<Brick>,
}

impl BrickMap {
    /// The map of `selection` over `tree`; none when the tree is no taller than a brick or its root
    /// is not at the origin (a part of a distributed volume), where the descent from the root is
    /// the whole walk.
    pub fn new(tree: &BonTree, selection: &Selection) -> Option<BrickMap> {
        let root = tree.node(0);
        if root.level() <= BRICK_LEVEL || root.lo() != [0; 3] {
            return None;
        }
        let cells = root.hi();
        let bricks = cells.map(|c| c.div_ceil(SIDE));
        let count = bricks.iter().map(|&b| b as usize).product();
        let mut map = BrickMap { cells, bricks, drawn: vec![Brick::Skip; count] };
        map.fill(tree, selection, 0, &root);
        Some(map)
    }

    /// Records node `i` (box `n`) and what lies below it.
    fn fill(&mut self, tree: &BonTree, selection: &Selection, i: usize, n: &BonNode) {
        if n.level() <= BRICK_LEVEL {
            // A box of level ≤ 3 under one of level ≥ 4 lies in one brick (its planes are multiples
            // of 8, or the volume's faces) and fills the part of it inside the volume.
            let k = self.index(n.lo().map(|c| c / SIDE));
            self.drawn[k] = Brick::of_node(selection, i, n);
            return;
        }
        match selection.decisions()[i] {
            Decision::Empty | Decision::Clipped | Decision::Unreached => {}
            Decision::Descend => {
                for (k, child) in tree.children(i).enumerate() {
                    self.fill(tree, selection, child, &layout::child_box(n, k));
                }
            }
            // Drawn whole by its model (a lone cell is a node of level 0, never here).
            Decision::Constant | Decision::Trilinear | Decision::Cell => {
                let (lo, hi) = (n.lo().map(|c| c / SIDE), n.hi().map(|c| c.div_ceil(SIDE)));
                for z in lo[2]..hi[2] {
                    for y in lo[1]..hi[1] {
                        for x in lo[0]..hi[0] {
                            let k = self.index([x, y, z]);
                            self.drawn[k] = Brick::Region(i as u32);
                        }
                    }
                }
            }
        }
    }

    #[inline]
    fn index(&self, b: [u32; 3]) -> usize {
        b[0] as usize + self.bricks[0] as usize * (b[1] as usize + self.bricks[1] as usize * b[2] as usize)
    }

    /// The cells of brick `b`, `[lo, hi)`.
    #[inline]
    fn cells_of(&self, b: [u32; 3]) -> ([u32; 3], [u32; 3]) {
        let lo = b.map(|v| v * SIDE);
        (lo, [0, 1, 2].map(|a| (lo[a] + SIDE).min(self.cells[a])))
    }
}

/// Walks the ray from `ta` to `tb` brick by brick, each drawn as the selection has it there; bricks
/// drawn wholly as cells one after another are walked as one run of cells, entered once.
pub(crate) fn walk(f: &Frame, map: &BrickMap, r: &mut RayState, ta: f32, tb: f32) {
    let mut brick = [0u32; 3];
    let mut t_next = [f32::INFINITY; 3];
    for a in 0..3 {
        brick[a] = grid::entry_index::<SIDE>(r, a, 0, map.bricks[a], ta);
        t_next[a] = grid::next_plane::<SIDE>(r, a, brick[a]);
    }
    // Where the run of bricks drawn as cells that the ray is in began.
    let mut run = None;
    // The region drawn last: the bricks after its first are inside it, already drawn.
    let mut region = u32::MAX;
    let mut t = ta;
    loop {
        let a = first_crossing(t_next);
        let t_exit = t_next[a].min(tb);
        if t_exit > t {
            let drawn = map.drawn[map.index(brick)];
            r.counts.regions += 1;
            if drawn == Brick::Cells {
                run.get_or_insert(t);
            } else {
                if let Some(start) = run.take() {
                    grid::walk_selected(f, r, [0; 3], map.cells, start, t);
                    if r.done(f) {
                        return;
                    }
                }
                draw(f, map, r, (drawn, brick), &mut region, (t, t_exit), tb);
                if r.done(f) {
                    return;
                }
            }
        }
        let leaves = if t_exit >= tb {
            true
        } else if r.d[a] > 0.0 {
            brick[a] += 1;
            brick[a] >= map.bricks[a]
        } else if brick[a] == 0 {
            true
        } else {
            brick[a] -= 1;
            false
        };
        if leaves {
            if let Some(start) = run {
                grid::walk_selected(f, r, [0; 3], map.cells, start, t_exit);
            }
            return;
        }
        t_next[a] = grid::next_plane::<SIDE>(r, a, brick[a]);
        t = t_exit;
    }
}

/// One brick that is not drawn as cells, over `[t, t_exit]` of the ray.
#[inline]
fn draw(
    f: &Frame,
    map: &BrickMap,
    r: &mut RayState,
    (drawn, brick): (Brick, [u32; 3]),
    region: &mut u32,
    (t, t_exit): (f32, f32),
    tb: f32,
) {
    match drawn {
        Brick::Skip => r.leaf(t, t_exit),
        Brick::Node(i) => {
            let (lo, hi) = map.cells_of(brick);
            traverse::node(f, r, i as usize, &BonNode::new(lo, hi), t, t_exit)
        }
        Brick::Region(i) if i != *region => {
            *region = i;
            let n = f.p.tree.node(i as usize);
            traverse::node(f, r, i as usize, &n, t, region_exit(r, &n, tb));
        }
        Brick::Region(_) | Brick::Cells => {}
    }
}

/// Where the ray leaves region `n` (it is inside), at most `tb`: its first crossing of a face it
/// is heading for — the plane its parent would have cut it at, crossed by the same formula.
fn region_exit(r: &RayState, n: &BonNode, tb: f32) -> f32 {
    let (lo, hi) = (n.lo(), n.hi());
    (0..3).fold(tb, |t, a| {
        if r.d[a] > 0.0 {
            t.min(r.t_plane(a, hi[a]))
        } else if r.d[a] < 0.0 {
            t.min(r.t_plane(a, lo[a]))
        } else {
            t
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every brick is recorded as the node whose box holds it is decided: the map agrees, brick by
    /// brick, with a descent through the tree to each brick's first cell, on volumes whose sides are
    /// not multiples of a brick, with coarse regions (τ > 0) and without.
    #[test]
    fn every_brick_is_the_node_that_covers_it() {
        // Bricks seen of each kind, [skip, cells, node, region]: each must be met.
        let mut kinds = [0; 4];
        for (spec, tolerance) in [("hipip-like:40x37x21", 0.0), ("hipip-like:40x37x21", 0.2), ("sphere:33", 0.1)] {
            let mut s = crate::scene::Scene::default();
            s.data.synthetic = Some(spec.into());
            s.selection.use_paper_rule(tolerance);
            let p = s.prepare().unwrap();
            let map = BrickMap::new(&p.tree, &p.selection).expect("a tree taller than a brick");
            let decisions = p.selection.decisions();
            // Per brick, the shallowest node whose box holds it and whose decision settles it.
            for z in 0..map.bricks[2] {
                for y in 0..map.bricks[1] {
                    for x in 0..map.bricks[0] {
                        let centre = [x, y, z].map(|b| (b * SIDE) as f32 + 0.5);
                        let mut i = 0;
                        let want = loop {
                            let n = p.tree.node(i);
                            if n.level() <= BRICK_LEVEL {
                                break Brick::of_node(&p.selection, i, &n);
                            }
                            match decisions[i] {
                                Decision::Descend => i = p.tree.child_containing(i, centre),
                                Decision::Constant | Decision::Trilinear | Decision::Cell => {
                                    break Brick::Region(i as u32)
                                }
                                _ => break Brick::Skip,
                            }
                        };
                        assert_eq!(map.drawn[map.index([x, y, z])], want, "{spec} τ {tolerance}: brick {x} {y} {z}");
                        kinds[match want {
                            Brick::Skip => 0,
                            Brick::Cells => 1,
                            Brick::Node(_) => 2,
                            Brick::Region(_) => 3,
                        }] += 1;
                    }
                }
            }
        }
        assert!(kinds.iter().all(|&k| k > 0), "bricks of each kind (skip, cells, node, region): {kinds:?}");
    }
}
