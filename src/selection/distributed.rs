//! The decisions over one rank's tree of a distributed volume ([`crate::distributed`]): the shared
//! nodes above the rank's part first, then the part's own subtrees, and the local nodes drawn as
//! parts of shared nodes.

use super::optical::exact_optical_rule;
use super::{
    fixed_decision, model_of, paper_rule, region_error, trilinear_floor, Decision, LevelRegions, SelectionCounts,
    SelectionParams,
};
use crate::distributed::shared::{Child, SharedTop};
use crate::error_model::ImageErrorModel;
use crate::tree::{BonNode, BonTree, NodeErrors, NodeFit};

/// node's model on the local node's box, and what the rank counts of it.
pub(super) struct SharedDraw {
    pub(super) local: u32,
    pub(super) decision: Decision,
    /// The shared node's model restricted to the local node's box.
    pub(super) fit: NodeFit,
    /// The shared node's own box, errors and corners (what its bound and counts are of).
    pub(super) node: BonNode,
    pub(super) errors: (NodeErrors, [f32; 2]),
    pub(super) corners: [f32; 8],
    /// This rank counts it (its box holds the node's first cell); the others draw their part only.
    pub(super) owned: bool,
}

impl SharedDraw {
    pub(super) fn bound(&self, p: &SelectionParams, m: &ImageErrorModel, exact: f32) -> Option<f64> {
        let whole = (self.node.lo(), self.node.hi());
        model_of(self.decision).map(|model| region_error(whole, &self.errors, || self.corners, model, p, m, exact))
    }

    /// Moves what [`tally`] counted of the local node to the shared node: once, on its owner.
    pub(super) fn recount(&self, counts: &mut SelectionCounts, local: &BonNode) {
        let top = self.node.level() as usize;
        if counts.by_level.len() <= top {
            let from = counts.by_level.len();
            counts.by_level.extend((from..=top).map(|l| LevelRegions { level: l as u32, ..Default::default() }));
        }
        for (level, cells, sign) in
            [(local.level() as usize, local.cell_count(), -1i64), (top, self.node.cell_count(), 1)]
        {
            if sign > 0 && !self.owned {
                continue;
            }
            let l = &mut counts.by_level[level];
            let field = match self.decision {
                Decision::Constant => &mut l.constant,
                Decision::Trilinear => &mut l.trilinear,
                _ => &mut l.skipped,
            };
            *field = field.wrapping_add_signed(sign);
            if model_of(self.decision).is_some() {
                counts.coarse_cells = counts.coarse_cells.wrapping_add_signed(sign * cells as i64);
            }
        }
    }
}

/// The decisions over one rank's tree of a distributed volume: the shared nodes top down with the
/// whole volume's σ and size (every rank decides them alike), each decision given to the local
/// node over its part; then the rank's own subtrees under the shared nodes refined, the same way.
/// Returns the decisions and the local nodes drawn as part of shared nodes (sorted).
pub(super) fn distributed_decisions(
    tree: &BonTree,
    top: &SharedTop,
    params: &SelectionParams,
    exact: f32,
) -> (Vec<Decision>, Vec<SharedDraw>) {
    let total_cells = top.total_cells.max(1) as f64;
    let tau_sigma = params.tolerance.max(0.0) as f64 * top.stats.std;
    // The optical rule at a zero target decides each node alone; at any other target it ranks all
    // regions against each other, which the ranks cannot do apart ([`crate::distributed`] refuses it).
    let optical = params.max_error.is_some() && params.image_error.is_some();
    let rule = |node: &BonNode, e: &(NodeErrors, [f32; 2]), corners: &dyn Fn() -> [f32; 8], p: &SelectionParams| {
        fixed_decision(node, || (e.0.min, e.0.max), p).unwrap_or_else(|| match (&p.image_error, optical) {
            (Some(m), true) => exact_optical_rule(
                |model| region_error((node.lo(), node.hi()), e, corners, model, p, m, exact),
                || trilinear_floor((node.lo(), node.hi()), e, p, m, exact),
            ),
            _ => {
                let fit_errors = ([e.0.err_constant, e.0.err_trilinear], e.1);
                paper_rule(node.cell_count() as f64 / total_cells, fit_errors, tau_sigma, p, exact)
            }
        })
    };
    let mut decisions = vec![Decision::Unreached; tree.node_count()];
    let mut shared = Vec::new();
    let (mut stack, mut local) = if top.nodes.is_empty() { (vec![], vec![0]) } else { (vec![0], vec![]) };
    // A shared node's box is in whole-volume cells and the clip box in the part's: the node is
    // tested against the clip here, and the rule sees no clip.
    let unclipped = SelectionParams { clip: None, ..params.clone() };
    let at = |a: usize, v: u32| v as f32 - top.offset[a] as f32;
    while let Some(s) = stack.pop() {
        let n = &top.nodes[s];
        let Some(l) = n.local else { continue };
        let node = n.node();
        let errors = (NodeErrors::of(&n.fit), [n.fit.werr_constant, n.fit.werr_trilinear]);
        let clipped =
            params.clip.as_ref().is_some_and(|c| (0..3).any(|a| at(a, n.hi[a]) < c.lo[a] || at(a, n.lo[a]) > c.hi[a]));
        let d = if clipped { Decision::Clipped } else { rule(&node, &errors, &|| n.fit.corners, &unclipped) };
        decisions[l as usize] = d;
        if d == Decision::Descend {
            for c in &n.children {
                match *c {
                    Child::Shared(j) => stack.push(j as usize),
                    Child::Local(i) => local.push(i as usize),
                    Child::Elsewhere => {}
                }
            }
        } else {
            // Its cut is the local node's box; the model is the shared node's, on that box.
            let local = tree.node(l as usize);
            let (lo, hi) = (local.lo(), local.hi());
            let whole = |v: [u32; 3]| [0, 1, 2].map(|a| v[a] + top.offset[a]);
            shared.push(SharedDraw {
                local: l,
                decision: d,
                fit: n.fit_on(whole(lo), whole(hi)),
                node,
                errors,
                corners: n.fit.corners,
                owned: n.owner == top.rank,
            });
        }
    }
    while let Some(i) = local.pop() {
        let (n, e) = tree.node_errors(i);
        decisions[i] = rule(&n, &e, &|| tree.fit(i).corners, params);
        if decisions[i] == Decision::Descend {
            local.extend(tree.children(i));
        }
    }
    // A drawn shared node's local node is decided once: only its descendants could map to it too,
    // and they are not reached.
    shared.sort_by_key(|s| s.local);
    (decisions, shared)
}
