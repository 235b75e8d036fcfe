"""DEM limit: splat SPH (one particle per primary) against LAMMPS `pair granular`
on the identical geometry.

splat writes `primaries.data` (LAMMPS atom_style sphere data file, with
velocities) and the contact/material constants in summary.json's plan
(src/output/lammps.rs, src/scene_sph.rs). LAMMPS reads that file and runs

  pair granular: hertz/material E e ν, damping coeff_restitution,
                 tangential linear_nohistory 0 0 (no friction), per type;
                 LAMMPS mixes type pairs as E* = 1/Σ(1−ν²)/E, as nano does;
  fix wall/gran: the same model; its modulus is set so that the wall contact
                 has nano's E* = 1/((1−ν_p²)/E_p + (1−ν_w²)/E_w);
  fix external:  the DMT pull-off −4πγR* on every touching pair and wall
                 contact (R* = a_i a_j/(a_i + a_j), R for a wall).

nano/src/contact.rs:  F = k a δ − η(e) √(m* k a) v_n − 4πγR*, k = 4/3 E*, a = √(R*δ).
LAMMPS hertz/material + coeff_restitution gives the first two terms exactly
(damping prefactor η √(m* F_n/δ) with F_n/δ = k a, the same η(e)); LAMMPS
refuses coeff_restitution (and tsuji) damping together with its own `dmt`
model, and `dmt` would put the pull-off inside F_n and hence inside the
damping, which nano does not; so the pull-off is added outside the pair
style, which makes the LAMMPS law identical to nano's term by term.
Both codes integrate with velocity Verlet and evaluate the damping with the
half-step velocity; LAMMPS runs at splat's mean time step.

Both outputs are measured by splatval.metrics on sphere clouds
(Cloud.from_spheres: each primary filled with lattice points), with the same
spacing, the same R0, the same surface z = 0 and at the same time.
"""
import math
import re
import time
from pathlib import Path

import numpy as np

from . import agglomerate as agg
from . import lammps_granular as lg
from . import splat_io, splat_runs
from .metrics import Cloud, all_metrics, interface_layer_thickness_interp_m, slab_fractions

REPO = Path(__file__).resolve().parents[2]
CASES = {"wall": REPO / "cases" / "verification" / "sph_wall_agglomerate_500.toml",
         "bed": REPO / "cases" / "seed" / "sph_sph_agglomerate_500.toml"}
DEM_SETS = {"wall": ["agglomerate.particles_across_primary=1"],
            "bed": ["agglomerate.particles_across_primary=1", "bed.particles_across_primary=1"]}


def _num(s):
    return float(s.split()[0])


def _props(s):
    """'z=0e0 rho=2.78e3 E=7.6e10 nu=0.33' -> dict of floats."""
    return {k: float(v) for k, v in re.findall(r"(\w+)=([-+0-9.eE]+)", s)}


def plan_constants(summary):
    p = summary["plan"]
    out = {"restitution": _num(p["contact_restitution"]),
           "surface_energy": _num(p["contact_surface_energy_j_m2"]),
           "materials": {int(k.split("_")[1]): _props(v) for k, v in p.items() if k.startswith("material_")},
           "surfaces": {k.split("_", 1)[1]: _props(v) for k, v in p.items() if k.startswith("surface_")}}
    return out


def run_splat(kind, velocity, out, extra=()):
    sets = [f'agglomerate.velocity="{velocity} m/s"'] + DEM_SETS[kind] + list(extra)
    s, wall, d = splat_runs.run(CASES[kind], out, sets)
    if s.get("status") != "complete":
        raise RuntimeError(f"splat {kind} {velocity} m/s: {s.get('status')}: {s.get('reason')}")
    return s, wall, Path(d)


# ---------------------------------------------------------------- cohesion
def pairs_within(x, cut):
    """All pairs (i < j) closer than `cut`, by a cell list (cells of size cut)."""
    c = np.floor(x / cut).astype(np.int64)
    c -= c.min(0)
    dims = c.max(0) + 3
    key = ((c[:, 0] + 1) * dims[1] + (c[:, 1] + 1)) * dims[2] + (c[:, 2] + 1)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    I, J = [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                nk = key + (dx * dims[1] + dy) * dims[2] + dz
                lo = np.searchsorted(ks, nk, "left")
                hi = np.searchsorted(ks, nk, "right")
                cnt = hi - lo
                tot = int(cnt.sum())
                if tot == 0:
                    continue
                i = np.repeat(np.arange(len(x)), cnt)
                start = np.repeat(lo - np.concatenate([[0], np.cumsum(cnt)[:-1]]), cnt)
                j = order[start + np.arange(tot)]
                m = i < j
                I.append(i[m]); J.append(j[m])
    I = np.concatenate(I) if I else np.zeros(0, int)
    J = np.concatenate(J) if J else np.zeros(0, int)
    d = np.linalg.norm(x[I] - x[J], axis=1)
    k = d < cut
    return I[k], J[k]


class Cohesion:
    """DMT pull-off for LAMMPS `fix external pf/callback`: −4πγR* along the
    line of centres of every overlapping pair; −4πγR towards each plane
    z = z_w (particles above it) the particle touches. Candidate pairs are
    kept in a Verlet list with a skin, rebuilt when anything moved half of it."""

    def __init__(self, gamma, radius_by_tag, planes, skin):
        self.g, self.r, self.planes, self.skin = gamma, radius_by_tag, planes, skin
        self.x_ref = None
        self.calls = 0

    def __call__(self, caller, step, nlocal, tag, x, f):
        self.calls += 1
        x = np.asarray(x)[:nlocal]
        r = self.r[np.asarray(tag)[:nlocal]]
        f[:] = 0.0
        if self.g == 0.0:
            return
        if (self.x_ref is None or len(self.x_ref) != nlocal
                or np.max(np.sum((x - self.x_ref) ** 2, 1)) > (0.5 * self.skin) ** 2):
            i, j = pairs_within(x, 2.0 * r.max() + self.skin)
            d = np.linalg.norm(x[i] - x[j], axis=1)
            k = d < r[i] + r[j] + self.skin
            self.pairs = (i[k], j[k])
            self.x_ref = x.copy()
        i, j = self.pairs
        d = x[i] - x[j]
        dist = np.sqrt((d * d).sum(1))
        rs = r[i] + r[j]
        t = dist < rs
        if np.any(t):
            i, j, d, dist, rs = i[t], j[t], d[t], dist[t], rs[t]
            reff = r[i] * r[j] / rs
            fc = (4.0 * math.pi * self.g * reff / dist)[:, None] * d  # on i, towards j
            n = len(x)
            for a in range(3):
                f[:, a] += np.bincount(j, fc[:, a], n) - np.bincount(i, fc[:, a], n)
        for z_w in self.planes:
            t = (x[:, 2] - z_w < r) & (x[:, 2] > z_w - r)
            f[t, 2] -= 4.0 * math.pi * self.g * r[t]


# ---------------------------------------------------------------- LAMMPS
def _hertz(E, e, nu):
    return (f"hertz/material {E:.12e} {e:.12e} {nu:.12e} damping coeff_restitution "
            "tangential linear_nohistory 0 0")


def _wall_youngs(p, w):
    """LAMMPS mixes a wall with the wall model's own E, ν as E/(2(1−ν²)); with
    the particle's ν the wall E that gives nano's E*(particle, wall) is this."""
    es = 1.0 / ((1 - p["nu"] ** 2) / p["E"] + (1 - w["nu"] ** 2) / w["E"])
    return 2.0 * (1 - p["nu"] ** 2) * es


def run_lammps(run_dir, out, dt, end_time, frames=6, cohesion=True):
    """LAMMPS on splat's primaries.data with splat's constants (summary.json
    plan). Returns a dict with the final dump frame, timings and counts."""
    run_dir = Path(run_dir)
    k = plan_constants(splat_io.read_summary(run_dir))
    if not cohesion:
        k["surface_energy"] = 0.0
    return run_lammps_data(run_dir / "primaries.data", k, out, dt, int(round(end_time / dt)), frames)


def run_lammps_data(data, k, out, dt, steps, frames=6, extra=()):
    """LAMMPS granular on an atom_style sphere data file (type t has material
    k['materials'][t-1]) with the planes k['surfaces'] (z, E, nu)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    e, gam, mats = k["restitution"], k["surface_energy"], k["materials"]
    sph = agg.read_data(data)
    ntypes = int(re.search(r"(\d+)\s+atom types", Path(data).read_text()).group(1))
    types = list(range(1, ntypes + 1))
    every = max(1, steps // frames)
    dump = out / "dump.txt"
    lmp = lg.new_lammps(out / "log.lammps")
    rmax = 0.5 * float(sph.diameters.max())
    cmds = ["units si", "atom_style sphere", "dimension 3", "boundary m m m", "newton off",
            "comm_modify vel yes", "atom_modify map array sort 0 0", f"read_data {data}",
            "pair_style granular"]
    for t in types:
        m = mats[t - 1]
        cmds.append(f"pair_coeff {t} {t} {_hertz(m['E'], e, m['nu'])}")
    for t in types:
        cmds.append(f"group t{t} type {t}")
    cmds += [f"neighbor {0.2 * rmax:.6e} bin", "neigh_modify delay 0 every 1 check yes",
             "fix nve all nve/sphere", f"timestep {dt:.12e}"] + list(extra)
    planes = []
    for name, s in k["surfaces"].items():
        planes.append(s["z"])
        for t in types:  # one wall fix per type: nano's E* pairs the wall with each material
            Ew = _wall_youngs(mats[t - 1], s)
            cmds.append(f"fix w_{name}_{t} t{t} wall/gran granular "
                        f"{_hertz(Ew, e, mats[t - 1]['nu'])} zplane {s['z']:.12e} NULL")
    cmds += [f"dump d all custom {every} {dump} id type radius mass x y z vx vy vz",
             "dump_modify d sort id format float %.12e", "thermo_style custom step time atoms ke",
             f"thermo {every}"]
    t0 = time.time()
    for c in cmds:
        lmp.command(c)
    coh = None
    if gam > 0:
        r_by_tag = np.zeros(int(sph.ids.max()) + 1)
        r_by_tag[sph.ids] = 0.5 * sph.diameters
        coh = Cohesion(gam, r_by_tag, planes, skin=0.2 * rmax)
        lmp.command("fix coh all external pf/callback 1 1")
        lmp.set_fix_external_callback("coh", coh, None)
    lmp.command(f"run {steps}")
    wall_s = time.time() - t0
    natoms = lmp.get_natoms()
    lmp.close()
    fr = lg.read_dump(dump)
    return {"frame": fr[-1], "frames_time": [f["step"] * dt for f in fr], "dt": dt, "steps": steps,
            "end_time": steps * dt, "wall_s": wall_s, "atoms": natoms, "cohesion": gam,
            "cohesion_calls": coh.calls if coh else 0, "dump": str(dump)}


def nano_contact_ode(m1, r1, m2, r2, es, e, gamma, v, wall=False, nsteps=20000):
    """Head-on impact under nano's law (nano/src/contact.rs), integrated with
    velocity Verlet (damping at the half-step velocity, as both codes do).
    Body 2 is a wall when `wall` (R* = r1, m* = m1). Returns the final
    relative separation velocity (positive = apart) or 0 if they stick."""
    if wall:
        reff, meff = r1, m1
    else:
        reff, meff = r1 * r2 / (r1 + r2), m1 * m2 / (m1 + m2)
    le = math.log(e)
    eta = -math.sqrt(1.5) * 2 * math.sqrt(5 / 6) * le / math.sqrt(math.pi**2 + le**2)
    tc = 2.87 * (meff**2 / (reff * es**2 * v)) ** 0.2
    dt = 3 * tc / nsteps
    d, u = 0.0, v  # overlap and closing speed; one relative coordinate
    k = 4.0 / 3.0 * es

    def acc(d, u):
        if d <= 0:
            return 0.0
        ka = k * math.sqrt(reff * d)
        return -(ka * d + eta * math.sqrt(meff * ka) * u - 4 * math.pi * gamma * reff) / meff

    a = acc(d, u)
    for _ in range(nsteps):
        uh = u + 0.5 * dt * a
        d += dt * uh
        a = acc(d, uh)
        u = uh + 0.5 * dt * a
        if d < 0 and u < 0:
            return -u
    return 0.0


# ---------------------------------------------------------------- metrics
def sphere_cloud(x, r, body, mass, v, primary, h):
    dens = mass / (4.0 / 3.0 * math.pi * r**3)
    return Cloud.from_spheres(x, r, body, dens, v, primary=primary, h=h)


def splat_cloud(run_dir, h, frame=-1):
    fr = splat_io.read_frame(Path(run_dir) / "fields.h5", frame)
    p = fr["particles"]
    c = sphere_cloud(fr["coords"], p["radius"], p["body"].astype(int), p["mass"], fr["velocity"],
                     p["primary"].astype(int) + 1_000_000 * p["body"].astype(int), h)
    return c, fr["time"]


def lammps_cloud(frame, h):
    return sphere_cloud(np.stack([frame["x"], frame["y"], frame["z"]], 1), frame["radius"],
                        frame["type"].astype(int) - 1, frame["mass"],
                        np.stack([frame["vx"], frame["vy"], frame["vz"]], 1),
                        frame["id"].astype(int), h)


def measure(cloud, r0, spacing, kind):
    m = all_metrics(cloud, 0.0, r0, spacing)
    if kind == "wall":
        m["interface_layer_thickness_m"] = float("nan")
        m["interface_layer_thickness_interp_m"] = float("nan")
    else:
        m["interface_layer_thickness_interp_m"] = interface_layer_thickness_interp_m(cloud, 0.0, spacing)
    return m


def scene(kind, velocity, work, spacing=1e-6, r0=10e-6, lammps_dt_factor=1.0, cohesion=True,
          splat_extra=(), tag=""):
    """One scene at one velocity: splat, then LAMMPS on splat's primaries.
    Returns splat and LAMMPS metrics plus run facts."""
    work = Path(work)
    s, s_wall, d = run_splat(kind, velocity, work / f"dem_{kind}_{velocity}{tag}_splat", splat_extra)
    c_s, t_end = splat_cloud(d, spacing / 2)
    dt = t_end / s["cost"]["steps"] * lammps_dt_factor
    L = run_lammps(d, work / f"dem_{kind}_{velocity}{tag}_lammps", dt, t_end, cohesion=cohesion)
    c_l = lammps_cloud(L["frame"], spacing / 2)
    ms, ml = measure(c_s, r0, spacing, kind), measure(c_l, r0, spacing, kind)
    res = {"kind": kind, "velocity": velocity, "splat": ms, "lammps": ml,
           "splat_summary_metrics": s.get("metrics", {}),
           "splat_run": {"dir": str(d), "steps": s["cost"]["steps"], "wall_s": s_wall,
                         "end_time": t_end, "particles": s["cost"]["elements"]},
           "lammps_run": {k: v for k, v in L.items() if k != "frame"},
           "constants": plan_constants(s)}
    if kind == "bed":
        for who, cl in (("splat", c_s), ("lammps", c_l)):
            sf = slab_fractions(cl, 0.0, spacing)
            below = [v for kk, v in sf.items() if kk < 0]
            res[f"{who}_slab_peak"] = (max((v[0] for v in below), default=0.0),
                                      max((v[1] for v in below), default=0.0))
            res[f"{who}_slabs"] = {kk: v for kk, v in sf.items() if max(v) > 0.05 and min(v) > 0.02}
    print(f"  DEM {kind} {velocity} m/s: splat " + _fmtm(ms) + " | LAMMPS " + _fmtm(ml)
          + f"  (splat {s['cost']['steps']} steps {s_wall:.1f} s; LAMMPS dt {dt:.3e} s, "
          f"{L['steps']} steps {L['wall_s']:.1f} s)", flush=True)
    return res


def _fmtm(m):
    short = {"area_ratio": "area", "interface_layer_thickness_m": "layer(slabs)",
             "interface_layer_thickness_interp_m": "layer", "splash_fraction": "splash"}
    return ", ".join(f"{short.get(k, k)} {v:.4g}" for k, v in m.items())


def history(splat_dir, lammps_dir, kind, spacing=1e-6, r0=10e-6):
    """Both codes' metrics at every output frame (sampling-time sensitivity)."""
    frames = lg.read_dump(Path(lammps_dir) / "dump.txt")
    with __import__("h5py").File(Path(splat_dir) / "fields.h5", "r") as h5:
        n = len(splat_io.frame_names(h5))
    rows = []
    for k in range(min(n, len(frames))):
        cs, t = splat_cloud(splat_dir, spacing / 2, k)
        rows.append({"t_splat": t, "step_lammps": frames[k]["step"],
                     "splat": measure(cs, r0, spacing, kind),
                     "lammps": measure(lammps_cloud(frames[k], spacing / 2), r0, spacing, kind)})
    return rows


def resolved(kind, velocity, dem_work, out, spacing=1e-6, r0=10e-6):
    """splat with resolved primaries (the case's particles across a primary)
    against the LAMMPS DEM run of the same scene and velocity. splat is
    measured on its SPH particles as points (volume m/ρ), the DEM spheres
    filled with lattice points."""
    from .splat_io import sph_cloud

    sets = [f'agglomerate.velocity="{velocity} m/s"']
    s, wall, d = splat_runs.run(CASES[kind], Path(out) / f"res_{kind}_{velocity}", sets)
    row = {"kind": kind, "velocity": velocity, "status": s.get("status"), "reason": s.get("reason"),
           "particles": s["cost"]["elements"], "steps": s["cost"]["steps"], "wall_s": wall,
           "plan_across": s["plan"].get("particles_per_primary")}
    if s.get("status") != "complete":
        return row
    cl = sph_cloud(Path(d) / "fields.h5")
    row["splat"] = measure(cl, r0, spacing, kind)
    row["splat_summary_metrics"] = s.get("metrics", {})
    fr = lg.read_dump(Path(dem_work) / f"dem_{kind}_{velocity}_lammps" / "dump.txt")[-1]
    row["lammps_dem"] = measure(lammps_cloud(fr, spacing / 2), r0, spacing, kind)
    print(f"  resolved {kind} {velocity} m/s ({row['plan_across']}): splat " + _fmtm(row["splat"])
          + " | LAMMPS DEM " + _fmtm(row["lammps_dem"]) + f"  ({row['particles']} particles, {wall:.0f} s)",
          flush=True)
    return row


METRIC_KEYS = ("area_ratio", "interface_layer_thickness_m", "interface_layer_thickness_interp_m",
               "splash_fraction")


def ensemble(kind, velocity, work, spacing=1e-6, cfls=(0.1,), splat_extra=(), cohesion=True):
    """The scene as an ensemble: one splat run per CFL number and LAMMPS on
    each run's primaries at that run's mean step. The impacts are chaotic (the
    two codes' trajectories part after ~20 ns, and either code against itself
    when only its step changes), so the metrics are compared as ensemble
    means; the members' spread is kept. The first member is the reference run
    (its folders keep the plain names)."""
    members = []
    for k, cfl in enumerate(cfls):
        tag = "" if k == 0 else f"_cfl{cfl:g}"
        members.append(scene(kind, velocity, work, spacing, splat_extra=[f"sph.cfl={cfl:g}"] + list(splat_extra),
                             tag=tag, cohesion=cohesion))
        members[-1]["cfl"] = cfl
    res = dict(members[0])
    for who in ("splat", "lammps"):
        res[who] = {key: float(np.mean([m[who][key] for m in members])) for key in METRIC_KEYS}
        res[f"{who}_range"] = {key: (float(np.min([m[who][key] for m in members])),
                                     float(np.max([m[who][key] for m in members]))) for key in METRIC_KEYS}
    res["members"] = [{"cfl": m["cfl"], "splat": m["splat"], "lammps": m["lammps"],
                       "steps": m["splat_run"]["steps"], "dt": m["lammps_run"]["dt"],
                       "splat_wall_s": m["splat_run"]["wall_s"], "lammps_wall_s": m["lammps_run"]["wall_s"]}
                      for m in members]
    if len(members) > 1:
        print(f"  DEM {kind} {velocity} m/s, mean of {len(members)}: splat " + _fmtm(res["splat"])
              + " | LAMMPS " + _fmtm(res["lammps"]), flush=True)
    return res


def divergence(splat_dir, lammps_dir):
    """Per output frame: rms and max distance between the same primary in the
    two codes, and both kinetic energies (primaries.data ids follow splat's
    (body, primary) order)."""
    import h5py

    frames = lg.read_dump(Path(lammps_dir) / "dump.txt")
    rows = []
    with h5py.File(Path(splat_dir) / "fields.h5", "r") as h5:
        p = h5["particles"]
        body, prim, mass = p["body"][:], p["primary"][:], p["mass"][:]
        keys = sorted(set(zip(body.tolist(), prim.tolist())))
        idx = {k: i + 1 for i, k in enumerate(keys)}
        order = np.argsort([idx[(b, q)] for b, q in zip(body.tolist(), prim.tolist())])
        for name, f in zip(splat_io.frame_names(h5), frames):
            g = h5["frames"][name]
            x, v = g["coords"][:][order], g["velocity"][:][order]
            xl = np.stack([f["x"], f["y"], f["z"]], 1)
            vl = np.stack([f["vx"], f["vy"], f["vz"]], 1)
            dx = np.linalg.norm(x - xl, axis=1)
            rows.append({"t": float(g.attrs["time"]), "rms_dx": float(np.sqrt((dx**2).mean())),
                         "max_dx": float(dx.max()),
                         "ke_splat": float(0.5 * (mass[order] * (v**2).sum(1)).sum()),
                         "ke_lammps": float(0.5 * (f["mass"] * (vl**2).sum(1)).sum())})
    return rows
