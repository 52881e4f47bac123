//! Any bytes given as a checkpoint give a state or an error, never a panic.
#![no_main]
use fpmd_core::math::{D2, D3};
use fpmd_io::measure::Measurements;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Raw files test the header checks; sealed ones get past the checksum and test
    // the decoding of the state itself.
    check(data);
    check(&fpmd_io::checkpoint::seal(data));
});

fn check(data: &[u8]) {
    let Ok(ck) = fpmd_io::checkpoint::decode(data) else {
        return;
    };
    let _ = ck.snapshot::<D2>();
    let _ = ck.snapshot::<D3>();
    // Small configurations only: the fuzzer must not spend its time simulating.
    if let Ok(config) = fpmd_io::config::Config::parse(&ck.config) {
        if let Ok(resolved) = config.resolve() {
            if resolved.counts.iter().sum::<usize>() <= 2000 {
                let _ = match resolved.model_spec.dimension {
                    2 => fpmd_io::setup::from_checkpoint::<D2>(&resolved, &ck).map(|_| ()),
                    _ => fpmd_io::setup::from_checkpoint::<D3>(&resolved, &ck).map(|_| ()),
                };
                // The measurement state is decoded defensively too.
                if fpmd_io::measure::wanted(&resolved) {
                    let _ = match resolved.model_spec.dimension {
                        2 => Measurements::<D2>::restore(&resolved, 0, &ck.measurements).map(|_| ()),
                        _ => Measurements::<D3>::restore(&resolved, 0, &ck.measurements).map(|_| ()),
                    };
                }
            }
        }
    }
}
