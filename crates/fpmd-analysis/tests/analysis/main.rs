//! Known-answer tests of the analysis crate on synthetic data with fixed seeds.

mod checkpoint;
mod correlation;
mod fit;
mod green_kubo;
mod msd;
mod plot;
mod profile;
mod rdf;

use fpmd_analysis::Estimate;
use fpmd_core::rng::{Rng, Stream};

/// Sequential normals and uniforms from the core's counter-based generator.
pub struct Gen {
    rng: Rng,
    counter: u64,
    normals: Vec<f64>,
    uniforms: Vec<f64>,
}

impl Gen {
    pub fn new(seed: u64) -> Self {
        Gen {
            rng: Rng::new(seed, Stream::InitialVelocities),
            counter: 0,
            normals: Vec::new(),
            uniforms: Vec::new(),
        }
    }

    pub fn normal(&mut self) -> f64 {
        if self.normals.is_empty() {
            self.counter += 1;
            self.normals.extend(self.rng.particle_normals(self.counter, 0, 0, 0));
        }
        self.normals.pop().unwrap()
    }

    pub fn uniform(&mut self) -> f64 {
        if self.uniforms.is_empty() {
            self.counter += 1;
            self.uniforms.extend(self.rng.particle_uniforms(self.counter, 1, 0, 0));
        }
        self.uniforms.pop().unwrap()
    }
}

/// `|x - expected| < 4σ`, with a message.
pub fn within_4_sigma(what: &str, e: Estimate, expected: f64) {
    assert!(e.stderr.is_finite() && e.stderr > 0.0, "{what}: no error bar ({e:?})");
    let z = (e.mean - expected) / e.stderr;
    assert!(
        z.abs() < 4.0,
        "{what}: {} ± {} vs {expected} ({z:.2} σ)",
        e.mean,
        e.stderr
    );
}
