"""LAMMPS `pair granular` scenes for the DEM limit of splat's agglomerate model.

The contact law between primaries is Hertz (`hertz/material E e ν`, damping
`coeff_restitution`, no friction: `tangential linear_nohistory 0 0`), or with a
surface energy γ > 0 the DMT law (`dmt E η ν γ`). LAMMPS accepts neither
coeff_restitution nor tsuji damping with a cohesive model, so with γ > 0 the
damping is `mass_velocity` with η chosen to equal splat's
η(e)·√(m* k a) at the elastic Hertz peak overlap of the mean primary at the
impact speed (an approximation: splat's damping grows with √a).
nano/src/contact.rs documents that splat's contact is the same law.

Scenes, from a LAMMPS data file (atom_style sphere, type 1 = particle (Fe),
type 2 = substrate bed (Al)):
  (a) "wall": the agglomerate (type 1 only) against a flat Al wall at z = 0
      (`fix wall/gran` with the same granular model; its modulus is set so that
      the wall contact has the Fe–Al effective modulus E*);
  (b) "bed": the agglomerate into the granular Al bed (type 2) whose top is at
      z = 0, resting on a wall at its bottom.
Dumps `id type radius x y z vx vy vz`.
"""
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import agglomerate as agg
from .metrics import Cloud, all_metrics


@dataclass
class Material:
    youngs: float
    poisson: float
    density: float


@dataclass
class GranularScene:
    data: str
    kind: str = "wall"  # "wall" or "bed"
    velocity: float = 500.0
    particle: Material = None
    substrate: Material = None
    restitution: float = 0.5
    surface_energy: float = 0.0
    gap: float = 0.05e-6
    end_time: float = None  # default: 3 agglomerate diameters of travel
    frames: int = 10
    out: str = "."
    extra: dict = field(default_factory=dict)


def e_star(a: Material, b: Material):
    return 1.0 / ((1 - a.poisson**2) / a.youngs + (1 - b.poisson**2) / b.youngs)


def hertz_contact_time(m_eff, r_eff, es, v):
    """Duration of an elastic Hertz impact (Johnson 1985): 2.87 (m*²/(R* E*² v))^(1/5)."""
    return 2.87 * (m_eff**2 / (r_eff * es**2 * max(v, 1e-9))) ** 0.2


def hertz_max_overlap(m_eff, r_eff, es, v):
    """Elastic Hertz approach at rest: (15 m* v² / (16 E* √R*))^(2/5)."""
    return (15.0 * m_eff * v**2 / (16.0 * es * math.sqrt(r_eff))) ** 0.4


def new_lammps(log):
    from lammps import lammps

    return lammps(cmdargs=["-log", str(log), "-screen", "none", "-nocite"])


def restitution_eta(e):
    """splat's (nano/src/contact.rs) damping prefactor for restitution e."""
    le = math.log(e)
    return -math.sqrt(1.5) * 2.0 * math.sqrt(5.0 / 6.0) * le / math.sqrt(math.pi**2 + le**2)


def dmt_mass_velocity_eta(e, m_eff, r_eff, es, v):
    """η_n0 for LAMMPS `damping mass_velocity` (F = -η_n0 m* v_n) that equals
    η(e) √(m* k a) v_n at the elastic Hertz peak overlap (k a = 4/3 E* √(R* δ))."""
    d = hertz_max_overlap(m_eff, r_eff, es, v)
    ka = 4.0 / 3.0 * es * math.sqrt(r_eff * d)
    return restitution_eta(e) * math.sqrt(ka / m_eff)


def _normal_model(mat: Material, e, gamma, eta=None):
    if gamma > 0:
        return (f"dmt {mat.youngs:.6e} {eta:.6e} {mat.poisson} {gamma:.6e} damping mass_velocity "
                "tangential linear_nohistory 0 0")
    return (f"hertz/material {mat.youngs:.6e} {e} {mat.poisson} damping coeff_restitution "
            "tangential linear_nohistory 0 0")


def _wall_material(p: Material, s: Material):
    """LAMMPS mixes a granular wall as if it were the particle's own material
    (E_mix = E / (2(1-ν²))); choose E so that the mix equals the Fe–Al E*."""
    es = e_star(p, s)
    return Material(2.0 * (1 - p.poisson**2) * es, p.poisson, s.density)


def read_dump(path):
    """Frames of a text dump written with `id type radius x y z vx vy vz`."""
    frames = []
    with open(path) as f:
        lines = f.read().splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            cols = lines[i + 8].split()[2:]
            a = np.array([[float(v) for v in l.split()] for l in lines[i + 9:i + 9 + n]])
            order = np.argsort(a[:, cols.index("id")])
            frames.append({"step": step, **{c: a[order, k] for k, c in enumerate(cols)}})
            i += 9 + n
        else:
            i += 1
    return frames


def dump_cloud(frame, densities, h):
    """A dump frame as a metrics.Cloud (type 1 → body 0, type 2 → body 1)."""
    t = frame["type"].astype(int)
    dens = np.array([densities[k] for k in t])
    x = np.stack([frame["x"], frame["y"], frame["z"]], 1)
    v = np.stack([frame["vx"], frame["vy"], frame["vz"]], 1)
    return Cloud.from_spheres(x, frame["radius"], t - 1, dens, v,
                              primary=frame["id"].astype(int), h=h)


def run_scene(sc: GranularScene):
    """Run one scene; returns dict with the dump path, timings and the
    agglomerate's initial radius / lowest point used for the metrics."""
    out = Path(sc.out)
    out.mkdir(parents=True, exist_ok=True)
    sph = agg.read_data(sc.data)
    part = sph.types == 1
    if sc.kind == "wall":
        sph = sph.select(part)
        part = sph.types == 1
    elif not np.any(~part):
        raise ValueError(f"{sc.data}: scene 'bed' needs type-2 (bed) atoms")
    xp, rp = sph.positions[part], 0.5 * sph.diameters[part]
    centre = xp.mean(0)
    r0 = float(np.max(np.linalg.norm(xp - centre, axis=1) + rp))
    if sc.kind == "bed":
        xb, rb = sph.positions[~part], 0.5 * sph.diameters[~part]
        surface = float((xb[:, 2] + rb).max())
        bottom = float((xb[:, 2] - rb).min())
        bed_centre = xb[:, :2].mean(0)
    else:
        surface, bottom, bed_centre = 0.0, None, np.zeros(2)
    # place the agglomerate `gap` above the surface, on the axis of the bed
    shift = np.array([bed_centre[0] - centre[0], bed_centre[1] - centre[1],
                      surface + sc.gap - float((xp[:, 2] - rp).min())])
    pm, sm = sc.particle, sc.substrate
    rmin = float(rp.min())
    mmin = pm.density * 4 / 3 * math.pi * rmin**3
    es_ps = e_star(pm, sm)
    tc = hertz_contact_time(0.5 * mmin, 0.5 * rmin, es_ps, sc.velocity)
    if sc.kind == "bed":
        rbm = float(rb.min())
        mb = sm.density * 4 / 3 * math.pi * rbm**3
        tc = min(tc, hertz_contact_time(0.5 * mb, 0.5 * rbm, e_star(sm, sm), sc.velocity))
    dt = tc / 40.0
    rmean = float(rp.mean())
    mmean = pm.density * 4 / 3 * math.pi * rmean**3
    eta = (dmt_mass_velocity_eta(sc.restitution, 0.5 * mmean, 0.5 * rmean, es_ps, sc.velocity)
           if sc.surface_energy > 0 else None)
    end = sc.end_time if sc.end_time else 3.0 * 2 * r0 / sc.velocity
    steps = int(math.ceil(end / dt))
    every = max(1, steps // sc.frames)
    dump = out / "dump.txt"
    lmp = new_lammps(out / "log.lammps")
    span = 4.0 * r0
    cmds = [
        "units si", "atom_style sphere", "dimension 3", "boundary m m m",
        "newton off", "comm_modify vel yes", "atom_modify map array",
        f"read_data {sc.data}",
        "group agg type 1", "group bed type 2",
    ]
    if sc.kind == "wall":
        cmds.append("delete_atoms group bed")
    cmds += [
        f"displace_atoms agg move {shift[0]:.9e} {shift[1]:.9e} {shift[2]:.9e} units box",
        f"velocity agg set 0 0 {-sc.velocity} units box",
        "pair_style granular",
        f"pair_coeff 1 1 {_normal_model(pm, sc.restitution, sc.surface_energy, eta)}",
        f"pair_coeff 2 2 {_normal_model(sm, sc.restitution, sc.surface_energy, eta)}",
        f"neighbor {0.5 * rmin:.6e} bin", "neigh_modify delay 0 every 1 check yes",
        "fix nve all nve/sphere",
        f"timestep {dt:.6e}",
        f"dump d all custom {every} {dump} id type radius x y z vx vy vz",
        "dump_modify d sort id format float %.9e",
        "thermo_style custom step time atoms ke", f"thermo {every}",
    ]
    if sc.kind == "wall":
        wm = _wall_material(pm, sm)
        cmds.append(f"fix wall agg wall/gran granular "
                    f"{_normal_model(wm, sc.restitution, sc.surface_energy, eta)} zplane {surface} NULL")
    else:
        cmds.append(f"fix floor all wall/gran granular "
                    f"{_normal_model(sm, sc.restitution, sc.surface_energy, eta)} zplane {bottom} NULL")
    t0 = time.time()
    for c in cmds:
        lmp.command(c)
    lmp.command(f"run {steps}")
    wall_s = time.time() - t0
    natoms = lmp.get_natoms()
    lmp.close()
    return {"dump": str(dump), "r0": r0, "surface_z": surface, "dt": dt, "steps": steps,
            "end_time": steps * dt, "wall_s": wall_s, "atoms": natoms,
            "ns_per_atom_step": 1e9 * wall_s / max(1, natoms * steps)}


def scene_metrics(sc: GranularScene, res, spacing):
    frames = read_dump(res["dump"])
    dens = {1: sc.particle.density, 2: sc.substrate.density}
    cloud = dump_cloud(frames[-1], dens, h=spacing / 2)
    m = all_metrics(cloud, res["surface_z"], res["r0"], spacing)
    if sc.kind == "wall":
        m["interface_layer_thickness_m"] = float("nan")  # no substrate material
    return m


def single_sphere_wall(radius, velocity, particle, substrate, restitution, out):
    """A single sphere dropped on the wall. Returns the realised restitution
    (rebound / impact speed), the largest approach δ and the analytic Hertz
    values, plus the sphere's final state for the metrics pipeline."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data = out / "one.data"
    s = agg.Spheres(np.array([1]), np.array([1]), np.array([2 * radius]),
                    np.array([particle.density]), np.array([[0.0, 0.0, radius + 1e-3 * radius]]))
    agg.write_data(data, s, margin=4 * radius)
    m = particle.density * 4 / 3 * math.pi * radius**3
    es = e_star(particle, substrate)
    tc = hertz_contact_time(m, radius, es, velocity)
    dt = tc / 400.0
    lmp = new_lammps(out / "log.lammps")
    wm = _wall_material(particle, substrate)
    for c in ["units si", "atom_style sphere", "atom_modify map array", "boundary m m m", "newton off",
              "comm_modify vel yes", f"read_data {data}",
              "pair_style granular",
              f"pair_coeff * * {_normal_model(particle, restitution, 0.0)}",
              f"fix wall all wall/gran granular {_normal_model(wm, restitution, 0.0)} zplane 0 NULL",
              "fix nve all nve/sphere", f"timestep {dt:.6e}",
              f"velocity all set 0 0 {-velocity} units box",
              "variable z equal z[1]", "variable vz equal vz[1]",
              "thermo_style custom step v_z v_vz", "thermo 1000000"]:
        lmp.command(c)
    zmin = np.inf
    nsteps = int(3 * tc / dt)
    for _ in range(nsteps // 10):
        lmp.command("run 10 pre no post no")
        zmin = min(zmin, lmp.extract_variable("z"))
    vz = lmp.extract_variable("vz")
    z = lmp.extract_variable("z")
    lmp.close()
    return {"restitution": vz / velocity, "max_overlap": radius - zmin,
            "hertz_max_overlap_elastic": hertz_max_overlap(m, radius, es, velocity),
            "z": z, "vz": vz, "contact_time_s": tc}
