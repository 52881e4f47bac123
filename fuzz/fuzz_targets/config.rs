//! Any text given as a configuration gives a configuration or an error, never a panic;
//! a small valid one also sets up its measurements, runs a few steps, samples them and
//! writes its report, so that what a configuration sizes (bins, lags) is exercised too.
#![no_main]
use fpmd_core::math::{Dim, D2, D3};
use fpmd_io::config::{Config, Resolved};
use fpmd_io::measure::Measurements;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(config) = Config::parse(text) else { return };
    // A valid configuration resolves, describes itself and round-trips.
    let resolved = config.resolve().expect("a parsed configuration resolves");
    let model = fpmd_core::model::Model::new(&resolved.model_spec).expect("a resolved model builds");
    let _ = model.describe(3);
    let _ = model.estimate_timestep(resolved.model_spec.number_density);
    let again = Config::parse(&config.to_toml()).expect("serialised configurations parse");
    assert_eq!(again, config);
    // Small systems and measurements only: the fuzzer must not spend its time simulating.
    let n: usize = resolved.counts.iter().sum();
    let measured: u64 = resolved
        .analysis
        .as_ref()
        .map_or(0, |a| a.memory_bytes(n, resolved.model_spec.dimension).iter().map(|(_, b)| b).sum());
    if n <= 300 && measured <= 64 << 20 {
        match resolved.model_spec.dimension {
            2 => steps::<D2>(&resolved),
            _ => steps::<D3>(&resolved),
        }
    }
});

/// Three steps with the measurements of the configuration, as a run takes them.
fn steps<D: Dim>(resolved: &Resolved) {
    let Ok(mut sim) = fpmd_io::setup::fresh::<D>(resolved) else { return };
    let measures = Measurements::<D>::new(resolved, 0, &sim);
    let mut measures = match measures {
        Ok(m) => m,
        Err(_) => return,
    };
    if let Some(m) = &measures {
        m.prepare(&mut sim);
    }
    for _ in 0..3 {
        // Every step computes the virial, as a step with a thermo row does.
        if sim.step_holding(true, false).is_err() {
            return;
        }
        let row = sim.thermo();
        if let Some(m) = measures.as_mut() {
            m.observe(&sim, Some(&row));
        }
    }
    if let Some(m) = &measures {
        let report = m.report();
        let _ = report.summary();
        let _ = report.lines();
        let state = m.state();
        let back = Measurements::<D>::restore(resolved, 0, &state).expect("a measurement state restores");
        assert_eq!(back.state(), state);
    }
}
