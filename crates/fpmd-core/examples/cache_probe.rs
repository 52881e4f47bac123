//! How far the cache this process gets reaches, sampled over time.
//!
//! `cargo run --release -p fpmd-core --example cache_probe -- [SAMPLES] [MB...]`
//!
//! For each working set of the given sizes (default 2, 4 and 8 MB), the time of one
//! load in a chase of pointers through it: every cache line once, in a random cycle,
//! so that each load waits for the last and no prefetcher can guess the next. A
//! working set that fits in the cache this process gets takes a cache's latency per
//! load (about 15 ns for the L3 of the benchmark machine); one that does not, the
//! memory's (about 130 ns). One line per sample (default 20), half a second apart.
//!
//! On a machine shared with other guests, the cache a process gets changes with what
//! they run: on the benchmark machine the 8 MB chase can take 20 ns a load in one
//! second and 130 ns in the next. Pin it to a CPU to sample one
//! core's view: `taskset -c 0 target/release/examples/cache_probe`.

use std::time::{Duration, Instant};

#[path = "probe/samples.rs"]
mod probe;

/// A cache line: the index of the next line of the cycle, and padding.
#[derive(Clone, Copy)]
#[repr(align(64))]
struct Line {
    next: usize,
}

/// `bytes / 64` lines linked in one random cycle (a fixed seed).
fn cycle(bytes: usize) -> Vec<Line> {
    let n = (bytes / 64).max(2);
    let mut order: Vec<usize> = (0..n).collect();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for i in (1..n).rev() {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        order.swap(i, (state % (i as u64 + 1)) as usize);
    }
    let mut lines = vec![Line { next: 0 }; n];
    for k in 0..n {
        lines[order[k]].next = order[(k + 1) % n];
    }
    lines
}

/// Nanoseconds per load of `loads` loads through `lines`, after one pass to warm up.
fn chase(lines: &[Line], loads: usize) -> f64 {
    let mut at = 0;
    for _ in 0..lines.len() {
        at = lines[at].next;
    }
    let start = Instant::now();
    for _ in 0..loads {
        at = lines[at].next;
    }
    let ns = start.elapsed().as_nanos() as f64 / loads as f64;
    std::hint::black_box(at);
    ns
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parse = |s: &String| s.parse::<f64>().ok().filter(|x| x.is_finite() && *x > 0.0);
    let samples = probe::samples(args.first());
    let mut sizes = Vec::new();
    for s in args.iter().skip(1) {
        match parse(s) {
            Some(mb) => sizes.push(mb),
            None => {
                eprintln!("error: working set {s:?}: give a size in MB, a positive number");
                std::process::exit(2);
            }
        }
    }
    if sizes.is_empty() {
        sizes = vec![2.0, 4.0, 8.0];
    }
    let sets: Vec<Vec<Line>> = sizes.iter().map(|mb| cycle((mb * 1048576.0) as usize)).collect();
    let start = Instant::now();
    for sample in 0..samples {
        if sample > 0 {
            std::thread::sleep(Duration::from_millis(500));
        }
        let cells: Vec<String> = sizes
            .iter()
            .zip(&sets)
            .map(|(mb, lines)| format!("{mb} MB {:6.1} ns", chase(lines, 1_500_000)))
            .collect();
        println!("{:7.1} s  {}", start.elapsed().as_secs_f64(), cells.join("   "));
    }
}
