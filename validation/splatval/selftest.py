"""Self-tests of metrics.py on synthetic configurations with known answers,
plus the LAMMPS granular set-up against Hertz theory and the dump → metrics
round trip. `python -m splatval.selftest` prints each number with its
tolerance and exits non-zero on a failure."""
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from . import agglomerate as agg
from . import metrics as M


def _row(name, got, want, tol, rel=True):
    err = abs(got - want) / abs(want) if rel and want != 0 else abs(got - want)
    return {"name": name, "got": got, "want": want, "tol": tol, "rel": rel,
            "err": err, "pass": bool(err <= tol)}


def _lattice_disc(radius, z0, z1, s, body, primary0=0):
    """Points on a lattice of spacing s filling a disc of `radius` between z0 and z1."""
    n = int(math.ceil(radius / s)) + 1
    g = (np.arange(-n, n) + 0.5) * s
    zz = np.arange(z0 + 0.5 * s, z1, s)
    X, Y, Z = np.meshgrid(g, g, zz, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    x = x[np.hypot(x[:, 0], x[:, 1]) <= radius]
    k = len(x)
    return M.Cloud(x, np.full(k, s**3), np.full(k, body), primary0 + np.arange(k),
                   np.full(k, 7850 * s**3), np.zeros((k, 3)))


def _cat(*cl):
    return M.Cloud(*(np.concatenate([getattr(c, f) for c in cl]) for f in
                     ("positions", "volume", "body", "primary", "mass", "velocity")))


def metric_tests():
    rows = []
    s, r0 = 0.1e-6, 2e-6
    # 1. a flat disc of radius 1.6 R0 on the surface: A/A0 = 2.56
    disc = _lattice_disc(1.6 * r0, 0.0, s, s, 0)
    rows.append(_row("area_ratio: flat disc 1.6 R0", M.area_ratio(disc, 0.0, r0, s), 2.56, 0.02))
    # 2. a lattice-filled sphere resting on the surface: the material within one
    #    spacing of the surface is a disc of radius √(2 R s − s²) (+ cell staircase)
    sph = M.Cloud.from_spheres([[0, 0, r0]], [r0], [0], 7850.0, [[0, 0, 0]], h=s / 4)
    want = (2 * r0 * s - s**2) / r0**2
    rows.append(_row("area_ratio: resting sphere (cap disc, cell staircase ~s/rho)",
                     M.area_ratio(sph, 0.0, r0, s), want, 0.2))
    # 2b. a cell-aligned square plate 2 µm x 2 µm: exactly L² / (π R0²)
    g = (np.arange(20) + 0.5) * s
    X, Y = np.meshgrid(g, g, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), np.full(X.size, 0.3 * s)], 1)
    sq = M.Cloud(x, np.full(len(x), s**3), np.zeros(len(x), int), np.arange(len(x)),
                 np.ones(len(x)), np.zeros((len(x), 3)))
    rows.append(_row("area_ratio: cell-aligned square plate", M.area_ratio(sq, 0.0, r0, s),
                     (20 * s) ** 2 / (math.pi * r0**2), 1e-12))
    # 3. sphere filling conserves volume and mass and keeps the centre
    vol = sph.volume.sum()
    rows.append(_row("from_spheres: volume", vol, 4 / 3 * math.pi * r0**3, 1e-12))
    com = (sph.mass[:, None] * sph.positions).sum(0) / sph.mass.sum()
    rows.append(_row("from_spheres: centre z", com[2], r0, 1e-9))
    # 4. interface layer: substrate fills z < 0, particle fills -0.3 µm < z < 0.5 µm
    #    over the same footprint; both fractions are 1 in the 3 slabs below 0
    sub = _lattice_disc(1.0e-6, -1.0e-6, 0.0, s, 1, primary0=10**6)
    par = _lattice_disc(1.0e-6, -0.3e-6, 0.5e-6, s, 0)
    rows.append(_row("interface layer: 0.3 um overlap", M.interface_layer_thickness_m(
        _cat(sub, par), 0.0, s), 0.3e-6, 1e-9))
    # 5. same, but the particle occupies only 5 % of the overlap slabs: no layer
    part5 = par.positions[:, 2] < 0
    ix = np.round(par.positions[:, 0] / s - 0.5).astype(int)
    iy = np.round(par.positions[:, 1] / s - 0.5).astype(int)
    keep = ~part5 | ((ix + 7 * iy) % 20 == 0)
    thin = M.Cloud(*(getattr(par, f)[keep] for f in ("positions", "volume", "body", "primary", "mass", "velocity")))
    rows.append(_row("interface layer: 5 % mixing is below 10 %", M.interface_layer_thickness_m(
        _cat(sub, thin), 0.0, s), 0.0, 1e-12, rel=False))
    # 6. splash: 10 equal primaries, 3 on top fly off at 100 m/s, 1 sits 3 R0 above, 1 slow (30 m/s)
    c = np.zeros((10, 3))
    v = np.zeros((10, 3))
    v[:3, 2] = 100.0
    c[:3, 2] = 1e-6
    c[3, 2] = 3 * r0
    v[4, 2] = 30.0
    cl = M.Cloud.from_spheres(c, np.full(10, 0.2e-6), np.zeros(10, int), 7850.0, v, h=0.05e-6)
    rows.append(_row("splash fraction: 4 of 10", M.splash_fraction(cl, 0.0, r0), 0.4, 1e-12))
    # 7. splash weights by mass: one big primary (8x mass) rebounds among 8 small
    rr = np.array([0.4e-6] + [0.2e-6] * 8)
    v = np.zeros((9, 3))
    v[0, 2] = 200.0
    c = np.zeros((9, 3))
    c[0, 2] = 1e-6
    cl = M.Cloud.from_spheres(c, rr, np.zeros(9, int), 7850.0, v, h=0.05e-6)
    rows.append(_row("splash fraction: mass-weighted 0.5", M.splash_fraction(cl, 0.0, r0), 0.5, 1e-12))
    # 8. a deposit that bounces off as a whole is not splash: all 10 primaries
    #    move up at 80 m/s, the 2 on top at 140 m/s (60 m/s faster: splash)
    c = np.zeros((10, 3))
    c[:, 2] = np.arange(10) * 0.4e-6
    v = np.zeros((10, 3))
    v[:, 2] = 80.0
    v[8:, 2] = 140.0
    cl = M.Cloud.from_spheres(c, np.full(10, 0.2e-6), np.zeros(10, int), 7850.0, v, h=0.05e-6)
    rows.append(_row("rebound velocity: lowest quarter 80 m/s", M.rebound_velocity(cl), 80.0, 1e-9))
    rows.append(_row("splash fraction: rebounding deposit 0.2", M.splash_fraction(cl, 0.0, r0), 0.2, 1e-12))
    rows += sph_reader_test()
    # interpolated 10 % rule: cell-aligned square blocks, particle z in [-1, 1] µm,
    # substrate z in [-3, 0] µm, slabs of 0.5 µm: both fractions are 1 in the two
    # slabs of the 1 µm overlap and 0 next to them, so the linear interpolation
    # between slab centres adds 0.9 of a slab on each side: (1 + 2 · 0.9) · 0.5 µm.
    sl = 0.5e-6
    g = (np.arange(-8, 8) + 0.5) * sl / 2

    def block(z0, z1, body):
        zz = np.arange(z0 + sl / 4, z1, sl / 2)
        X, Y, Z = np.meshgrid(g, g, zz, indexing="ij")
        x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
        k = len(x)
        return M.Cloud(x, np.full(k, (sl / 2) ** 3), np.full(k, body), np.arange(k),
                       np.full(k, (sl / 2) ** 3), np.zeros((k, 3)))

    two = _cat(block(-1e-6, 1e-6, 0), block(-3e-6, 0.0, 1))
    rows.append(_row("interface layer, interpolated 10 % crossings: sharp 1 µm overlap",
                     M.interface_layer_thickness_interp_m(two, 0.0, sl), 2.8 * sl, 1e-9))
    rows.append(_row("interface layer, slab count: same blocks", M.interface_layer_thickness_m(two, 0.0, sl),
                     1e-6, 1e-9))
    return rows


def sph_reader_test():
    """Write a splat SPH fields.h5 in the planned layout (/particles/{mass, body,
    primary, radius}, /frames/NNNNNN/{coords, velocity, density, ...}) and check
    that splat_io.sph_cloud + metrics give what the in-memory cloud gives."""
    import h5py

    from . import splat_io

    s, r0 = 0.1e-6, 2e-6
    sub = _lattice_disc(1.0e-6, -1.0e-6, 0.0, s, 1, primary0=10**6)
    par = _lattice_disc(1.0e-6, -0.3e-6, 0.5e-6, s, 0)
    c = _cat(sub, par)
    c.velocity[c.body == 0, 2] = np.where(c.primary[c.body == 0] % 4 == 0, 100.0, -10.0)
    d = tempfile.mkdtemp(prefix="splatval_h5_")
    with h5py.File(f"{d}/fields.h5", "w") as h5:
        p = h5.create_group("particles")
        p["mass"], p["body"], p["primary"] = c.mass, c.body.astype(np.uint32), c.primary.astype(np.uint32)
        p["radius"] = np.full(len(c), 0.05e-6)
        for k, t in enumerate((0.0, 1e-9)):
            g = h5.create_group(f"frames/{k:06d}")
            g.attrs["time"], g.attrs["step"] = t, k
            g["coords"], g["velocity"] = c.positions, c.velocity
            g["density"] = c.mass / c.volume
            for f in ("eps_p", "temperature", "damage", "pressure", "von_mises"):
                g[f] = np.zeros(len(c))
    h = splat_io.sph_cloud(f"{d}/fields.h5")
    want = M.all_metrics(c, 0.0, r0, s)
    got = M.all_metrics(h, 0.0, r0, s)
    return [_row(f"splat SPH fields.h5 reader: {k}", got[k], want[k], 1e-12, rel=False) for k in want]


def lammps_tests(workdir=None):
    """Hertz theory for one sphere on the wall (checks the wall/gran modulus
    mixing and the restitution damping), and the dump → Cloud round trip."""
    from . import lammps_granular as lg
    from . import materials as mt

    workdir = workdir or tempfile.mkdtemp(prefix="splatval_")
    fe, al = mt.granular("paper.fe"), mt.granular("paper.al2024")
    rows = []
    r = lg.single_sphere_wall(1e-6, 500.0, fe, al, 1.0, f"{workdir}/one_e1")
    rows.append(_row("LAMMPS Hertz wall: max overlap vs (15 m v^2/16E*sqrtR)^(2/5)",
                     r["max_overlap"], r["hertz_max_overlap_elastic"], 0.01))
    rows.append(_row("LAMMPS Hertz wall: restitution e=1", r["restitution"], 1.0, 1e-3))
    r = lg.single_sphere_wall(1e-6, 500.0, fe, al, 0.5, f"{workdir}/one_e05")
    rows.append(_row("LAMMPS Hertz wall: restitution e=0.5", r["restitution"], 0.5, 0.01))
    # the rebounding sphere (250 m/s up) is splashed; area ratio from the dump cloud
    cl = M.Cloud.from_spheres([[0, 0, r["z"]]], [1e-6], [0], fe.density, [[0, 0, r["vz"]]], h=0.1e-6)
    rows.append(_row("metrics on LAMMPS state: rebounding sphere splashes", M.splash_fraction(cl, 0.0, 1e-6), 1.0, 1e-12))
    # round trip: data file -> LAMMPS run 0 -> dump -> Cloud equals data file -> Cloud
    a = agg.agglomerate(seed=3, envelope_diameter=6e-6, iterations=3000)
    data = f"{workdir}/rt.data"
    agg.write_data(data, a)
    lmp = lg.new_lammps(f"{workdir}/rt.log")
    for cmd in ["units si", "atom_style sphere", "boundary m m m", f"read_data {data}",
                f"write_dump all custom {workdir}/rt.dump id type radius x y z vx vy vz modify sort id format float %.12e"]:
        lmp.command(cmd)
    lmp.close()
    fr = lg.read_dump(f"{workdir}/rt.dump")[0]
    c1 = lg.dump_cloud(fr, {1: 7850.0, 2: 2780.0}, h=0.25e-6)
    c2 = M.Cloud.from_spheres(a.positions, 0.5 * a.diameters, a.types - 1, a.densities,
                              np.zeros((len(a), 3)), primary=a.ids, h=0.25e-6)
    zs = float((a.positions[:, 2] - 0.5 * a.diameters).min())
    ar1, ar2 = M.area_ratio(c1, zs, 3e-6, 0.5e-6), M.area_ratio(c2, zs, 3e-6, 0.5e-6)
    rows.append(_row("data -> LAMMPS dump -> metrics round trip (area ratio)", ar1, ar2, 1e-9))
    rows.append(_row("data -> LAMMPS dump -> mass", c1.mass.sum(), c2.mass.sum(), 1e-9))
    return rows


def dem_law_tests(workdir=None):
    """The LAMMPS set-up of splatval.dem_limit (hertz/material + coeff_restitution
    + fix external DMT pull-off, wall modulus mapping) against nano's contact
    law (nano/src/contact.rs) integrated directly: rebound speeds with
    cohesion, for a sphere on a wall and a Fe–Al pair of unequal radii."""
    from . import dem_limit as dl
    from . import materials as mt

    workdir = workdir or tempfile.mkdtemp(prefix="splatval_")
    Path(workdir).mkdir(parents=True, exist_ok=True)
    fe, al = mt.load("paper.fe"), mt.load("paper.al2024")
    mats = {0: {"E": fe["youngs"], "nu": fe["poisson"], "rho": fe["density"]},
            1: {"E": al["youngs"], "nu": al["poisson"], "rho": al["density"]}}
    rows = []
    gamma, e = 1.0, 0.5

    def es(a, b):
        return 1.0 / ((1 - a["nu"] ** 2) / a["E"] + (1 - b["nu"] ** 2) / b["E"])

    def mass(m, r):
        return m["rho"] * 4.0 / 3.0 * math.pi * r**3

    # (a) Fe sphere, r = 1 µm, onto an Al wall at 20 m/s: the pull-off takes a
    # large share of the rebound energy at this speed.
    r1, v = 1e-6, 20.0
    k = {"restitution": e, "surface_energy": gamma, "materials": mats,
         "surfaces": {"wall": {"z": 0.0, **mats[1]}}}
    want = dl.nano_contact_ode(mass(mats[0], r1), r1, 0, 0, es(mats[0], mats[1]), e, gamma, v, wall=True)
    want0 = dl.nano_contact_ode(mass(mats[0], r1), r1, 0, 0, es(mats[0], mats[1]), e, 0.0, v, wall=True)
    data = f"{workdir}/coh_wall.data"
    agg.write_data(data, agg.Spheres(np.array([1]), np.array([1]), np.array([2 * r1]),
                                     np.array([mats[0]["rho"]]), np.array([[0, 0, r1 * 1.0001]])),
                   margin=4 * r1)
    tc = 2.87 * (mass(mats[0], r1) ** 2 / (r1 * es(mats[0], mats[1]) ** 2 * v)) ** 0.2
    L = dl.run_lammps_data(data, k, f"{workdir}/coh_wall", tc / 2000, 6000, frames=1,
                           extra=[f"velocity t1 set 0 0 {-v} units box"])
    rows.append(_row(f"LAMMPS = nano law: Fe sphere on Al wall, γ 1 J/m², 20 m/s, rebound m/s "
                     f"(without γ {want0:.4g})", float(L["frame"]["vz"][0]), want, 2e-3))
    # (b) Fe (r 1 µm) onto a free Al sphere (r 0.7 µm) at 50 m/s: pair mixing of E*, R*, m*.
    r2, v = 0.7e-6, 50.0
    k = {"restitution": e, "surface_energy": gamma, "materials": mats, "surfaces": {}}
    m1, m2 = mass(mats[0], r1), mass(mats[1], r2)
    want = dl.nano_contact_ode(m1, r1, m2, r2, es(mats[0], mats[1]), e, gamma, v)
    data = f"{workdir}/coh_pair.data"
    agg.write_data(data, agg.Spheres(np.array([1, 2]), np.array([1, 2]), np.array([2 * r1, 2 * r2]),
                                     np.array([mats[0]["rho"], mats[1]["rho"]]),
                                     np.array([[0, 0, (r1 + r2) * 1.0001], [0, 0, 0]])), margin=4 * r1)
    meff, reff = m1 * m2 / (m1 + m2), r1 * r2 / (r1 + r2)
    tc = 2.87 * (meff**2 / (reff * es(mats[0], mats[1]) ** 2 * v)) ** 0.2
    L = dl.run_lammps_data(data, k, f"{workdir}/coh_pair", tc / 2000, 6000, frames=1,
                           extra=[f"velocity t1 set 0 0 {-v} units box"])
    fr = L["frame"]
    rows.append(_row("LAMMPS = nano law: Fe–Al pair (R 1, 0.7 µm), γ 1 J/m², 50 m/s, separation m/s",
                     float(fr["vz"][0] - fr["vz"][1]), want, 2e-3))
    return rows


def print_rows(rows):
    for r in rows:
        kind = "rel" if r["rel"] else "abs"
        print(f"  [{'PASS' if r['pass'] else 'FAIL'}] {r['name']}: got {r['got']:.6g}, "
              f"want {r['want']:.6g}, {kind} err {r['err']:.2e} (tol {r['tol']:g})")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    rows = metric_tests()
    if "--no-lammps" not in argv:
        rows += lammps_tests() + dem_law_tests()
    print_rows(rows)
    bad = [r for r in rows if not r["pass"]]
    print(f"selftest: {len(rows) - len(bad)} passed, {len(bad)} failed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
