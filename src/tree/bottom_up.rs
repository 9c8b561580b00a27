//! Every node's unweighted fit from its children's moments, so the volume is read about six times in
//! all (the level-1 and level-2 boxes, which overlap, and the faces above) instead of once per level.
//!
//! A node's closed box of samples (`lo..=hi`) overlaps its siblings' on the split planes, so closed
//! boxes do not add up; their half-open boxes (`lo..hi`) do: the children's half-open boxes
//! partition the parent's. So each node keeps [`Moments`] over its half-open box — `Σg`, `Σg·X`, …,
//! `Σg·XYZ` and `Σg²` of `g = f − f₀`, `X = x − lo` — which move exactly to the parent's origin and
//! shift (binomial expansion; f64, in sums of integers where the data are integers). The parent adds
//! the samples of its three upper faces, the closed box's rest, and centres the result: those are the
//! moments [`super::fit`] fits from. Level-1 nodes are fitted from their 27 samples, and level-2
//! nodes read their own half-open box (their children's are 8 samples each). Work is done one
//! breadth-first layer at a time, deepest first, each layer in parallel, so no thread owns a subtree
//! and the root costs its faces only.
//!
//! `f₀` is each node's first sample, as in the direct fit, so sums cancel against a box's own
//! variation, not its mean; the residuals come from the same identities (the tests hold the two
//! paths to each other).

use super::fit::{add_row, fit_unweighted, range_of, Grid, Sums};
use super::narrow::narrow;
use super::{BonNode, NodeFit};
use rayon::prelude::*;

/// Sums over a set of samples of `g = f − f0` times `X^a·Y^b·Z^c` (bit 0 of the index = X, bit 1 = Y,
/// bit 2 = Z; coordinates from the set's origin), of `g²`, and the count.
#[derive(Debug, Clone, Copy, Default)]
struct Moments {
    f0: f32,
    s: [f64; 8],
    sq: f64,
    count: f64,
}

impl Moments {
    fn new(f0: f32) -> Moments {
        Moments { f0, ..Default::default() }
    }

    /// Adds one row of samples at `(Y, Z)` whose first sample has `X = x0`.
    #[inline]
    fn add_row(&mut self, g: &Grid, start: usize, n: usize, x0: f64, y: f64, z: f64) {
        let r = g.row_sums(start, n, self.f0, x0);
        add_row(&mut self.s, r.s0, r.s1, y, z);
        self.sq += r.s2;
        self.count += n as f64;
    }

    /// The same sums with `g` shifted to `f0` (the set being the box `0..n` per axis) and the origin
    /// moved by `−d` (coordinates become `X + d`).
    fn moved(&self, f0: f32, n: [usize; 3], d: [f64; 3]) -> Moments {
        let delta = self.f0 as f64 - f0 as f64;
        let mut s = self.s;
        if delta != 0.0 {
            // Σ X^a over 0..n is n (a = 0) or n(n−1)/2 (a = 1); the box's sums are their products.
            let g = |axis: usize, bit: usize| {
                let n = n[axis] as f64;
                if bit == 0 {
                    n
                } else {
                    n * (n - 1.0) / 2.0
                }
            };
            for (b, sb) in s.iter_mut().enumerate() {
                *sb += delta * g(0, b & 1) * g(1, (b >> 1) & 1) * g(2, (b >> 2) & 1);
            }
        }
        Moments {
            f0,
            s: shifted(&s, d),
            sq: self.sq + 2.0 * delta * self.s[0] + delta * delta * self.count,
            count: self.count,
        }
    }

    fn add(&mut self, o: &Moments) {
        for (a, b) in self.s.iter_mut().zip(&o.s) {
            *a += b;
        }
        self.sq += o.sq;
        self.count += o.count;
    }
}

/// `Σ g·(X + d)^a(Y + d)^b(Z + d)^c` from the sums of lower powers: each bit of `b` either keeps its
/// coordinate or contributes its offset.
fn shifted(s: &[f64; 8], d: [f64; 3]) -> [f64; 8] {
    std::array::from_fn(|b| {
        let mut sum = 0.0;
        for (sub, s_sub) in s.iter().enumerate() {
            if sub & !b != 0 {
                continue;
            }
            let factor: f64 = (0..3).filter(|a| (b & !sub) & (1 << a) != 0).map(|a| d[a]).product();
            sum += factor * s_sub;
        }
        sum
    })
}

/// Moments of the half-open box `lo..hi` read from the samples, from the box's first sample.
fn half_open(g: &Grid, lo: [u32; 3], hi: [u32; 3]) -> Moments {
    let [x0, y0, z0] = lo.map(|v| v as usize);
    let [nx, ny, nz] = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize);
    let mut m = Moments::new(g.at(g.row_start(x0, y0, z0)));
    for k in 0..nz {
        for j in 0..ny {
            let at = g.row_start(x0, y0 + j, z0 + k);
            m.add_row(g, at, nx, 0.0, j as f64, k as f64);
        }
    }
    m
}

/// A child as its parent merges it: its box, half-open moments and closed-box extremes.
struct Child {
    lo: [u32; 3],
    hi: [u32; 3],
    moments: Moments,
    min: f32,
    max: f32,
}

/// A node's half-open moments from its children's, moved to its origin and shift, and its closed
/// box's extremes from theirs.
fn merged<'a>(g: &Grid, n: &BonNode, children: impl Iterator<Item = &'a Child>) -> (Moments, f32, f32) {
    let f0 = g.at(g.row_start(n.lo()[0] as usize, n.lo()[1] as usize, n.lo()[2] as usize));
    let mut half = Moments::new(f0);
    let (mut min, mut max) = (f32::INFINITY, f32::NEG_INFINITY);
    for c in children {
        let size = [0, 1, 2].map(|a| (c.hi[a] - c.lo[a]) as usize);
        let d = [0, 1, 2].map(|a| (c.lo[a] - n.lo()[a]) as f64);
        half.add(&c.moments.moved(f0, size, d));
        (min, max) = (min.min(c.min), max.max(c.max));
    }
    (half, min, max)
}

/// A node's fit from its half-open moments (shifted by its first sample) and its closed box's
/// extremes: the upper faces added, centred.
fn closed_fit(g: &Grid, n: &BonNode, half: &Moments, min: f32, max: f32) -> NodeFit {
    let [x0, y0, z0] = n.lo().map(|v| v as usize);
    let [nx, ny, nz] = [0, 1, 2].map(|a| (n.hi()[a] - n.lo()[a]) as usize);
    let f0 = half.f0;
    // The closed box's rest: the face x = hi (all y, z), then y = hi (x < hi), then z = hi (x, y < hi).
    let mut closed = *half;
    for k in 0..=nz {
        for j in 0..=ny {
            let at = g.row_start(x0 + nx, y0 + j, z0 + k);
            closed.add_row(g, at, 1, nx as f64, j as f64, k as f64);
        }
        let at = g.row_start(x0, y0 + ny, z0 + k);
        closed.add_row(g, at, nx, 0.0, ny as f64, k as f64);
    }
    for j in 0..ny {
        let at = g.row_start(x0, y0 + j, z0 + nz);
        closed.add_row(g, at, nx, 0.0, j as f64, nz as f64);
    }
    let centre = [nx, ny, nz].map(|n| -(n as f64) / 2.0);
    let centred = closed.moved(f0, [0; 3], centre);
    Sums { mom: centred.s, sq: centred.sq, min, max }.fit(n.lo(), n.hi(), f0)
}

/// The unweighted fits of the nodes of level 2 and up and the errors `[constant, trilinear]` of the
/// others, each in node order (breadth first, children contiguous), bottom-up, written where they
/// stay: a layer at a time, deepest first, holding only the layer below's slots and moments besides.
/// The level-1 fits, seven in eight of all, keep only their errors; a parent reads such a child's
/// range from its samples again (at most 27 of them) rather than hold every child's range.
pub(crate) fn fit_tree(
    g: &Grid,
    nodes: &[BonNode],
    first_children: &[u32],
    fitted: &(dyn Fn(usize) + Sync),
) -> (Vec<NodeFit>, Vec<[u16; 2]>) {
    let layers = layers(nodes, first_children);
    // Each layer's first slot among the kept fits and among the others' errors.
    let mut starts = Vec::with_capacity(layers.len());
    let (mut kept, mut others) = (0, 0);
    for layer in &layers {
        starts.push((kept, others));
        let k = nodes[layer.clone()].iter().filter(|n| n.keeps_fit()).count();
        (kept, others) = (kept + k, others + layer.len() - k);
    }
    let mut fits = vec![NodeFit::default(); kept];
    let mut errors = vec![[0u16; 2]; others];
    // The layer below: its first index, each node's slot among its kind there, and its kept nodes'
    // half-open moments.
    let mut below: (usize, Vec<u32>, Vec<Moments>) = (nodes.len(), Vec::new(), Vec::new());
    for (layer, &(k0, e0)) in layers.iter().zip(&starts).rev() {
        let (mut small, mut upper, mut slot) = (Vec::new(), Vec::new(), Vec::with_capacity(layer.len()));
        for i in layer.clone() {
            let list = if nodes[i].keeps_fit() { &mut upper } else { &mut small };
            slot.push(list.len() as u32);
            list.push(i);
        }
        let here = &mut errors[e0..e0 + small.len()];
        // In chunks, each told to `fitted` once: the bulk of a build, where a progress display looks.
        here.par_chunks_mut(1 << 12).zip(small.par_chunks(1 << 12)).for_each(|(out, chunk)| {
            for (out, &i) in out.iter_mut().zip(chunk) {
                let f = fit_unweighted(g, nodes[i].lo(), nodes[i].hi());
                *out = [narrow(f.err_constant), narrow(f.err_trilinear)];
            }
            fitted(chunk.len());
        });
        let (fits_here, fits_deeper) = fits[k0..].split_at_mut(upper.len());
        // A child's closed-box extremes, and its half-open moments when it keeps a fit.
        let child = |c: usize| -> (f32, f32, Option<&Moments>) {
            let s = below.1[c - below.0] as usize;
            match nodes[c].keeps_fit() {
                true => (fits_deeper[s].min, fits_deeper[s].max, Some(&below.2[s])),
                false => {
                    let (min, max) = range_of(g, nodes[c].lo(), nodes[c].hi());
                    (min, max, None)
                }
            }
        };
        let moments: Vec<Moments> = fits_here
            .par_iter_mut()
            .zip(upper.par_iter().enumerate())
            .with_min_len(16)
            .map(|(out, (u, &i))| {
                let n = &nodes[i];
                let first = first_children[k0 + u] as usize;
                let (half, min, max) = if n.level() == 2 {
                    // Its children's boxes are small (level 1 and below, none keeping a fit): read its
                    // own half-open box, and its closed box's range, which is theirs together.
                    let (min, max) = range_of(g, n.lo(), n.hi());
                    (half_open(g, n.lo(), n.hi()), min, max)
                } else {
                    let mut merged_children = [const { None }; 8];
                    let children = (first..first + n.child_count()).map(|c| (c, child(c)));
                    for (slot, (c, (min, max, kept))) in merged_children.iter_mut().zip(children) {
                        let (lo, hi) = (nodes[c].lo(), nodes[c].hi());
                        let moments = kept.copied().unwrap_or_else(|| half_open(g, lo, hi));
                        *slot = Some(Child { lo, hi, moments, min, max });
                    }
                    merged(g, n, merged_children.iter().flatten())
                };
                *out = closed_fit(g, n, &half, min, max);
                half
            })
            .collect();
        fitted(upper.len());
        below = (layer.start, slot, moments);
    }
    (fits, errors)
}

/// Breadth-first layers as index ranges: a layer's children make up the next layer.
fn layers(nodes: &[BonNode], first_children: &[u32]) -> Vec<std::ops::Range<usize>> {
    let mut layers = Vec::new();
    layers.push(0..nodes.len().min(1));
    // The nodes with node children so far: the next one's first child is `first_children[parents]`.
    let mut parents = 0;
    while let Some(last) = layers.last().cloned() {
        let mut end = last.end;
        for n in nodes[last.clone()].iter().filter(|n| n.level() >= 2) {
            end = end.max(first_children[parents] as usize + n.child_count());
            parents += 1;
        }
        if end <= last.end {
            break;
        }
        layers.push(last.end..end);
    }
    layers
}

#[cfg(test)]
mod tests {
    use super::super::fit::fit_box;
    use super::super::layout::build_topology;
    use super::*;

    fn volume(dims: [usize; 3], mut value: impl FnMut(usize, usize, usize) -> f32) -> Vec<f32> {
        let mut out = Vec::with_capacity(dims.iter().product());
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    out.push(value(x, y, z));
                }
            }
        }
        out
    }

    /// Against the two-pass fit of each node's own samples (unit weights), on grids whose trees
    /// collapse nodes at the borders, on noise riding a large offset (cancellation) and on a
    /// constant (errors exactly 0).
    #[test]
    fn bottom_up_fits_match_each_node_fitted_alone() {
        let mut state = 99u64;
        let mut noise = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        let cases: Vec<([usize; 3], Vec<f32>, f32)> = vec![
            ([37, 21, 10], volume([37, 21, 10], |_, _, _| (noise() * 4096.0).floor()), 4096.0),
            ([33, 33, 33], volume([33, 33, 33], |x, y, z| (x * y) as f32 - 3.0 * z as f32 + 0.25 * x as f32), 1100.0),
            ([18, 40, 9], volume([18, 40, 9], |x, _, _| 20000.0 + (x % 3) as f32 * 0.5), 1.0),
            ([17, 9, 12], vec![7.0; 17 * 9 * 12], 1.0),
        ];
        for (dims, samples, range) in cases {
            let cells = dims.map(|n| n as u32 - 1);
            let (nodes, first_children) = build_topology(cells);
            let ones = vec![1.0f32; samples.len()];
            let plain = Grid { samples: (&samples).into(), weights: None, dims };
            let fitted = std::sync::atomic::AtomicUsize::new(0);
            let (got, _) = fit_tree(&plain, &nodes, &first_children, &|n| {
                fitted.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
            });
            assert_eq!(fitted.into_inner(), nodes.len(), "progress counts every node once");
            let reference = Grid { samples: (&samples).into(), weights: Some(&ones), dims };
            let upper: Vec<_> = nodes.iter().enumerate().filter(|(_, n)| n.keeps_fit()).collect();
            assert_eq!(got.len(), upper.len(), "one fit per node of level 2 and up");
            for ((i, n), g) in upper.into_iter().zip(&got) {
                let want = fit_box(&reference, n.lo(), n.hi());
                // Within the data's range to 1e−5, or an f32 rounding of the value itself.
                let close = |a: f32, b: f32| (a - b).abs() <= 1e-5 * range + f32::EPSILON * a.abs().max(b.abs());
                assert!(
                    g.corners.iter().zip(&want.corners).all(|(a, b)| close(*a, *b)),
                    "{dims:?} node {i}: {g:?} vs {want:?}"
                );
                assert!(close(g.mean, want.mean) && g.min == want.min && g.max == want.max, "{dims:?} node {i}");
                assert!(
                    close(g.err_trilinear, want.err_trilinear),
                    "{dims:?} node {i}: {} vs {}",
                    g.err_trilinear,
                    want.err_trilinear
                );
                assert!(
                    close(g.err_constant, want.err_constant),
                    "{dims:?} node {i}: {} vs {}",
                    g.err_constant,
                    want.err_constant
                );
                if range == 1.0 && samples.iter().all(|&v| v == samples[0]) {
                    assert_eq!((g.err_trilinear, g.err_constant), (0.0, 0.0));
                }
            }
        }
    }

    /// Moving moments and adding them is summing the moved set directly.
    #[test]
    fn moved_moments_are_the_moved_sums() {
        let samples: Vec<f32> = (0..60).map(|k| ((k * 37) % 11) as f32).collect();
        let g = Grid { samples: (&samples).into(), weights: None, dims: [5, 4, 3] };
        let m = half_open(&g, [1, 1, 0], [4, 3, 2]);
        let moved = m.moved(2.0, [3, 2, 2], [1.0, 1.0, 0.0]);
        let mut direct = Moments::new(2.0);
        for z in 0..2 {
            for y in 1..3 {
                let at = g.row_start(1, y, z);
                direct.add_row(&g, at, 3, 1.0, y as f64, z as f64);
            }
        }
        for (a, b) in moved.s.iter().zip(&direct.s) {
            assert!((a - b).abs() < 1e-9, "{:?} vs {:?}", moved.s, direct.s);
        }
        assert!((moved.sq - direct.sq).abs() < 1e-9 && moved.count == direct.count);
    }
}
