//! The memory check's estimate against the measured peak: the marginal bytes per
//! particle between two sizes of the same fluid, from the peak resident set that the
//! kernel reports for each run (`wait4`). The estimate must cover the peak (the check
//! must not let through a run that cannot fit) without being far above it (it must
//! not refuse one that fits).

#![cfg(target_os = "linux")]

use std::process::Command;

/// A short FPM run with spin (the largest state per particle) in a box of edge `l`;
/// its peak resident set in bytes.
fn peak(d: usize, l: f64) -> u64 {
    let dir = std::env::temp_dir().join(format!("fpmd-memory-{}-{d}-{l}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let lengths = vec![format!("{l:.1}"); d].join(", ");
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        format!(
            r#"version = 1
[system]
dimension = {d}
box = [{lengths}]
number_density = 3.0
kT = 1.0
seed = 1
[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1
[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = {{ kind = "dpd", a = 25.0 }}
dissipation = {{ kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }}
[integrator]
kind = "dpd-vv"
timestep = 0.01
[run]
steps = 3
thermo_every = 1
trajectory_every = 0
"#
        ),
    )
    .unwrap();
    let out = dir.join("run");
    #[allow(clippy::zombie_processes)] // waited for by wait4 below
    let child = Command::new(env!("CARGO_BIN_EXE_fpmd"))
        .args(["run", cfg.to_str().unwrap(), "--output", out.to_str().unwrap()])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut status = 0;
    // SAFETY: rusage is plain data that wait4 fills; the child is ours and not yet waited for.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let pid = unsafe { libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage) };
    assert_eq!(pid, child.id() as libc::pid_t, "wait4 failed");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "the run failed"
    );
    std::fs::remove_dir_all(&dir).unwrap();
    usage.ru_maxrss as u64 * 1024
}

#[test]
fn the_memory_estimate_tracks_the_measured_peak() {
    for (d, small, large) in [(3, 20.0, 40.0), (2, 160.0, 320.0)] {
        let count = |l: f64| (3.0 * f64::powi(l, d as i32)).round() as u64;
        let (n1, n2) = (count(small), count(large));
        let (p1, p2) = (peak(d, small), peak(d, large));
        let measured = (p2 as f64 - p1 as f64) / (n2 - n1) as f64;
        let estimated =
            (fpmd_io::config::memory_need(n2, d) - fpmd_io::config::memory_need(n1, d)) as f64 / (n2 - n1) as f64;
        eprintln!("{d}D: measured {measured:.0} bytes per particle, estimated {estimated:.0}");
        assert!(
            (1.0..1.4).contains(&(estimated / measured)),
            "{d}D: the estimate is {estimated:.0} bytes per particle, the measured peak {measured:.0}"
        );
    }
}
