//! Any bytes given as a checkpoint give a state or an error, never a panic; and a
//! resume into a folder of outputs (any bytes too) continues only the outputs that the
//! checkpoint's run wrote, cutting nothing otherwise.
//!
//! The input is read both ways: whole, as a checkpoint (raw and sealed); and as a
//! little-endian u32 length k, a checkpoint payload of k bytes (sealed here) and the
//! bytes of thermo.csv and the trajectory, each behind its own u32 length (`fuzz/seed.sh`
//! makes such an input from a real run).
#![no_main]
use fpmd_core::math::{D2, D3};
use fpmd_io::checkpoint::Checkpoint;
use fpmd_io::measure::Measurements;
use fpmd_io::outputs::{check_prefix, AppendFile};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Raw files test the header checks; sealed ones get past the checksum and test
    // the decoding of the state itself.
    check(data);
    check(&fpmd_io::checkpoint::seal(data));
    if let Some([payload, thermo, trajectory]) = split(data) {
        if let Ok(ck) = fpmd_io::checkpoint::decode(&fpmd_io::checkpoint::seal(payload)) {
            resume_outputs(&ck, thermo, trajectory);
        }
    }
});

/// Three pieces, each behind its u32 length (the last takes the rest).
fn split(data: &[u8]) -> Option<[&[u8]; 3]> {
    let mut rest = data;
    let mut pieces = [&data[..0]; 2];
    for piece in pieces.iter_mut() {
        let k = u32::from_le_bytes(rest.get(..4)?.try_into().ok()?) as usize;
        let body = &rest[4..];
        let k = k.min(body.len());
        *piece = &body[..k];
        rest = &body[k..];
    }
    Some([pieces[0], pieces[1], rest])
}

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

/// Resume into a folder of these outputs: a file is cut only after its prefix checked
/// out, and then holds exactly that prefix.
fn resume_outputs(ck: &Checkpoint, thermo: &[u8], trajectory: &[u8]) {
    let dir = std::env::temp_dir().join(format!("fpmd-fuzz-resume-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let o = &ck.offsets;
    for (name, bytes, len, expected) in [
        ("thermo.csv", thermo, o.thermo, o.thermo_fingerprint),
        ("trajectory.xyz", trajectory, o.trajectory, o.trajectory_fingerprint),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, bytes).expect("the fuzz folder is writable");
        match check_prefix(&path, len, expected, &dir.join("checkpoint")) {
            Err(_) => assert_eq!(std::fs::read(&path).unwrap(), bytes, "{name} was touched"),
            Ok(at) => {
                assert!(len <= bytes.len() as u64);
                let out = AppendFile::resume(path.clone(), len, at).expect("a checked prefix is cut");
                assert_eq!(out.len(), len);
                drop(out);
                assert_eq!(std::fs::read(&path).unwrap(), &bytes[..len as usize]);
                if let Some(x) = expected {
                    assert_eq!(fpmd_io::checkpoint::fingerprint(&bytes[..len as usize]), x);
                }
            }
        }
    }
}
