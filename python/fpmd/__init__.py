"""fpmd: Español's fluid particle model (FPM), DPD and transverse DPD, from Python.

The physics runs in Rust (the fpmd-core library of the ``fpmd`` command); this package
drives it from Python with numpy arrays::

    import fpmd
    sim = fpmd.Simulation.from_file("examples/fpm_2d.toml", seed=7)
    sim.run(1000)                      # 1000 time steps, GIL released, Ctrl-C safe
    x = sim.positions                  # (N, D) array in tag order
    t = sim.thermo()                   # thermo history: dict of arrays (thermo.csv columns)
    sim.save_checkpoint("runs/a/checkpoint")   # continue with `fpmd run --resume`

A configuration is the TOML schema of the ``fpmd`` command (docs/configuration.md of the fpmd repository), given
as a file, a string or a dict. The same configuration and seed give the same run, bit
for bit, as ``fpmd run CONFIG``.

Errors: ValueError for an invalid configuration or checkpoint, RuntimeError for a run
that blows up, OSError for files, each with the message the command line prints.
"""

try:
    from ._fpmd import (
        CONFIG_VERSION,
        Simulation,
        SimulationIterator,
        __version__,
        read_thermo,
        thermo_columns,
    )
except ModuleNotFoundError as e:  # pragma: no cover
    if e.name != __name__ + "._fpmd":
        raise
    raise ImportError(
        f"the native module fpmd._fpmd is missing beside {__file__}: this looks like the source folder "
        "python/fpmd, not the installed package. Install it (pip install ./python) and run from another "
        "folder than python/."
    ) from e

__all__ = [
    "CONFIG_VERSION",
    "Simulation",
    "SimulationIterator",
    "__version__",
    "read_thermo",
    "thermo_columns",
]
