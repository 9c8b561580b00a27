//! The optical error model's rule: refinement of the region with the largest bound until the bounds
//! sum to the target's budget (or, at a zero budget, a sweep in the tree's order), and the rule
//! for one node at a zero target.

use super::{decide_top_down, fixed_decision, node_error, trilinear_floor, Decision, Model, SelectionParams};
use crate::error_model::ImageErrorModel;
use crate::tree::BonTree;

/// The optical rule at a zero target for one node: the coarsest model whose bound is zero, which is
/// what refining every region with a bound makes ([`zero_budget_decisions`]). `floor` is a lower
/// bound of the trilinear model's that needs no fit ([`trilinear_floor`]): where it is positive the
/// node descends without its fit being read, which for a small node is a refit from its samples.
pub(super) fn exact_optical_rule(bound: impl Fn(Model) -> f64, floor: impl Fn() -> f64) -> Decision {
    if bound(Model::Constant) <= 0.0 {
        Decision::Constant
    } else if floor() <= 0.0 && bound(Model::Trilinear) <= 0.0 {
        Decision::Trilinear
    } else {
        Decision::Descend
    }
}

/// The optical error model's rule: starting from the root drawn with its constant model, refine the
/// region with the largest error bound (to within a quarter octave, [`RefinementQueue`]) — constant
/// to trilinear (when that fit is better), trilinear to children — until the summed bound is within
/// the budget of `target` image RMS. The order of refinements does not depend on the target, and
/// each target stops at the first point where the sum is within it, so a smaller target refines a
/// superset: the selection is monotone. Returns the decisions and each drawn region's bound.
///
/// A budget of zero refines every region with a bound, in whatever order: there each node is decided
/// alone instead ([`zero_budget_decisions`]), which makes the same cut with no bounds kept.
pub(super) fn optical_decisions(
    tree: &BonTree,
    params: &SelectionParams,
    model: &ImageErrorModel,
    target: f32,
    exact: f32,
) -> (Vec<Decision>, FoundBounds) {
    let budget = model.budget(target);
    if budget <= 0.0 {
        return (zero_budget_decisions(tree, params, model, exact), FoundBounds::Zero);
    }
    let (decisions, bounds) = refine_to(tree, params, model, budget, exact);
    (decisions, FoundBounds::Each(bounds))
}

/// The bounds of the drawn regions as the rule found them: each node's (0 where not drawn), or zero
/// for every one.
pub(super) enum FoundBounds {
    Each(Vec<f64>),
    Zero,
}

/// The cut at a zero budget: every node reached decided by [`exact_optical_rule`], top down
/// ([`super::decide_top_down`]: parents before children, each node read once, in storage order),
/// keeping no bounds: the largest-first refinement holds 16 bytes a node for them, reads them all over
/// the tree — which a tree paged from scratch files ([`crate::scratch_heap`]) cannot afford — and
/// zero is the default target.
fn zero_budget_decisions(
    tree: &BonTree,
    params: &SelectionParams,
    model: &ImageErrorModel,
    exact: f32,
) -> Vec<Decision> {
    decide_top_down(tree, |i| {
        let (n, e) = tree.node_errors(i);
        fixed_decision(&n, || (e.0.min, e.0.max), params).unwrap_or_else(|| {
            exact_optical_rule(
                |m| node_error(tree, (i, &n), &e, m, (params, model, exact)),
                || trilinear_floor((n.lo(), n.hi()), &e, params, model, exact),
            )
        })
    })
}

/// [`optical_decisions`] to `budget`, largest bound first; the decisions and each node's bound.
fn refine_to(
    tree: &BonTree,
    params: &SelectionParams,
    model: &ImageErrorModel,
    budget: f64,
    exact: f32,
) -> (Vec<Decision>, Vec<f64>) {
    let mut r = Refinement {
        tree,
        params,
        model,
        exact,
        decisions: vec![Decision::Unreached; tree.node_count()],
        errors: vec![0.0; tree.node_count()],
        trilinear: vec![0.0; tree.node_count()],
        queue: RefinementQueue::new(),
        total: 0.0,
        open: 0,
    };
    r.reach(0);
    while r.open > 0 && r.total > budget {
        let Some(i) = r.queue.pop() else { break };
        r.refine(i);
    }
    (r.decisions, r.errors)
}

/// The regions waiting for refinement, largest bound first — to within a quarter of an octave: a
/// bucket per value of a bound's top 13 bits (exponent and 2 mantissa bits), last in first out within
/// a bucket. The order is still fixed by the tree alone (what monotonicity needs) and a pop costs
/// O(1), where a binary heap over a million regions spent most of the selection's time.
struct RefinementQueue {
    buckets: Vec<Vec<u32>>,
    /// No bucket above this one holds anything.
    top: usize,
}

impl RefinementQueue {
    fn new() -> RefinementQueue {
        RefinementQueue { buckets: vec![Vec::new(); 1 << 13], top: 0 }
    }

    /// Queues node `i` with bound `q` (positive and finite, so its bits order like its value).
    fn push(&mut self, q: f64, i: usize) {
        let b = (q.to_bits() >> 50) as usize;
        self.buckets[b].push(i as u32);
        self.top = self.top.max(b);
    }

    fn pop(&mut self) -> Option<usize> {
        loop {
            if let Some(i) = self.buckets[self.top].pop() {
                return Some(i as usize);
            }
            if self.top == 0 {
                return None;
            }
            self.top -= 1;
        }
    }
}

/// The state of [`optical_decisions`]: the current cut, its regions' bounds and their sum.
struct Refinement<'a> {
    tree: &'a BonTree,
    params: &'a SelectionParams,
    model: &'a ImageErrorModel,
    exact: f32,
    decisions: Vec<Decision>,
    errors: Vec<f64>,
    /// A constant region's bound as trilinear, found when it is reached: the bound needs the
    /// model's corners, which most nodes refit from their samples, and the children of one node,
    /// reached together, read their samples together (later, in the queue's order, each would miss
    /// the cache on its own).
    trilinear: Vec<f64>,
    /// The regions waiting, largest bound first.
    queue: RefinementQueue,
    total: f64,
    /// Regions of the cut with a non-zero bound (the sum is exactly zero when there are none).
    open: usize,
}

impl Refinement<'_> {
    fn reach(&mut self, i: usize) {
        let (n, e) = self.tree.node_errors(i);
        match fixed_decision(&n, || (e.0.min, e.0.max), self.params) {
            Some(d) => self.decisions[i] = d,
            None => {
                let bound = |model| node_error(self.tree, (i, &n), &e, model, (self.params, self.model, self.exact));
                let constant = bound(Model::Constant);
                // Only a region with an error is refined.
                self.trilinear[i] = if constant > 0.0 { bound(Model::Trilinear) } else { 0.0 };
                self.draw(i, constant, Model::Constant)
            }
        }
    }

    /// Draws node `i` with `model`, whose bound is `q`.
    fn draw(&mut self, i: usize, q: f64, model: Model) {
        self.decisions[i] = if model == Model::Constant { Decision::Constant } else { Decision::Trilinear };
        self.errors[i] = q;
        if q > 0.0 {
            self.total += q;
            self.open += 1;
            self.queue.push(q, i);
        }
    }

    fn refine(&mut self, i: usize) {
        let before = self.errors[i];
        self.total -= before;
        self.open -= 1;
        // A constant region goes trilinear when that fit is better.
        if self.decisions[i] == Decision::Constant && self.trilinear[i] < before {
            self.draw(i, self.trilinear[i], Model::Trilinear);
        } else {
            self.decisions[i] = Decision::Descend;
            self.errors[i] = 0.0;
            for c in self.tree.children(i) {
                self.reach(c);
            }
        }
        if self.open == 0 {
            self.total = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::EXACT_EPS;
    use super::*;

    /// At a zero budget, the sweep in the tree's order makes the cut that largest-first refinement
    /// makes, every drawn region's bound zero — over smooth, odd-sized and opaque volumes, oblique views.
    #[test]
    fn a_zero_budget_sweep_makes_the_largest_first_cut() {
        for spec in ["hipip-like:33", "odd:17x6x11", "sphere:24"] {
            let mut scene = crate::scene::Scene::default();
            scene.data.synthetic = Some(spec.into());
            (scene.camera.azimuth, scene.camera.elevation) = (30.0, 25.0);
            let prepared = scene.prepare().unwrap();
            let (tree, params) = (&prepared.tree, prepared.selection.params());
            let model = params.image_error.as_ref().unwrap();
            let stats = tree.stats();
            let exact = EXACT_EPS * stats.min.abs().max(stats.max.abs());
            let swept = zero_budget_decisions(tree, params, model, exact);
            let (queued, queued_bounds) = refine_to(tree, params, model, 0.0, exact);
            assert_eq!(swept, queued, "{spec}");
            // What `FoundBounds::Zero` says of the sweep's regions.
            assert!(queued_bounds.iter().all(|&q| q == 0.0), "{spec}: a region drawn with a bound");
            let descended = swept.iter().filter(|d| **d == Decision::Descend).count();
            assert!(descended > 10, "{spec}: the cut refines ({descended} nodes descended)");
        }
    }
}
