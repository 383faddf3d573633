//! Stage outputs that exist only when a scene option asks for them: an [`Optional`] slice
//! splits like a slice when present and costs nothing when absent (the particle shift of
//! the correction without shifting), so the stage's scratch is not sized for it.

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn present_splits_as_the_slice_and_absent_stays_absent() {
        let mut v = [1, 2, 3, 4, 5];
        let (a, b) = Optional(Some(&mut v[..])).split(2);
        assert_eq!((a.0.as_deref(), b.0.as_deref()), (Some(&[1, 2][..]), Some(&[3, 4, 5][..])));
        let (a, b) = Optional::<u8>(None).split(2);
        assert!(a.0.is_none() && b.0.is_none());
    }
}
