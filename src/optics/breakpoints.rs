//! Where a value falls among sorted breakpoints, in constant time: the fast integrator asks at
//! every piece's end (the table's bin) and the accurate one twice a monotone piece (the
//! breakpoints inside it), and a binary search is a chain of dependent loads. A uniform grid over
//! the breakpoints' span remembers, per grid cell, how many breakpoints lie at or below its lower
//! edge; a query starts there and steps over the breakpoints inside its grid cell (rarely any), so
//! the answer is the binary search's exactly, whatever the rounding of the grid.

/// Grid cells over the breakpoints' span: enough that most hold no breakpoint.
const GRID: usize = 1024;

/// Sorted breakpoints (duplicates allowed) and the grid over them.
#[derive(Debug, Clone)]
pub struct Breakpoints {
    xs: Vec<f32>,
    lo: f32,
    inv_width: f32,
    /// Per grid cell, the number of breakpoints at or below its lower edge.
    start: Vec<u32>,
}

impl Breakpoints {
    /// `xs` sorted ascending. The grid spans the finite ones; infinite ones are stepped over.
    pub fn new(xs: Vec<f32>) -> Breakpoints {
        debug_assert!(xs.windows(2).all(|w| w[0] <= w[1]));
        let mut finite = xs.iter().copied().filter(|x| x.is_finite());
        let lo = finite.next().unwrap_or(0.0);
        let hi = finite.next_back().unwrap_or(lo);
        let width = if (hi - lo).is_finite() && hi > lo { (hi - lo) / GRID as f32 } else { 1.0 };
        let start = (0..GRID)
            .map(|g| {
                let edge = lo + g as f32 * width;
                xs.partition_point(|&x| x <= edge) as u32
            })
            .collect();
        Breakpoints { xs, lo, inv_width: 1.0 / width, start }
    }

    pub fn as_slice(&self) -> &[f32] {
        &self.xs
    }

    /// A count near the answer for `s`: the grid cell's (0 below the first breakpoint or for NaN).
    #[inline]
    fn guess(&self, s: f32) -> usize {
        if s.is_nan() || s < self.lo || self.xs.is_empty() {
            return 0;
        }
        // +∞ lands in the last cell. Capped as a float (the same cell), the conversion is to i32,
        // which x86-64 has an instruction for where it has none to usize.
        let g = ((s - self.lo) * self.inv_width).min((GRID - 1) as f32) as i32 as usize;
        self.start[g] as usize
    }

    /// The number of breakpoints `≤ s` (`partition_point(|&x| x <= s)`).
    #[inline]
    pub fn count_at_or_below(&self, s: f32) -> usize {
        let (xs, mut k) = (&self.xs, self.guess(s));
        while k > 0 && xs[k - 1] > s {
            k -= 1;
        }
        while k < xs.len() && xs[k] <= s {
            k += 1;
        }
        k
    }

    /// The number of breakpoints `< s` (`partition_point(|&x| x < s)`).
    #[inline]
    pub fn count_below(&self, s: f32) -> usize {
        let (xs, mut k) = (&self.xs, self.guess(s));
        while k > 0 && xs[k - 1] >= s {
            k -= 1;
        }
        while k < xs.len() && xs[k] < s {
            k += 1;
        }
        k
    }
}

impl std::ops::Index<usize> for Breakpoints {
    type Output = f32;

    #[inline]
    fn index(&self, k: usize) -> &f32 {
        &self.xs[k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both counts equal the binary search's for values at, between, beside (one ulp) and beyond
    /// the breakpoints, with duplicates (a jump), one breakpoint, none, and widely spread ones.
    #[test]
    fn counts_are_the_binary_searchs() {
        let sets: [Vec<f32>; 6] = [
            vec![0.0, 800.0, 1000.0, 1150.0, 1600.0, 2000.0, 3272.0],
            vec![0.5, 0.6, 0.6, 0.61, 0.9],
            vec![3.0],
            vec![],
            vec![-1e30, -1.0, 0.0, 1e-30, 1e-3, 2e-3, 1e30],
            vec![f32::NEG_INFINITY, 0.0, 1.0, f32::INFINITY],
        ];
        let mut state = 7u64;
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 40) as f32 / (1u64 << 24) as f32
        };
        for xs in sets {
            let b = Breakpoints::new(xs.clone());
            let finite: Vec<f32> = xs.iter().copied().filter(|x| x.is_finite()).collect();
            let (lo, hi) = (finite.first().copied().unwrap_or(0.0), finite.last().copied().unwrap_or(1.0));
            let mut values = vec![f32::NEG_INFINITY, f32::INFINITY, f32::NAN, f32::MAX, -f32::MAX, 0.0];
            for &x in &xs {
                values.extend([x, x.next_down(), x.next_up()]);
            }
            values.extend((0..10_000).map(|_| lo + (hi - lo) * (rnd() * 1.2 - 0.1)));
            for s in values {
                assert_eq!(b.count_at_or_below(s), xs.partition_point(|&x| x <= s), "{xs:?} ≤ {s}");
                assert_eq!(b.count_below(s), xs.partition_point(|&x| x < s), "{xs:?} < {s}");
            }
        }
    }
}
