//! Walls (docs/walls.md): no particle ends a step inside a wall, the fluid's momentum
//! changes by exactly what the walls give it, the thread count and a resume change no
//! bit, the temperature stays kT in every slab next to still walls (the
//! fluctuation–dissipation theorem at the wall), and configurations that do not
//! combine are refused with one message.

use fpmd_core::math::{Dim, D3};
use fpmd_core::simulation::Simulation;
use fpmd_io::config::Config;
use fpmd_io::setup;

/// A slit of Groot–Warren DPD (or the FPM with spin) between walls normal to y, the
/// upper one moving at `v_top` along x.
fn slit(box_: [f64; 3], v_top: f64, spin: bool, seed: u64, dt: f64) -> String {
    let (inertia, perp) = if spin { ("0.1", 4.5) } else { ("\"frozen\"", 0.0) };
    format!(
        r#"version = 1
[system]
dimension = 3
box = [{}, {}, {}]
boundary = ["periodic", "open", "periodic"]
number_density = 3.0
kT = 1.0
seed = {seed}
[[types]]
name = "fluid"
mass = 1.0
inertia = {inertia}
[[types]]
name = "wall"
mass = 1.0
inertia = "frozen"
count = 0
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = {perp} }}
[[pairs]]
types = ["fluid", "wall"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = {perp} }}
[[pairs]]
types = ["wall", "wall"]
cutoff = 1.0
conservative = {{ kind = "none" }}
dissipation = {{ kind = "none" }}
[[walls]]
axis = "y"
side = "lower"
type = "wall"
[[walls]]
axis = "y"
side = "upper"
type = "wall"
velocity = [{v_top}, 0.0, 0.0]
[integrator]
kind = "dpd-vv"
timestep = {dt}
[run]
steps = 100
"#,
        box_[0], box_[1], box_[2]
    )
}

fn sim(text: &str) -> Simulation<D3> {
    let r = Config::parse(text).unwrap().resolve().unwrap();
    setup::fresh::<D3>(&r).unwrap()
}

fn momentum(s: &Simulation<D3>) -> [f64; 3] {
    let mut p = [0.0; 3];
    for v in &s.particles.velocities {
        for a in 0..3 {
            p[a] += v[a];
        }
    }
    p
}

fn inside(s: &Simulation<D3>) -> usize {
    let w = s.walls().unwrap();
    s.particles
        .positions
        .iter()
        .filter(|x| w.inside(D3::vector_xyz(**x)))
        .count()
}

#[test]
fn no_particle_ends_a_step_inside_a_wall() {
    // A fast wall and a long step: many particles cross the surfaces.
    let mut s = sim(&slit([4.0, 5.0, 4.0], 3.0, true, 1, 0.04));
    for _ in 0..300 {
        s.step(false).unwrap();
        assert_eq!(inside(&s), 0, "step {}: particles inside a wall", s.step);
        for x in &s.particles.positions {
            assert!(
                x[1] >= 0.0 && x[1] <= 5.0,
                "step {}: a particle left the slit at {x:?}",
                s.step
            );
        }
    }
    let bounces = s.walls().unwrap().bounces();
    assert!(
        bounces > 100,
        "only {bounces} bounces: the test did not test the bounce-back"
    );
    assert_eq!(s.thermo().walls.unwrap().inside, 0);
}

#[test]
fn the_fluid_gains_the_momentum_the_walls_give() {
    // Velocity Verlet: each step's momentum change is half the wall force before
    // the drift, the bounces' impulse, and half the force after it. The pairs
    // between fluid particles add nothing but round-off.
    momentum_balance(&slit([4.0, 6.0, 4.0], 2.0, true, 2, 0.02));
}

#[test]
fn under_pair_split_the_fluid_gains_the_momentum_the_walls_give() {
    // The same balance: the sweep's pair updates conserve momentum, and the walls'
    // forces (friction and noise included) enter the kicks around the drift.
    momentum_balance(&pair_split(&slit([4.0, 6.0, 4.0], 2.0, true, 2, 0.02)));
}

/// The slit `text` with the pair-split integrator (its default order).
fn pair_split(text: &str) -> String {
    text.replace(r#"kind = "dpd-vv""#, r#"kind = "pair-split""#)
}

fn momentum_balance(text: &str) {
    let r = Config::parse(text).unwrap().resolve().unwrap();
    let dt = r.settings.timestep;
    let mut s = sim(text);
    let wall_force = |s: &Simulation<D3>| {
        let f = s.walls().unwrap().pair_forces();
        std::array::from_fn::<f64, 3, _>(|a| f.iter().map(|w| w[a]).sum())
    };
    let p0 = momentum(&s);
    let mut f_before = wall_force(&s);
    let mut expected = p0;
    let mut scale = 0.0;
    for _ in 0..200 {
        s.step(false).unwrap();
        let f_after = wall_force(&s);
        let j = s.walls().unwrap().bounce_impulses();
        for a in 0..3 {
            let jw: f64 = j.iter().map(|w| w[a]).sum();
            let dp = 0.5 * dt * (f_before[a] + f_after[a]) + jw;
            expected[a] += dp;
            scale += dp.abs();
        }
        f_before = f_after;
    }
    let p = momentum(&s);
    assert!(scale > 100.0, "the walls exchanged little momentum ({scale})");
    assert!(
        (p[0] - p0[0]).abs() > 10.0,
        "the moving wall dragged the fluid too little"
    );
    for a in 0..3 {
        assert!(
            (p[a] - expected[a]).abs() < 1e-9 * scale,
            "axis {a}: momentum {} but the walls gave {}",
            p[a],
            expected[a]
        );
    }
    // And the thermo's wall forces are the pair forces plus the bounces over dt.
    let t = s.thermo().walls.unwrap();
    let (f, j) = (s.walls().unwrap().pair_forces(), s.walls().unwrap().bounce_impulses());
    assert_eq!(t.forces[1][0], f[1][0] + j[1][0] / dt);
}

fn bits(s: &Simulation<D3>) -> Vec<u64> {
    let idx = s.particles.index_by_tag();
    let p = &s.particles;
    let mut out = vec![];
    for &i in &idx {
        for v in [
            p.positions[i],
            p.velocities[i],
            p.spins[i],
            s.forces()[i],
            s.torques()[i],
        ] {
            out.extend(v.as_slice().iter().map(|x| x.to_bits()));
        }
    }
    let t = s.thermo();
    out.extend(t.walls.unwrap().forces.iter().flatten().map(|x| x.to_bits()));
    out
}

#[test]
fn the_thread_count_changes_no_bit() {
    // More than two chunks of particles, so that the threads share the work.
    let text = slit([6.0, 10.0, 6.0], 1.0, true, 3, 0.02);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut s = sim(&text);
            s.run(60).unwrap();
            assert!(s.walls().unwrap().bounces() > 0);
            bits(&s)
        })
    };
    let one = run(1);
    assert!(one == run(2), "1 vs 2 threads");
    assert!(one == run(3), "1 vs 3 threads");
}

#[test]
fn a_resumed_run_is_bit_identical() {
    let text = slit([4.0, 6.0, 4.0], 1.5, true, 4, 0.02);
    let r = Config::parse(&text).unwrap().resolve().unwrap();
    let mut straight = sim(&text);
    straight.run(120).unwrap();
    let mut first = sim(&text);
    first.run(60).unwrap();
    let bytes = fpmd_io::checkpoint::encode_with_measurements(&first, &text, Default::default(), "");
    let ck = fpmd_io::checkpoint::decode(&bytes).unwrap();
    drop(first);
    let mut resumed = setup::from_checkpoint::<D3>(&r, &ck).unwrap();
    resumed.run(60).unwrap();
    assert!(bits(&straight) == bits(&resumed), "the resumed run differs");
}

/// Block averages of each slab's temperature (every 10 steps, 20 blocks): the mean
/// and its standard error from the spread of the block means.
#[test]
fn the_temperature_is_kt_in_every_slab_next_to_still_walls() {
    kt_in_every_slab(&slit([5.0, 8.0, 5.0], 0.0, false, 5, 0.01));
}

#[test]
fn under_pair_split_the_temperature_is_kt_in_every_slab() {
    // The walls' friction and noise are explicit forces in the kicks, the fluid's
    // pairs exact updates of the sweep: the fluctuation–dissipation theorem still
    // holds at the wall to within the same 4 standard errors.
    kt_in_every_slab(&pair_split(&slit([5.0, 8.0, 5.0], 0.0, false, 5, 0.01)));
}

fn kt_in_every_slab(text: &str) {
    let ly = 8.0;
    let mut s = sim(text);
    s.run(1000).unwrap();
    let slabs = 8;
    let blocks = 20;
    let per_block = 150;
    let mut means = vec![vec![0.0; blocks]; slabs];
    for b in 0..blocks {
        let mut sum = vec![0.0; slabs];
        let mut count = vec![0.0; slabs];
        for _ in 0..per_block {
            s.run(10).unwrap();
            for (x, v) in s.particles.positions.iter().zip(&s.particles.velocities) {
                let k = ((x[1] / ly * slabs as f64) as usize).min(slabs - 1);
                sum[k] += v.dot(*v);
                count[k] += 3.0;
            }
        }
        for k in 0..slabs {
            means[k][b] = sum[k] / count[k];
        }
    }
    for (k, m) in means.iter().enumerate() {
        let mean = m.iter().sum::<f64>() / blocks as f64;
        let var = m.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (blocks - 1) as f64;
        let se = (var / blocks as f64).sqrt();
        eprintln!("slab {k}: kT = {mean:.4} ± {se:.4}");
        assert!(se > 0.0 && se < 0.01, "slab {k}: standard error {se}");
        assert!(
            (mean - 1.0).abs() < 4.0 * se,
            "slab {k} (y in [{}, {})): kT = {mean:.4} ± {se:.4}, not 1 within 4 standard errors",
            k as f64 * ly / slabs as f64,
            (k + 1) as f64 * ly / slabs as f64
        );
    }
}

fn refused(text: &str, words: &[&str]) {
    let e = match Config::parse(text) {
        Err(e) => e.0,
        Ok(_) => panic!("accepted:\n{text}"),
    };
    for w in words {
        assert!(e.contains(w), "the message {e:?} does not say {w:?}");
    }
}

#[test]
fn walls_that_do_not_combine_are_refused_with_one_message() {
    let ok = slit([4.0, 6.0, 4.0], 0.0, false, 1, 0.02);
    Config::parse(&ok).unwrap();
    // A wall on a periodic axis.
    refused(
        &ok.replace(r#"["periodic", "open", "periodic"]"#, r#""periodic""#),
        &["walls[0]", "open axis", "y is periodic"],
    );
    // Two walls on one face.
    refused(
        &ok.replace(r#"side = "upper""#, r#"side = "lower""#),
        &["walls[1]", "walls[0]", "overlap"],
    );
    // Walls closer than a cutoff.
    refused(
        &ok.replace("box = [4, 6, 4]", "box = [4, 0.8, 4]"),
        &["walls[0]", "at least one cutoff apart"],
    );
    // Too thin.
    refused(
        &ok.replace("velocity = [0, 0.0, 0.0]", "velocity = [0, 0.0, 0.0]\nthickness = 0.5"),
        &["walls[1].thickness", "one cutoff"],
    );
    // A wall moving through its own surface.
    refused(
        &ok.replace("velocity = [0, 0.0, 0.0]", "velocity = [0, 1.0, 0.0]"),
        &["walls[1].velocity", "normal"],
    );
    // A wall type that holds fluid particles, or is not a type.
    refused(&ok.replace("count = 0\n", ""), &["walls[0].type", "count = 0"]);
    refused(
        &ok.replace(r#"type = "wall""#, r#"type = "solid""#),
        &["walls[0].type", "\"solid\"", "[[types]]"],
    );
    // A second open axis: corners.
    refused(
        &ok.replace(r#"["periodic", "open", "periodic"]"#, r#"["periodic", "open", "open"]"#),
        &["walls[0]", "z is open"],
    );
    // A structure that is not one.
    refused(
        &ok.replacen("type = \"wall\"\n", "type = \"wall\"\nstructure = \"crystal\"\n", 1),
        &["walls[0].structure", "\"crystal\"", "\"equilibrated\"", "\"random\""],
    );
    // A pipe: 3D, along a periodic axis with the others open, inside the box.
    let pipe = ok
        .replace(r#"["periodic", "open", "periodic"]"#, r#"["periodic", "open", "open"]"#)
        .replace("box = [4, 6, 4]", "box = [4, 6, 6]")
        .replace(
            "[[walls]]\naxis = \"y\"\nside = \"lower\"\ntype = \"wall\"\n",
            "[[walls]]\nshape = \"pipe\"\naxis = \"x\"\nradius = 2.5\ntype = \"wall\"\n",
        );
    let pipe_only = pipe.replace(
        "[[walls]]\naxis = \"y\"\nside = \"upper\"\ntype = \"wall\"\nvelocity = [0, 0.0, 0.0]\n",
        "",
    );
    Config::parse(&pipe_only).unwrap();
    refused(&pipe, &["a pipe combines with no other wall"]);
    refused(
        &pipe_only.replace("radius = 2.5", "radius = 3.5"),
        &["walls[0]", "does not fit"],
    );
    refused(
        &pipe_only.replace("radius = 2.5", "radius = 0.4"),
        &["walls[0].radius", "cutoff apart"],
    );
    refused(
        &pipe_only.replace(r#"axis = "x""#, r#"axis = "y""#),
        &["walls[0]", "periodic axis", "y is open"],
    );
}

/// The pairs of `points` closer than `r`, the minimum image along x and z (period `l`).
fn close_pairs(points: &[[f64; 3]], l: [f64; 3], r: f64) -> usize {
    let mut close = 0;
    for (i, p) in points.iter().enumerate() {
        for q in &points[..i] {
            let d2: f64 = [0, 1, 2]
                .iter()
                .map(|&a| {
                    let d = p[a] - q[a];
                    let d = if a == 1 { d } else { d - l[a] * (d / l[a]).round() };
                    d * d
                })
                .sum();
            close += (d2 < r * r) as usize;
        }
    }
    close
}

#[test]
fn the_frozen_particles_are_cut_from_an_equilibrated_fluid() {
    // The default cuts them from an equilibrated block of the fluid: at the number
    // density, inside the solid, the same for the same seed, and with the fluid's
    // correlation hole (fewer close pairs than the ideal gas of `structure = "random"`).
    let text = slit([6.0, 5.0, 5.0], 0.0, false, 8, 0.02);
    let random = text.replace("type = \"wall\"\n", "type = \"wall\"\nstructure = \"random\"\n");
    let (a, b, c) = (sim(&text), sim(&text), sim(&random));
    let (wa, wc) = (a.walls().unwrap(), c.walls().unwrap());
    let l = [6.0, 5.0, 5.0];
    let mut close = [0, 0];
    for w in 0..2 {
        let p = wa.frozen_positions(w, 0.0);
        assert!(
            p == b.walls().unwrap().frozen_positions(w, 0.0),
            "wall {w}: the same seed, other particles"
        );
        // 3 × 30 per wall, within the rounding of the tiles' edges.
        assert!(
            (p.len() as f64 - 90.0).abs() < 10.0,
            "wall {w}: {} frozen particles",
            p.len()
        );
        let (lo, hi) = if w == 0 { (-1.0, 0.0) } else { (5.0, 6.0) };
        assert!(
            p.iter().all(|x| x[1] >= lo && x[1] < hi),
            "wall {w}: a frozen particle outside its solid"
        );
        close[0] += close_pairs(&p, l, 0.3);
        close[1] += close_pairs(&wc.frozen_positions(w, 0.0), l, 0.3);
    }
    // An ideal gas has about 2 × 90 · 89/2 · (4π/3) 0.3³ / 30 ≈ 30 such pairs (± 5);
    // the fluid fewer than half as many.
    assert!(close[1] > 15, "the random walls have only {} close pairs", close[1]);
    assert!(
        2 * close[0] < close[1],
        "equilibrated: {} close pairs, random: {}",
        close[0],
        close[1]
    );
}

#[test]
fn a_pipe_holds_the_fluid_inside_at_the_number_density() {
    let text = slit([4.0, 7.0, 7.0], 0.0, false, 6, 0.02)
        .replace(r#"["periodic", "open", "periodic"]"#, r#"["periodic", "open", "open"]"#)
        .replace(
            "[[walls]]\naxis = \"y\"\nside = \"lower\"\ntype = \"wall\"\n",
            "[[walls]]\nshape = \"pipe\"\naxis = \"x\"\nradius = 3.0\ntype = \"wall\"\n",
        )
        .replace(
            "[[walls]]\naxis = \"y\"\nside = \"upper\"\ntype = \"wall\"\nvelocity = [0, 0.0, 0.0]\n",
            "",
        );
    let mut s = sim(&text);
    let n = (3.0 * std::f64::consts::PI * 9.0 * 4.0_f64).round() as usize;
    assert_eq!(s.particles.len(), n);
    assert_eq!(inside(&s), 0);
    for _ in 0..200 {
        s.step(false).unwrap();
        assert_eq!(inside(&s), 0, "step {}", s.step);
    }
    assert!(s.walls().unwrap().bounces() > 0);
}

#[test]
fn walls_work_in_2d() {
    // The slit of the 3D tests, in the plane: the walls push on the fluid (their pair
    // forces hold the pressure) and drag it along; nothing gets inside.
    let text = slit([6.0, 6.0, 0.0], 2.0, true, 7, 0.02)
        .replace("dimension = 3", "dimension = 2")
        .replace("box = [6, 6, 0]", "box = [6, 6]")
        .replace(r#"["periodic", "open", "periodic"]"#, r#"["periodic", "open"]"#)
        .replace("velocity = [2, 0.0, 0.0]", "velocity = [2, 0.0]");
    let r = Config::parse(&text).unwrap().resolve().unwrap();
    let mut s = setup::fresh::<fpmd_core::math::D2>(&r).unwrap();
    let mut push = 0.0;
    for _ in 0..200 {
        s.step(false).unwrap();
        let w = s.walls().unwrap();
        assert!(s
            .particles
            .positions
            .iter()
            .all(|x| !w.inside(fpmd_core::math::D2::vector_xyz(*x))));
        push += w.pair_forces()[0][1] - w.pair_forces()[1][1];
    }
    // Each wall's normal force holds the fluid's pressure (about 24) over its length 6.
    assert!(push / 200.0 > 200.0, "the walls' mean push {}", push / 200.0);
    let p: f64 = s.particles.velocities.iter().map(|v| v[0]).sum();
    assert!(p > 20.0, "the moving wall dragged the fluid too little: {p}");
}
