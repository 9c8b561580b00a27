//! The optical model shared by every renderer: emission–absorption along a ray, premultiplied
//! front-to-back compositing, two segment integrators and Blinn–Phong shading (paper §4, §5).
//!
//! A transfer function gives colour `c(s)` and opacity per unit length `α₁(s)`; extinction is
//! `κ = −ln(1 − α₁)`. A segment of length `L` with constant `s` has opacity `1 − e^{−κL}`
//! (computed as `−expm1(−κL)`) and premultiplied colour `c·(1 − e^{−κL})`. Lengths are in voxel units
//! (see [`crate::transfer`]). The integrators:
//! - [`Integrator::Paper`]: the paper's approximation — evaluate entry and exit, average colour and
//!   opacity per unit length, treat the segment as constant (with the paper's shading rule);
//! - [`Integrator::Accurate`], the reference: the field along a segment of a trilinear region is a
//!   cubic in the ray parameter; split it where it turns and where it crosses a transfer-function
//!   breakpoint (or a shading-range end), so on each piece the field is monotone and the transfer
//!   function linear; integrate each piece adaptively until halving a step changes its RGBA by less
//!   than `tolerance × length`. Pieces with zero opacity at both ends are exactly transparent and
//!   skipped; pieces with a flat transfer function and no shading are integrated in closed form.
//! - [`Integrator::Fast`], the default for `render` and `view`: the field's monotone pieces (cut
//!   where it turns; a piece crossing breakpoints is cut there only where its bound asks), each
//!   looked up in the transfer function's running integrals ([`SegmentTable`]: exact optical depth
//!   and colour to second order for a value linear along the piece, at any length) and halved, with
//!   Richardson extrapolation, only where a bound on one lookup's error
//!   ([`SegmentTable::lookup_error`]: the field's bend, and colour's change on optically thick
//!   pieces) exceeds `REFINE` (in `tabulated.rs`, with the rest of this path). Both that bound and
//!   the test of the halves are weighed by the transmittance in front of the piece, since that is how
//!   much of an error reaches the pixel: pieces behind nearly opaque material are not refined (the
//!   oblique CT head 0.89× the frame, at 2.9e−5 RMS from exact instead of 1.9e−5). Its cost per piece
//!   does not grow with length, so a coarse region is one segment's work. Chosen by the speed–error
//!   curve (`REFINE` has it): against the integrator it replaced (one Richardson step per `accurate`
//!   piece), 512², one thread, 0.86× the time on the neghip preset (a 4-unit opacity ramp; 1.0e−4 RMS
//!   from `accurate` against 1.5e−4) and about the same time on the VTK comparison views
//!   (`../shared/peers`, 6e−5 from exact); the
//!   bound took another 0.94× and 0.82–0.84× off those. Never halving is 1.5× faster on smooth
//!   transfer functions but 1.2e−3 off on the sharp one. Shaded segments are
//!   integrated by `accurate`'s bisection, accepting a step at the fast integrator's tolerance for
//!   halves ([`Optics::bisection_tolerance`]), as the GPU integrates every `fast` segment: lighting
//!   follows the gradient, not the value, so no table holds it. On the VTK views shaded (512²)
//!   that is 0.62× (neghip) and 0.52× (CT head) `accurate`'s frame, 0.45× on the oblique CT head,
//!   at 5.8e−5, 3.0e−4 and 2.0e−4 RMS from it with termination off. Tried and not kept: the table seen through
//!   the lighting (Blinn–Phong is affine in the reflectivity, so a piece's colour maps in closed
//!   form from the lighting at its ends), judged by its halves: as fast (0.57×) at 4.4e−4, but a
//!   highlight or an edge-on turn between the points it looks at goes unseen (random shaded cells:
//!   9e−2 worst from a tight `accurate`); halving it wherever the normals turn by more than 11° (3e−3
//!   worst then) made it no faster than `accurate` (0.88×, neghip 1.1×).
//!
//! The GLSL renderers mirror this file and tests pin them to it, with one exception: the GPU
//! integrates `fast` as `accurate`'s bisection, accepting a step at the fast integrator's own
//! tolerance for halves ([`Optics::bisection_tolerance`]) instead of looking pieces up in the table.
//! A table read is a gather across the lanes of a CPU driver's SIMD batch, about 40 of them per
//! segment: the table mirrored (the branch `gpu-fast-table`) was 1.7× *slower* than `accurate` on
//! lavapipe, while the looser bisection is 0.6× (neghip) and 0.87× (cthead) of `accurate`'s time on
//! the VTK views, 512², within 4e−5 per channel of `accurate` there — as close as the CPU's `fast`.

mod bin_grid;
mod breakpoints;
pub mod patch;
mod preint;
mod segment_colour;
mod segment_table;
mod shading;
mod tabulated;

use breakpoints::Breakpoints;
pub use patch::{Cubic, Patch};
pub use segment_table::{Carried, Lookup, SegmentTable};
use shading::Eye;
pub use shading::{GradientSource, Shading};
pub use tabulated::CellLookup;

use crate::transfer::{extinction, TransferFunction};
use glam::Vec3;

/// Which segment integrator to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Integrator {
    Paper,
    Accurate,
    Fast,
}

impl Integrator {
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Paper => "paper",
            Integrator::Accurate => "accurate",
            Integrator::Fast => "fast",
        }
    }
}

/// Premultiplied colour and opacity of a piece of ray.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rgba {
    pub rgb: [f32; 3],
    pub alpha: f32,
}

impl Rgba {
    /// `self` in front of `back` (the "over" operator, premultiplied).
    #[inline]
    pub fn over(self, back: Rgba) -> Rgba {
        let w = 1.0 - self.alpha;
        Rgba {
            rgb: [self.rgb[0] + w * back.rgb[0], self.rgb[1] + w * back.rgb[1], self.rgb[2] + w * back.rgb[2]],
            alpha: self.alpha + w * back.alpha,
        }
    }

    #[inline]
    fn max_diff(&self, o: &Rgba) -> f32 {
        let d = |a: f32, b: f32| (a - b).abs();
        d(self.rgb[0], o.rgb[0]).max(d(self.rgb[1], o.rgb[1])).max(d(self.rgb[2], o.rgb[2])).max(d(self.alpha, o.alpha))
    }
}

/// Everything that turns field values along a ray into colour.
#[derive(Debug, Clone)]
pub struct Optics {
    pub tf: TransferFunction,
    pub integrator: Integrator,
    /// Accurate integrator: allowed RGBA change per unit length when a step is halved.
    pub tolerance: f32,
    pub shading: Option<Shading>,
    /// Stop a ray once its accumulated opacity reaches this.
    pub termination: f32,
    /// Breakpoints of the transfer function plus the shading range ends, sorted.
    splits: Breakpoints,
    /// The fast integrator's running integrals of `tf`, built on first use (shared by clones).
    segment_table: std::sync::Arc<std::sync::OnceLock<SegmentTable>>,
}

/// The accurate integrator's default tolerance (RGBA per unit length).
pub const DEFAULT_TOLERANCE: f32 = 1e-4;

/// State of the optical model at one point of a piece.
#[derive(Clone, Copy, Default)]
struct State {
    rgb: [f32; 3],
    kappa: f32,
}

impl Optics {
    pub fn new(tf: TransferFunction, integrator: Integrator, shading: Option<Shading>) -> Optics {
        let mut splits: Vec<f32> = tf.breakpoints().to_vec();
        if let Some(s) = &shading {
            splits.extend(s.range);
        }
        splits.sort_by(f32::total_cmp);
        splits.dedup();
        let splits = Breakpoints::new(splits);
        Optics {
            tf,
            integrator,
            tolerance: DEFAULT_TOLERANCE,
            shading,
            termination: 0.999,
            splits,
            segment_table: Default::default(),
        }
    }

    /// The segment's own premultiplied colour and opacity (`view`: unit vector toward the eye). The
    /// depth cue is the renderers' (it scales what they composite).
    pub fn integrate(&self, patch: &Patch, length: f32, view: Vec3) -> Rgba {
        if length <= 0.0 {
            return Rgba::default();
        }
        match self.integrator {
            Integrator::Paper => self.paper(patch, length, view),
            Integrator::Fast if self.shading.is_none() => self.integrate_tabulated(&patch.cubic, length, None, 1.0).0,
            Integrator::Accurate | Integrator::Fast => self.accurate(patch, length, &self.eye(view)),
        }
    }

    /// The tolerance `accurate`'s bisection accepts a step at, here and on the GPU: for `fast`
    /// (which bisects shaded pieces here, and every piece on the device; see the module's doc) the
    /// fast integrator's tolerance for a halved piece ([`FAST_TOLERANCE`]); otherwise `accurate`'s.
    pub fn bisection_tolerance(&self) -> f32 {
        if self.integrator == Integrator::Fast {
            FAST_TOLERANCE
        } else {
            self.tolerance
        }
    }

    /// Breakpoints of the transfer function plus the shading range's ends, sorted: where the
    /// integrators cut a segment (the GPU uploads the same list).
    pub fn splits(&self) -> &[f32] {
        self.splits.as_slice()
    }

    /// The eye toward `view` as the lighting needs it (unshaded: nothing to work out).
    fn eye(&self, view: Vec3) -> Eye {
        self.shading.as_ref().map_or(Eye::unlit(view), |s| s.eye(view))
    }

    /// A constant slab: exact.
    fn constant(rgb: [f32; 3], kappa: f32, length: f32) -> Rgba {
        let alpha = segment_opacity(kappa * length);
        Rgba { rgb: rgb.map(|c| c * alpha), alpha }
    }

    fn paper(&self, p: &Patch, length: f32, view: Vec3) -> Rgba {
        let (s0, s1) = (p.value(0.0), p.value(1.0));
        let (c0, c1) = (self.tf.eval(s0), self.tf.eval(s1));
        let alpha = 0.5 * (c0[3] + c1[3]);
        let mut rgb = [0, 1, 2].map(|k| 0.5 * (c0[k] + c1[k]));
        if let Some(sh) = &self.shading {
            if let Some(shaded) = sh.paper_rule(&self.tf, p, s0, s1, view) {
                rgb = shaded;
            }
        }
        Self::constant(rgb, extinction(alpha), length)
    }

    fn state(&self, p: &Patch, seg: usize, t: f32, eye: &Eye) -> State {
        let s = p.value(t);
        let c = self.tf.eval_segment(seg, s);
        let mut rgb = [c[0], c[1], c[2]];
        if let Some(sh) = &self.shading {
            rgb = sh.shade_point(rgb, s, p.gradient(t), eye);
        }
        State { rgb, kappa: extinction(c[3]) }
    }

    fn accurate(&self, p: &Patch, length: f32, eye: &Eye) -> Rgba {
        let mut acc = Rgba::default();
        self.for_each_piece(&p.cubic, |ta, tb| {
            acc = acc.over(self.piece(p, ta, tb, length, eye));
            acc.alpha < self.termination
        });
        acc
    }

    /// The transfer function's running integrals (built on first use).
    pub fn segment_table(&self) -> &SegmentTable {
        self.segment_table.get_or_init(|| SegmentTable::new(&self.tf))
    }

    /// True when segments go through [`integrate_tabulated`](Self::integrate_tabulated) (the fast
    /// integrator, unshaded).
    pub fn tabulates(&self) -> bool {
        self.integrator == Integrator::Fast && self.shading.is_none()
    }

    /// Calls `piece(ta, tb)` for each piece of `[0, 1]` in ray order, while it returns true: cut at
    /// the cubic's turning points and where the field crosses a transfer-function breakpoint or a
    /// shading-range end, so on each piece the field is monotone and the transfer function linear.
    #[inline]
    fn for_each_piece(&self, field: &Cubic, mut piece: impl FnMut(f32, f32) -> bool) {
        let (ext, n_ext) = field.extrema();
        let mut ta = 0.0;
        for tb in ext[..n_ext].iter().copied().chain(std::iter::once(1.0)) {
            if !self.cut_at_breakpoints(field, (ta, tb), &mut piece) {
                return;
            }
            ta = tb;
        }
    }

    /// Calls `piece` for each part of the monotone piece `[ta, tb]` between the breakpoints and
    /// shading-range ends inside it, in ray order; false when `piece` stopped it.
    #[inline]
    fn cut_at_breakpoints(
        &self,
        field: &Cubic,
        (ta, tb): (f32, f32),
        piece: &mut impl FnMut(f32, f32) -> bool,
    ) -> bool {
        let (sa, sb) = (field.eval(ta), field.eval(tb));
        let (lo, hi) = (sa.min(sb), sa.max(sb));
        // Breakpoints strictly inside the monotone piece, in ray order.
        let first = self.splits.count_at_or_below(lo);
        let last = self.splits.count_below(hi);
        let mut t = ta;
        for k in 0..last.saturating_sub(first) {
            let x = if sb >= sa { self.splits[first + k] } else { self.splits[last - 1 - k] };
            let cut = field.solve_monotone(x, t, tb);
            if cut > t {
                if !piece(t, cut) {
                    return false;
                }
                t = cut;
            }
        }
        tb <= t || piece(t, tb)
    }

    /// One piece: field monotone, transfer function linear on it.
    fn piece(&self, p: &Patch, ta: f32, tb: f32, length: f32, eye: &Eye) -> Rgba {
        let seg = self.tf.segment_of(p.value(0.5 * (ta + tb)));
        let a = self.state(p, seg, ta, eye);
        let b = self.state(p, seg, tb, eye);
        let h = (tb - ta) * length;
        if a.kappa == 0.0 && b.kappa == 0.0 {
            // Opacity is linear in s and s is monotone here: zero at both ends is zero throughout.
            return Rgba::default();
        }
        if self.shading.is_none() && self.tf.segment_is_flat(seg) {
            return Self::constant(a.rgb, a.kappa, h);
        }
        self.bisect(p, seg, Span { ta, tb, a, b, whole: step(a, b, h) }, length, eye)
    }

    /// Adaptive bisection of one piece, depth first, the nearer half first: a span is accepted,
    /// Richardson-extrapolated, when its two half steps agree with its whole step to `tolerance ×
    /// length`; otherwise its halves are judged in turn. The GLSL walks the same spans in the same
    /// order without a stack (a span is its depth and index there); here the recursion is the
    /// stack, which costs nothing to set up (a zeroed 14-span array did: 3 % of an `accurate` frame).
    fn bisect(&self, p: &Patch, seg: usize, piece: Span, length: f32, eye: &Eye) -> Rgba {
        let mut out = Rgba::default();
        self.bisect_span(p, seg, piece, 0, (length, eye), &mut out);
        out
    }

    /// One span of [`bisect`](Self::bisect) composited behind `out`; false once `out` is opaque
    /// enough to stop.
    fn bisect_span(
        &self,
        p: &Patch,
        seg: usize,
        s: Span,
        depth: u32,
        (length, eye): (f32, &Eye),
        out: &mut Rgba,
    ) -> bool {
        let tm = 0.5 * (s.ta + s.tb);
        let m = self.state(p, seg, tm, eye);
        let h = (s.tb - s.ta) * length;
        let (left, right) = (step(s.a, m, 0.5 * h), step(m, s.b, 0.5 * h));
        let halves = left.over(right);
        if depth >= MAX_DEPTH || halves.max_diff(&s.whole) <= self.bisection_tolerance() * h {
            *out = out.over(richardson(halves, s.whole));
            return out.alpha < self.termination;
        }
        let near = Span { ta: s.ta, tb: tm, a: s.a, b: m, whole: left };
        let far = Span { ta: tm, tb: s.tb, a: m, b: s.b, whole: right };
        self.bisect_span(p, seg, near, depth + 1, (length, eye), out)
            && self.bisect_span(p, seg, far, depth + 1, (length, eye), out)
    }
}

/// Opacity `1 − e^{−τ}` of optical depth `τ`: below 1/64 a 5-term series (relative error < 1e−12),
/// above it `1 − e^{−τ}` in f64, whose cancellation costs nothing f32 keeps — and which is twice as
/// fast as f32's `exp_m1` (glibc's `expm1f`, a tenth of the reference integrator's neghip frame).
#[inline]
pub fn segment_opacity(tau: f32) -> f32 {
    if tau < 1.0 / 64.0 {
        tau * (1.0 - tau * 0.5 * (1.0 - tau * (1.0 / 3.0) * (1.0 - tau * 0.25 * (1.0 - tau * 0.2))))
    } else {
        (1.0 - (-(tau as f64)).exp()) as f32
    }
}

/// The fast integrator's acceptance of a halved piece (RGBA per unit length); tighter costs more
/// halving for little (1e−3: 0.96× as fast for 2.6e−5 instead of 3.5e−5 with every piece halved).
const FAST_TOLERANCE: f32 = 2e-3;

/// Deepest bisection of one piece (2¹² sub-steps); the GPU's bisection stack is sized by it.
pub const MAX_DEPTH: u32 = 12;

/// A sub-interval of a piece: its end states and its one-step estimate.
#[derive(Clone, Copy, Default)]
struct Span {
    ta: f32,
    tb: f32,
    a: State,
    b: State,
    whole: Rgba,
}

#[inline]
fn richardson(fine: Rgba, coarse: Rgba) -> Rgba {
    let r = |f: f32, c: f32| f + (f - c) * (1.0 / 3.0);
    Rgba {
        rgb: [0, 1, 2].map(|c| r(fine.rgb[c], coarse.rgb[c]).max(0.0)),
        alpha: r(fine.alpha, coarse.alpha).clamp(0.0, 1.0),
    }
}

/// One second-order step: trapezoidal optical depth, extinction-weighted colour.
#[inline]
fn step(a: State, b: State, h: f32) -> Rgba {
    let k = a.kappa + b.kappa;
    let alpha = segment_opacity(0.5 * k * h);
    let rgb = if k > 0.0 { [0, 1, 2].map(|c| (a.rgb[c] * a.kappa + b.rgb[c] * b.kappa) / k * alpha) } else { [0.0; 3] };
    Rgba { rgb, alpha }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf(points: &[[f32; 5]]) -> TransferFunction {
        TransferFunction::new(points).unwrap()
    }

    /// A constant slab: closed-form colour and opacity, both integrators.
    #[test]
    fn constant_slab_is_exact() {
        let t = tf(&[[0.0, 0.2, 0.4, 0.8, 0.3], [1.0, 0.2, 0.4, 0.8, 0.3]]);
        for integ in [Integrator::Paper, Integrator::Accurate] {
            let o = Optics::new(t.clone(), integ, None);
            let r = o.integrate(&Patch::constant(0.5), 7.5, Vec3::Z);
            let alpha = 1.0 - (1.0f64 - 0.3).powf(7.5);
            assert!((r.alpha as f64 - alpha).abs() < 1e-6, "{integ:?}: {} vs {alpha}", r.alpha);
            for (c, want) in r.rgb.iter().zip([0.2, 0.4, 0.8]) {
                assert!((*c as f64 - want * alpha).abs() < 1e-6);
            }
        }
    }

    /// A linear ramp s = τ through a linear transfer function, against the exact integral (computed
    /// by fine f64 quadrature of the emission–absorption equation).
    #[test]
    fn linear_ramp_matches_the_exact_integral() {
        let t = tf(&[[0.0, 1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 1.0, 0.5]]);
        let o = Optics::new(t, Integrator::Accurate, None);
        let corners = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
        let p = Patch::new(corners, Vec3::new(0.0, 0.5, 0.5), Vec3::X, Vec3::ONE);
        let length = 4.0;
        let got = o.integrate(&p, length, Vec3::Z);
        // Exact: κ(s) = −ln(1 − s/2), c(s) = (1 − s, 0, s), s = x / L.
        let n = 200_000;
        let (mut tr, mut r, mut b) = (1.0f64, 0.0f64, 0.0f64);
        for i in 0..n {
            let s = (i as f64 + 0.5) / n as f64;
            let k = -(1.0 - 0.5 * s).ln();
            let dt = length as f64 / n as f64;
            let a = 1.0 - (-k * dt).exp();
            r += tr * a * (1.0 - s);
            b += tr * a * s;
            tr *= 1.0 - a;
        }
        assert!((got.alpha as f64 - (1.0 - tr)).abs() < 1e-5, "alpha {} vs {}", got.alpha, 1.0 - tr);
        assert!((got.rgb[0] as f64 - r).abs() < 1e-5, "red {} vs {r}", got.rgb[0]);
        assert!((got.rgb[2] as f64 - b).abs() < 1e-5, "blue {} vs {b}", got.rgb[2]);
    }

    /// The paper's Figure 3: a transfer function stepping inside one cell whose field is linear.
    /// `accurate` resolves the step exactly (it splits there); `paper` averages it away.
    #[test]
    fn step_inside_a_cell() {
        let t = tf(&[
            [0.0, 1.0, 0.0, 0.0, 0.0],
            [0.8, 1.0, 0.0, 0.0, 0.0],
            [0.8, 1.0, 0.0, 0.0, 0.9],
            [1.0, 1.0, 0.0, 0.0, 0.9],
        ]);
        let corners = [0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
        let p = Patch::new(corners, Vec3::new(0.0, 0.5, 0.5), Vec3::X, Vec3::ONE);
        let exact = 1.0 - (0.1f64).powf(0.2); // opaque part: the last 20 % of a unit cell
        let acc = Optics::new(t.clone(), Integrator::Accurate, None).integrate(&p, 1.0, Vec3::Z);
        assert!((acc.alpha as f64 - exact).abs() < 1e-4, "accurate {} vs {exact}", acc.alpha);
        let pap = Optics::new(t, Integrator::Paper, None).integrate(&p, 1.0, Vec3::Z);
        assert!((pap.alpha as f64 - exact).abs() > 0.05, "paper {} should miss {exact}", pap.alpha);
    }

    #[test]
    fn over_is_associative() {
        let (a, b, c) = (
            Rgba { rgb: [0.1, 0.2, 0.05], alpha: 0.3 },
            Rgba { rgb: [0.3, 0.0, 0.1], alpha: 0.5 },
            Rgba { rgb: [0.0, 0.4, 0.2], alpha: 0.6 },
        );
        let l = a.over(b).over(c);
        let r = a.over(b.over(c));
        assert!(l.max_diff(&r) < 1e-7);
    }
}
