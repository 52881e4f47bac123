//! The pool's threads: kept awake through a run, and run together as a team.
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
//!
//! Reading data that another CPU has just written costs more than reading one's
//! own, and on a virtual machine, at times, several times more (the
//! `transfer_probe` example measures it). So the sort by cell runs as one team
//! ([`together`]) whose member t works on the t-th stretch of the particles
//! throughout, the first on the calling thread, as the first share of the force
//! loop's team is (`crate::neighbor`): no member writes a line that another wrote in
//! the same sort. The other passes over the particles keep rayon's splitting, which hands
//! the pieces out as the threads come for them: in fixed stretches, a pass would
//! wait for the slower thread whenever the host takes time from one of the CPUs.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// Particles per chunk of parallel work in per-particle loops: fixed, so that per-chunk
/// results do not depend on the thread count.
pub const CHUNK: usize = 512;

/// The first of the `len` items of member `t`'s stretch when `threads` members of a
/// team ([`together`]) share them in order.
pub fn share_start(len: usize, t: usize, threads: usize) -> usize {
    len * t / threads
}

/// One thread of a team run by [`together`].
pub struct Member<'a> {
    index: usize,
    threads: usize,
    arrived: &'a AtomicUsize,
    failed: &'a AtomicBool,
    rounds: std::cell::Cell<usize>,
}

impl Member<'_> {
    /// This thread's place in the team: the calling thread's is 0.
    pub fn index(&self) -> usize {
        self.index
    }

    /// Wait until every member has come to its barrier as many times as this one,
    /// spinning and then yielding but never sleeping (waking a sleeping thread cost
    /// more than the waits, module docs). The Release/Acquire pair makes what each
    /// member wrote before it visible to all after it. False if a member panicked:
    /// then nobody waits for it, and the caller should return.
    pub fn wait(&self) -> bool {
        let round = self.rounds.get() + 1;
        self.rounds.set(round);
        self.arrived.fetch_add(1, Ordering::AcqRel);
        let target = round * self.threads;
        let mut spins = 0u32;
        while self.arrived.load(Ordering::Acquire) < target {
            if self.failed.load(Ordering::Relaxed) {
                return false;
            }
            if spins < 1 << 12 {
                spins += 1;
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        true
    }
}

/// Run `work` on every thread of the current pool at once ([`rayon::broadcast`]),
/// as a team whose member 0 is the calling thread; its results in member order. A
/// member that returns `None` has stopped because another panicked
/// ([`Member::wait`]); the panic goes on here once every member has returned.
pub fn together<R, W>(work: W) -> Vec<R>
where
    R: Send,
    W: Fn(&Member) -> Option<R> + Sync,
{
    let threads = rayon::current_num_threads();
    let caller = rayon::current_thread_index().unwrap_or(0) % threads;
    let arrived = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let result = rayon::broadcast(|ctx| {
        assert_eq!(ctx.num_threads(), threads);
        let member = Member {
            index: (ctx.index() + threads - caller) % threads,
            threads,
            arrived: &arrived,
            failed: &failed,
            rounds: std::cell::Cell::new(0),
        };
        let run = std::panic::AssertUnwindSafe(|| work(&member));
        std::panic::catch_unwind(run)
            .map(|r| (member.index, r))
            .inspect_err(|_| failed.store(true, Ordering::Relaxed))
    });
    let mut done = Vec::with_capacity(threads);
    let mut panicked = None;
    for r in result {
        match r {
            Ok((index, Some(r))) => done.push((index, r)),
            Ok((_, None)) => {}
            Err(e) => panicked = panicked.or(Some(e)),
        }
    }
    if let Some(e) = panicked {
        std::panic::resume_unwind(e);
    }
    assert_eq!(done.len(), threads, "every member ran to the end");
    done.sort_unstable_by_key(|&(index, _)| index);
    done.into_iter().map(|(_, r)| r).collect()
}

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

    /// A team has every thread of the pool, the calling thread as member 0 and the
    /// results in member order; after a barrier every member sees what all wrote
    /// before it.
    #[test]
    fn a_team_is_every_thread_with_the_caller_first() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
        for _ in 0..50 {
            let (caller, got) = pool.install(|| {
                let slots: Vec<AtomicUsize> = (0..3).map(|_| AtomicUsize::new(0)).collect();
                let got = together(|member| {
                    let me = rayon::current_thread_index().unwrap();
                    slots[member.index()].store(me + 1, Ordering::Relaxed);
                    if !member.wait() {
                        return None;
                    }
                    let seen: Vec<usize> = slots.iter().map(|s| s.load(Ordering::Relaxed)).collect();
                    Some((member.index(), me, seen))
                });
                (rayon::current_thread_index().unwrap(), got)
            });
            let threads: Vec<usize> = got.iter().map(|&(_, me, _)| me).collect();
            assert_eq!(got.iter().map(|&(i, _, _)| i).collect::<Vec<_>>(), vec![0, 1, 2]);
            assert_eq!(threads[0], caller, "the calling thread is member 0");
            let mut sorted = threads.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, vec![0, 1, 2], "every thread once");
            for (_, _, seen) in &got {
                assert_eq!(seen.iter().map(|s| s - 1).collect::<Vec<_>>(), threads);
            }
        }
    }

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
                assert_eq!(sum, (0..10_000u64).map(|x| x ^ round).sum::<u64>());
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
