//! The regular-grid ray caster (the paper's "Regular Grid Raycasting" column): cell by cell through
//! the whole grid with no tree (Amanatides & Woo). Each axis's next crossing is recomputed from the
//! integer index of the next cell plane, never accumulated.

use super::ray::{Frame, RayState};

/// Walks every cell the ray crosses between `t0` and `t1`.
pub(crate) fn walk(f: &Frame, r: &mut RayState, t0: f32, t1: f32) {
    let nc = f.cells;
    let p = r.o + r.d * t0;
    let mut cell = [0u32; 3];
    let mut t_next = [f32::INFINITY; 3];
    for a in 0..3 {
        let x = p[a].clamp(0.0, nc[a] as f32);
        let mut c = x.floor() as i64;
        // On a cell plane going down, the ray is in the cell below.
        if r.d[a] < 0.0 && x == x.floor() {
            c -= 1;
        }
        cell[a] = c.clamp(0, nc[a] as i64 - 1) as u32;
        t_next[a] = next_plane(r, a, cell[a]);
    }
    let mut t = t0;
    while t < t1 && !r.done(f) {
        let tn = t_next[0].min(t_next[1]).min(t_next[2]);
        let t_exit = tn.min(t1);
        r.cell(f, cell, t, t_exit);
        if t_exit >= t1 {
            break;
        }
        // Step every axis whose plane is crossed here (an edge or a vertex crosses several).
        for a in 0..3 {
            if t_next[a] <= tn {
                let step = if r.d[a] > 0.0 { 1i64 } else { -1 };
                let c = cell[a] as i64 + step;
                if c < 0 || c >= nc[a] as i64 {
                    return;
                }
                cell[a] = c as u32;
                t_next[a] = next_plane(r, a, cell[a]);
            }
        }
        t = tn;
    }
}

/// `t` of the next cell plane along `axis` leaving cell index `c`.
#[inline]
fn next_plane(r: &RayState, axis: usize, c: u32) -> f32 {
    if r.d[axis] > 0.0 {
        r.t_plane(axis, c + 1)
    } else if r.d[axis] < 0.0 {
        r.t_plane(axis, c)
    } else {
        f32::INFINITY
    }
}
