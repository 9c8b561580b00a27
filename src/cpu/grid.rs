//! Cell-by-cell walks (Amanatides & Woo): the regular-grid ray caster (the paper's "Regular Grid
//! Raycasting" column) walks the whole grid this way, and the hierarchical one walks each small
//! subtree that the selection draws cell by cell, where stepping from cell to cell is cheaper than
//! descending node by node. Each axis's next crossing is computed from the integer index of the next
//! cell plane, never accumulated, and ties are stepped one axis at a time (the cell between is empty),
//! so the segments telescope exactly as the tree walk's do.

use super::cell_batch::CellBatch;
use super::ray::{first_crossing, Frame, RayState};
use crate::selection::DrawnCells;
use crate::volume::Sample;
use crate::with_samples;

/// Walks every cell the ray crosses between `t0` and `t1`, each skipped by its samples' range.
pub(crate) fn walk(f: &Frame, r: &mut RayState, t0: f32, t1: f32) {
    with_samples!(f.samples, s => walk_samples(f, r, s, None, ([0; 3], f.cells), (t0, t1)))
}

/// Walks the cells of the box `[lo, hi)` (cell indices) that the ray crosses between `ta` and `tb`,
/// which lie inside the box and which the selection draws as cells: those it does not draw are
/// skipped by its bit ([`crate::selection::DrawnCells`]), their samples unread.
pub(crate) fn walk_selected(f: &Frame, r: &mut RayState, lo: [u32; 3], hi: [u32; 3], ta: f32, tb: f32) {
    let drawn = Some(f.p.selection.drawn_cells());
    with_samples!(f.samples, s => walk_samples(f, r, s, drawn, (lo, hi), (ta, tb)))
}

/// The walk over the samples in their stored type; a cell's index follows its steps. With `drawn`,
/// a cell is drawn when its bit says so; without, when its samples' range is not transparent. Where
/// the frame batches them, drawn cells are integrated through a [`CellBatch`], flushed before a cell
/// passed over and where the walk leaves the box.
fn walk_samples<T: Sample>(
    f: &Frame,
    r: &mut RayState,
    s: &[T],
    drawn: Option<&DrawnCells>,
    (lo, hi): ([u32; 3], [u32; 3]),
    (ta, tb): (f32, f32),
) {
    let (sy, sz) = (f.dims[0], f.dims[0] * f.dims[1]);
    let stride = [1, sy, sz];
    let mut cell = [0u32; 3];
    let mut t_next = [f32::INFINITY; 3];
    for a in 0..3 {
        cell[a] = entry_index::<1>(r, a, lo[a], hi[a], ta);
        t_next[a] = next_plane::<1>(r, a, cell[a]);
    }
    let mut base = cell[0] as usize + sy * cell[1] as usize + sz * cell[2] as usize;
    // Drawn cells one after another go through the table a batch at a time (fast, unshaded).
    let mut batch = f.batched.then(CellBatch::new);
    let mut t = ta;
    loop {
        let a = first_crossing(t_next);
        let t_exit = t_next[a].min(tb);
        if t_exit > t {
            let corners = || {
                let c = &s[base..base + sz + sy + 2];
                [0, 1, sy, sy + 1, sz, sz + 1, sz + sy, sz + sy + 1].map(|k| c[k].value())
            };
            match (drawn, &mut batch) {
                (None, None) => r.cell_with(f, cell, corners(), t, t_exit),
                (Some(d), None) if d.contains(base) => r.drawn_cell(f, cell, corners(), t, t_exit),
                (Some(_), None) => r.skipped_cell(t, t_exit),
                (drawn, Some(b)) => {
                    // Drawn by its bit, or (the whole grid) unless its samples' range is transparent.
                    let field = match drawn {
                        Some(d) => d.contains(base).then(|| r.cell_field(cell, &corners(), t, t_exit)),
                        None => {
                            let c = corners();
                            (!f.transparent(&c)).then(|| r.cell_field(cell, &c, t, t_exit))
                        }
                    };
                    if b.cell(f, r, field, (t, t_exit)) {
                        return;
                    }
                }
            }
            if r.done(f) {
                return;
            }
        }
        let leaves = if t_exit >= tb {
            true
        } else if r.d[a] > 0.0 {
            cell[a] += 1;
            base += stride[a];
            cell[a] >= hi[a]
        } else if cell[a] <= lo[a] {
            true
        } else {
            cell[a] -= 1;
            base -= stride[a];
            false
        };
        if leaves {
            if let Some(b) = &mut batch {
                b.flush(f, r);
            }
            return;
        }
        t_next[a] = next_plane::<1>(r, a, cell[a]);
        t = t_exit;
    }
}

/// The cell of `[lo, hi)` along `axis` that the ray is in at `t` (with `SIDE` > 1, the block of
/// `SIDE` cells, `lo` and `hi` counting blocks): the one whose planes' crossings bracket `t` (as the
/// tree walk decides which side of a split plane the ray starts on), so the walk and the crossings
/// it steps at agree exactly.
#[inline]
pub(crate) fn entry_index<const SIDE: u32>(r: &RayState, axis: usize, lo: u32, hi: u32, t: f32) -> u32 {
    let x = (r.o[axis] + r.d[axis] * t) / SIDE as f32;
    // Truncation is the floor at or above `lo` (≥ 0), and below it the clamp decides; `floor` is a
    // library call on the baseline x86-64 target.
    let mut c = (x.max(lo as f32) as u32).clamp(lo, hi - 1);
    let plane = |c: u32| r.t_plane(axis, c * SIDE);
    if r.d[axis] > 0.0 {
        // In cell c when t(c) ≤ t < t(c + 1).
        while c + 1 < hi && plane(c + 1) <= t {
            c += 1;
        }
        while c > lo && plane(c) > t {
            c -= 1;
        }
    } else if r.d[axis] < 0.0 {
        // Going down, in cell c when t(c + 1) ≤ t < t(c).
        while c > lo && plane(c) <= t {
            c -= 1;
        }
        while c + 1 < hi && plane(c + 1) > t {
            c += 1;
        }
    }
    c
}

/// `t` of the next plane along `axis` leaving cell (or block of `SIDE` cells) `c`.
#[inline]
pub(crate) fn next_plane<const SIDE: u32>(r: &RayState, axis: usize, c: u32) -> f32 {
    if r.d[axis] > 0.0 {
        r.t_plane(axis, (c + 1) * SIDE)
    } else if r.d[axis] < 0.0 {
        r.t_plane(axis, c * SIDE)
    } else {
        f32::INFINITY
    }
}
