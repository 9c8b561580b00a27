//! The cells a selection draws one by one, as a bit per cell: what a ray walking cell to cell asks
//! of each cell it enters. Without it the walk loads a cell's 8 samples and looks their range up
//! in the transfer function's zero table only to skip it; with it a transparent cell costs one bit.
//!
//! A bit is indexed by the sample index of the cell's lower corner (`x + nx·(y + ny·z)` over the
//! samples' dims), so a walk that steps through the samples has the index at hand; the bits of the
//! samples on the upper faces, which start no cell, stay clear. The selection sets them while it
//! counts its cells (each refined level-1 node tests its cells there anyway), from any thread.

use std::sync::atomic::{AtomicU64, Ordering};

/// One bit per cell: set when the selection draws the cell by itself (a level-0 region, or a cell
/// of a refined level-1 node that is neither transparent nor clipped).
#[derive(Debug, Clone, Default)]
pub struct DrawnCells {
    bits: Vec<u64>,
}

impl DrawnCells {
    /// The index a cell's bit has: its lower corner's sample index over samples of `dims`.
    #[inline]
    pub fn index_of(dims: [usize; 3], cell: [u32; 3]) -> usize {
        cell[0] as usize + dims[0] * (cell[1] as usize + dims[1] * cell[2] as usize)
    }

    /// Whether the cell whose lower corner is sample `index` is drawn.
    #[inline]
    pub fn contains(&self, index: usize) -> bool {
        self.bits[index / 64] >> (index % 64) & 1 == 1
    }

    /// The number of cells drawn.
    pub fn count(&self) -> u64 {
        self.bits.iter().map(|b| u64::from(b.count_ones())).sum()
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.bits.len() * 8
    }
}

/// [`DrawnCells`] being filled in, from several threads at once.
pub(crate) struct DrawnCellsBuilder {
    dims: [usize; 3],
    bits: Vec<AtomicU64>,
}

impl DrawnCellsBuilder {
    /// No cell drawn yet, over samples of `dims`.
    pub fn new(dims: [usize; 3]) -> DrawnCellsBuilder {
        let samples = dims.iter().product::<usize>();
        DrawnCellsBuilder { dims, bits: (0..samples.div_ceil(64)).map(|_| AtomicU64::new(0)).collect() }
    }

    /// Marks `cell` (its lower corner's sample coordinates) drawn.
    #[inline]
    pub fn mark(&self, cell: [u32; 3]) {
        let index = DrawnCells::index_of(self.dims, cell);
        self.bits[index / 64].fetch_or(1 << (index % 64), Ordering::Relaxed);
    }

    pub fn finish(self) -> DrawnCells {
        DrawnCells { bits: self.bits.into_iter().map(AtomicU64::into_inner).collect() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marks_exactly_the_cells_given_by_their_sample_index() {
        let dims = [5, 4, 3];
        let b = DrawnCellsBuilder::new(dims);
        let marked = [[0, 0, 0], [3, 2, 1], [1, 0, 1], [3, 2, 1]];
        for c in marked {
            b.mark(c);
        }
        let d = b.finish();
        for z in 0..3u32 {
            for y in 0..4u32 {
                for x in 0..5u32 {
                    let index = (x + 5 * (y + 4 * z)) as usize;
                    assert_eq!(d.contains(index), marked.contains(&[x, y, z]), "{x} {y} {z}");
                }
            }
        }
        assert_eq!((d.count(), d.bytes()), (3, 8));
    }
}
