//! Data parallelism across processes: the ranks of a job each compute their share of the
//! global batch (`data_parallel` cuts it the same way it cuts it for threads), sum their
//! gradients with an all-reduce, and take the same optimiser step, so every rank holds
//! the same weights; rank 0 alone writes the run folder.
//!
//! [`Collective`] is the little a training needs from the processes' communication
//! layer. MPI provides it (`mpi_collective`, the `mpi` feature); one process is
//! [`Ranks::single`].

use std::sync::Arc;

/// The collective operations of a data-parallel training, called from one thread of
/// each rank in the same order on every rank.
pub trait Collective: Send + Sync {
    /// This process's rank, 0-based.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Element-wise sums over the ranks, in place (every rank gets the sums).
    fn sum_f32(&self, values: &mut [f32]);
    fn sum_u32(&self, values: &mut [u32]);
    /// Every rank's `value`, in rank order.
    fn gather_u64(&self, value: u64) -> Vec<u64>;
    /// Ends every rank of the job with `code` (after an error on this rank, so that the
    /// others do not wait in a collective for it).
    fn abort(&self, code: i32) -> !;
}

/// The ranks a training runs on: one process, or the ranks of a [`Collective`].
#[derive(Clone, Default)]
pub struct Ranks(Option<Arc<dyn Collective>>);

impl Ranks {
    /// One process: rank 0 of 1, no communication.
    pub fn single() -> Self {
        Ranks(None)
    }

    pub fn new(collective: Arc<dyn Collective>) -> Self {
        Ranks(Some(collective))
    }

    pub fn rank(&self) -> usize {
        self.0.as_ref().map_or(0, |c| c.rank())
    }

    pub fn size(&self) -> usize {
        self.0.as_ref().map_or(1, |c| c.size())
    }

    /// Rank 0, the one that writes checkpoints, metrics and figures.
    pub fn is_root(&self) -> bool {
        self.rank() == 0
    }

    /// The collective when there are several ranks (`None` for one process, or a job of
    /// one rank, where nothing needs communicating).
    pub fn collective(&self) -> Option<&dyn Collective> {
        self.0.as_deref().filter(|c| c.size() > 1)
    }
}

impl std::fmt::Debug for Ranks {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Ranks(rank {} of {})", self.rank(), self.size())
    }
}
