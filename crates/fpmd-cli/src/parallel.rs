//! The processes of a run: one, or the ranks of an MPI job (the `mpi` feature).
//!
//! Under `mpirun`/`srun` every rank runs `fpmd run` with the same arguments; rank 0
//! reads and writes the files, the others only compute. The physics is split
//! between them by [`fpmd_core::domain`], and everything rank 0 writes is byte for
//! byte what one process writes.

use crate::CliError;
use fpmd_core::domain::Transport;

/// This process's place in the run.
pub struct Ranks {
    /// The transport to the other ranks; `None` when the run is one process.
    pub transport: Option<Box<dyn Transport>>,
    /// This rank (0 for one process).
    pub rank: usize,
    /// The number of ranks.
    pub size: usize,
    /// Keeps MPI initialised until the end of the run.
    #[cfg(feature = "mpi")]
    _universe: Option<mpi::environment::Universe>,
}

impl Ranks {
    /// One process, or the ranks of the MPI job this process was started in.
    pub fn start() -> Ranks {
        #[cfg(feature = "mpi")]
        {
            // MPI is called only from the main thread; rayon's threads never call it.
            if let Some((universe, _)) = mpi::initialize_with_threading(mpi::Threading::Funneled) {
                let t = mpi_transport::MpiTransport::new(&universe);
                let (rank, size) = (t.rank(), t.size());
                return Ranks {
                    transport: (size > 1).then(|| Box::new(t) as Box<dyn Transport>),
                    rank,
                    size,
                    _universe: Some(universe),
                };
            }
        }
        Ranks {
            transport: None,
            rank: 0,
            size: 1,
            #[cfg(feature = "mpi")]
            _universe: None,
        }
    }
}

impl Ranks {
    /// Agree on how the preparation went: if it failed on any rank, every rank
    /// returns the error of the lowest failed rank (so that rank 0 reports it), in
    /// lockstep. One process returns `r` as it is.
    pub fn agree<T>(&mut self, r: Result<T, CliError>) -> Result<T, CliError> {
        let Some(t) = self.transport.as_mut() else { return r };
        let mine = match &r {
            Ok(_) => vec![],
            Err(e) => std::iter::once(e.code as f64)
                .chain(e.message.bytes().map(|b| b as f64))
                .collect(),
        };
        let size = t.size();
        let me = t.rank();
        let mut all = t.all_to_all(vec![mine.clone(); size]);
        all[me] = mine;
        match all.iter().find(|m| !m.is_empty()) {
            None => r,
            Some(m) => {
                let message =
                    String::from_utf8_lossy(&m[1..].iter().map(|&b| b as u8).collect::<Vec<_>>()).into_owned();
                Err(CliError {
                    message,
                    code: m[0] as u8,
                    lockstep: true,
                })
            }
        }
    }

    /// End the whole job at once (MPI_Abort), for a failure on this rank alone.
    pub fn abort(&self, code: u8) {
        #[cfg(feature = "mpi")]
        if self.size > 1 {
            if let Some(u) = &self._universe {
                mpi::traits::Communicator::abort(&u.world(), code as i32);
            }
        }
        let _ = code;
    }
}

#[cfg(feature = "mpi")]
mod mpi_transport {
    use fpmd_core::domain::Transport;
    use mpi::topology::{Communicator, SimpleCommunicator};
    use mpi::traits::*;
    use mpi::Count;

    /// [`Transport`] over MPI: `MPI_Alltoall` for the counts of a collective, then
    /// non-blocking sends and receives.
    pub struct MpiTransport {
        world: SimpleCommunicator,
        rank: usize,
        size: usize,
    }

    // SAFETY: the communicator is used only through `&mut self`, from the thread that
    // owns the simulation (MPI is initialised `Funneled`); `&self` methods read plain
    // integers.
    unsafe impl Send for MpiTransport {}
    unsafe impl Sync for MpiTransport {}

    impl MpiTransport {
        pub fn new(universe: &mpi::environment::Universe) -> Self {
            let world = universe.world();
            let (rank, size) = (world.rank() as usize, world.size() as usize);
            MpiTransport { world, rank, size }
        }
    }

    impl Transport for MpiTransport {
        fn rank(&self) -> usize {
            self.rank
        }

        fn size(&self) -> usize {
            self.size
        }

        /// The counts by `MPI_Alltoall`, then the messages point to point
        /// ([`Transport::exchange_with`]) straight from and into their own vectors:
        /// `MPI_Alltoallv` needs every message in one buffer and hands back one, so a
        /// gather of the whole system to rank 0 held it twice more on each side.
        fn all_to_all(&mut self, mut send: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
            assert_eq!(send.len(), self.size, "a message per rank");
            send[self.rank].clear();
            let counts: Vec<Count> = send.iter().map(|m| m.len() as Count).collect();
            let mut recv_counts = vec![0 as Count; self.size];
            self.world.all_to_all_into(&counts[..], &mut recv_counts[..]);
            let to: Vec<(usize, Vec<f64>)> = send.into_iter().enumerate().filter(|(_, m)| !m.is_empty()).collect();
            let from: Vec<(usize, usize)> = (0..self.size)
                .filter(|&r| r != self.rank && recv_counts[r] > 0)
                .map(|r| (r, recv_counts[r] as usize))
                .collect();
            let got = self.exchange_with(to, &from);
            let mut out = vec![vec![]; self.size];
            for ((r, _), m) in from.iter().zip(got) {
                out[*r] = m;
            }
            out
        }

        /// Non-blocking sends and receives with the neighbours only: all receives
        /// posted, then all sends, then every request waited for.
        fn exchange_with(&mut self, send: Vec<(usize, Vec<f64>)>, recv: &[(usize, usize)]) -> Vec<Vec<f64>> {
            let mut bufs: Vec<Vec<f64>> = recv.iter().map(|&(_, n)| vec![0.0; n]).collect();
            mpi::request::scope(|scope| {
                let mut requests = Vec::with_capacity(recv.len() + send.len());
                for (buf, &(r, _)) in bufs.iter_mut().zip(recv) {
                    requests.push(
                        self.world
                            .process_at_rank(r as i32)
                            .immediate_receive_into(scope, &mut buf[..]),
                    );
                }
                for (r, m) in &send {
                    requests.push(self.world.process_at_rank(*r as i32).immediate_send(scope, &m[..]));
                }
                for q in requests {
                    q.wait();
                }
            });
            bufs
        }
    }
}
