//! How the parallel passes split into tasks.
//!
//! Rayon splits a parallel iterator adaptively: with two threads, a pass that nobody steals
//! from runs as about four sequential leaves. Where the pool has the cores to itself that is
//! cheapest, but a daemon's cores are shared with its network threads (and a game server's),
//! and a pool thread descheduled in the middle of a quarter of a pass holds up the pass's
//! end while the other thread waits with nothing left to steal. Passes over particles and
//! cells therefore split into at least [`LEAVES_PER_THREAD`] leaves per thread, so that a
//! thread that is held up leaves most of its share to be stolen. The splitting never changes
//! a result: every item is computed on its own, and reductions are order-independent.

use rayon::iter::{IndexedParallelIterator, MaxLen};

/// Leaves per pool thread a pass splits into at least. More leaves cost a join each (tens
/// of nanoseconds); fewer leave more of a pass stranded behind a descheduled thread.
pub const LEAVES_PER_THREAD: usize = 8;

/// Fine splitting for a parallel pass.
pub trait Leaves: IndexedParallelIterator {
    /// This iterator in leaves of at most `len / (threads · LEAVES_PER_THREAD)` items.
    fn leaves(self) -> MaxLen<Self> {
        let tasks = LEAVES_PER_THREAD * rayon::current_num_threads();
        let max = self.len().div_ceil(tasks).max(1);
        self.with_max_len(max)
    }
}

impl<I: IndexedParallelIterator> Leaves for I {}

/// Most threads the solver's pool may be asked for: four per core (at least 16). Beyond the
/// cores a thread only adds switches; a few times over lets a run oversubscribe on purpose,
/// and a bound keeps `--threads 100000` from starting a hundred thousand threads.
pub fn max_threads() -> usize {
    (4 * std::thread::available_parallelism().map_or(1, |n| n.get())).max(16)
}

/// The solver's pool, its threads named `swp-solver-N` so that logs, profilers and the load
/// benchmark's CPU split tell them from the runtime's (unnamed, they would take the name of
/// whichever thread first used the pool).
pub fn pool() -> rayon::ThreadPoolBuilder {
    rayon::ThreadPoolBuilder::new().thread_name(crate::threads::pool)
}
