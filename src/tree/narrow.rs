//! Fit errors in 16 bits: the level-1 nodes and lone cells — seven in eight of the tree's nodes —
//! keep only their two fit errors (and, with an importance function, two more), so their width is a
//! good part of the tree's bytes. An error is kept as the upper half of its f32 (a bfloat16: f32's
//! exponent range, 8 significant bits), rounded toward +∞, so the error read back is never below
//! the one computed and at most 2⁻⁷ of it above (below f32's normal range, one step of 2⁻¹³³): a
//! selection can only be more careful for it, never less, and an exact fit (error 0) stays exact.

/// `e` (an error: ≥ 0, or +∞) in 16 bits, rounded up.
#[inline]
pub(crate) fn narrow(e: f32) -> u16 {
    debug_assert!(e >= 0.0, "an error is never negative nor NaN: {e}");
    let bits = e.to_bits();
    // A carry out of the significand steps the exponent, which is the next value up; the largest
    // finite values round to +∞.
    ((bits >> 16) + u32::from(bits & 0xffff != 0)) as u16
}

/// An error kept by [`narrow`].
#[inline]
pub(crate) fn widen(h: u16) -> f32 {
    f32::from_bits(u32::from(h) << 16)
}

/// `e` as it reads back once kept: what a node whose errors are kept narrow has as its errors.
#[inline]
pub(crate) fn rounded(e: f32) -> f32 {
    widen(narrow(e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Read back, an error is never below itself and at most 2⁻⁷ above (a step below the normal
    /// range), exact where 8 bits hold it; 0 stays 0, +∞ stays +∞, and only values above the
    /// largest bfloat16 round up to +∞.
    #[test]
    fn errors_round_up_within_a_bfloat16_step() {
        let mut state = 5u64;
        let mut values = vec![0.0f32, 1.0, 0.5, 3.0, f32::MIN_POSITIVE, 1e-40, 1e-6, 123.456, 65504.0, 1e30];
        for _ in 0..100_000 {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            values.push(f32::from_bits((state >> 33) as u32 & 0x7f7f_ffff));
        }
        for e in values {
            let r = rounded(e);
            let largest = f32::from_bits(0x7f7f_0000);
            if e > largest {
                assert_eq!(r, f32::INFINITY);
                continue;
            }
            let step = f32::from_bits(1 << 16);
            assert!(r >= e && r - e <= (e * (1.0 / 128.0)).max(step), "{e} → {r}");
            if e.to_bits() & 0xffff == 0 {
                assert_eq!(r, e);
            }
        }
        assert_eq!(rounded(f32::INFINITY), f32::INFINITY);
        assert_eq!(rounded(f32::MAX), f32::INFINITY);
        assert_eq!(narrow(0.0), 0);
    }
}
