//! The scheduler of a rank's step (DESIGN §5): each stage is a small task graph over the
//! blocks of the rank's owned particles.
//!
//! ```text
//!  border block tasks ──▶ exchange task: post the border values to the neighbours,
//!                         receive the halo (on the calling, communication, thread)
//!  interior block tasks   no dependency: they run on the pool while the messages travel
//! ```
//!
//! A block is a range of particle indices ([`Block`]); storage keeps the interior blocks
//! (whose particles read owned particles only) before the border blocks (which read halo
//! particles, and whose results are what neighbours receive), so a stage's output splits
//! into interior, border and halo parts. A step is its stages in order, each starting
//! after the previous one's exchange. Nothing here knows SPH: a stage is a closure over a
//! block and its part of the output ([`Split`]), an exchange a closure over the border and
//! halo parts; every task's start and end go to a [`Recorder`].

use rayon::ThreadPool;
use std::ops::Range;
use std::time::Instant;

/// A task's unit of work: a range of consecutive particles.
pub trait Block: Sync {
    fn range(&self) -> Range<usize>;
}

/// A stage output that can be cut at a particle index: a mutable slice, or a pair of them
/// for stages that write two fields. Splitting is recursive (`split_at_mut` +
/// `rayon::join`), so nothing is allocated per call and results do not depend on the
/// thread count.
pub trait Split: Send + Sized {
    /// Pointers and lengths of the output, to hand it to the border tasks and take it back
    /// for their exchange ([`lend`]).
    type Raw: Copy + Send;
    /// The particles `..mid` and `mid..`.
    fn split(self, mid: usize) -> (Self, Self);
    fn into_raw(self) -> Self::Raw;
    /// # Safety
    /// `raw` must come from [`Split::into_raw`] of an output whose borrow is still live and
    /// of which nothing else is in use.
    unsafe fn from_raw(raw: Self::Raw) -> Self;
}

impl<T: Send> Split for &mut [T] {
    type Raw = RawSlice<T>;
    fn split(self, mid: usize) -> (Self, Self) {
        self.split_at_mut(mid)
    }
    fn into_raw(self) -> RawSlice<T> {
        RawSlice { ptr: self.as_mut_ptr(), len: self.len() }
    }
    unsafe fn from_raw(raw: RawSlice<T>) -> Self {
        // SAFETY: by the caller's contract the slice is live and unaliased.
        unsafe { std::slice::from_raw_parts_mut(raw.ptr, raw.len) }
    }
}

impl<A: Split, B: Split> Split for (A, B) {
    type Raw = (A::Raw, B::Raw);
    fn split(self, mid: usize) -> (Self, Self) {
        let (a0, a1) = self.0.split(mid);
        let (b0, b1) = self.1.split(mid);
        ((a0, b0), (a1, b1))
    }
    fn into_raw(self) -> Self::Raw {
        (self.0.into_raw(), self.1.into_raw())
    }
    unsafe fn from_raw(raw: Self::Raw) -> Self {
        // SAFETY: forwarded contract.
        unsafe { (A::from_raw(raw.0), B::from_raw(raw.1)) }
    }
}

/// A slice as pointer and length.
pub struct RawSlice<T> {
    ptr: *mut T,
    len: usize,
}

impl<T> Clone for RawSlice<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for RawSlice<T> {}

// SAFETY: a RawSlice is only turned back into a slice by `Split::from_raw`, whose contract
// makes it the sole user; sending it is sending a `&mut [T]`, which is Send for T: Send.
unsafe impl<T: Send> Send for RawSlice<T> {}

/// Runs `f` on the output and gives the output back, so that the border tasks can write it
/// and the exchange then read it.
///
/// # Safety
/// `f` must not keep its argument, or anything borrowed from it, beyond its return: the
/// output is handed out again afterwards. (The only caller passes [`for_blocks`] over the
/// stage's border blocks, which returns when every block's task has.)
unsafe fn lend<O: Split>(out: O, f: impl FnOnce(O)) -> O {
    let raw = out.into_raw();
    // SAFETY: `raw` was just taken from a live output, and `f` consumes the only handle.
    f(unsafe { O::from_raw(raw) });
    // SAFETY: by the contract, nothing handed to `f` outlives it.
    unsafe { O::from_raw(raw) }
}

/// Runs `f(block, output_of_block)` for every block, in parallel when `parallel` is set.
/// The output covers particles `base..`; block ranges must be sorted, contiguous and
/// inside it.
pub fn for_blocks<B, O, F>(parallel: bool, blocks: &[B], base: usize, out: O, f: &F)
where
    B: Block,
    O: Split,
    F: Fn(&B, O) + Sync,
{
    match blocks.len() {
        0 => {}
        1 => {
            let r = blocks[0].range();
            let (_, rest) = out.split(r.start - base);
            let (mine, _) = rest.split(r.len());
            f(&blocks[0], mine);
        }
        n => {
            let mid = n / 2;
            let split = blocks[mid].range().start;
            let (a, b) = out.split(split - base);
            if parallel {
                rayon::join(
                    || for_blocks(true, &blocks[..mid], base, a, f),
                    || for_blocks(true, &blocks[mid..], split, b, f),
                );
            } else {
                for_blocks(false, &blocks[..mid], base, a, f);
                for_blocks(false, &blocks[mid..], split, b, f);
            }
        }
    }
}

/// Which blocks a task belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Reads owned particles only: runs while halo messages are in flight.
    Interior,
    /// Reads halo particles; its results are what neighbours receive.
    Border,
}

impl Group {
    pub fn name(self) -> &'static str {
        match self {
            Group::Interior => "interior",
            Group::Border => "border",
        }
    }
}

/// Receives the timing of every task and message wait (traces, load balancing).
pub trait Recorder: Sync + Send {
    /// A block of `particles` particles starting at `block` ran from `start` to `end` on the
    /// calling thread as part of `stage`.
    fn task(&self, stage: &'static str, group: Group, block: usize, particles: usize, start: Instant, end: Instant);
    /// The calling (communication) thread exchanged `what` from `start` to `end`.
    fn exchange(&self, what: &'static str, start: Instant, end: Instant);
}

/// The blocks of a stage, split at the interior/border boundary of storage.
pub struct Blocks<'a, B> {
    pub interior: &'a [B],
    pub border: &'a [B],
    /// Owned particles before the first border block, and owned particles in all: the
    /// output's halo part starts at `n_owned`.
    pub n_interior: usize,
    pub n_owned: usize,
}

impl<B> Clone for Blocks<'_, B> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<B> Copy for Blocks<'_, B> {}

/// Fills the halo part of a stage's output from its border part (through the neighbours).
pub type HaloFill<'a, O, E> = &'a mut dyn FnMut(O, O) -> Result<(), E>;

/// Where and how a stage's tasks run.
#[derive(Clone, Copy)]
pub struct Stage<'a> {
    /// The worker pool (none: the global rayon pool).
    pub pool: Option<&'a ThreadPool>,
    pub recorder: Option<&'a dyn Recorder>,
    /// Blocks run in parallel (else one after another, on the calling thread's pool slot).
    pub parallel: bool,
}

impl Stage<'_> {
    /// Runs the graph of stage `name`: `compute` over the border blocks, then the
    /// `exchange` of their output on the calling thread while the interior blocks run on
    /// the pool (DESIGN §5). Without an exchange (a single rank) all blocks run at once and
    /// nothing is packed.
    pub fn run<B, O, F, E>(
        &self,
        name: &'static str,
        blocks: Blocks<'_, B>,
        out: O,
        compute: &F,
        exchange: Option<HaloFill<'_, O, E>>,
    ) -> Result<(), E>
    where
        B: Block,
        O: Split,
        F: Fn(&B, O) + Sync,
    {
        let recorder = self.recorder;
        let record = |group: Group, b: &B, start: Instant| {
            if let Some(r) = recorder {
                r.task(name, group, b.range().start, b.range().len(), start, Instant::now());
            }
        };
        let interior_task = |b: &B, o: O| {
            let start = Instant::now();
            compute(b, o);
            record(Group::Interior, b, start);
        };
        let border_task = |b: &B, o: O| {
            let start = Instant::now();
            compute(b, o);
            record(Group::Border, b, start);
        };
        let (owned, halo) = out.split(blocks.n_owned);
        let (interior, border) = owned.split(blocks.n_interior);
        let parallel = self.parallel;
        let in_pool = |job: &mut (dyn FnMut() + Send)| match self.pool {
            Some(p) => p.install(job),
            None => job(),
        };
        let Some(exchange) = exchange else {
            let (mut interior, mut border) = (Some(interior), Some(border));
            in_pool(&mut || {
                if let (Some(i), Some(b)) = (interior.take(), border.take()) {
                    for_blocks(parallel, blocks.border, blocks.n_interior, b, &border_task);
                    for_blocks(parallel, blocks.interior, 0, i, &interior_task);
                }
            });
            return Ok(());
        };
        // SAFETY: the closure runs the border tasks through `for_blocks`, which returns
        // only when each has, and none keeps its part of the output.
        let border = unsafe {
            lend(border, |b| {
                let mut b = Some(b);
                in_pool(&mut || {
                    if let Some(b) = b.take() {
                        for_blocks(parallel, blocks.border, blocks.n_interior, b, &border_task)
                    }
                })
            })
        };
        let exchange_task = move || {
            let start = Instant::now();
            let result = exchange(border, halo);
            if let Some(r) = recorder {
                r.exchange(name, start, Instant::now());
            }
            result
        };
        match self.pool {
            Some(p) => p.in_place_scope(move |s| {
                s.spawn(move |_| for_blocks(parallel, blocks.interior, 0, interior, &interior_task));
                exchange_task()
            }),
            None => rayon::in_place_scope(move |s| {
                s.spawn(move |_| for_blocks(parallel, blocks.interior, 0, interior, &interior_task));
                exchange_task()
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Condvar, Mutex};
    use std::time::Duration;

    struct Range2(Range<usize>);

    impl Block for Range2 {
        fn range(&self) -> Range<usize> {
            self.0.clone()
        }
    }

    /// Counts the finished interior tasks and wakes whoever waits for them.
    #[derive(Default)]
    struct Counter {
        interior_done: Mutex<usize>,
        changed: Condvar,
        border_after_exchange: Mutex<bool>,
        exchanging: Mutex<bool>,
    }

    impl Recorder for Counter {
        fn task(&self, _: &'static str, group: Group, _: usize, _: usize, _: Instant, _: Instant) {
            match group {
                Group::Interior => {
                    *self.interior_done.lock().unwrap() += 1;
                    self.changed.notify_all();
                }
                Group::Border => {
                    if *self.exchanging.lock().unwrap() {
                        *self.border_after_exchange.lock().unwrap() = true;
                    }
                }
            }
        }

        fn exchange(&self, _: &'static str, _: Instant, _: Instant) {}
    }

    /// The exchange of a stage does not return before every interior task has finished: if
    /// the runner ran the interior blocks only after the exchange (no overlap), the exchange
    /// would time out. No timing decides it, only the order of events. Blocks of two
    /// particles over 8 owned ones (4 interior, 4 border) and a halo of 2.
    fn interior_runs_while_exchange_waits(pool: Option<&ThreadPool>, parallel: bool) {
        let all: Vec<Range2> = (0..4).map(|b| Range2(2 * b..2 * b + 2)).collect();
        let blocks = Blocks { interior: &all[..2], border: &all[2..], n_interior: 4, n_owned: 8 };
        let counter = Counter::default();
        let stage = Stage { pool, recorder: Some(&counter), parallel };
        let mut out = vec![f64::NAN; 10];
        let compute = |b: &Range2, o: &mut [f64]| {
            for (k, v) in b.range().zip(o.iter_mut()) {
                *v = k as f64;
            }
        };
        let mut fill = |border: &mut [f64], halo: &mut [f64]| -> Result<(), String> {
            assert_eq!(border, &[4.0, 5.0, 6.0, 7.0], "border blocks are computed before they are sent");
            *counter.exchanging.lock().unwrap() = true;
            let mut done = counter.interior_done.lock().unwrap();
            while *done < 2 {
                let (d, timeout) = counter.changed.wait_timeout(done, Duration::from_secs(120)).unwrap();
                if timeout.timed_out() {
                    return Err("interior tasks did not run while the exchange waited".into());
                }
                done = d;
            }
            halo.copy_from_slice(&[-1.0, -2.0]);
            Ok(())
        };
        stage.run("test", blocks, out.as_mut_slice(), &compute, Some(&mut fill)).unwrap();
        assert_eq!(out, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, -1.0, -2.0]);
        assert!(!*counter.border_after_exchange.lock().unwrap(), "no border task after the exchange began");
    }

    #[test]
    fn interior_blocks_overlap_the_exchange_on_a_one_thread_pool() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        interior_runs_while_exchange_waits(Some(&pool), false);
        interior_runs_while_exchange_waits(Some(&pool), true);
    }

    #[test]
    fn interior_blocks_overlap_the_exchange_on_the_global_pool() {
        interior_runs_while_exchange_waits(None, true);
    }

    #[test]
    fn without_exchange_every_block_runs_once() {
        let all: Vec<Range2> = (0..5).map(|b| Range2(3 * b..3 * b + 3)).collect();
        let blocks = Blocks { interior: &all[..3], border: &all[3..], n_interior: 9, n_owned: 15 };
        let mut a = [0.0; 15];
        let mut b = [0usize; 15];
        let compute = |blk: &Range2, (x, n): (&mut [f64], &mut [usize])| {
            for (k, (v, c)) in blk.range().zip(x.iter_mut().zip(n.iter_mut())) {
                *v += k as f64;
                *c += 1;
            }
        };
        Stage { pool: None, recorder: None, parallel: true }
            .run::<_, _, _, String>("test", blocks, (&mut a[..], &mut b[..]), &compute, None)
            .unwrap();
        assert_eq!(b, [1; 15]);
        assert!(a.iter().enumerate().all(|(k, &v)| v == k as f64));
    }
}
