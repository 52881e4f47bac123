//! Keeping the pool's threads awake through a run.
//!
//! Between two parallel loops of a step a rayon worker that finds no work yields a
//! few dozen times and then sleeps, and the next loop has to wake it. On a virtual
//! machine a sleeping virtual CPU halts, and waking it costs tens of microseconds
//! to milliseconds, depending on what else its host runs: on the 2-core benchmark
//! machine two threads then gained as little as 5 % over one, though two separate
//! one-thread runs each kept their full speed. OpenMP codes avoid this by waiting
//! actively (libgomp spins a while before it sleeps). [`KeepAwake`] does that for
//! rayon: for as long as it lives, every worker but the caller runs a job that
//! looks for work ([`rayon::yield_now`], which also runs the pool's broadcasts) and
//! spins when there is none. The workers then take the caller's parallel work
//! without being woken. Which thread runs what changes no result.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// While alive, the other workers of the current pool wait for work by spinning
/// instead of sleeping (module docs). It uses their CPUs fully, as a run would.
pub struct KeepAwake {
    stop: Arc<AtomicBool>,
    running: Arc<AtomicUsize>,
}

impl KeepAwake {
    /// Start, if the caller is a worker of a pool of more than one thread (the main
    /// thread of `fpmd run` is one); otherwise there is nobody to keep awake.
    pub fn start() -> Option<Self> {
        let me = rayon::current_thread_index()?;
        if rayon::current_num_threads() < 2 {
            return None;
        }
        let stop = Arc::new(AtomicBool::new(false));
        let running = Arc::new(AtomicUsize::new(0));
        let (s, r) = (stop.clone(), running.clone());
        rayon::spawn_broadcast(move |ctx| {
            if ctx.index() == me {
                return;
            }
            r.fetch_add(1, Ordering::SeqCst);
            while !s.load(Ordering::Relaxed) {
                if rayon::yield_now() != Some(rayon::Yield::Executed) {
                    std::hint::spin_loop();
                }
            }
            r.fetch_sub(1, Ordering::SeqCst);
        });
        Some(KeepAwake { stop, running })
    }
}

impl Drop for KeepAwake {
    /// Stop the spinning jobs and wait until the last has returned to the pool.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        while self.running.load(Ordering::SeqCst) > 0 {
            std::thread::yield_now();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// With the other workers spinning, parallel loops, joins and broadcasts from the
    /// caller still complete, with every thread taking part, and stopping returns.
    #[test]
    fn parallel_work_runs_while_awake() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        pool.install(|| {
            assert!(KeepAwake::start().is_some());
            let awake = KeepAwake::start().expect("a worker of 3 threads");
            for round in 0..200u64 {
                let sum: u64 = (0..10_000u64).into_par_iter().map(|x| x ^ round).sum();
                assert_eq!(sum, (0..10_000u64).map(|x| x ^ round).sum());
                let (a, b) = rayon::join(|| round + 1, || round + 2);
                assert_eq!(a + b, 2 * round + 3);
            }
            let seen: Vec<usize> = rayon::broadcast(|ctx| ctx.index());
            assert_eq!(seen, vec![0, 1, 2]);
            drop(awake);
        });
        // Not a worker: nothing to do.
        assert!(KeepAwake::start().is_none());
    }
}
