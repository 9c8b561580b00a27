//! Consecutive drawn cells of a cell walk integrated a batch at a time through the optics' table
//! (the fast integrator, unshaded): the same segments, colour and counts as one cell at a time, bit
//! for bit, in an order the processor can overlap.
//!
//! One cell's integration is a chain — its back value, that value's bin, the running sums there,
//! the segment's optical depth and colour — of several hundred instructions, longer than a core's
//! reorder window, so cell after cell it ran nearly serially: on the CT head view VTK's FixedPoint
//! caster executes 2.84 G instructions a frame to bonvol's 3.84 G, yet took 0.45× the time — it
//! retires 1.66× the instructions per second on the same cores (callgrind, one thread; compare.sh).
//! Only the last step needs the ray: the bound that decides whether a lookup is enough is weighed
//! by the opacity in front of the cell. So a batch looks up every cell's back, then the sums there,
//! then every cell's segment, each a loop of independent chains, and composites them in order,
//! judging each with the ray's opacity then and stopping where the ray is opaque enough (what was
//! looked up beyond is dropped). That adds instructions (the CT head view 1.09×, neghip 1.11×) and
//! takes less time: 0.91× and 0.95× (one thread, minima of 11 interleaved frames). neghip gains less
//! because its rays cross the shell in runs of a few cells, which cells passed over cut short.
//! Holding those in the batch too, so that it runs on across them, was slower on both: with their
//! spans and a front per cell (1.07–1.08×) and as counts with a front only where one follows a gap
//! (1.05–1.06×); batches of 4 or 12 cells were no faster, of 16 slower.

use super::ray::{Frame, RayState};
use super::TableSegment;
use crate::optics::{Carried, CellLookup, Cubic, Lookup};

/// Cells per batch.
const CELLS: usize = 8;

/// Up to [`CELLS`] consecutive drawn cells of one walk: each one's field along the ray and its span,
/// each span starting where the one before ends.
pub(crate) struct CellBatch {
    len: usize,
    fields: [Cubic; CELLS],
    spans: [(f32, f32); CELLS],
}

impl CellBatch {
    pub fn new() -> CellBatch {
        CellBatch { len: 0, fields: [Cubic([0.0; 4]); CELLS], spans: [(0.0, 0.0); CELLS] }
    }

    /// The walk's next cell, drawn with its field along the ray or passed over (`None`), whose span
    /// starts where the last one's ends: a drawn one joins the batch, a cell passed over ends it
    /// (integrated first, so that cells are counted in ray order). True when the ray is then opaque
    /// enough to stop.
    #[inline]
    pub fn cell(&mut self, f: &Frame, r: &mut RayState, field: Option<Cubic>, span: (f32, f32)) -> bool {
        match field {
            Some(field) => self.push(f, r, field, span),
            None if self.flush(f, r) => true,
            None => {
                r.skipped_cell(span.0, span.1);
                false
            }
        }
    }

    /// Adds a drawn cell; integrates the batch once it is full. True when the ray is then opaque
    /// enough to stop.
    #[inline]
    fn push(&mut self, f: &Frame, r: &mut RayState, field: Cubic, span: (f32, f32)) -> bool {
        debug_assert!(self.len == 0 || self.spans[self.len - 1].1 == span.0);
        self.fields[self.len] = field;
        self.spans[self.len] = span;
        self.len += 1;
        self.len == CELLS && self.flush(f, r)
    }

    /// Integrates and composites the cells held, in ray order, and empties the batch. True when
    /// the ray is then opaque enough to stop (the cells after the one that made it so are dropped,
    /// uncounted, as a cell-at-a-time walk would never have reached them).
    pub fn flush(&mut self, f: &Frame, r: &mut RayState) -> bool {
        let n = std::mem::take(&mut self.len);
        if n == 0 {
            return false;
        }
        let optics = &f.p.optics;
        let table = optics.segment_table();
        let (fields, spans) = (&self.fields[..n], &self.spans[..n]);
        // Each cell's ends: the first front from the cell before where the ray continues it.
        let continues = r.carries_to(spans[0].0);
        let mut ends = [Carried::default(); CELLS + 1];
        ends[0] = match continues {
            Some(c) => c,
            None => table.carried(table.lookup(fields[0].eval(0.0))),
        };
        let mut backs = [Lookup::default(); CELLS];
        for (back, field) in backs.iter_mut().zip(fields) {
            *back = table.lookup(field.eval(1.0));
        }
        for (end, &back) in ends[1..=n].iter_mut().zip(&backs) {
            *end = table.carried(back);
        }
        let mut looked = [None::<CellLookup>; CELLS];
        for (i, (look, (field, &(ta, tb)))) in looked.iter_mut().zip(fields.iter().zip(spans)).enumerate() {
            *look = optics.look_up_cell(field, tb - ta, &ends[i], &ends[i + 1]);
        }
        for (i, (field, &(ta, tb))) in fields.iter().zip(spans).enumerate() {
            r.counts.cells += 1;
            r.leaf(ta, tb);
            if let Some(segments) = &mut r.table_record {
                segments.push(TableSegment { field: *field, length: tb - ta, continues: i > 0 || continues.is_some() });
            }
            let visible = 1.0 - r.acc.alpha;
            let seg = optics.judge_cell(field, tb - ta, (&ends[i], &ends[i + 1]), looked[i], visible);
            r.composite(f, seg, ta, tb);
            if r.done(f) {
                r.carry(&ends[i + 1], tb);
                return true;
            }
        }
        r.carry(&ends[n], spans[n - 1].1);
        false
    }
}

#[cfg(test)]
mod tests {
    use super::super::ray::{Frame, RayState};
    use super::super::{cast, CpuMethod};
    use crate::scene::{Scene, TransferSpec};

    /// Batched, the tree and grid walks integrate what one cell at a time does: every pixel's colour
    /// bit for bit, the same segments and the same cells entered — on a haze seen obliquely (cells
    /// whose fields turn, a batch cut short by cells passed over) and on an opaque shell, where
    /// rays stop inside a batch.
    #[test]
    fn a_batch_integrates_what_one_cell_at_a_time_does() {
        let shell = TransferSpec {
            points: vec![
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [0.3, 1.0, 0.8, 0.6, 0.0],
                [0.4, 1.0, 1.0, 1.0, 0.9],
                [1.0, 1.0, 1.0, 1.0, 0.9],
            ],
            normalized: true,
        };
        let (mut turning, mut stopped) = (0, 0);
        for (spec, transfer) in [("hipip-like:40x37x21", None), ("sphere:40", Some(shell))] {
            let mut s = Scene::default();
            s.data.synthetic = Some(spec.into());
            s.transfer = transfer.or(s.transfer);
            (s.image.width, s.image.height) = (48, 40);
            (s.camera.azimuth, s.camera.elevation) = (30.0, 25.0);
            let p = s.prepare().unwrap();
            let batched = Frame::new(&p);
            assert!(batched.batched, "{spec}: the fast integrator, unshaded, batches");
            let mut single = Frame::new(&p);
            single.batched = false;
            for j in 0..s.image.height {
                for i in 0..s.image.width {
                    for method in [CpuMethod::Tree, CpuMethod::Grid] {
                        let a = cast(&batched, method, i, j, true);
                        let b = cast(&single, method, i, j, true);
                        assert_eq!(
                            (a.acc.rgb, a.acc.alpha),
                            (b.acc.rgb, b.acc.alpha),
                            "{spec} {method:?}: pixel {i} {j}"
                        );
                        assert_eq!(a.counts, b.counts, "{spec} {method:?}: pixel {i} {j}");
                        let fields = |r: &RayState| {
                            r.table_record
                                .iter()
                                .flatten()
                                .map(|t| (t.field, t.length, t.continues))
                                .collect::<Vec<_>>()
                        };
                        assert_eq!(fields(&a), fields(&b), "{spec} {method:?}: pixel {i} {j}");
                        turning += fields(&a).iter().filter(|(c, _, _)| c.extrema().1 > 0).count();
                        stopped += usize::from(a.done(&batched));
                    }
                }
            }
        }
        eprintln!("{turning} cells whose field turns, {stopped} rays stopped early");
        assert!(turning > 0, "no cell's field turned");
        assert!(stopped > 100, "{stopped} rays stopped early");
    }
}
