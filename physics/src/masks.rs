//! The bit masks of the neighbour lists ([`crate::neighbours::BlockNeighbours`]): setting a
//! particle's bits from its distances to its run's candidates ([`within`]) and reading its
//! neighbours back out of them ([`select`]), each with an AVX2 path that gives the same
//! result as the portable one (tests below).

use crate::vector::Vector;

/// Appends to `masks` the mask of the particle at `x` (storage index `me`): one bit per
/// candidate closer than √`support2`, other than `me`, 64 to a word; `at` holds the
/// candidates' positions axis by axis and `r2` is scratch of one per candidate. The
/// squared distances are summed axis by axis over all candidates (a loop that vectorises,
/// the same sum in the same order as per pair), then tested into the words without a
/// branch per candidate.
#[inline]
pub(crate) fn within<const D: usize>(
    x: Vector<D>,
    me: u32,
    (candidates, at): (&[u32], &[f64]),
    support2: f64,
    r2: &mut [f64],
    masks: &mut Vec<u64>,
) {
    let n = candidates.len();
    if n == 0 {
        return;
    }
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        let _ = r2;
        within_avx2(x, me, (candidates, at), support2, masks);
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    within_portable(x, me, (candidates, at), support2, r2, masks);
}

/// [`within`] in plain Rust: the squared distances into `r2`, then packed into words.
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx2"), allow(dead_code))]
#[inline]
fn within_portable<const D: usize>(
    x: Vector<D>,
    me: u32,
    (candidates, at): (&[u32], &[f64]),
    support2: f64,
    r2: &mut [f64],
    masks: &mut Vec<u64>,
) {
    let n = candidates.len();
    for (a, column) in at.chunks_exact(n).enumerate() {
        let xa = x[a];
        if a == 0 {
            // the sum starts at the first axis: 0 + d² is d², bit for bit
            for (r, &p) in r2.iter_mut().zip(column) {
                let d = xa - p;
                *r = d * d;
            }
        } else {
            for (r, &p) in r2.iter_mut().zip(column) {
                let d = xa - p;
                *r += d * d;
            }
        }
    }
    for (js, rs) in candidates.chunks(64).zip(r2.chunks(64)) {
        let mut word = 0u64;
        for (b, (&j, &r)) in js.iter().zip(rs).enumerate() {
            word |= u64::from((r < support2) & (j != me)) << b;
        }
        masks.push(word);
    }
}

/// [`within`] four candidates at a time with AVX2: each group's squared distances stay in
/// a register (the same subtractions, products and sums, axis by axis, as
/// [`within_portable`], so the same bits) and the comparison's sign bits are the mask's
/// four bits (`movemask`), where the portable loop shifts and ors a bit per candidate;
/// `me` is cleared by comparing the four candidate indices. Tests:
/// `within_avx2_is_the_portable_mask`.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline]
fn within_avx2<const D: usize>(
    x: Vector<D>,
    me: u32,
    (candidates, at): (&[u32], &[f64]),
    support2: f64,
    masks: &mut Vec<u64>,
) {
    use std::arch::x86_64::{
        __m128i, _CMP_LT_OQ, _mm_castsi128_ps, _mm_cmpeq_epi32, _mm_loadu_si128, _mm_movemask_ps, _mm_set1_epi32,
        _mm256_add_pd, _mm256_cmp_pd, _mm256_loadu_pd, _mm256_movemask_pd, _mm256_mul_pd, _mm256_set1_pd,
        _mm256_sub_pd,
    };
    let n = candidates.len();
    let groups = n / 4;
    // SAFETY: AVX2 is enabled at compile time (the cfg above); every load reads four
    // elements at 4 g < 4 groups ≤ n of a column of n values or of `candidates`.
    unsafe {
        let s2 = _mm256_set1_pd(support2);
        let mine = _mm_set1_epi32(me as i32);
        let xs: [_; D] = std::array::from_fn(|a| _mm256_set1_pd(x[a]));
        let mut word = 0u64;
        for g in 0..groups {
            let c = 4 * g;
            let mut r = {
                let d = _mm256_sub_pd(xs[0], _mm256_loadu_pd(at.as_ptr().add(c)));
                _mm256_mul_pd(d, d)
            };
            for (a, xa) in xs.iter().enumerate().skip(1) {
                let d = _mm256_sub_pd(*xa, _mm256_loadu_pd(at.as_ptr().add(a * n + c)));
                r = _mm256_add_pd(r, _mm256_mul_pd(d, d));
            }
            let near = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r, s2)) as u64;
            let ids = _mm_loadu_si128(candidates.as_ptr().add(c).cast::<__m128i>());
            let me_here = _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(ids, mine))) as u64;
            word |= (near & !me_here) << (c % 64);
            if c % 64 == 60 {
                masks.push(word);
                word = 0;
            }
        }
        for c in 4 * groups..n {
            let mut r = 0.0;
            for a in 0..D {
                let d = x[a] - at[a * n + c];
                r = if a == 0 { d * d } else { r + d * d };
            }
            word |= u64::from((r < support2) & (candidates[c] != me)) << (c % 64);
        }
        if n % 64 != 0 {
            masks.push(word);
        }
    }
}

/// The candidates whose bits are set in `words`, in candidate order, into `buf` (resized
/// to them). With AVX2 eight candidates at a time: each byte of the mask picks its set
/// lanes with one permutation ([`SET_LANES`]) and stores all eight at the count so far,
/// the next store overwriting the lanes past it: 2.3× fewer instructions than a loop over
/// the set bits, whose store per neighbour behind a bit scan was 12 % of the 3-D step.
#[inline]
pub(crate) fn select(words: &[u64], candidates: &[u32], buf: &mut Vec<u32>) {
    let n = words.iter().map(|w| w.count_ones() as usize).sum::<usize>();
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    {
        buf.resize(n + 8, 0);
        let k = select_avx2(words, candidates, buf);
        debug_assert_eq!(k, n);
        buf.truncate(n);
    }
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    {
        buf.resize(n, 0);
        let mut k = 0;
        for (w, &bits) in words.iter().enumerate() {
            k = select_bits(bits, &candidates[64 * w..], buf, k);
        }
    }
}

/// The set bits of `bits` (up to 64) picking from `at`, written from `out[k]`; the new count.
#[inline]
fn select_bits(mut bits: u64, at: &[u32], out: &mut [u32], mut k: usize) -> usize {
    while bits != 0 {
        out[k] = at[bits.trailing_zeros() as usize];
        k += 1;
        bits &= bits - 1;
    }
    k
}

/// Per byte value: the positions of its set bits, one per byte from the lowest, 0 after.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
const SET_LANES: [u64; 256] = {
    let mut table = [0u64; 256];
    let mut byte = 0;
    while byte < 256 {
        let (mut lanes, mut n, mut bit) = (0u64, 0, 0);
        while bit < 8 {
            if byte & (1 << bit) != 0 {
                lanes |= (bit as u64) << (8 * n);
                n += 1;
            }
            bit += 1;
        }
        table[byte] = lanes;
        byte += 1;
    }
    table
};

/// [`select`] eight candidates at a time; `out` holds the count plus 8. Returns the count.
#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
#[inline]
fn select_avx2(words: &[u64], candidates: &[u32], out: &mut [u32]) -> usize {
    use std::arch::x86_64::{
        __m256i, _mm_cvtsi64_si128, _mm256_cvtepu8_epi32, _mm256_loadu_si256, _mm256_permutevar8x32_epi32,
        _mm256_storeu_si256,
    };
    let mut k = 0;
    for (w, &bits) in words.iter().enumerate() {
        let (mut bits, mut base) = (bits, 64 * w);
        while bits != 0 {
            let byte = (bits & 0xff) as usize;
            if base + 8 <= candidates.len() {
                // SAFETY: candidates[base..base + 8] is in the slice; the store writes
                // out[k..k + 8], and k ≤ count (the set bits before this byte) while out
                // holds count + 8.
                unsafe {
                    let lanes = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(SET_LANES[byte] as i64));
                    let eight = _mm256_loadu_si256(candidates.as_ptr().add(base).cast::<__m256i>());
                    let picked = _mm256_permutevar8x32_epi32(eight, lanes);
                    _mm256_storeu_si256(out.as_mut_ptr().add(k).cast::<__m256i>(), picked);
                }
                k += byte.count_ones() as usize;
            } else {
                // the block's last candidates: no eight to load
                k = select_bits(byte as u64, &candidates[base..], out, k);
            }
            bits >>= 8;
            base += 8;
        }
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 mask is the portable one bit for bit: for candidate counts that end inside
    /// a group of four and a word, candidates on the support's edge, and the particle itself
    /// among its candidates.
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    #[test]
    fn within_avx2_is_the_portable_mask() {
        fn check<const D: usize>(seed: u64) {
            let mut state = seed;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 11) as f64 / (1u64 << 53) as f64
            };
            let support2 = 0.09;
            for n in [1usize, 3, 4, 5, 63, 64, 65, 67, 128, 241] {
                let x = Vector::<D>(std::array::from_fn(|_| next()));
                let mut at = vec![0.0; D * n];
                for c in 0..n {
                    for a in 0..D {
                        at[a * n + c] = x[a] + 0.6 * (next() - 0.5);
                    }
                }
                // one candidate exactly on the edge of the support, one at the particle
                at[n / 2] = x[0] + 0.3;
                for a in 1..D {
                    at[a * n + n / 2] = x[a];
                }
                let candidates: Vec<u32> = (0..n as u32).map(|c| 7 + 2 * c).collect();
                let me = candidates[n / 3];
                for a in 0..D {
                    at[a * n + n / 3] = x[a];
                }
                let (mut portable, mut avx2) = (Vec::new(), Vec::new());
                within_portable(x, me, (&candidates, &at), support2, &mut vec![0.0; n], &mut portable);
                within_avx2(x, me, (&candidates, &at), support2, &mut avx2);
                assert_eq!(avx2, portable, "{D}-D, {n} candidates");
                assert_eq!(portable.len(), n.div_ceil(64));
                let me_bit = portable[n / 3 / 64] >> (n / 3 % 64) & 1;
                assert_eq!(me_bit, 0, "the particle is not its own neighbour");
            }
        }
        check::<2>(0x1234_5678_9abc_def1);
        check::<3>(0x0fed_cba9_8765_4321);
    }

    /// The eight-at-a-time selection gives what a loop over the set bits gives, for masks
    /// of every density and candidate lists that end inside a byte.
    #[test]
    fn select_matches_the_set_bits_in_order() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut buf = Vec::new();
        for len in [0usize, 1, 7, 8, 9, 63, 64, 65, 130, 257] {
            let candidates: Vec<u32> = (0..len as u32).map(|c| 1000 + 3 * c).collect();
            for density in 0..4 {
                let mut words: Vec<u64> =
                    (0..len.div_ceil(64)).map(|_| (0..density).fold(!0, |m, _| m & next())).collect();
                if let Some(last) = words.last_mut().filter(|_| len % 64 != 0) {
                    *last &= (1u64 << (len % 64)) - 1;
                }
                let want: Vec<u32> =
                    (0..len).filter(|&c| words[c / 64] >> (c % 64) & 1 == 1).map(|c| candidates[c]).collect();
                select(&words, &candidates, &mut buf);
                assert_eq!(buf, want, "{len} candidates, density 2^-{density}");
            }
        }
    }
}
