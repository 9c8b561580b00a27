//! [`super::comm::Communicator`] over MPI (the `mpi` crate, rsmpi, on the system's Open MPI): one process per
//! rank, started by `mpirun`.

use super::comm::{Communicator as Ranks, Reduce};
use mpi::collective::SystemOperation;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

/// This process's rank in `MPI_COMM_WORLD`; MPI is finalized when it is dropped.
pub struct MpiRanks {
    _universe: mpi::environment::Universe,
    world: SimpleCommunicator,
}

impl MpiRanks {
    /// Initializes MPI; `None` when it was already initialized in this process.
    pub fn init() -> Option<MpiRanks> {
        let universe = mpi::initialize()?;
        let world = universe.world();
        Some(MpiRanks { _universe: universe, world })
    }

    /// Ends every rank's process with `code`: one rank that fails must not leave the others
    /// waiting for it.
    pub fn abort(&self, code: i32) -> ! {
        self.world.abort(code)
    }
}

impl Ranks for MpiRanks {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn all_reduce(&self, values: &mut [f64], op: Reduce) {
        let op = match op {
            Reduce::Sum => SystemOperation::sum(),
            Reduce::Min => SystemOperation::min(),
            Reduce::Max => SystemOperation::max(),
        };
        let send = values.to_vec();
        self.world.all_reduce_into(&send[..], values, op);
    }

    fn exchange(&self, send: Vec<(usize, Vec<f32>)>, from: &[usize]) -> Vec<Vec<f32>> {
        mpi::request::scope(|scope| {
            let requests: Vec<_> = send
                .iter()
                .map(|(to, v)| self.world.process_at_rank(*to as i32).immediate_send(scope, &v[..]))
                .collect();
            let got = from.iter().map(|&r| self.world.process_at_rank(r as i32).receive_vec::<f32>().0).collect();
            for r in requests {
                r.wait();
            }
            got
        })
    }
}
