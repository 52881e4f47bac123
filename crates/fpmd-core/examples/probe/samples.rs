//! The number of samples a probe takes (`cache_probe`, `transfer_probe`): the first
//! argument, 20 if none is given.

/// `arg` as a number of samples, at least 1 (20 if `None`); a clear message and exit
/// code 2 otherwise.
pub fn samples(arg: Option<&String>) -> usize {
    match arg {
        None => 20,
        Some(s) => match s.parse::<usize>() {
            Ok(n) if n > 0 => n,
            _ => {
                eprintln!("error: SAMPLES = {s:?}: give a whole number of samples, at least 1");
                std::process::exit(2);
            }
        },
    }
}
