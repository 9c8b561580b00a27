//! The bin a value falls in, from one load. The fast integrator looks a value up at every segment's
//! end, and finding its bin through the breakpoints, then the bin within its transfer-function
//! segment, is a chain of dependent loads and float steps that the next steps of the segment wait
//! on (a segment is bound by such chains, not by its instruction count: with this grid the
//! integrator replayed alone takes 0.87× the time on the CT head view and 0.91× on neghip's, for
//! more instructions). Bins are numbered in value order, so a value's bin never decreases as the
//! value grows; a uniform grid over the breakpoints' span keeps, per grid cell, the bin at its
//! lower end, the first value at which the next bin begins there, and that bin — exact whatever
//! the rounding, because each split is found by bisection on the exact rule itself. A grid cell in
//! which two bins begin is sent back to the exact rule (rare: the grid is made finer than half the
//! narrowest bin).

/// At most this many grid cells (a 12-byte record each): transfer functions with nearly coincident
/// breakpoints fall back to the exact rule around them rather than growing the grid further.
const MAX_CELLS: usize = 1 << 16;

/// A grid cell: bins `below` and `above` either side of `split` (`above` for values `≥ split`).
#[derive(Debug, Clone, Copy)]
struct Cell {
    split: f32,
    below: u32,
    above: u32,
}

/// Marks a grid cell whose values need the exact rule.
const EXACT: u32 = u32::MAX;

/// The grid.
#[derive(Debug, Clone)]
pub struct BinGrid {
    lo: f32,
    inv_width: f32,
    /// The last grid cell's index, as a float for the cap.
    last: f32,
    cells: Vec<Cell>,
}

impl BinGrid {
    /// The grid over `[lo, hi]` for the monotone rule `bin_of` (non-decreasing over values in their
    /// total order, NaN in the lowest bin), whose bins are at least `narrowest` wide inside the span.
    pub fn new(lo: f32, hi: f32, narrowest: f64, bin_of: impl Fn(f32) -> u32) -> BinGrid {
        let span = (hi - lo) as f64;
        let n = if span.is_finite() && span > 0.0 && narrowest > 0.0 {
            ((2.0 * span / narrowest).ceil().max(1024.0) as usize).next_power_of_two().min(MAX_CELLS)
        } else {
            1
        };
        // One grid cell more at each end, so that the values beyond the span, often many, share
        // no grid cell with a split.
        let width = if n > 2 { (span / (n - 2) as f64) as f32 } else { 1.0 };
        let mut grid =
            BinGrid { lo: lo - width, inv_width: 1.0 / width, last: (n - 1) as f32, cells: Vec::with_capacity(n) };
        // Every value where the bin changes, ascending: the least value of each bin after the first.
        let (first, last) = (bin_of(f32::NEG_INFINITY), bin_of(f32::INFINITY));
        let mut splits: Vec<f32> = (first + 1..=last).map(|k| least_at_or_above(&bin_of, k)).collect();
        splits.dedup();
        let mut splits = splits.into_iter().peekable();
        let mut bin = first;
        for g in 0..n {
            let below = bin;
            let mut here = 0;
            let mut split = f32::INFINITY;
            while let Some(s) = splits.next_if(|&s| grid.index(s) == g) {
                (split, bin, here) = (s, bin_of(s), here + 1);
            }
            grid.cells.push(match here {
                0 | 1 => Cell { split, below, above: bin },
                _ => Cell { split: f32::INFINITY, below: EXACT, above: EXACT },
            });
        }
        grid
    }

    /// The grid cell of `s`: the first for values below the span and NaN, the last above it.
    #[inline]
    fn index(&self, s: f32) -> usize {
        // Capped as a float, converted to i32: one instruction, where usize takes several.
        ((s - self.lo) * self.inv_width).max(0.0).min(self.last) as i32 as usize
    }

    /// The bin of `s`, or `None` where the exact rule must decide.
    #[inline]
    pub fn bin(&self, s: f32) -> Option<u32> {
        let c = &self.cells[self.index(s)];
        let bin = if s >= c.split { c.above } else { c.below };
        (bin != EXACT).then_some(bin)
    }
}

/// The least value (in the floats' total order, −∞ to +∞) whose bin is `k` or later.
fn least_at_or_above(bin_of: &impl Fn(f32) -> u32, k: u32) -> f32 {
    // Keys that order the non-NaN floats as integers: −∞ lowest, −0 just below +0.
    let key = |x: f32| {
        let b = x.to_bits() as i32;
        b ^ (((b >> 31) as u32) >> 1) as i32
    };
    let value = |k: i32| f32::from_bits((k ^ (((k >> 31) as u32) >> 1) as i32) as u32);
    let (mut lo, mut hi) = (key(f32::NEG_INFINITY), key(f32::INFINITY));
    // bin_of(value(lo)) < k ≤ bin_of(value(hi)); the keys' difference overflows i32.
    while (hi as i64 - lo as i64) > 1 {
        let mid = ((lo as i64 + hi as i64) / 2) as i32;
        if bin_of(value(mid)) >= k {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    value(hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid's bin is the rule's at and one ulp either side of every split, at random values over
    /// and beyond the span, and at NaN, the infinities and the largest floats — for bins of one
    /// width, bins of mixed widths, and a pair of splits closer than any grid cell.
    #[test]
    fn the_grids_bin_is_the_rules() {
        let rules: [Vec<f32>; 3] = [
            (0..50).map(|k| k as f32 * 2.0).collect(),
            vec![-3.0, 0.0, 0.001, 0.5, 0.75, 10.0, 10.0, 11.0, 200.0],
            vec![1.0, 1.0 + 1e-6, 2.0],
        ];
        let mut state = 5u64;
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        for edges in rules {
            // Bin k holds values from edges[k − 1] on: the breakpoints' own rule.
            let bin_of = |s: f32| edges.partition_point(|&e| e <= s) as u32;
            let (lo, hi) = (edges[0], *edges.last().unwrap());
            let narrowest =
                edges.windows(2).map(|w| (w[1] - w[0]) as f64).filter(|&w| w > 1e-3).fold(f64::MAX, f64::min);
            let grid = BinGrid::new(lo, hi, narrowest, bin_of);
            let mut values = vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, -f32::MAX, 0.0, -0.0];
            for &e in &edges {
                values.extend([e, e.next_down(), e.next_up()]);
            }
            values.extend((0..20_000).map(|_| lo - 5.0 + (hi - lo + 10.0) * rnd()));
            let mut exact = 0;
            for s in values {
                match grid.bin(s) {
                    Some(b) => assert_eq!(b, bin_of(s), "{edges:?}: {s}"),
                    None => exact += 1,
                }
            }
            assert!(exact < 100, "{edges:?}: {exact} values sent to the exact rule");
        }
    }
}
