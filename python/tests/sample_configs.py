"""Small configurations for the tests (in the TOML schema of the fpmd command)."""

# 3D Groot-Warren DPD with frozen spins: 6^3 * 3 = 648 particles.
DPD_3D = """\
version = 1

[system]
dimension = 3
box = [6.0, 6.0, 6.0]
number_density = 3.0
kT = 1.0
seed = 1

[[types]]
name = "fluid"
mass = 1.0
inertia = "frozen"

[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 0.0, s_par = 2.0 }

[integrator]
kind = "dpd-vv"
timestep = 0.04

[run]
steps = 200
thermo_every = 10
trajectory_every = 50
"""

# 2D fluid particle model in the paper's noise-amplitude form, with spins, the D x D
# Wiener matrix and a Groot-Warren lambda != 1/2 (velocity prediction).
FPM_2D = """\
version = 1

[system]
dimension = 2
box = [10.0, 10.0]
number_density = 4.0
kT = 1.0
seed = 3

[[types]]
name = "fluid"
mass = 1.0
inertia = 0.1

[[pairs]]
types = ["fluid", "fluid"]
cutoff = 1.0
conservative = { kind = "dpd", a = 18.0 }
dissipation = { kind = "noise", sigma = 3.0, a_tilde = { amplitude = 1.0, s = 1.0 }, b_tilde = { amplitude = 1.0, s = 1.0 }, c_tilde = { amplitude = 0.5, s = 1.0 } }

[integrator]
kind = "dpd-vv"
timestep = 0.01
lambda = 0.65
noise = "matrix"

[run]
steps = 200
thermo_every = 10
"""

# 3D two-type mixture with spins (transverse friction), pair-split integrator.
MIXTURE_3D = """\
version = 1

[system]
dimension = 3
box = [5.0, 5.0, 5.0]
number_density = 3.0
kT = 1.0
seed = 5

[[types]]
name = "solvent"
mass = 1.0
inertia = 0.1

[[types]]
name = "solute"
mass = 4.0
inertia = 0.8
fraction = 0.2

[[pairs]]
types = ["solvent", "solvent"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }

[[pairs]]
types = ["solvent", "solute"]
cutoff = 1.0
conservative = { kind = "dpd", a = 30.0 }
dissipation = { kind = "friction", gamma_par = 6.0, gamma_perp = 3.0 }

[[pairs]]
types = ["solute", "solute"]
cutoff = 1.0
conservative = { kind = "dpd", a = 25.0 }
dissipation = { kind = "friction", gamma_par = 4.5, gamma_perp = 4.5 }

[integrator]
kind = "pair-split"
timestep = 0.02

[run]
steps = 100
thermo_every = 5
checkpoint_every = 50
"""

CONFIGS = {"dpd_3d": DPD_3D, "fpm_2d": FPM_2D, "mixture_3d": MIXTURE_3D}


def write_config(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path
