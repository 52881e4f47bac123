//! Build an FPM system in code, with a weight function of your own, and run it.
//!
//! The friction weight here is `w(r) = cos²(π r / (2 r_c))`, smooth at the cutoff,
//! used for both the parallel and the perpendicular friction of a fluid with spin.
//!
//! ```text
//! cargo run --release -p fpmd-core --example custom_weight
//! ```

use fpmd_core::prelude::*;
use fpmd_core::stats::block_average;
use std::sync::Arc;

/// `cos²(π r / (2 r_c))`.
#[derive(Debug)]
struct CosineSquared;

impl WeightFunction for CosineSquared {
    fn name(&self) -> String {
        "cos^2(pi r / 2 rc)".into()
    }
    fn value(&self, r: f64, cutoff: f64) -> f64 {
        let c = (std::f64::consts::FRAC_PI_2 * r / cutoff).cos();
        c * c
    }
    // Derivatives are optional (finite differences by default); exact here.
    fn derivative(&self, r: f64, cutoff: f64) -> f64 {
        let x = std::f64::consts::PI * r / cutoff;
        -std::f64::consts::FRAC_PI_2 / cutoff * x.sin()
    }
}

fn main() {
    let weight = Weight::Custom(Arc::new(CosineSquared));
    let fluid = PairSpec {
        types: (0, 0),
        cutoff: 1.0,
        conservative: Conservative::Dpd { a: 25.0 },
        dissipation: Dissipation::Friction {
            gamma_par: 4.5,
            gamma_perp: 4.5,
            weight_par: weight.clone(),
            weight_perp: weight,
        },
    };
    let spec = ModelSpec {
        dimension: 3,
        kt: 1.0,
        number_density: 3.0,
        types: vec![ParticleType {
            name: "fluid".into(),
            mass: 1.0,
            inertia: Some(0.1),
        }],
        pairs: vec![fluid],
    };
    let model = match Model::new(&spec) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    let sim_box = SimBox::<D3>::new(Vect([6.0, 6.0, 6.0]), [true; 3]);
    let particles = random_particles(&model, &sim_box, &[648], 42);
    let settings = Settings {
        timestep: 0.01,
        integrator: Integrator::DpdVelocityVerlet { lambda: 0.5 },
        noise_form: NoiseForm::Projected,
        seed: 42,
    };
    let mut sim = Simulation::new(model, sim_box, particles, settings);
    if let Err(e) = sim.run(500) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
    let (mut t, mut tw, mut p) = (vec![], vec![], vec![]);
    for _ in 0..200 {
        if let Err(e) = sim.run(10) {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
        let th = sim.thermo();
        t.push(th.temperature);
        tw.push(th.spin_temperature);
        p.push(th.pressure);
    }
    let (t, tw, p) = (block_average(&t), block_average(&tw), block_average(&p));
    println!("weight: {}", CosineSquared.name());
    println!("temperature      {:.4} ± {:.4}", t.mean, t.stderr);
    println!("spin temperature {:.4} ± {:.4}", tw.mean, tw.stderr);
    println!("pressure         {:.3} ± {:.3}", p.mean, p.stderr);
}
