//! Rigid bodies (docs/colloids.md): no fluid particle ends a step inside a body, the
//! momentum of fluid and bodies together is exact, the thread count and a resume
//! change no bit, a free body's temperatures are kT, and configurations that do not
//! combine are refused with one message.

use fpmd_core::math::D3;
use fpmd_core::simulation::Simulation;
use fpmd_io::config::Config;
use fpmd_io::setup;

/// The FPM with spin (or Groot–Warren DPD) in a periodic box with spheres of `radius`
/// at `centres`, the first moving at `v0` along x.
fn suspension(box_: f64, centres: &[[f64; 3]], radius: f64, v0: f64, extra: &str) -> String {
    let mut bodies = String::new();
    for (k, c) in centres.iter().enumerate() {
        let v = if k == 0 { v0 } else { 0.0 };
        bodies += &format!(
            "[[bodies]]\ntype = \"colloid\"\nradius = {radius}\ncenter = [{}, {}, {}]\nvelocity = [{v}, 0.0, 0.0]\n",
            c[0], c[1], c[2]
        );
    }
    format!(
        r#"version = 1
[system]
dimension = 3
box = [{box_}, {box_}, {box_}]
number_density = 3.0
kT = 1.0
seed = 21
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[types]]
name = "colloid"
mass = 1.0
inertia = 0.1
count = 0
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[[pairs]]
types = ["fluid", "colloid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[[pairs]]
types = ["colloid", "colloid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
{bodies}{extra}
[integrator]
kind = "dpd-vv"
timestep = 0.02
[run]
steps = 100
"#
    )
}

fn sim(text: &str) -> Simulation<D3> {
    let r = Config::parse(text).unwrap().resolve().unwrap();
    setup::fresh::<D3>(&r).unwrap()
}

/// Momentum of fluid and bodies.
fn momentum(s: &Simulation<D3>) -> [f64; 3] {
    s.thermo().momentum
}

fn inside(s: &Simulation<D3>) -> u64 {
    s.bodies().unwrap().report(&s.particles.positions).inside
}

/// Every bit of the state: the fluid's and the bodies'.
fn bits(s: &Simulation<D3>) -> Vec<u64> {
    let p = &s.particles;
    let mut out: Vec<u64> = vec![];
    for k in 0..p.len() {
        for a in 0..3 {
            out.push(p.positions[k][a].to_bits());
            out.push(p.velocities[k][a].to_bits());
            out.push(p.spins[k][a].to_bits());
        }
        out.push(p.tags[k] as u64);
    }
    for b in s.bodies().unwrap().states() {
        for x in b.position.iter().chain(&b.orientation).chain(&b.velocity) {
            out.push(x.to_bits());
        }
        for x in b.angular_momentum.iter().chain(&b.force).chain(&b.torque) {
            out.push(x.to_bits());
        }
    }
    out
}

#[test]
fn no_fluid_particle_ends_a_step_inside_a_body() {
    // A fast body and a long step: many fluid particles cross its surface.
    let mut s = sim(&suspension(8.0, &[[4.0, 4.0, 4.0]], 1.5, 3.0, ""));
    for _ in 0..200 {
        s.step(false).unwrap();
        assert_eq!(inside(&s), 0, "step {}: fluid inside the body", s.step);
    }
    let placed = s.bodies().unwrap().report(&s.particles.positions);
    assert!(placed.states[0].position[0] != 4.0, "the body did not move");
}

#[test]
fn the_momentum_of_fluid_and_bodies_is_exact() {
    let mut s = sim(&suspension(10.0, &[[3.0, 3.0, 3.0], [7.0, 7.0, 6.5]], 1.5, 1.0, ""));
    let p0 = momentum(&s);
    let mass: f64 = s.particles.len() as f64 + s.bodies().unwrap().masses().iter().sum::<f64>();
    for _ in 0..10 {
        s.run(20).unwrap();
        let p = momentum(&s);
        for a in 0..3 {
            // Round-off of sums of 3000 terms of order 1.
            assert!(
                (p[a] - p0[a]).abs() < 1e-10 * mass,
                "step {}: momentum {p:?}, at the start {p0:?}",
                s.step
            );
        }
    }
    // The body took momentum from the fluid, and kept it in the total.
    let v = s.bodies().unwrap().states()[0].velocity[0];
    assert!(v != 1.0, "the body's velocity did not change");
}

#[test]
fn the_thread_count_changes_no_bit() {
    let text = suspension(8.0, &[[4.0, 4.0, 4.0]], 1.5, 1.0, "");
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut s = sim(&text);
            s.run(60).unwrap();
            bits(&s)
        })
    };
    let one = run(1);
    assert!(one == run(2), "1 vs 2 threads");
    assert!(one == run(3), "1 vs 3 threads");
}

#[test]
fn a_resumed_run_is_bit_identical() {
    let text = suspension(10.0, &[[3.0, 3.0, 3.0], [7.0, 7.0, 6.5]], 1.5, 1.0, "");
    let r = Config::parse(&text).unwrap().resolve().unwrap();
    let mut straight = sim(&text);
    straight.run(80).unwrap();
    let mut first = sim(&text);
    first.run(40).unwrap();
    let bytes = fpmd_io::checkpoint::encode_with_measurements(&first, &text, Default::default(), "");
    let ck = fpmd_io::checkpoint::decode(&bytes).unwrap();
    drop(first);
    let mut resumed = setup::from_checkpoint::<D3>(&r, &ck).unwrap();
    resumed.run(40).unwrap();
    assert!(bits(&straight) == bits(&resumed), "the resumed run differs");
}

#[test]
fn the_pair_split_integrator_runs_bodies_bit_identically_across_threads() {
    let text = suspension(8.0, &[[4.0, 4.0, 4.0]], 1.5, 1.0, "")
        .replace("kind = \"dpd-vv\"", "kind = \"pair-split\"\norder = \"before\"");
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut s = sim(&text);
            let p0 = s.thermo().momentum;
            s.run(40).unwrap();
            let p = s.thermo().momentum;
            assert!((0..3).all(|a| (p[a] - p0[a]).abs() < 1e-9), "{p:?} {p0:?}");
            assert_eq!(inside(&s), 0);
            bits(&s)
        })
    };
    assert!(run(1) == run(2), "1 vs 2 threads");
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
fn bodies_that_do_not_combine_are_refused_with_one_message() {
    let ok = suspension(10.0, &[[3.0, 3.0, 3.0], [7.0, 7.0, 7.0]], 1.5, 0.0, "");
    Config::parse(&ok).unwrap();
    // Overlapping bodies.
    refused(
        &suspension(10.0, &[[3.0, 3.0, 3.0], [5.0, 3.0, 3.0]], 1.5, 0.0, ""),
        &["bodies[1]", "bodies[0]", "overlap"],
    );
    // Through the periodic boundary too.
    refused(
        &suspension(10.0, &[[0.5, 3.0, 3.0], [9.0, 3.0, 3.0]], 1.0, 0.0, ""),
        &["bodies[1]", "overlap"],
    );
    // A body larger than half the box.
    refused(
        &suspension(10.0, &[[5.0, 5.0, 5.0]], 3.0, 0.0, ""),
        &["bodies[0]", "larger than half the box"],
    );
    // Not a type, or a type with fluid particles.
    refused(
        &ok.replace("type = \"colloid\"\nradius", "type = \"bead\"\nradius"),
        &["bodies[0].type", "\"bead\""],
    );
    refused(&ok.replace("count = 0\n", ""), &["bodies[0].type", "count = 0"]);
    // A fixed body that moves, a sphere without radius, a shape that does not exist.
    refused(
        &suspension(10.0, &[[3.0, 3.0, 3.0]], 1.5, 1.0, "")
            .replace("velocity = [1, 0.0, 0.0]", "velocity = [1, 0.0, 0.0]\nfixed = true"),
        &["bodies[0]", "fixed"],
    );
    refused(&ok.replace("radius = 1.5\n", ""), &["bodies[0]", "radius"]);
    refused(
        &ok.replace(
            "radius = 1.5\ncenter = [3",
            "shape = \"cube\"\nradius = 1.5\ncenter = [3",
        ),
        &["bodies[0].shape", "\"cube\"", "\"sphere\""],
    );
    // Shear, and a file that cannot be read.
    refused(
        &ok.replace("[integrator]", "[flow]\nshear_rate = 0.1\n[integrator]"),
        &["[[bodies]]", "shear_rate"],
    );
    refused(
        &ok.replace(
            "radius = 1.5\ncenter = [3",
            "shape = \"file\"\nfile = \"/no/such/file.txt\"\ncenter = [3",
        ),
        &["bodies[0].file", "/no/such/file.txt", "cannot read"],
    );
}

#[test]
fn a_body_crossing_a_wall_is_refused() {
    let text = suspension(10.0, &[[5.0, 1.0, 5.0]], 1.5, 0.0, "")
        .replace("box = [10, 10, 10]", "box = [10, 10, 10]\nboundary = [\"periodic\", \"open\", \"periodic\"]")
        .replace(
            "[[pairs]]\ntypes = [\"fluid\", \"fluid\"]",
            "[[types]]\nname = \"wall\"\nmass = 1.0\ninertia = \"frozen\"\ncount = 0\n[[pairs]]\ntypes = [\"fluid\", \"wall\"]\ncutoff = 1.0\nconservative = { kind = \"dpd\", a = 25.0 }\ndissipation = { kind = \"friction\", gamma_par = 4.5 }\n[[pairs]]\ntypes = [\"wall\", \"wall\"]\ncutoff = 1.0\nconservative = { kind = \"none\" }\ndissipation = { kind = \"none\" }\n[[pairs]]\ntypes = [\"colloid\", \"wall\"]\ncutoff = 1.0\nconservative = { kind = \"none\" }\ndissipation = { kind = \"none\" }\n[[pairs]]\ntypes = [\"fluid\", \"fluid\"]",
        )
        .replace(
            "[integrator]",
            "[[walls]]\naxis = \"y\"\nside = \"lower\"\ntype = \"wall\"\n[[walls]]\naxis = \"y\"\nside = \"upper\"\ntype = \"wall\"\n[integrator]",
        );
    refused(&text, &["bodies[0]", "crosses walls[0]"]);
    let clear = text.replace("center = [5, 1, 5]", "center = [5, 5, 5]");
    refused(&clear, &["bodies[0]", "[body_contact]"]);
    let ok = clear.replace(
        "[integrator]",
        "[body_contact]\nstrength = 50.0\nrange = 0.5\n[integrator]",
    );
    let mut s = sim(&ok);
    s.run(20).unwrap();
    assert_eq!(inside(&s), 0);
}

/// A free sphere in the FPM solvent: its translational and rotational kinetic
/// temperatures, M⟨V²⟩/3 and ⟨L·Ω⟩/3 with the body's own inertia, are kT within 4
/// standard errors (block averages; the standard errors are about 0.04).
#[test]
fn a_free_body_has_the_temperature_of_the_fluid() {
    // A light body (13 constituents) with much friction for its inertia: dpd-vv's
    // explicit friction heats its rotation by about 8 % per 0.01 of dt, so a small dt.
    let text = suspension(6.0, &[[3.0, 3.0, 3.0]], 1.0, 0.0, "").replace("timestep = 0.02", "timestep = 0.005");
    let mut s = sim(&text);
    s.run(500).unwrap();
    let blocks = 20;
    let (mut trans, mut rot) = (vec![0.0; blocks], vec![0.0; blocks]);
    let per_block = 100;
    for b in 0..blocks {
        for _ in 0..per_block {
            s.run(10).unwrap();
            let (t, r) = s.bodies().unwrap().kinetic_energies()[0];
            trans[b] += 2.0 * t / 3.0 / per_block as f64;
            rot[b] += 2.0 * r / 3.0 / per_block as f64;
        }
    }
    assert_eq!(inside(&s), 0);
    // With the total momentum of fluid and body fixed at zero, the body's velocity has
    // the variance kT (1 − M/M_total)/M; its angular momentum is not conserved.
    let mass = s.bodies().unwrap().masses()[0];
    let total = mass + s.particles.len() as f64;
    let expected = [1.0 - mass / total, 1.0];
    for ((name, x), want) in [("translational", &trans), ("rotational", &rot)]
        .into_iter()
        .zip(expected)
    {
        let mean = x.iter().sum::<f64>() / blocks as f64;
        let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (blocks - 1) as f64;
        let se = (var / blocks as f64).sqrt();
        eprintln!("{name}: kT = {mean:.4} ± {se:.4}, expected {want:.4}");
        assert!(se > 0.0 && se < 0.1, "{name}: standard error {se}");
        assert!(
            (mean - want).abs() < 4.0 * se,
            "{name} temperature of the body {mean:.4} ± {se:.4}, not {want:.4} within 4 standard errors"
        );
    }
}

/// A disc in a 2D FPM fluid: the momentum of fluid and disc is exact, no fluid particle
/// is ever inside it, it stays in the plane, and the thread count changes no bit.
#[test]
fn a_disc_in_two_dimensions() {
    let text = suspension(8.0, &[[4.0, 4.0, 0.0]], 1.5, 1.0, "")
        .replace("dimension = 3", "dimension = 2")
        .replace("box = [8, 8, 8]", "box = [8, 8]")
        .replace("center = [4, 4, 0]", "center = [4, 4]")
        .replace("velocity = [1, 0.0, 0.0]", "velocity = [1, 0.0]");
    let r = Config::parse(&text).unwrap().resolve().unwrap();
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut s = setup::fresh::<fpmd_core::math::D2>(&r).unwrap();
            let p0 = s.thermo().momentum;
            for _ in 0..100 {
                s.step(false).unwrap();
                let b = s.bodies().unwrap();
                assert_eq!(b.report(&s.particles.positions).inside, 0, "step {}", s.step);
            }
            let p = s.thermo().momentum;
            assert!((0..2).all(|a| (p[a] - p0[a]).abs() < 1e-9), "{p:?} {p0:?}");
            let st = s.bodies().unwrap().states()[0];
            assert_eq!(st.position[2], 0.0);
            assert_eq!(st.velocity[2], 0.0);
            assert_eq!((st.angular_momentum[0], st.angular_momentum[1]), (0.0, 0.0));
            // The disc turns about z only: its orientation stays a rotation about z.
            assert!(
                st.orientation[1].abs() < 1e-12 && st.orientation[2].abs() < 1e-12,
                "{:?}",
                st.orientation
            );
            let mut bits: Vec<u64> = s
                .particles
                .positions
                .iter()
                .flat_map(|x| [x[0].to_bits(), x[1].to_bits()])
                .collect();
            bits.extend(st.position.iter().chain(&st.orientation).map(|x| x.to_bits()));
            bits
        })
    };
    assert!(run(1) == run(2), "1 vs 2 threads");
}

/// In an open box (no periodic image) the angular momentum of fluid and bodies, orbital
/// and spin, is exact: the pairs, the bodies' kicks and drifts and the bounces all keep it.
#[test]
fn the_angular_momentum_is_exact_in_an_open_box() {
    let text = suspension(10.0, &[[3.5, 3.5, 5.0], [6.5, 6.5, 5.0]], 1.5, 1.5, "")
        .replace("box = [10, 10, 10]", "box = [10, 10, 10]\nboundary = \"open\"")
        .replace(
            "velocity = [1.5, 0.0, 0.0]",
            "velocity = [1.5, 0.0, 0.0]\nangular_velocity = [0.5, -1.0, 2.0]",
        );
    let mut s = sim(&text);
    let l0 = s.thermo().angular_momentum;
    let scale = l0.iter().map(|x| x.abs()).fold(1.0, f64::max);
    for _ in 0..10 {
        s.run(20).unwrap();
        let l = s.thermo().angular_momentum;
        for a in 0..3 {
            assert!(
                (l[a] - l0[a]).abs() < 1e-10 * scale * s.particles.len() as f64,
                "step {}: angular momentum {l:?}, at the start {l0:?}",
                s.step
            );
        }
        assert_eq!(inside(&s), 0);
    }
}

/// `analysis.bodies`: the mean-square displacement of the free bodies' centres and the
/// correlation of their axes are those computed directly from the bodies' states at
/// the sampled steps, a fixed body is left out, and a measurement continued from its
/// saved state gives the same numbers as one that never stopped.
#[test]
fn the_bodies_analysis_is_the_direct_average_of_the_sampled_states() {
    use fpmd_core::bodies::rigid::matrix;
    use fpmd_io::measure::Measurements;
    let analysis = "[analysis]\nbodies = { max_lag = 12, every = 2, origin_every = 1, fit = [6, 12] }\n";
    let text = suspension(8.0, &[[2.0, 2.0, 2.0], [6.0, 6.0, 6.0]], 1.0, 0.5, analysis);
    let text = text.replace(
        "[[bodies]]\ntype = \"colloid\"\nradius = 1\ncenter = [6, 6, 6]\nvelocity = [0, 0.0, 0.0]\n",
        "[[bodies]]\ntype = \"colloid\"\nradius = 1\ncenter = [6, 6, 6]\nfixed = true\n",
    );
    assert!(text.contains("fixed = true"), "{text}");
    let r = Config::parse(&text).unwrap().resolve().unwrap();
    let mut s = setup::fresh::<D3>(&r).unwrap();
    let mut m = Measurements::<D3>::new(&r, 0, &s).unwrap().unwrap();
    let mut states = vec![];
    let mut saved = None;
    for step in 1..=80u64 {
        s.run(1).unwrap();
        m.observe(&s, None);
        if step % 2 == 0 {
            states.push(s.bodies().unwrap().states());
        }
        if step == 40 {
            saved = Some(m.state());
        }
    }
    let report = m.report();
    let b = report.bodies().expect("the bodies were measured");
    let n = states.len();
    for lag in 0..=12 {
        let (mut msd, mut c, mut count) = (0.0, 0.0, 0.0);
        for i in 0..n - lag {
            let (a, z) = (&states[i][0], &states[i + lag][0]);
            msd += (0..3).map(|k| (z.position[k] - a.position[k]).powi(2)).sum::<f64>();
            let (ra, rz) = (matrix(a.orientation), matrix(z.orientation));
            c += (0..3)
                .map(|col| (0..3).map(|k| ra[k][col] * rz[k][col]).sum::<f64>())
                .sum::<f64>()
                / 3.0;
            count += 1.0;
        }
        let (msd, c) = (msd / count, c / count);
        let got = (b.msd.msd[lag].mean, b.axes.function[lag].mean);
        assert!(
            (got.0 - msd).abs() <= 1e-12 * (1.0 + msd),
            "lag {lag}: MSD {} against {msd}",
            got.0
        );
        assert!((got.1 - c).abs() <= 1e-12, "lag {lag}: axes {} against {c}", got.1);
    }
    assert!(b.msd.msd[12].mean > 0.0 && b.axes.function[12].mean < 1.0);
    // D_r from the slope of ln C over the fitted lags, against the same from the curve.
    let ln: Vec<f64> = (6..=12).map(|l| b.axes.function[l].mean.ln()).collect();
    let t: Vec<f64> = (6..=12).map(|l| l as f64 * 2.0 * 0.02).collect();
    let (tm, lm) = (t.iter().sum::<f64>() / 7.0, ln.iter().sum::<f64>() / 7.0);
    let slope = t.iter().zip(&ln).map(|(t, l)| (t - tm) * (l - lm)).sum::<f64>()
        / t.iter().map(|t| (t - tm).powi(2)).sum::<f64>();
    let d_r = b.rotational.as_ref().unwrap().mean;
    assert!(
        (d_r + slope / 2.0).abs() < 1e-9 * d_r.abs(),
        "D_r {d_r} against {}",
        -slope / 2.0
    );

    // Only fixed bodies: nothing to measure, refused; so is a driven fluid.
    let fixed =
        suspension(8.0, &[[4.0, 4.0, 4.0]], 1.0, 0.0, analysis).replace("velocity = [0, 0.0, 0.0]\n", "fixed = true\n");
    refused(&fixed, &["analysis.bodies", "not fixed"]);
    let driven = text.replace(
        "[analysis]",
        "[[flow.body_force]]\nforce = [0.01, 0.0, 0.0]\ntypes = [\"fluid\"]\n[analysis]",
    );
    refused(&driven, &["analysis.bodies", "equilibrium"]);

    // Stopped at step 40 and continued: the same report, to the bit.
    let mut s2 = setup::fresh::<D3>(&r).unwrap();
    s2.run(40).unwrap();
    let mut m2 = Measurements::<D3>::restore(&r, 0, &saved.unwrap(), &s2).unwrap();
    for _ in 41..=80 {
        s2.run(1).unwrap();
        m2.observe(&s2, None);
    }
    let b2 = m2.report();
    let b2 = b2.bodies().unwrap();
    for lag in 0..=12 {
        assert_eq!(b2.msd.msd[lag].mean.to_bits(), b.msd.msd[lag].mean.to_bits());
        assert_eq!(
            b2.axes.function[lag].mean.to_bits(),
            b.axes.function[lag].mean.to_bits()
        );
    }
}
