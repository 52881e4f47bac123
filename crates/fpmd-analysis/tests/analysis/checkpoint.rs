//! Every accumulator can be written half way, read back and continued: the result is
//! exactly that of the uninterrupted run.
use crate::Gen;
use fpmd_analysis::blocks::ScalarSeries;
use fpmd_analysis::correlation::{Autocorrelation, CorrelationSettings};
use fpmd_analysis::green_kubo::{GreenKubo, GreenKuboSettings, ShearComponents};
use fpmd_analysis::msd::Msd;
use fpmd_analysis::profile::{Masses, Profile, ProfileSample, ProfileSettings};
use fpmd_analysis::rdf::{Rdf, RdfSettings};
use fpmd_core::boundary::SimBox;
use fpmd_core::math::{Vect, D2};
use serde::{de::DeserializeOwned, Serialize};

fn resumed<T: Serialize + DeserializeOwned>(x: &T) -> T {
    serde_json::from_str(&serde_json::to_string(x).unwrap()).unwrap()
}

/// Run `feed` for `samples` steps on `fresh`, once straight and once with a
/// checkpoint before the first step and after `cut` steps; compare the finished
/// results (as JSON, so that NaN errors compare equal).
fn check<T, R, F>(fresh: T, samples: usize, cut: usize, mut feed: F, finish: impl Fn(&T) -> R)
where
    T: Serialize + DeserializeOwned + Clone,
    R: Serialize,
    F: FnMut(&mut T, usize),
{
    let mut straight = fresh.clone();
    for s in 0..samples {
        feed(&mut straight, s);
    }
    // Even an accumulator that has seen nothing is a valid checkpoint.
    let mut fresh = resumed(&fresh);
    for s in 0..cut {
        feed(&mut fresh, s);
    }
    let mut back = resumed(&fresh);
    for s in cut..samples {
        feed(&mut back, s);
    }
    let a = serde_json::to_string(&finish(&straight)).unwrap();
    let b = serde_json::to_string(&finish(&back)).unwrap();
    assert!(a == b, "resumed result differs");
}

#[test]
fn every_accumulator_resumes_exactly() {
    let n = 50;
    let mut gen = Gen::new(71);
    let samples = 700;
    // Pre-drawn data, so that both runs see the same samples.
    let data: Vec<Vec<Vect<2>>> = (0..samples)
        .map(|_| {
            (0..n)
                .map(|_| Vect([4.0 * gen.uniform(), 4.0 * gen.uniform()]))
                .collect()
        })
        .collect();
    let spins: Vec<Vect<1>> = (0..n).map(|i| Vect([i as f64 * 0.1])).collect();
    let sim_box = SimBox::<D2>::new(Vect([4.0, 4.0]), [true; 3]);
    let grid = CorrelationSettings {
        max_lag: 7,
        origin_every: 2,
        interval: 0.1,
    };

    let profile = Profile::<D2>::new(ProfileSettings {
        axis: 1,
        nbins: 5,
        stress: false,
    })
    .unwrap();
    check(
        profile,
        samples,
        333,
        |p, s| {
            p.sample(
                &sim_box,
                &ProfileSample {
                    positions: &data[s],
                    velocities: &data[(s + 1) % samples],
                    spins: &spins,
                    masses: Masses::Uniform(1.5),
                    stress: None,
                },
            )
        },
        |p| p.finish(),
    );
    let acf = Autocorrelation::<Vect<2>>::new(n, grid.clone()).unwrap();
    check(acf, samples, 301, |a, s| a.sample(&data[s]), |a| a.finish());
    let msd = Msd::<D2>::new(n, grid).unwrap();
    check(
        msd,
        samples,
        299,
        |m, s| m.sample(&data[s]),
        |m| m.finish().diffusion(None).unwrap(),
    );
    let gk = GreenKubo::<D2>::new(GreenKuboSettings {
        volume: 16.0,
        kt: 1.0,
        timestep: 0.01,
        sample_every: 1,
        max_lag: 9,
        components: ShearComponents::Traceless,
        includes_random_stress: true,
    })
    .unwrap();
    check(
        gk,
        samples,
        350,
        |g, s| {
            let (a, b) = (data[s][0][0], data[s][0][1]);
            g.sample(&[[a, b, 0.0], [b, -a, 0.0], [0.0; 3]]);
        },
        |g| g.finish(),
    );
    let rdf = Rdf::<D2>::new(
        RdfSettings {
            r_max: 1.5,
            nbins: 10,
            types: 1,
        },
        &sim_box,
    )
    .unwrap();
    check(rdf, 300, 129, |r, s| r.sample(&sim_box, &data[s], None), |r| r.finish());
    let series = ScalarSeries::new();
    check(series, samples, 257, |x, s| x.push(data[s][1][0]), |x| x.estimate());
}
