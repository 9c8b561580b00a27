//! The CPU ray casters — the reference every other method is measured against.
//!
//! `cpu` walks the selection hierarchically: brick by brick across the volume ([`bricks`]), each
//! brick drawn by the paper's descent from its node ([`traverse`]), stepping cell to cell through
//! the small subtrees it draws cell by cell; `cpu-grid` walks every cell of the grid with no tree
//! ([`grid`]).
//! Both cast one ray per pixel centre from the scene's [`crate::camera::Camera`], integrate cell face
//! to cell face (never at fixed steps) with the scene's optics, and composite front to back over the
//! background. Work is split into 16×16 tiles that the threads of a rayon pool take in image order
//! from one counter; each pixel is computed alone, so the image is bit-identical for any number of
//! threads.

mod bricks;
mod cell_batch;
mod grid;
pub(crate) mod ray;
mod traverse;

use crate::framebuffer::Framebuffer;
use crate::scene::Prepared;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Which CPU traversal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CpuMethod {
    /// Hierarchical: the selection's regions (the paper's method), brick by brick ([`bricks`]).
    Tree,
    /// The same walk by the descent from the root at every level (the paper's Figure 2 as it is
    /// written): what `Tree` is tested against, segment for segment.
    Descent,
    /// Every cell of the regular grid.
    Grid,
}

/// Work counters of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    pub rays: u64,
    /// Segments integrated (regions or cells a ray passed through that were not skipped).
    pub segments: u64,
    /// Cells a ray entered (skipped or integrated).
    pub cells: u64,
    /// Tree nodes (and bricks, [`bricks`]) a ray entered.
    pub regions: u64,
}

impl std::ops::AddAssign for Counts {
    fn add_assign(&mut self, o: Counts) {
        self.rays += o.rays;
        self.segments += o.segments;
        self.cells += o.cells;
        self.regions += o.regions;
    }
}

const TILE: u32 = 16;

/// Renders the prepared scene on `pool` (None: rayon's global pool); the caller keeps the pool
/// between frames, since building one costs a thread start per worker.
pub fn render(p: &Prepared, method: CpuMethod, pool: Option<&rayon::ThreadPool>) -> (Framebuffer, Counts, f64) {
    match pool {
        None => render_in_pool(p, method),
        Some(pool) => pool.install(|| render_in_pool(p, method)),
    }
}

/// A rendered tile: its pixels row by row, and its work counters.
type Tile = (Vec<[f32; 4]>, Counts);

fn render_in_pool(p: &Prepared, method: CpuMethod) -> (Framebuffer, Counts, f64) {
    let start = Instant::now();
    let frame = ray::Frame::new(p);
    let (w, h) = (p.camera.width, p.camera.height);
    let tiles: Vec<(u32, u32)> =
        (0..h.div_ceil(TILE)).flat_map(|ty| (0..w.div_ceil(TILE)).map(move |tx| (tx, ty))).collect();
    let render_tile = |(tx, ty): (u32, u32)| {
        let mut px = Vec::with_capacity((TILE * TILE) as usize);
        let mut counts = Counts::default();
        for j in ty * TILE..((ty + 1) * TILE).min(h) {
            for i in tx * TILE..((tx + 1) * TILE).min(w) {
                let (c, n) = pixel(&frame, method, i, j);
                px.push(c);
                counts += n;
            }
        }
        (px, counts)
    };
    // Every thread takes the next tile in image order from one counter, so the threads work side by
    // side on neighbouring tiles — on the same part of the tree and the samples — rather than on
    // far-apart halves of the image as a split range would have them: what a volume paged from
    // disk needs (its working set is then one band of tiles), at no cost in memory.
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, Tile)> = (0..rayon::current_num_threads())
        .into_par_iter()
        .flat_map_iter(|_| {
            std::iter::from_fn(|| {
                let t = next.fetch_add(1, Ordering::Relaxed);
                tiles.get(t).map(|&tile| (t, render_tile(tile)))
            })
            .collect::<Vec<_>>()
        })
        .collect();
    done.sort_unstable_by_key(|(t, _)| *t);
    let results = done.into_iter().map(|(_, r)| r);
    let mut fb = Framebuffer::new(w, h);
    let mut total = Counts::default();
    for ((tx, ty), (px, counts)) in tiles.iter().zip(results) {
        let mut k = 0;
        for j in ty * TILE..((ty + 1) * TILE).min(h) {
            for i in tx * TILE..((tx + 1) * TILE).min(w) {
                fb.pixels[(j * w + i) as usize] = px[k];
                k += 1;
            }
        }
        total += counts;
    }
    (fb, total, start.elapsed().as_secs_f64())
}

/// One pixel: its ray through the volume (clipped to the clip box), over the background.
fn pixel(f: &ray::Frame, method: CpuMethod, i: u32, j: u32) -> ([f32; 4], Counts) {
    let r = cast(f, method, i, j, false);
    let a = r.acc;
    let bg = f.p.background;
    let rgb = [0, 1, 2].map(|c| a.rgb[c] + (1.0 - a.alpha) * bg[c]);
    ([rgb[0], rgb[1], rgb[2], a.alpha], r.counts)
}

/// Pixel `(i, j)`'s ray walked through the volume, clipped to the clip box; with `record`, the
/// segments it hands the optics' table are kept ([`table_segments`]).
fn cast(f: &ray::Frame, method: CpuMethod, i: u32, j: u32, record: bool) -> ray::RayState {
    let ray = f.p.camera.ray(i, j);
    let mut r = ray::RayState::new(f, &ray);
    if record {
        r.table_record = Some(Vec::new());
    }
    let mut lo = Vec3::ZERO;
    let mut hi = Vec3::new(f.cells[0] as f32, f.cells[1] as f32, f.cells[2] as f32);
    if let Some(c) = &f.p.selection.params().clip {
        lo = lo.max(Vec3::from(c.lo));
        hi = hi.min(Vec3::from(c.hi));
    }
    if let Some((t0, t1)) = r.clip(lo, hi) {
        walk(f, method, &mut r, t0, t1);
    }
    r
}

/// The ray from `t0` to `t1` by `method`.
fn walk(f: &ray::Frame, method: CpuMethod, r: &mut ray::RayState, t0: f32, t1: f32) {
    match (method, &f.bricks) {
        (CpuMethod::Tree, Some(map)) => bricks::walk(f, map, r, t0, t1),
        (CpuMethod::Tree | CpuMethod::Descent, _) => traverse::root(f, r, t0, t1),
        (CpuMethod::Grid, _) => grid::walk(f, r, t0, t1),
    }
}

/// One segment as the fast integrator is handed it ([`crate::optics::Optics::integrate_tabulated`]):
/// the field along the ray over it (`τ ∈ [0, 1]`), its length, and whether it continues the
/// segment before it (a cell the ray entered where it left the cell before, so the lookup at its
/// front is the one made at the other's back; a region drawn by its fit never does).
#[derive(Debug, Clone, Copy)]
pub struct TableSegment {
    pub field: crate::optics::Cubic,
    pub length: f32,
    pub continues: bool,
}

/// The segments one frame of the hierarchical traversal hands the optics' table, ray by ray:
/// `(pixel index, its segments in order)` for every ray that has any. With the fast integrator,
/// unshaded, that is every segment, and replaying them ([`replay`]) gives those pixels' colour bit
/// for bit — which lets the integrator be timed apart from the walk (`benches/integration.rs`). One
/// thread, every pixel: for benchmarks and tests, not frames.
pub fn table_segments(p: &Prepared) -> Vec<(usize, Vec<TableSegment>)> {
    let frame = ray::Frame::new(p);
    let (w, h) = (p.camera.width, p.camera.height);
    (0..h)
        .flat_map(|j| (0..w).map(move |i| (i, j)))
        .filter_map(|(i, j)| {
            let segments = cast(&frame, CpuMethod::Tree, i, j, true).table_record.unwrap_or_default();
            (!segments.is_empty()).then(|| ((j * w + i) as usize, segments))
        })
        .collect()
}

/// A ray's recorded segments integrated again as its frame integrated them: front to back, a
/// segment that continues the one before starting from the lookup that one left, each seen
/// through what lies in front of it (no depth cue).
pub fn replay(optics: &crate::optics::Optics, segments: &[TableSegment]) -> crate::optics::Rgba {
    let mut acc = crate::optics::Rgba::default();
    let mut back = None;
    for c in segments {
        let front = if c.continues { back } else { None };
        let (seg, b) = optics.integrate_tabulated(&c.field, c.length, front, 1.0 - acc.alpha);
        acc = acc.over(seg);
        back = Some(b);
    }
    acc
}

/// Segment lengths a ray integrates, for the chord invariant tests: `(sum of lengths, chord)`.
pub fn segment_lengths(p: &Prepared, method: CpuMethod, ray: &crate::camera::Ray) -> (f64, f64) {
    let f = ray::Frame::new(p);
    let mut r = ray::RayState::new(&f, ray);
    r.record = Some(Vec::new());
    let hi = Vec3::new(f.cells[0] as f32, f.cells[1] as f32, f.cells[2] as f32);
    let Some((t0, t1)) = r.clip(Vec3::ZERO, hi) else { return (0.0, 0.0) };
    walk(&f, method, &mut r, t0, t1);
    let sum = r.record.unwrap_or_default().iter().map(|(a, b)| (b - a) as f64).sum();
    (sum, (t1 - t0) as f64)
}
