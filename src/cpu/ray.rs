//! One ray in index space, and the integration of one region along it — shared by the hierarchical
//! and the regular-grid traversals so they differ only in how they walk the volume.

use super::Counts;
use crate::camera::Ray;
use crate::optics::{Carried, Cubic, GradientSource, Patch, Rgba};
use crate::piecewise::ZeroTable;
use crate::scene::Prepared;
use crate::selection::DrawnCells;
use crate::volume::SampleSlice;
use glam::Vec3;

/// What every ray of a frame shares.
pub(crate) struct Frame<'a> {
    pub p: &'a Prepared,
    pub samples: SampleSlice<'a>,
    pub dims: [usize; 3],
    pub cells: [u32; 3],
    /// Where opacity is zero: the selection's table, made with it from the same transfer function
    /// (none when the selection skips nothing transparent, and then neither does the grid walk).
    pub zero: Option<&'a ZeroTable>,
    pub central_gradients: bool,
    /// Segments go through the optics' table (the fast integrator, unshaded).
    pub tabulated: bool,
    /// Runs of drawn cells go through the table a batch at a time ([`super::cell_batch`]): set
    /// with `tabulated`, cleared by the test that pins a batch to one cell at a time.
    pub batched: bool,
    /// What the selection draws per brick, for the hierarchical walk (none for a tree no taller
    /// than a brick).
    pub bricks: Option<super::bricks::BrickMap>,
    /// The optics' early-termination opacity and the scene's depth cue, read per cell and per
    /// segment: kept here, one load away, rather than behind the scene's pointers.
    termination: f32,
    depth_cue: f32,
}

impl<'a> Frame<'a> {
    pub fn new(p: &'a Prepared) -> Frame<'a> {
        let samples = p.samples();
        let zero = p.selection.params().opacity.as_ref();
        let central_gradients =
            p.optics.shading.as_ref().is_some_and(|s| s.gradient == GradientSource::CentralDifference);
        let tabulated = p.optics.tabulates();
        Frame {
            p,
            samples,
            dims: p.volume.dims(),
            cells: p.tree.cells(),
            zero,
            central_gradients,
            tabulated,
            batched: tabulated,
            bricks: super::bricks::BrickMap::new(&p.tree, &p.selection),
            termination: p.optics.termination,
            depth_cue: p.scene.render.depth_cue,
        }
    }

    #[inline]
    pub fn sample(&self, x: u32, y: u32, z: u32) -> f32 {
        self.samples.get(x as usize + self.dims[0] * (y as usize + self.dims[1] * z as usize))
    }

    /// The 8 samples of a cell, x-high = bit 0, y-high = bit 1, z-high = bit 2.
    #[inline]
    pub fn cell_corners(&self, c: [u32; 3]) -> [f32; 8] {
        self.samples.cell(self.dims, c)
    }

    /// True when a cell with samples `corners` is transparent throughout: the selection's table says
    /// so of their range.
    #[inline]
    pub fn transparent(&self, corners: &[f32; 8]) -> bool {
        let (lo, hi) = corners.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
        self.zero.is_some_and(|z| z.is_zero_over(lo, hi))
    }

    /// Central-difference gradient (world units) at a sample; one-sided at the borders.
    fn central_gradient(&self, x: u32, y: u32, z: u32) -> Vec3 {
        let scale = self.p.world.scale;
        let d = |a: usize, c: [u32; 3]| -> f32 {
            let n = self.dims[a] as u32;
            let (mut lo, mut hi) = (c, c);
            lo[a] = c[a].saturating_sub(1);
            hi[a] = (c[a] + 1).min(n - 1);
            (self.sample(hi[0], hi[1], hi[2]) - self.sample(lo[0], lo[1], lo[2])) / ((hi[a] - lo[a]) as f32 * scale[a])
        };
        let c = [x, y, z];
        Vec3::new(d(0, c), d(1, c), d(2, c))
    }
}

/// The axis whose crossing comes first; of equal ones the lowest, so that ties are stepped one axis
/// at a time, x before y before z (the cell or child between gets an empty segment). The tree walk and
/// the cell walk both take crossings in this order, so their segments are the same.
#[inline]
pub(crate) fn first_crossing(t: [f32; 3]) -> usize {
    if t[0] <= t[1] && t[0] <= t[2] {
        0
    } else if t[1] <= t[2] {
        1
    } else {
        2
    }
}

/// `[t0, t1]` of the ray `o + t·d` (`inv_d = 1 / d`) inside the box `[lo, hi]`, from `t = 0` on.
pub(crate) fn box_span(o: Vec3, d: Vec3, inv_d: Vec3, lo: Vec3, hi: Vec3) -> Option<(f32, f32)> {
    let (mut t0, mut t1) = (0.0f32, f32::INFINITY);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((lo[a] - o[a]) * inv_d[a], (hi[a] - o[a]) * inv_d[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t1 > t0).then_some((t0, t1))
}

/// A ray's geometry in index space plus its accumulated colour.
pub(crate) struct RayState {
    pub o: Vec3,
    pub d: Vec3,
    pub inv_d: Vec3,
    pub view: Vec3,
    pub acc: Rgba,
    pub counts: Counts,
    /// When set, every leaf segment `[ta, tb]` walked (drawn or skipped) is recorded (tests).
    pub record: Option<Vec<(f32, f32)>>,
    /// When set, every segment handed to the optics' table is recorded ([`super::table_segments`]).
    pub table_record: Option<Vec<super::TableSegment>>,
    /// Where the last integrated cell was left (NaN when a region was integrated last or none
    /// was): the next cell entered there starts with the table lookup made there (the sampled
    /// field is continuous across cell faces), which is `ends[last]`. The next cell's back is
    /// written to the other, so that neither is copied.
    carry_t: f32,
    ends: [Carried; 2],
    last: usize,
}

impl RayState {
    pub fn new(f: &Frame, ray: &Ray) -> RayState {
        let o = f.p.world.to_index(ray.origin);
        let d = ray.dir / f.p.world.scale;
        RayState {
            o,
            d,
            inv_d: Vec3::ONE / d,
            view: -ray.dir,
            acc: Rgba::default(),
            counts: Counts { rays: 1, ..Default::default() },
            record: None,
            table_record: None,
            carry_t: f32::NAN,
            ends: Default::default(),
            last: 0,
        }
    }

    /// Ray parameter where it meets the plane `x_axis = plane` (±∞ when parallel).
    #[inline]
    pub fn t_plane(&self, axis: usize, plane: u32) -> f32 {
        (plane as f32 - self.o[axis]) * self.inv_d[axis]
    }

    /// `[t0, t1]` of the ray inside the box `[lo, hi]` (index space), starting no earlier than 0.
    pub fn clip(&self, lo: Vec3, hi: Vec3) -> Option<(f32, f32)> {
        box_span(self.o, self.d, self.inv_d, lo, hi)
    }

    #[inline]
    pub fn leaf(&mut self, ta: f32, tb: f32) {
        if let Some(r) = &mut self.record {
            r.push((ta, tb));
        }
    }

    pub fn done(&self, f: &Frame) -> bool {
        self.acc.alpha >= f.termination
    }

    /// Integrates the model `corners` over the box `[lo, hi]` (cells) between `ta` and `tb`.
    pub fn integrate_box(
        &mut self,
        f: &Frame,
        corners: [f32; 8],
        (lo, hi): ([u32; 3], [u32; 3]),
        (ta, tb): (f32, f32),
        gradients: Option<[Vec3; 8]>,
    ) {
        let lo_v = Vec3::new(lo[0] as f32, lo[1] as f32, lo[2] as f32);
        let ext = Vec3::new((hi[0] - lo[0]) as f32, (hi[1] - lo[1]) as f32, (hi[2] - lo[2]) as f32);
        let u0 = (self.o + self.d * ta - lo_v) / ext;
        let u1 = (self.o + self.d * tb - lo_v) / ext;
        let mut patch = Patch::new(corners, u0, u1 - u0, Vec3::ONE / (ext * f.p.world.scale));
        patch.corner_gradients = gradients;
        self.integrate(f, &patch, ta, tb);
    }

    /// Integrates one region's patch over `[ta, tb]` and composites it behind what is there.
    pub fn integrate(&mut self, f: &Frame, patch: &Patch, ta: f32, tb: f32) {
        self.carry_t = f32::NAN;
        let seg = if f.tabulated && tb > ta {
            if let Some(segments) = &mut self.table_record {
                segments.push(super::TableSegment { field: patch.cubic, length: tb - ta, continues: false });
            }
            f.p.optics.integrate_tabulated(&patch.cubic, tb - ta, None, 1.0 - self.acc.alpha).0
        } else {
            f.p.optics.integrate(patch, tb - ta, self.view)
        };
        self.composite(f, seg, ta, tb);
    }

    /// A cell's field over `[ta, tb]` through the optics' table, continuing from the cell before
    /// when the ray left it at `ta`.
    fn integrate_cell(&mut self, f: &Frame, field: &Cubic, ta: f32, tb: f32) {
        let continues = self.carry_t == ta;
        if let Some(segments) = &mut self.table_record {
            segments.push(super::TableSegment { field: *field, length: tb - ta, continues });
        }
        let [a, b] = &mut self.ends;
        let (front, back) = if self.last == 0 { (a, b) } else { (b, a) };
        let visible = 1.0 - self.acc.alpha;
        let seg = f.p.optics.integrate_carried(field, tb - ta, continues.then_some(&*front), back, visible);
        self.last ^= 1;
        self.carry_t = tb;
        self.composite(f, seg, ta, tb);
    }

    /// The lookup the last integrated cell left at `ta`, where the ray left it there.
    #[inline]
    pub fn carries_to(&self, ta: f32) -> Option<Carried> {
        (self.carry_t == ta).then(|| self.ends[self.last])
    }

    /// Carries the lookup `back` made at `tb`, where the ray leaves the last cell integrated, to
    /// the cell after, as [`integrate_cell`](Self::integrate_cell) leaves it.
    #[inline]
    pub fn carry(&mut self, back: &Carried, tb: f32) {
        self.last ^= 1;
        self.ends[self.last] = *back;
        self.carry_t = tb;
    }

    /// Composites a segment's own colour behind what is there, with the depth cue.
    #[inline]
    pub fn composite(&mut self, f: &Frame, mut seg: Rgba, ta: f32, tb: f32) {
        let cue = f.depth_cue;
        if cue > 0.0 {
            let cam = &f.p.camera;
            let rel = (0.5 * (ta + tb) - cam.near) / (cam.far - cam.near);
            let depth = 1.0 - cue * rel.clamp(0.0, 1.0);
            seg.rgb = seg.rgb.map(|c| c * depth);
        }
        self.acc = self.acc.over(seg);
        self.counts.segments += 1;
    }

    /// A cell of the whole grid: skipped when its samples' range is transparent, else integrated.
    #[inline]
    pub fn cell_with(&mut self, f: &Frame, c: [u32; 3], corners: [f32; 8], ta: f32, tb: f32) {
        if tb > ta && f.transparent(&corners) {
            return self.skipped_cell(ta, tb);
        }
        self.drawn_cell(f, c, corners, ta, tb)
    }

    /// A cell of the selection: integrated when the selection draws it, else skipped without
    /// reading its samples.
    #[inline]
    pub fn selected_cell(&mut self, f: &Frame, c: [u32; 3], ta: f32, tb: f32) {
        if f.p.selection.drawn_cells().contains(DrawnCells::index_of(f.dims, c)) {
            self.drawn_cell(f, c, f.cell_corners(c), ta, tb)
        } else {
            self.skipped_cell(ta, tb)
        }
    }

    /// A cell passed over (transparent or clipped).
    #[inline]
    pub fn skipped_cell(&mut self, ta: f32, tb: f32) {
        self.counts.cells += 1;
        self.leaf(ta, tb);
    }

    /// Where the ray is at `ta` and `tb` in cell `c`'s local coordinates: a cell is one voxel unit
    /// along each index axis, so they are index offsets.
    #[inline]
    fn cell_span(&self, c: [u32; 3], ta: f32, tb: f32) -> (Vec3, Vec3) {
        let lo = Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
        (self.o + self.d * ta - lo, self.o + self.d * tb - lo)
    }

    /// The field of cell `c` (its samples `corners`) along the ray from `ta` to `tb`.
    #[inline]
    pub fn cell_field(&self, c: [u32; 3], corners: &[f32; 8], ta: f32, tb: f32) -> Cubic {
        let (u0, u1) = self.cell_span(c, ta, tb);
        Cubic::along(corners, u0, u1 - u0)
    }

    /// A cell known to be drawn, integrated with its 8 samples.
    #[inline]
    pub fn drawn_cell(&mut self, f: &Frame, c: [u32; 3], corners: [f32; 8], ta: f32, tb: f32) {
        self.counts.cells += 1;
        self.leaf(ta, tb);
        if tb <= ta {
            return;
        }
        let grads = f.central_gradients.then(|| {
            [0, 1, 2, 3, 4, 5, 6, 7]
                .map(|k: u32| f.central_gradient(c[0] + (k & 1), c[1] + ((k >> 1) & 1), c[2] + (k >> 2)))
        });
        if f.tabulated {
            // The table needs only the field along the ray, not a patch with gradients.
            return self.integrate_cell(f, &self.cell_field(c, &corners, ta, tb), ta, tb);
        }
        let (u0, u1) = self.cell_span(c, ta, tb);
        let mut patch = Patch::new(corners, u0, u1 - u0, Vec3::ONE / f.p.world.scale);
        patch.corner_gradients = grads;
        self.integrate(f, &patch, ta, tb);
    }
}
