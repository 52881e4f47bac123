"""The same run from Python and from the command line: do they take the same time?

    python python/bench_compare.py [--config examples/groot_warren.toml] [--steps 400] [--repeat 5]

Runs `fpmd run CONFIG --steps S` and `Simulation.from_file(CONFIG).run(S)` alternately,
`--repeat` times each (trajectory output off, the same threads), checks that both end
in the same state, and prints the median wall times (each including set-up: reading
the configuration, the initial state and forces). The command also writes thermo.csv,
checkpoints and summary.json; Python only records the thermo rows in memory.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
# This script sits beside the source folder fpmd/, which lacks the compiled module:
# import the installed package instead.
sys.path = [p for p in sys.path if Path(p or ".").resolve() != HERE]
import fpmd  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=REPO / "examples" / "groot_warren.toml")
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--threads", type=int, default=None, help="default: all cores")
    ap.add_argument(
        "--fpmd",
        type=Path,
        default=Path(os.environ.get("FPMD_BIN", REPO / "target" / "release" / "fpmd")),
        help="the fpmd command (default: $FPMD_BIN or target/release/fpmd)",
    )
    args = ap.parse_args()
    if not args.fpmd.is_file():
        sys.exit(f"{args.fpmd} not found: build it with `cargo build --release -p fpmd`, or pass --fpmd")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        text = args.config.read_text()
        sim0 = fpmd.Simulation.from_toml(text)
        cfg = sim0.config
        cfg["run"]["trajectory_every"] = 0
        cfg["run"]["equilibration"] = 0
        config = tmp / "bench.toml"
        config.write_text(fpmd.Simulation.from_dict(cfg).config_toml)
        threads = args.threads or sim0.threads
        cli_times, py_times, cli_cpu, py_cpu = [], [], [], []
        for k in range(args.repeat):
            out = tmp / f"cli{k}"
            cmd = [str(args.fpmd), "run", str(config), "--steps", str(args.steps), "--output", str(out)]
            cmd += ["--threads", str(threads)]
            c0 = children_cpu()
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True)
            cli_times.append(time.perf_counter() - t0)
            cli_cpu.append(children_cpu() - c0)

            c0 = time.process_time()
            t0 = time.perf_counter()
            sim = fpmd.Simulation.from_file(config, threads=threads)
            sim.run(args.steps)
            py_times.append(time.perf_counter() - t0)
            py_cpu.append(time.process_time() - c0)

            ref = fpmd.Simulation.load_checkpoint(out / "checkpoint")
            same = np.array_equal(ref.positions, sim.positions) and np.array_equal(ref.velocities, sim.velocities)
            if not same:
                sys.exit("the two runs differ: the Python module and the command were built from different sources?")

    med = statistics.median
    spread = lambda xs: (max(xs) - min(xs)) / med(xs)  # noqa: E731
    print(
        f"{'configuration':<20} {'particles':>9} {'steps':>6} {'threads':>7} | {'wall s: command':>15} {'Python':>7} "
        f"{'ratio':>6} | {'CPU s: command':>14} {'Python':>7} {'ratio':>6}"
    )
    print(
        f"{args.config.name:<20} {len(sim0):>9} {args.steps:>6} {threads:>7} | {med(cli_times):>15.3f} "
        f"{med(py_times):>7.3f} {med(py_times) / med(cli_times):>6.3f} | {med(cli_cpu):>14.3f} {med(py_cpu):>7.3f} "
        f"{med(py_cpu) / med(cli_cpu):>6.3f}"
    )
    print(
        f"(medians of {args.repeat} alternating runs; spread (max - min)/median of the wall times: command "
        f"{spread(cli_times):.0%}, Python {spread(py_times):.0%}; final states identical. CPU time (user + sys) "
        f"is the fairer figure on a machine busy with other work; check `uptime`.)"
    )


def children_cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


if __name__ == "__main__":
    main()
