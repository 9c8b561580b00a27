//! A subset of the tree's nodes with O(1) rank: what lets an array hold records for only some
//! nodes (the tree's kept fits, the selection's drawn small regions) and still be indexed by node.
//!
//! One bit per node says whether it belongs, and per block of 64 nodes a count of the members
//! before the block, so a member's slot is that count plus one popcount — 12 bytes per 64 nodes.

/// The members of a set of node indices `0..len`, and each member's rank among them.
#[derive(Debug, Clone, Default)]
pub(crate) struct NodeSubset {
    before: Vec<u32>,
    bits: Vec<u64>,
}

impl NodeSubset {
    /// The nodes `0..len` for which `member` holds.
    pub fn new(len: usize, member: impl Fn(usize) -> bool) -> NodeSubset {
        let mut set =
            NodeSubset { before: Vec::with_capacity(len.div_ceil(64)), bits: Vec::with_capacity(len.div_ceil(64)) };
        let mut count = 0u32;
        for start in (0..len).step_by(64) {
            set.before.push(count);
            let bits = (start..len.min(start + 64)).fold(0u64, |b, i| b | (u64::from(member(i)) << (i - start)));
            count += bits.count_ones();
            set.bits.push(bits);
        }
        set
    }

    /// Whether node `i` belongs.
    #[inline]
    pub fn contains(&self, i: usize) -> bool {
        self.bits.get(i / 64).is_some_and(|b| b >> (i % 64) & 1 == 1)
    }

    /// The number of members before node `i`: a member's slot.
    #[inline]
    pub fn rank(&self, i: usize) -> usize {
        let below = self.bits[i / 64] & ((1u64 << (i % 64)) - 1);
        self.before[i / 64] as usize + below.count_ones() as usize
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.before.len() * 4 + self.bits.len() * 8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_count_the_members_before() {
        let member = |i: usize| i.is_multiple_of(3) || i == 100 || i == 127;
        let set = NodeSubset::new(200, member);
        let mut rank = 0;
        for i in 0..200 {
            assert_eq!(set.contains(i), member(i), "{i}");
            if member(i) {
                assert_eq!(set.rank(i), rank, "{i}");
                rank += 1;
            }
        }
        assert!(!set.contains(200) && !NodeSubset::new(0, member).contains(0));
    }
}
