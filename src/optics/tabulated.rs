//! The fast integrator, unshaded: each monotone piece of the field along a segment looked up in the
//! transfer function's running integrals ([`SegmentTable`]), halved with Richardson extrapolation
//! only where the bound on one lookup's error ([`SegmentTable::lookup_error`]), weighed by the
//! transmittance in front of the piece, exceeds [`REFINE`] — the path described in the module above
//! under [`Integrator::Fast`](super::Integrator::Fast); and its cell-sized form, a lookup made
//! before the ray's opacity is known and judged once it is ([`Optics::look_up_cell`],
//! [`Optics::judge_cell`]).

use super::{richardson, Carried, Cubic, Lookup, Optics, Rgba, SegmentTable, FAST_TOLERANCE};

/// A cell's segment looked up whole ([`Optics::look_up_cell`]): its colour and the bound on that
/// lookup's error, before the transmittance in front of it weighs the bound.
#[derive(Debug, Clone, Copy)]
pub struct CellLookup {
    whole: Rgba,
    error: f32,
}

impl Optics {
    /// The fast integrator, unshaded: the field's monotone pieces (cut where it turns, not at the
    /// transfer function's breakpoints, which the table integrates across exactly), each taken as
    /// linear between its end values and looked up in the [`SegmentTable`], refined by
    /// [`table_piece`](Self::table_piece) where that is not enough.
    /// `front` is the lookup at `τ = 0` when the caller has it (the exit of the cell before, whose
    /// field is continuous with this one); the lookup at `τ = 1` is returned for the next.
    /// `visible` is the transmittance in front of the segment (1 − the ray's opacity there): an
    /// error shows in the pixel times what lies in front of it, so the tolerances are judged there.
    pub fn integrate_tabulated(
        &self,
        field: &Cubic,
        length: f32,
        front: Option<Lookup>,
        visible: f32,
    ) -> (Rgba, Lookup) {
        let table = self.segment_table();
        let mut front = front.unwrap_or_else(|| table.lookup(field.eval(0.0)));
        let (ext, n_ext) = field.extrema();
        if n_ext == 0 {
            // Monotone over the whole segment (most cells): one piece, without the loop's
            // compositing onto an empty colour, which gives the piece itself bit for bit.
            let back = table.lookup(field.eval(1.0));
            return (self.monotone_piece(table, field, (0.0, 1.0), (front, back), length, visible), back);
        }
        let (mut acc, mut ta) = (Rgba::default(), 0.0);
        for tb in ext[..n_ext].iter().copied().chain(std::iter::once(1.0)) {
            if tb > ta {
                let back = table.lookup(field.eval(tb));
                let seen = visible * (1.0 - acc.alpha);
                acc = acc.over(self.monotone_piece(table, field, (ta, tb), (front, back), length, seen));
                front = back;
            }
            ta = tb;
        }
        (acc, front)
    }

    /// [`integrate_tabulated`](Self::integrate_tabulated) for one cell of a cell walk: its front
    /// the back of the cell before where it continues that one (the lookup with its sums), and its
    /// own back written to `back` for the cell after — the same colour bit for bit. A cell's field
    /// is nearly always monotone along the ray (every cell of the VTK comparison views), and that
    /// case is taken here without the general one's loop. It is [`look_up_cell`](Self::look_up_cell)
    /// then [`judge_cell`](Self::judge_cell), which a batch of cells calls in two passes.
    #[inline]
    pub fn integrate_carried(
        &self,
        field: &Cubic,
        length: f32,
        front: Option<&Carried>,
        back: &mut Carried,
        visible: f32,
    ) -> Rgba {
        let table = self.segment_table();
        let computed;
        let front = match front {
            Some(c) => c,
            None => {
                computed = table.carried(table.lookup(field.eval(0.0)));
                &computed
            }
        };
        *back = table.carried(table.lookup(field.eval(1.0)));
        let whole = self.look_up_cell(field, length, front, back);
        self.judge_cell(field, length, (front, back), whole, visible)
    }

    /// What a cell's segment is before the ray's opacity in front of it is known: where its field
    /// is monotone, looked up whole between its carried ends, with the bound on that lookup's
    /// error; none where the field turns.
    #[inline]
    pub fn look_up_cell(&self, field: &Cubic, length: f32, front: &Carried, back: &Carried) -> Option<CellLookup> {
        if field.extrema().1 != 0 {
            return None;
        }
        // As `monotone_piece` over (0, 1), whose length factor `(1 − 0)·length` is `length`.
        let table = self.segment_table();
        let (whole, tau) = table.segment_depth_carried(front, back, length);
        let error = table.lookup_error(&front.lookup, &back.lookup, tau, field.bend(0.0, 1.0), length);
        Some(CellLookup { whole, error })
    }

    /// A cell's segment from its lookup ([`look_up_cell`](Self::look_up_cell)) once `visible`, the
    /// transmittance in front of it, is known: the lookup where its bound allows, else refined;
    /// a turning field integrated piece by piece.
    #[inline]
    pub fn judge_cell(
        &self,
        field: &Cubic,
        length: f32,
        (front, back): (&Carried, &Carried),
        looked: Option<CellLookup>,
        visible: f32,
    ) -> Rgba {
        let Some(CellLookup { whole, error }) = looked else {
            return self.integrate_tabulated(field, length, Some(front.lookup), visible).0;
        };
        if visible * error <= REFINE {
            return whole;
        }
        let table = self.segment_table();
        self.unbounded_piece(table, field, (0.0, 1.0), (front.lookup, back.lookup), whole, length, visible)
    }

    /// One monotone piece from its end lookups: looked up whole where one lookup's bound allows,
    /// within one transfer-function segment or across breakpoints (short pieces: most cells);
    /// otherwise halved ([`refined_piece`](Self::refined_piece)) within one, or cut at the
    /// breakpoints and each part judged by [`table_piece`](Self::table_piece).
    #[inline]
    fn monotone_piece(
        &self,
        table: &SegmentTable,
        field: &Cubic,
        (ta, tb): (f32, f32),
        (front, back): (Lookup, Lookup),
        length: f32,
        visible: f32,
    ) -> Rgba {
        let whole = table.segment_depth(&front, &back, (tb - ta) * length);
        // The bound first, the same whether or not the piece crosses breakpoints: most pieces
        // pass it, so which of the two they are is asked only of those that do not (a branch
        // that went either way from cell to cell: on the CT head view 5.2 M of 28.8 M branches
        // mispredicted fewer, cachegrind's simulation, the frame 0.9–0.97× by the least of 9 runs).
        if visible * table.lookup_error(&front, &back, whole.1, field.bend(ta, tb), (tb - ta) * length) <= REFINE {
            return whole.0;
        }
        self.unbounded_piece(table, field, (ta, tb), (front, back), whole.0, length, visible)
    }

    /// [`monotone_piece`](Self::monotone_piece) where its segment looked up whole (`whole`) is
    /// not within the bound: halved within one transfer-function segment, else cut at the
    /// breakpoints. Kept out of line, so that the test most pieces pass is made without its spills.
    #[allow(clippy::too_many_arguments)]
    #[cold]
    #[inline(never)]
    fn unbounded_piece(
        &self,
        table: &SegmentTable,
        field: &Cubic,
        (ta, tb): (f32, f32),
        (front, back): (Lookup, Lookup),
        whole: Rgba,
        length: f32,
        visible: f32,
    ) -> Rgba {
        if !table.crosses_breakpoints(&front, &back) {
            return self.refined_piece(table, field, (ta, tb), (front, back), whole, length, visible, 0);
        }
        let (mut acc, mut near) = (Rgba::default(), front);
        self.cut_at_breakpoints(field, (ta, tb), &mut |a, b| {
            let far = table.lookup(field.eval(b));
            let part = table.segment_depth(&near, &far, (b - a) * length);
            acc = acc.over(self.table_piece(
                table,
                field,
                (a, b),
                (near, far),
                part,
                length,
                visible * (1.0 - acc.alpha),
                0,
            ));
            near = far;
            true
        });
        acc
    }

    /// One monotone piece `[ta, tb]` from its end lookups and its segment looked up whole (with
    /// its optical depth), which is the answer where the estimated error of it is within
    /// [`REFINE`]; otherwise the piece is also looked up as two halves, Richardson-extrapolated when
    /// the halves agree with the whole to [`FAST_TOLERANCE`] per unit length (as `accurate` accepts
    /// a step, 20× looser), else each half judged the same way (its lookup already made), down to
    /// [`REFINE_DEPTH`]. Both tests weigh the error by `visible`, the transmittance in front of the
    /// piece (the far half's includes the near half's).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn table_piece(
        &self,
        table: &SegmentTable,
        field: &Cubic,
        (ta, tb): (f32, f32),
        (front, back): (Lookup, Lookup),
        (whole, tau): (Rgba, f32),
        length: f32,
        visible: f32,
        depth: u32,
    ) -> Rgba {
        if visible * table.lookup_error(&front, &back, tau, field.bend(ta, tb), (tb - ta) * length) <= REFINE {
            return whole;
        }
        self.refined_piece(table, field, (ta, tb), (front, back), whole, length, visible, depth)
    }

    /// [`table_piece`](Self::table_piece) where one lookup is not enough: the piece's halves,
    /// apart from the test, which most pieces pass, so that the test is inlined where it is made.
    #[allow(clippy::too_many_arguments)]
    #[inline(never)]
    fn refined_piece(
        &self,
        table: &SegmentTable,
        field: &Cubic,
        (ta, tb): (f32, f32),
        (front, back): (Lookup, Lookup),
        whole: Rgba,
        length: f32,
        visible: f32,
        depth: u32,
    ) -> Rgba {
        let h = tb - ta;
        let tm = 0.5 * (ta + tb);
        let mid = table.lookup(field.eval(tm));
        let near = table.segment_depth(&front, &mid, 0.5 * h * length);
        let far = table.segment_depth(&mid, &back, 0.5 * h * length);
        let halves = near.0.over(far.0);
        if depth >= REFINE_DEPTH || visible * halves.max_diff(&whole) <= FAST_TOLERANCE * h * length {
            return richardson(halves, whole);
        }
        let near = self.table_piece(table, field, (ta, tm), (front, mid), near, length, visible, depth + 1);
        let far =
            self.table_piece(table, field, (tm, tb), (mid, back), far, length, visible * (1.0 - near.alpha), depth + 1);
        near.over(far)
    }
}

/// The bound on one table lookup's error ([`SegmentTable::lookup_error`]) above which a piece is
/// also looked up in halves. Before the bound, a cruder estimate (value change and bend × slope ×
/// length, blind to optical depth) had this curve (512², one thread, RMS from `accurate` on the
/// neghip preset / from exact on the VTK views, time against 1e−3): 1e−3 gave 1.0e−4 / 5.5e−5;
/// 1e−2, 3.1e−4 / 7.2e−5 at 0.89×; never halving, 1.2e−3 / 5.6e−5 at about 0.7×. The bound is
/// tight (within 0.8× of the error where it matters), so it needs a tolerance 10× lower for the
/// same accuracy: at 1e−4 every preset and VTK view is within 2e−6 RMS of the estimate's image
/// (termination off: neghip 1.7e−5, hipip 1.6e−5, cthead 1e−6 from `accurate`), per random cubic
/// segment within the 1e−4 RMS the estimate met, at 0.82–0.94× the time; 3e−4 misses that (1.3e−4).
const REFINE: f32 = 1e-4;

/// How many times the fast integrator may halve a piece.
const REFINE_DEPTH: u32 = 6;
