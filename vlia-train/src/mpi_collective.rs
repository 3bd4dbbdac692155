//! The ranks of an MPI job (`mpirun -np N vlia train ...`) as a [`Collective`], through
//! rsmpi over the system's MPI library (OpenMPI on Debian). Only the thread that started
//! MPI calls it (MPI's "funneled" level): the threads of a rank compute, and the trainer
//! reduces on its own thread.

use std::sync::Arc;

use mpi::collective::SystemOperation;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

use crate::distributed::{Collective, Ranks};
use crate::error::{Result, RunError};

/// MPI, started: finalised when dropped, so keep it for as long as the training runs.
pub struct MpiJob {
    _universe: Universe,
}

/// The world communicator's ranks. Holds no handle of its own: every call names the
/// world communicator, which lives as long as the [`MpiJob`].
struct World;

impl World {
    fn comm() -> SimpleCommunicator {
        SimpleCommunicator::world()
    }
}

impl Collective for World {
    fn rank(&self) -> usize {
        Self::comm().rank() as usize
    }

    fn size(&self) -> usize {
        Self::comm().size() as usize
    }

    fn sum_f32(&self, values: &mut [f32]) {
        let send = values.to_vec();
        Self::comm().all_reduce_into(&send[..], values, SystemOperation::sum());
    }

    fn sum_u32(&self, values: &mut [u32]) {
        let send = values.to_vec();
        Self::comm().all_reduce_into(&send[..], values, SystemOperation::sum());
    }

    fn gather_u64(&self, value: u64) -> Vec<u64> {
        let mut all = vec![0u64; self.size()];
        Self::comm().all_gather_into(&value, &mut all[..]);
        all
    }

    fn abort(&self, code: i32) -> ! {
        Self::comm().abort(code)
    }
}

/// Starts MPI and returns the job with its ranks (one rank when the process was not
/// started by `mpirun`).
pub fn start() -> Result<(MpiJob, Ranks)> {
    let (universe, _level) = mpi::initialize_with_threading(mpi::Threading::Funneled)
        .ok_or_else(|| RunError::Invalid("MPI is already started in this process".into()))?;
    Ok((
        MpiJob {
            _universe: universe,
        },
        Ranks::new(Arc::new(World)),
    ))
}
