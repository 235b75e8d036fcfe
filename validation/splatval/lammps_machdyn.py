"""LAMMPS MACHDYN (`smd/tlsph`) reference for splat's FE impact: a Johnson–Cook
Fe sphere on an Al 2024 block.

Materials come from splat's own library (cases/materials/paper.toml): elastic
constants, density, JC strength (A, B, n, C, ε̇0, Tm, m) and the shock EOS
(c0, s, Γ0). LAMMPS's tlsph JC has the thermal-softening factor commented out,
so compare with splat run with `solver.thermal_softening=false`.
Contact between the bodies is `smd/hertz` (contact radius l0/2, scale 1, so
the bodies touch when their particles are one spacing apart).

Metrics, from particle centres: flattening ratio (max lateral radius of Fe +
l0/2) / (the same for the undeformed sphere), and crater depth by
metrics.crater_floor_depth (initial top minus the highest Al centre left in the
central column of radius D0/8), the definition also applied to splat's nodes.
"""
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import materials
from .lammps_granular import new_lammps
from .metrics import crater_floor_depth


@dataclass
class MachdynCase:
    velocity: float = 500.0
    diameter: float = 20e-6
    spacing: float = 1.25e-6  # l0; 16 particles across the sphere
    half_width: float = 20e-6
    depth: float = 20e-6
    gap: float = 0.05e-6
    end_time: float = 50e-9
    kernel_factor: float = 2.01  # kernel diameter / l0 (support = sum of radii)
    q1: float = 0.56
    q2: float = 0.0
    hourglass: float = 10.0
    dt_safety: float = 0.1
    update_threshold: float = None  # *UPDATE_CONSTANT, m; None = never update
    particle: str = "paper.fe"
    substrate: str = "paper.al2024"
    out: str = "."


def _coeff(t, m, case):
    s, e = m["strength"], m["eos"]
    return (f"pair_coeff {t} {t} smd/tlsph *COMMON {m['density']} {m['youngs']:.6e} "
            f"{m['poisson']:.6f} {case.q1} {case.q2} {case.hourglass} {m['specific_heat']} "
            f"*JOHNSON_COOK {s['a']:.6e} {s['b']:.6e} {s['n']} {s['c']} {s['eps_dot0']} "
            f"{s['t_ref']} {s['t_melt']} {s['m']} "
            f"*EOS_SHOCK {e['c0']} {e['s1']} {e['gamma0']} *END")


class _quiet_stdout:
    """MACHDYN prints banners with C printf; send fd 1 to a file meanwhile."""

    def __init__(self, path):
        self.path = path

    def __enter__(self):
        import os
        import sys

        sys.stdout.flush()
        self.saved = os.dup(1)
        self.f = open(self.path, "a")
        os.dup2(self.f.fileno(), 1)

    def __exit__(self, *exc):
        import os

        os.dup2(self.saved, 1)
        os.close(self.saved)
        self.f.close()


def run(case: MachdynCase):
    out = Path(case.out)
    out.mkdir(parents=True, exist_ok=True)
    with _quiet_stdout(out / "stdout.txt"):
        return _run(case)


def _run(case: MachdynCase):
    out = Path(case.out)
    out.mkdir(parents=True, exist_ok=True)
    fe, al = materials.load(case.particle), materials.load(case.substrate)
    l0 = case.spacing
    R = 0.5 * case.diameter
    W, H = case.half_width, case.depth
    lmp = new_lammps(out / "log.lammps")
    upd = f"*UPDATE_CONSTANT {case.update_threshold:.6e} " if case.update_threshold else ""
    cmds = [
        "units si", "dimension 3", "boundary m m m", "atom_style smd",
        "comm_modify vel yes", "newton off", "atom_modify map array",
        f"neighbor {case.kernel_factor * l0:.6e} bin", "neigh_modify every 5 delay 0 check yes",
        f"lattice sc {l0:.6e}",
        f"region box block {-W - 2*l0:.6e} {W + 2*l0:.6e} {-W - 2*l0:.6e} {W + 2*l0:.6e} "
        f"{-H - 2*l0:.6e} {2*R + 4*l0:.6e} units box",
        "create_box 2 box",
        # lattice points at (i+1/2) l0: the block top layer sits at z = -l0/2
        f"lattice sc {l0:.6e} origin 0.5 0.5 0.5",
        f"region sub block {-W:.6e} {W:.6e} {-W:.6e} {W:.6e} {-H:.6e} 0 units box",
        f"region ball sphere 0 0 {R + l0:.6e} {R:.6e} units box",
        "create_atoms 2 region sub", "create_atoms 1 region ball",
        "group fe type 1", "group al type 2", "group tlsph type 1 2",
        f"set group all volume {l0**3:.6e}",
        f"set type 1 smd/mass/density {fe['density']}",
        f"set type 2 smd/mass/density {al['density']}",
        f"set group all diameter {case.kernel_factor * l0:.6e}",
        f"set group all smd/contact/radius {0.5 * l0:.6e}",
        "set type 1 mol 1", "set type 2 mol 2",
    ]
    for c in cmds:
        lmp.command(c)
    x = lmp.numpy.extract_atom("x")
    t = lmp.numpy.extract_atom("type")
    nloc = lmp.extract_global("nlocal")
    x, t = np.array(x[:nloc]), np.array(t[:nloc])
    top_al = x[t == 2, 2].max()
    low_fe = x[t == 1, 2].min()
    dz = top_al + l0 + case.gap - low_fe
    z_bottom = x[t == 2, 2].min()
    for c in [
        f"displace_atoms fe move 0 0 {dz:.9e} units box",
        f"region bottom block INF INF INF INF INF {z_bottom + 0.5 * l0:.6e} units box",
        "group bottom region bottom",
        f"velocity fe set 0 0 {-case.velocity} units box",
        f"pair_style hybrid/overlay smd/tlsph {upd}smd/hertz 1.0",
        _coeff(1, fe, case).replace("smd/tlsph", "smd/tlsph", 1),
        _coeff(2, al, case),
        f"pair_coeff 1 2 smd/hertz {fe['youngs']:.6e}",
        "fix int tlsph smd/integrate_tlsph",
        f"fix dtfix tlsph smd/adjust_dt {case.dt_safety}",
        "fix hold bottom smd/setvel 0 0 0",
        "compute eps all smd/plastic/strain",
        "compute nn all smd/tlsph/num/neighs",
        "variable time equal time",
        "thermo_style custom step time dt atoms ke", "thermo 100",
        "timestep 1e-12", "run 0",
        f"write_dump all custom {out/'dump_0.txt'} id type x y z vx vy vz c_eps c_nn modify sort id",
    ]:
        lmp.command(c)
    t0 = time.time()
    steps = 0
    while lmp.extract_variable("time") < case.end_time:
        lmp.command("run 100 pre no post no")
        steps += 100
    wall = time.time() - t0
    lmp.command(f"write_dump all custom {out/'dump_end.txt'} id type x y z vx vy vz c_eps c_nn modify sort id")
    natoms = lmp.get_natoms()
    tend = lmp.extract_variable("time")
    lmp.close()
    from .lammps_granular import read_dump

    f0 = read_dump(out / "dump_0.txt")[0]
    f1 = read_dump(out / "dump_end.txt")[0]
    fe1 = f1["type"] == 1
    al0 = f0["type"] == 2
    fe0 = f0["type"] == 1
    rlat = np.hypot(f1["x"][fe1], f1["y"][fe1])
    rlat0 = np.hypot(f0["x"][fe0], f0["y"][fe0])
    al1 = f1["type"] == 2
    crater = crater_floor_depth(f0["z"][al0].max(), np.hypot(f1["x"][al1], f1["y"][al1]),
                                f1["z"][al1], case.diameter / 8)
    top = al0 & (np.abs(f0["z"] - f0["z"][al0].max()) < 0.25 * l0)
    zf = f1["z"][fe1]
    return {
        "velocity": case.velocity, "spacing": l0, "atoms": natoms, "steps": steps,
        "end_time": tend, "wall_s": wall,
        "ns_per_particle_step": 1e9 * wall / (natoms * steps),
        # the staircase sphere's outer radius: outermost centre + l0/2, scaled so
        # that the undeformed sphere gives exactly 1
        "flattening_ratio": (rlat.max() + 0.5 * l0) / (rlat0.max() + 0.5 * l0),
        "flattening_ratio_centres": 2.0 * rlat.max() / case.diameter,
        "crater_depth_m": crater,
        "crater_depth_top_layer_m": float(np.max(f0["z"][top] - f1["z"][top])),
        "compression_ratio": 1.0 - (zf.max() - zf.min() + l0) / case.diameter,
        "max_plastic_strain": float(f1["c_eps"][fe1].max()),
        "mean_plastic_strain": float(f1["c_eps"][fe1].mean()),
        "mean_neighbours": float(f0["c_nn"].mean()),
        "rebound_velocity_m_s": float(f1["vz"][fe1].mean()),
    }
