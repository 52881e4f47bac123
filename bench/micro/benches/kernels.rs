//! Micro-benchmarks of the three kernels a step is made of: the pair force, the
//! neighbour search and the random numbers.
//!
//! ```sh
//! cargo bench -p fpmd-core --bench kernels            # all
//! cargo bench -p fpmd-core --bench kernels -- pair    # a subset, by name
//! ```
//!
//! The inputs are those of the Groot–Warren fluid (ρ = 3, a = 25, γ = 4.5, kT = 1,
//! r_c = 1, dt = 0.04): pair separations uniform in the cutoff sphere, velocities and
//! spins of unit variance. Throughputs are per pair (pair force), per particle
//! (neighbour list) and per Philox block (random numbers). `bench/README.md` has the
//! whole-program comparison with LAMMPS.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Vect, D3};
use fpmd_core::model::{pair_force, Conservative, Dissipation, NoiseForm, NoiseSource, PairModel, PairSpec, Weight};
use fpmd_core::neighbor::CellList;
use fpmd_core::rng::{philox4x32_10, Rng, Stream};
use fpmd_core::threads::KeepAwake;
use std::hint::black_box;

const KT: f64 = 1.0;
const DT: f64 = 0.04;
const DENSITY: f64 = 3.0;

/// Groot–Warren DPD (`gamma_perp = 0`: central) or transverse DPD / FPM (`gamma_perp > 0`).
fn pair_model(gamma_perp: f64) -> PairModel {
    let spec = PairSpec {
        types: (0, 0),
        cutoff: 1.0,
        conservative: Conservative::Dpd { a: 25.0 },
        dissipation: Dissipation::Friction {
            gamma_par: 4.5,
            gamma_perp,
            weight_par: Weight::Power { s: 2.0 },
            weight_perp: Weight::Power { s: 2.0 },
        },
    };
    PairModel::new(&spec, 3, KT, DENSITY, 1.0).expect("a valid pair model")
}

/// Deterministic uniform numbers in [0, 1), four at a time.
fn uniforms(seed: u64, n: usize) -> Vec<f64> {
    let rng = Rng::new(seed, Stream::InitialPositions);
    (0..n.div_ceil(4) as u32)
        .flat_map(|k| rng.particle_uniforms(0, 0, 0, k))
        .take(n)
        .collect()
}

/// One pair's inputs: `rij`, `r²`, `vij`, `ω_i + ω_j`, the two tags.
type PairInput = (Vect<3>, f64, Vect<3>, Vect<3>, u32, u32);

/// `n` pairs with separations uniform in the unit sphere (rejection), relative
/// velocities and spin sums with components in (-2, 2).
fn pair_inputs(n: usize) -> Vec<PairInput> {
    let u = uniforms(7, 40 * n);
    let mut it = u.chunks_exact(9);
    let mut out = Vec::with_capacity(n);
    let mut tag = 0u32;
    while out.len() < n {
        let c = it.next().expect("enough uniforms");
        let rij = Vect([2.0 * c[0] - 1.0, 2.0 * c[1] - 1.0, 2.0 * c[2] - 1.0]);
        let r2 = rij.dot(rij);
        if !(r2 < 1.0 && r2 > 1e-6) {
            continue;
        }
        let vij = Vect([4.0 * c[3] - 2.0, 4.0 * c[4] - 2.0, 4.0 * c[5] - 2.0]);
        let wsum = Vect([4.0 * c[6] - 2.0, 4.0 * c[7] - 2.0, 4.0 * c[8] - 2.0]);
        out.push((rij, r2, vij, wsum, tag, tag + 1 + (tag % 37)));
        tag += 1;
    }
    out
}

fn noise(form: NoiseForm) -> NoiseSource {
    NoiseSource {
        rng: Rng::new(1, Stream::PairNoise),
        step: 123,
        stage: 0,
        scale: (2.0 * KT / DT).sqrt(),
        form,
    }
}

fn bench_pair_force(c: &mut Criterion) {
    let pairs = pair_inputs(4096);
    let mut group = c.benchmark_group("pair_force");
    group.throughput(Throughput::Elements(pairs.len() as u64));
    let cases = [
        ("dpd_projected", 0.0, NoiseForm::Projected),
        ("dpd_matrix", 0.0, NoiseForm::Matrix),
        ("fpm_projected", 4.5, NoiseForm::Projected),
        ("fpm_matrix", 4.5, NoiseForm::Matrix),
    ];
    for (name, gamma_perp, form) in cases {
        let pm = pair_model(gamma_perp);
        let src = noise(form);
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut sum = Vect([0.0; 3]);
                for &(rij, r2, vij, wsum, ti, tj) in &pairs {
                    let f = pair_force::<D3>(&pm, black_box(rij), r2, vij, wsum, &src, ti, tj);
                    sum += f.total();
                }
                black_box(sum)
            })
        });
    }
    // Without noise (kT = 0 or a deterministic check): the friction and the
    // conservative force alone.
    let pm = pair_model(0.0);
    let mut quiet = noise(NoiseForm::Projected);
    quiet.scale = 0.0;
    group.bench_function("dpd_no_noise", |b| {
        b.iter(|| {
            let mut sum = Vect([0.0; 3]);
            for &(rij, r2, vij, wsum, ti, tj) in &pairs {
                sum += pair_force::<D3>(&pm, black_box(rij), r2, vij, wsum, &quiet, ti, tj).total();
            }
            black_box(sum)
        })
    });
    group.finish();
}

/// `n` uniformly random positions in a periodic cube of density 3.
fn random_system(n: usize) -> (Vec<Vect<3>>, SimBox<D3>) {
    let l = (n as f64 / DENSITY).cbrt();
    let u = uniforms(11, 3 * n);
    let positions = u
        .chunks_exact(3)
        .map(|c| Vect([l * c[0], l * c[1], l * c[2]]))
        .collect();
    (positions, SimBox::new(Vect([l; 3]), [true; 3]))
}

fn bench_neighbor(c: &mut Criterion) {
    let n = 24_000;
    let (positions, sim_box) = random_system(n);
    let mut group = c.benchmark_group("neighbor");
    group.throughput(Throughput::Elements(n as u64));
    group.sample_size(20);
    // The sort runs in parallel loops, as in `fpmd run`: in a pool of rayon's
    // default size that this thread is a worker of, the other workers spinning for
    // work (`KeepAwake`). Called from outside the pool, each loop would wait for a
    // sleeping worker to wake (`fpmd_core::threads`), and time that instead.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(rayon::current_num_threads())
        .use_current_thread()
        .build()
        .expect("a thread pool");
    let _awake = pool.install(KeepAwake::start);
    // Binning and the counting sort by cell (by tag inside a cell), done once per
    // force evaluation.
    let tags: Vec<u32> = (0..n as u32).collect();
    group.bench_function("cell_sort_24000", |b| {
        b.iter(|| pool.install(|| black_box(CellList::sorted::<D3>(black_box(&positions), &tags, &sim_box, 1.0))))
    });
    // The sort of every step: the particles come sorted by their last cells, and have
    // moved by about what one DPD step moves them (0.07, a few percent change cells).
    let (_, order) = CellList::sorted::<D3>(&positions, &tags, &sim_box, 1.0);
    let kicks = uniforms(12, 3 * n);
    let moved: Vec<Vect<3>> = order
        .iter()
        .zip(kicks.chunks_exact(3))
        .map(|(&k, u)| {
            let mut x = positions[k as usize];
            for a in 0..3 {
                x[a] = (x[a] + 0.14 * (u[a] - 0.5)).rem_euclid(sim_box.lengths[a]);
            }
            x
        })
        .collect();
    let moved_tags: Vec<u32> = order.iter().map(|&k| tags[k as usize]).collect();
    group.bench_function("cell_resort_24000", |b| {
        b.iter(|| pool.install(|| black_box(CellList::sorted::<D3>(black_box(&moved), &moved_tags, &sim_box, 1.0))))
    });
    group.finish();
}

fn bench_rng(c: &mut Criterion) {
    const BLOCKS: u32 = 4096;
    let mut group = c.benchmark_group("rng");
    group.throughput(Throughput::Elements(BLOCKS as u64));
    let key = [0x1234_5678, 0x9abc_def0];
    group.bench_function("philox4x32_10", |b| {
        b.iter(|| {
            let mut acc = 0u32;
            for k in 0..BLOCKS {
                let w = philox4x32_10(black_box([k, 7, 42, 99]), key);
                acc ^= w[0] ^ w[1] ^ w[2] ^ w[3];
            }
            black_box(acc)
        })
    });
    let rng = Rng::new(1, Stream::PairNoise);
    group.bench_function("pair_normals", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for k in 0..BLOCKS {
                let x = rng.pair_normals(black_box(123), 0, 0, k, k + 17);
                acc += x[0] + x[1] + x[2] + x[3];
            }
            black_box(acc)
        })
    });
    group.finish();
}

criterion_group!(benches, bench_pair_force, bench_neighbor, bench_rng);
criterion_main!(benches);
