//! How long data takes to move from one CPU's cache to another's, sampled over time.
//!
//! `cargo run --release -p fpmd-core --example transfer_probe -- [SAMPLES]`
//!
//! Two threads take turns over a buffer of 96 kB (the sort's order at N = 24 000):
//! one writes it, then the other reads it ("across"); and, for comparison, the one
//! that wrote it reads it back ("at home"). One line per sample (default 20), half
//! a second apart: the time per 64-byte cache line of each read, the median of 200
//! rounds. With more CPUs than the two threads, pin them to two:
//! `taskset -c 0,1 target/release/examples/transfer_probe`.
//!
//! On the 2-CPU benchmark machine the reads across take about 1.0 ns a line most of
//! the time and about 3 ns in periods that come and go (the guest's two CPUs, it
//! seems, placed farther apart on the host), while the reads at home stay below
//! 0.9 ns. In those periods fpmd's 2-thread runs lose 5–10 %, most of it in the
//! passes over the particles outside the force loop (the sort, the drift).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[path = "probe/samples.rs"]
mod probe;

/// 64-bit words in the buffer: 96 kB.
const WORDS: usize = 96 * 1024 / 8;
/// Rounds per sample.
const ROUNDS: usize = 200;

/// The buffer the two threads share. Written by one thread at a time, in the turns
/// that `Turns` hands out.
struct Buffer(std::cell::UnsafeCell<Vec<u64>>);

// SAFETY: the turns let one thread at a time touch the buffer; each turn's
// Release/Acquire pair orders its accesses after the last turn's.
unsafe impl Sync for Buffer {}

/// Whose turn it is, counted up: the writer's at even counts, the reader's at odd.
struct Turns(AtomicUsize);

impl Turns {
    fn wait_for(&self, turn: usize) {
        while self.0.load(Ordering::Acquire) != turn {
            std::hint::spin_loop();
        }
    }

    fn pass(&self, turn: usize) {
        self.0.store(turn + 1, Ordering::Release);
    }
}

/// Nanoseconds per cache line to read every word of `words` (folded into eight
/// words at once, so that the loads, not the folding, set the pace).
fn read(words: &[u64]) -> (f64, u64) {
    let start = Instant::now();
    let mut acc = [0u64; 8];
    for w in words.chunks_exact(8) {
        for k in 0..8 {
            acc[k] ^= w[k];
        }
    }
    let ns = start.elapsed().as_nanos() as f64 / (words.len() / 8) as f64;
    (ns, acc.iter().fold(0, |a, &b| a ^ b))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// One sample: the median time per line of the reads across and at home.
fn sample() -> (f64, f64) {
    let buffer = Arc::new(Buffer(std::cell::UnsafeCell::new(vec![0u64; WORDS])));
    let turns = Arc::new(Turns(AtomicUsize::new(0)));
    let reader = {
        let (buffer, turns) = (buffer.clone(), turns.clone());
        std::thread::spawn(move || {
            let mut times = Vec::with_capacity(ROUNDS);
            let mut sink = 0u64;
            for r in 0..ROUNDS {
                turns.wait_for(2 * r + 1);
                // SAFETY: the reader's turn (Turns).
                let (ns, s) = read(unsafe { &*buffer.0.get() });
                times.push(ns);
                sink ^= s;
                turns.pass(2 * r + 1);
            }
            std::hint::black_box(sink);
            median(times)
        })
    };
    let mut home = Vec::with_capacity(ROUNDS);
    let mut sink = 0u64;
    for r in 0..ROUNDS {
        turns.wait_for(2 * r);
        // SAFETY: the writer's turn (Turns).
        let words = unsafe { &mut *buffer.0.get() };
        for (k, w) in words.iter_mut().enumerate() {
            *w = (k + r) as u64;
        }
        let (ns, s) = read(words);
        home.push(ns);
        sink ^= s;
        // Written again, so that the reader's lines come from this thread's cache.
        for (k, w) in words.iter_mut().enumerate() {
            *w = (k + 2 * r) as u64;
        }
        turns.pass(2 * r);
    }
    std::hint::black_box(sink);
    let across = reader.join().expect("the reading thread");
    (across, median(home))
}

fn main() {
    let samples = probe::samples(std::env::args().nth(1).as_ref());
    let start = Instant::now();
    for k in 0..samples {
        if k > 0 {
            std::thread::sleep(Duration::from_millis(500));
        }
        let (across, home) = sample();
        println!(
            "{:7.1} s  across {across:5.2} ns/line   at home {home:5.2} ns/line",
            start.elapsed().as_secs_f64()
        );
    }
}
