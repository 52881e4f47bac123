//! Any text given as a configuration gives a configuration or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(config) = fpmd_io::config::Config::parse(text) {
            // A valid configuration resolves, describes itself and round-trips.
            let resolved = config.resolve().expect("a parsed configuration resolves");
            let model = fpmd_core::model::Model::new(&resolved.model_spec).expect("a resolved model builds");
            let _ = model.describe(3);
            let _ = model.estimate_timestep(resolved.model_spec.number_density);
            let again = fpmd_io::config::Config::parse(&config.to_toml()).expect("serialised configurations parse");
            assert_eq!(again, config);
        }
    }
});
