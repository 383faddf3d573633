//! Stage outputs that are not one value per particle: an [`Optional`] slice exists only
//! when a scene option asks for it (the particle shift of the correction without shifting
//! costs nothing), and a [`PerBlock`] output holds one value per block, for what a block
//! only reduces (the wall guard's count and largest cut), so the stage's scratch is not
//! sized by the particles for either.

use eisph_runtime::stage::Split;

/// A stage output of one `T` per particle, or none.
pub struct Optional<'a, T>(pub Option<&'a mut [T]>);

impl<'a, T: Send> Split for Optional<'a, T> {
    type Raw = Option<<&'a mut [T] as Split>::Raw>;
    fn split(self, mid: usize) -> (Self, Self) {
        match self.0 {
            Some(s) => {
                let (a, b) = s.split_at_mut(mid);
                (Optional(Some(a)), Optional(Some(b)))
            }
            None => (Optional(None), Optional(None)),
        }
    }
    fn into_raw(self) -> Self::Raw {
        self.0.map(Split::into_raw)
    }
    unsafe fn from_raw(raw: Self::Raw) -> Self {
        // SAFETY: the contract of `Split::from_raw`, forwarded to the slice's.
        Optional(raw.map(|r| unsafe { <&'a mut [T] as Split>::from_raw(r) }))
    }
}

/// A stage output of one `T` per block: `slots[b]` belongs to the block whose first
/// particle is `starts[b]` (the blocks in storage order). The stage cuts its outputs at
/// particle indices; a cut hands the slots of the blocks starting before it to the left,
/// so each block's task gets its own slot ([`PerBlock::slot`]).
pub struct PerBlock<'a, T> {
    slots: &'a mut [T],
    starts: &'a [usize],
    /// The storage index of this part's first particle.
    at: usize,
}

impl<'a, T> PerBlock<'a, T> {
    pub fn new(slots: &'a mut [T], starts: &'a [usize]) -> Self {
        assert_eq!(slots.len(), starts.len(), "one slot per block");
        debug_assert!(starts.is_sorted(), "blocks in storage order");
        Self { slots, starts, at: 0 }
    }

    /// The slot of the one block this part covers.
    pub fn slot(&mut self) -> &mut T {
        assert_eq!(self.slots.len(), 1, "a block's part of a per-block output holds one slot");
        &mut self.slots[0]
    }
}

impl<'a, T: Send> Split for PerBlock<'a, T> {
    type Raw = (<&'a mut [T] as Split>::Raw, &'a [usize], usize);
    fn split(self, mid: usize) -> (Self, Self) {
        let cut = self.at + mid;
        let k = self.starts.partition_point(|&s| s < cut);
        let (a, b) = self.slots.split_at_mut(k);
        let (sa, sb) = self.starts.split_at(k);
        (PerBlock { slots: a, starts: sa, at: self.at }, PerBlock { slots: b, starts: sb, at: cut })
    }
    fn into_raw(self) -> Self::Raw {
        (self.slots.into_raw(), self.starts, self.at)
    }
    unsafe fn from_raw((slots, starts, at): Self::Raw) -> Self {
        // SAFETY: the contract of `Split::from_raw`, forwarded to the slice's.
        PerBlock { slots: unsafe { <&'a mut [T] as Split>::from_raw(slots) }, starts, at }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eisph_runtime::stage::{Block, for_blocks};
    use std::ops::Range;

    struct B(Range<usize>);
    impl Block for B {
        fn range(&self) -> Range<usize> {
            self.0.clone()
        }
    }

    #[test]
    fn each_block_gets_its_own_slot_on_any_split() {
        // blocks of uneven sizes, with particles outside every block at both ends
        let blocks: Vec<B> = [(2, 5), (5, 6), (6, 13), (13, 14), (14, 30)].iter().map(|&(a, b)| B(a..b)).collect();
        let starts: Vec<usize> = blocks.iter().map(|b| b.range().start).collect();
        for parallel in [false, true] {
            let mut slots = vec![0usize; blocks.len()];
            let out = PerBlock::new(&mut slots, &starts);
            // cut as a stage does: the owned part, then the blocks from the first one's start
            let (owned, halo) = out.split(32);
            assert!(halo.slots.is_empty());
            for_blocks(parallel, &blocks, 0, owned, &|b: &B, mut o: PerBlock<'_, usize>| *o.slot() = b.range().start);
            assert_eq!(slots, starts);
        }
        let mut slots = vec![0usize; blocks.len()];
        let (left, right) = PerBlock::new(&mut slots, &starts).split(6);
        assert_eq!((left.starts, right.starts, right.at), (&starts[..2], &starts[2..], 6));
    }

    #[test]
    fn present_splits_as_the_slice_and_absent_stays_absent() {
        let mut v = [1, 2, 3, 4, 5];
        let (a, b) = Optional(Some(&mut v[..])).split(2);
        assert_eq!((a.0.as_deref(), b.0.as_deref()), (Some(&[1, 2][..]), Some(&[3, 4, 5][..])));
        let (a, b) = Optional::<u8>(None).split(2);
        assert!(a.0.is_none() && b.0.is_none());
    }
}
