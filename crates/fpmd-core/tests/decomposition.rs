//! A run split between ranks (domain decomposition, `fpmd_core::domain`) is
//! bitwise the run of one process: the same storage order, positions, velocities,
//! spins, forces, torques, virial and per-particle stresses, for every rank count and
//! rank grid, both integrators, 2D and 3D, periodic and open boxes. The ranks run as
//! threads over `LocalTransport`; the `fpmd` command's MPI tests check the same
//! through MPI.

mod common;

use common::*;
use fpmd_core::domain::{Decomposition, LocalTransport};
use fpmd_core::math::{Vect, D2, D3};
use fpmd_core::prelude::*;
use fpmd_core::virial::Tensor;

/// What a run leaves: the state in storage order, the virial of every virial step and
/// the per-particle stresses of the last step.
#[derive(Debug)]
struct Outcome<D: Dim> {
    snapshot: Snapshot<D>,
    virials: Vec<[u64; 28]>,
    stress: Option<Vec<Tensor>>,
}

fn virial_bits(v: &fpmd_core::virial::Virial) -> [u64; 28] {
    let mut out = [0u64; 28];
    let mut k = 0;
    for t in [&v.conservative, &v.dissipative, &v.random] {
        for row in t {
            for x in row {
                out[k] = x.to_bits();
                k += 1;
            }
        }
    }
    out[27] = v.potential_energy.to_bits();
    out
}

#[derive(Clone)]
struct Case<D: Dim> {
    model: Model,
    sim_box: SimBox<D>,
    particles: Particles<D>,
    settings: Settings,
    steps: u64,
    stress: bool,
}

/// Run the case's steps, the virial on every third and the last; its bits.
fn drive<D: Dim>(sim: &mut Simulation<D>, c: &Case<D>) -> Vec<[u64; 28]> {
    sim.request_particle_stress(c.stress);
    let mut virials = vec![];
    for k in 0..c.steps {
        let want = k % 3 == 2 || k + 1 == c.steps;
        sim.step(want).unwrap();
        if want {
            virials.push(virial_bits(sim.virial().unwrap()));
        }
    }
    virials
}

fn run_one<D: Dim>(c: &Case<D>) -> Outcome<D> {
    let mut sim = Simulation::new(c.model.clone(), c.sim_box.clone(), c.particles.clone(), c.settings);
    let virials = drive(&mut sim, c);
    Outcome {
        stress: sim.particle_stress().map(|s| s.to_vec()),
        snapshot: sim.snapshot(),
        virials,
    }
}

fn run_split<D: Dim>(c: &Case<D>, ranks: usize, dims: Option<[usize; 3]>) -> Outcome<D> {
    let handles: Vec<_> = LocalTransport::group(ranks)
        .into_iter()
        .map(|t| {
            let c = c.clone();
            std::thread::spawn(move || {
                let me = fpmd_core::domain::Transport::rank(&t);
                // Rank 0 starts with every particle; the first distribution sends them on.
                let mine = if me == 0 {
                    c.particles.clone()
                } else {
                    Particles::new(0)
                };
                let dec = Decomposition::new(Box::new(t), dims);
                let mut sim = Simulation::new_decomposed(c.model.clone(), c.sim_box.clone(), mine, c.settings, dec)
                    .expect("the ranks fit");
                let virials = drive(&mut sim, &c);
                sim.gather().map(|g| Outcome {
                    snapshot: g.snapshot,
                    virials,
                    stress: g.particle_stress,
                })
            })
        })
        .collect();
    let mut out = None;
    for h in handles {
        if let Some(o) = h.join().expect("rank thread") {
            out = Some(o);
        }
    }
    out.expect("rank 0 gathers")
}

fn vector_bits<V: VectorOps>(v: &[V]) -> Vec<u64> {
    v.iter()
        .flat_map(|x| (0..V::LEN).map(|k| x[k].to_bits()).collect::<Vec<_>>())
        .collect()
}

fn assert_same<D: Dim>(a: &Outcome<D>, b: &Outcome<D>, what: &str) {
    let (p, q) = (&a.snapshot.particles, &b.snapshot.particles);
    assert_eq!(p.tags, q.tags, "{what}: storage order");
    assert_same_state(p, q, what);
    assert_eq!(a.snapshot.step, b.snapshot.step, "{what}: step");
    assert!(
        vector_bits(&a.snapshot.forces) == vector_bits(&b.snapshot.forces),
        "{what}: forces"
    );
    assert!(
        vector_bits(&a.snapshot.torques) == vector_bits(&b.snapshot.torques),
        "{what}: torques"
    );
    assert_eq!(a.virials, b.virials, "{what}: virials");
    let st = |o: &Outcome<D>| {
        o.stress
            .as_ref()
            .map(|s| s.iter().flatten().flatten().map(|x| x.to_bits()).collect::<Vec<_>>())
    };
    assert_eq!(st(a), st(b), "{what}: per-particle stresses");
}

fn fluid<D: Dim>(lengths: D::Vector, periodic: [bool; 3], integrator: Integrator, steps: u64, stress: bool) -> Case<D> {
    let model = fpm_model(D::D, 1.0, 3.0, 25.0, 4.5, Some(0.1));
    let sim_box = SimBox::<D>::new(lengths, periodic);
    let volume: f64 = (0..D::D).map(|k| lengths[k]).product();
    let particles = random_particles(&model, &sim_box, &[(3.0 * volume) as usize], 11);
    let mut settings = settings(0.03, 0.65, NoiseForm::Projected, 11);
    settings.integrator = integrator;
    Case {
        model,
        sim_box,
        particles,
        settings,
        steps,
        stress,
    }
}

const VV: Integrator = Integrator::DpdVelocityVerlet { lambda: 0.65 };

#[test]
fn velocity_verlet_3d_is_the_same_on_any_rank_count() {
    let case = fluid::<D3>(Vect([8.0, 8.0, 10.0]), [true; 3], VV, 24, true);
    let one = run_one(&case);
    for ranks in [1, 2, 3, 4] {
        let split = run_split(&case, ranks, None);
        assert_same(&one, &split, &format!("DPD-VV on {ranks} ranks"));
    }
    let split = run_split(&case, 4, Some([1, 2, 2]));
    assert_same(&one, &split, "DPD-VV on a 1×2×2 rank grid");
}

/// A gather sends each rank's particles to rank 0 in pieces of at most 16 384: here
/// two ranks of about 17 000 particles each send two pieces, the second short, and
/// the per-particle stresses go with them.
#[test]
fn a_gather_in_several_pieces_is_the_whole_system() {
    let case = fluid::<D3>(Vect([24.0, 24.0, 20.0]), [true; 3], VV, 3, true);
    assert!(case.particles.len() / 2 > 1 << 14);
    let one = run_one(&case);
    let split = run_split(&case, 2, Some([2, 1, 1]));
    assert_same(&one, &split, "a gather in pieces");
}

#[test]
fn pair_split_is_the_same_on_any_rank_count() {
    for order in [SplitOrder::Symmetric, SplitOrder::Middle, SplitOrder::Before] {
        let integrator = Integrator::PairSplit { order, substeps: 1 };
        let case = fluid::<D3>(Vect([8.0, 8.0, 8.0]), [true; 3], integrator, 15, true);
        let one = run_one(&case);
        for ranks in [2, 4] {
            let split = run_split(&case, ranks, None);
            assert_same(&one, &split, &format!("pair-split {order:?} on {ranks} ranks"));
        }
    }
}

#[test]
fn two_dimensions_and_open_axes_are_the_same_on_any_rank_count() {
    let case = fluid::<D2>(Vect([16.0, 12.0]), [true; 3], VV, 30, false);
    let one = run_one(&case);
    for (ranks, dims) in [(2, None), (4, None), (3, Some([3, 1, 1])), (2, Some([1, 2, 1]))] {
        let split = run_split(&case, ranks, dims);
        assert_same(&one, &split, &format!("2D on {ranks} ranks {dims:?}"));
    }
    // Open along y (and z in 3D): the grid follows the particles, the domains with it.
    let case = fluid::<D2>(Vect([12.0, 10.0]), [true, false, false], VV, 30, true);
    let one = run_one(&case);
    for ranks in [2, 4] {
        let split = run_split(&case, ranks, Some([2, ranks / 2, 1]));
        assert_same(&one, &split, &format!("2D open y on {ranks} ranks"));
    }
    let integrator = Integrator::PairSplit {
        order: SplitOrder::Symmetric,
        substeps: 2,
    };
    let case = fluid::<D3>(Vect([8.0, 6.0, 6.0]), [false, true, false], integrator, 10, false);
    let one = run_one(&case);
    let split = run_split(&case, 2, None);
    assert_same(&one, &split, "3D open x, z, pair-split, on 2 ranks");
}

/// The error every rank of a split start gives (rank 0 holding the particles).
fn start_errors<D: Dim>(case: &Case<D>, ranks: usize, dims: Option<[usize; 3]>) -> Vec<String> {
    let handles: Vec<_> = LocalTransport::group(ranks)
        .into_iter()
        .map(|t| {
            let c = case.clone();
            std::thread::spawn(move || {
                let mine = if fpmd_core::domain::Transport::rank(&t) == 0 {
                    c.particles
                } else {
                    Particles::new(0)
                };
                let dec = Decomposition::new(Box::new(t), dims);
                Simulation::new_decomposed(c.model, c.sim_box, mine, c.settings, dec).err()
            })
        })
        .collect();
    handles
        .into_iter()
        .map(|h| h.join().unwrap().expect("an error on every rank"))
        .collect()
}

#[test]
fn too_many_ranks_for_the_box_is_a_clear_error() {
    let case = fluid::<D3>(Vect([4.0, 4.0, 4.0]), [true; 3], VV, 1, false);
    for e in start_errors(&case, 3, None) {
        assert!(e.contains("3 ranks do not fit this box: it has [4, 4, 4] cells"), "{e}");
    }
}

#[test]
fn a_rank_grid_the_box_cannot_take_is_a_clear_error() {
    let case = fluid::<D3>(Vect([8.0, 8.0, 8.0]), [true; 3], VV, 1, false);
    for e in start_errors(&case, 5, Some([1, 5, 1])) {
        assert!(e.contains("puts 5 ranks along y, but the box has 8 cells"), "{e}");
    }
}

/// Lees–Edwards shear: the sheared boundary rows run on rank 0, in one process's order.
#[test]
fn lees_edwards_shear_is_the_same_on_any_rank_count() {
    let sheared = |mut c: Case<D3>| {
        c.sim_box = c.sim_box.clone().sheared(0.5);
        c.particles = random_particles(&c.model, &c.sim_box, &[c.particles.len()], 13);
        c
    };
    let case = sheared(fluid::<D3>(Vect([8.0, 8.0, 6.0]), [true; 3], VV, 20, true));
    let one = run_one(&case);
    for (ranks, dims) in [
        (2, Some([2, 1, 1])),
        (2, Some([1, 2, 1])),
        (3, Some([1, 1, 3])),
        (4, None),
    ] {
        let split = run_split(&case, ranks, dims);
        assert_same(&one, &split, &format!("sheared DPD-VV on {ranks} ranks {dims:?}"));
    }
    let integrator = Integrator::PairSplit {
        order: SplitOrder::Symmetric,
        substeps: 1,
    };
    let case = sheared(fluid::<D3>(Vect([8.0, 8.0, 6.0]), [true; 3], integrator, 12, true));
    let one = run_one(&case);
    for (ranks, dims) in [(2, Some([1, 2, 1])), (4, Some([2, 2, 1]))] {
        let split = run_split(&case, ranks, dims);
        assert_same(&one, &split, &format!("sheared pair-split on {ranks} ranks {dims:?}"));
    }
    let mut case2 = fluid::<D2>(Vect([12.0, 10.0]), [true; 3], VV, 25, false);
    case2.sim_box = case2.sim_box.clone().sheared(-0.7);
    case2.particles = random_particles(&case2.model, &case2.sim_box, &[case2.particles.len()], 17);
    let one = run_one(&case2);
    for ranks in [2, 4] {
        let split = run_split(&case2, ranks, None);
        assert_same(&one, &split, &format!("sheared 2D on {ranks} ranks"));
    }
}

/// Thin splits: one block per rank along x (4 cells, 2 ranks), and a box too thin
/// along z for cells there (the minimum image along z) split along x and y.
#[test]
fn thin_domains_and_one_cell_axes_are_the_same_on_any_rank_count() {
    let case = fluid::<D3>(Vect([4.0, 8.0, 8.0]), [true; 3], VV, 15, true);
    let one = run_one(&case);
    let split = run_split(&case, 2, Some([2, 1, 1]));
    assert_same(&one, &split, "one block per rank along x");
    let case = fluid::<D3>(Vect([8.0, 8.0, 2.5]), [true; 3], VV, 15, false);
    let one = run_one(&case);
    for (ranks, dims) in [(4, Some([2, 2, 1])), (2, None)] {
        let split = run_split(&case, ranks, dims);
        assert_same(&one, &split, &format!("one cell along z, {ranks} ranks {dims:?}"));
    }
}
