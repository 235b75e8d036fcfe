"""validation/run entry point: `python -m splatval.main --quick|--full`.

Runs the self-tests, the seed FE sweep (Figs 3–5, Table 4), the LAMMPS MACHDYN
reference against splat FE, and the LAMMPS granular (DEM-limit) scenes, then
writes report/README.md (+ PNGs). Exits 1 when a tolerance fails."""
import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from . import dem_limit as dem
from . import lammps_machdyn as md
from . import report, selftest, splat_runs

HERE = Path(__file__).resolve().parents[1]

PROFILES = {
    # CI: checks that are meaningful and pass; no seed figures (report in work/quick/report).
    "quick": {
        "seed_velocities": [], "coarse": True,
        "machdyn_velocities": [300], "machdyn_spacing": 2.0e-6,
        "dem_velocities": [500], "dem_diagnostics": False,
        "dem_cfls": {"wall": [0.1, 0.08, 0.12], "bed": [0.1]},
    },
    "full": {
        "seed_velocities": [300, 400, 500, 600, 700, 900], "coarse": False,
        "machdyn_velocities": [300, 500, 700, 900], "machdyn_spacing": 1.25e-6,
        "dem_velocities": [300, 400, 500, 700], "dem_diagnostics": True,
        "dem_cfls": {"wall": [0.1, 0.08, 0.12], "bed": [0.1, 0.08, 0.12]},
    },
}
# splat-side setting of the DEM-limit scenes: CFL 0.1 (0.08, 0.12 for the other
# ensemble members) instead of the case's 0.3 (see the report).
DEM_SPLAT_SETS = ["sph.cfl=0.1"]
# splat-side setting of the MACHDYN comparison: the substrate block MACHDYN has
# (40 x 40 x 20 um, held bottom) instead of the seed case's 100 x 50 um
# non-reflecting block: 20 um radius and depth, roller sides and base.
MACHDYN_BLOCK = ['substrate.half_width="20 um"', 'substrate.depth="20 um"',
                 "substrate.non_reflecting=false"]
TOL = {"area_ratio": 0.03, "interface_layer_thickness_m": 0.10, "splash_fraction": 0.05,
       "flattening_ratio": 0.10, "crater_depth_m": 0.10}


def dem_scenes(prof, work, spacing):
    out = []
    for kind in ("wall", "bed"):
        for v in prof["dem_velocities"]:
            out.append(dem.ensemble(kind, v, work, spacing, cfls=prof["dem_cfls"][kind]))
    return out


def dem_diagnostics(work, spacing, v=500, reuse_resolved=False):
    """What moves the DEM-limit numbers: splat's time step (case CFL 0.3),
    LAMMPS's time step (dt/2: the chaotic spread of one code against itself),
    cohesion (γ = 0 in both), the sampling time (metrics at every frame), and
    resolved primaries (2 SPH particles across, against the LAMMPS DEM run)."""
    d = {}
    old = {}
    if reuse_resolved and (Path(work) / "results.json").exists():
        old = json.loads((Path(work) / "results.json").read_text()).get("dem_diag", {})
    for kind in ("wall", "bed"):
        d[f"{kind}_cfl03"] = dem.scene(kind, v, Path(work) / "diag_cfl03", spacing)
        d[f"{kind}_no_cohesion"] = dem.scene(kind, v, Path(work) / "diag_gamma0", spacing, cohesion=False,
                                            splat_extra=DEM_SPLAT_SETS + ['sph.surface_energy="0 J/m2"'])
        if f"{kind}_resolved" in old and "splat" in old[f"{kind}_resolved"]:
            d[f"{kind}_resolved"] = dict(old[f"{kind}_resolved"], reused=True)
            print(f"  resolved {kind} {v} m/s: reused from results.json", flush=True)
        else:
            d[f"{kind}_resolved"] = dem.resolved(kind, v, Path(work), Path(work) / "diag_resolved", spacing)
    d["divergence"] = {kind: dem.divergence(Path(work) / f"dem_{kind}_{v}_splat",
                                            Path(work) / f"dem_{kind}_{v}_lammps") for kind in ("wall", "bed")}
    d["history"] = {kind: dem.history(Path(work) / f"dem_{kind}_{v}_splat",
                                      Path(work) / f"dem_{kind}_{v}_lammps", kind, spacing)
                    for kind in ("wall", "bed")}
    return d


def report_dir(mode, work):
    """--full writes validation/report/ (committed); --quick its own copy under work/."""
    return HERE / "report" if mode == "full" else Path(work) / "quick" / "report"


def machdyn(prof, work, reuse=False):
    """LAMMPS MACHDYN runs; with `reuse`, take a run of the same velocity and
    spacing from work/<mode>/results.json when there is one (they take ~6 min each)."""
    out = []
    old = {}
    if reuse and (Path(work) / "results.json").exists():
        for r in json.loads((Path(work) / "results.json").read_text()).get("machdyn", []):
            old[(r["velocity"], r["spacing"])] = r
    for v in prof["machdyn_velocities"]:
        if (v, prof["machdyn_spacing"]) in old:
            r = dict(old[(v, prof["machdyn_spacing"])], reused=True)
            print(f"  LAMMPS MACHDYN {v} m/s: reused from results.json", flush=True)
            out.append(r)
            continue
        case = md.MachdynCase(velocity=v, spacing=prof["machdyn_spacing"],
                              out=str(Path(work) / f"machdyn_{v}"))
        r = md.run(case)
        print(f"  LAMMPS MACHDYN {v} m/s: flattening {r['flattening_ratio']:.4g}, crater "
              f"{r['crater_depth_m']*1e6:.4g} um, max eps_p {r['max_plastic_strain']:.3g} "
              f"({r['atoms']} particles, {r['steps']} steps, {r['wall_s']:.0f} s)", flush=True)
        out.append(r)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true")
    g.add_argument("--full", action="store_true")
    g.add_argument("--speed", action="store_true",
                   help="splat SPH against LAMMPS smd/tlsph, ns per particle-step (splatval.tlsph_speed)")
    ap.add_argument("--particles", type=int, default=100_000, help="--speed: block size")
    ap.add_argument("--steps", type=int, default=20, help="--speed: timed steps")
    ap.add_argument("--metric-spacing", type=float, default=1e-6)
    ap.add_argument("--reuse-resolved", action="store_true",
                    help="take the resolved-primaries SPH runs (DEM diagnostics) from the previous results.json")
    ap.add_argument("--reuse-machdyn", action="store_true",
                    help="take LAMMPS MACHDYN runs of the same velocity and spacing from the previous results.json")
    ap.add_argument("--work", default=str(HERE / "work"))
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the report from work/<mode>/results.json without running anything")
    a = ap.parse_args(argv)
    if a.speed:
        import os

        from . import tlsph_speed
        tlsph_speed.main(HERE / ".venv", Path(a.work) / "speed", os.environ["SPLAT_BIN"],
                         a.particles, a.steps)
        return 0
    mode = "full" if a.full else "quick"
    if a.report_only:
        res = json.loads((Path(a.work) / mode / "results.json").read_text())
        for k in ("seed", "fe_nosoft"):
            res[k] = {int(v): r for v, r in res[k].items()}
        ok = report.write(res, report_dir(mode, a.work))
        print("validation: " + ("all tolerances met" if ok else "a tolerance FAILED"))
        return 0 if ok else 1
    prof = PROFILES[mode]
    work = Path(a.work) / mode
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.time()
    timings = {}
    results = {"mode": mode, "tol": TOL}

    print("== self-tests (metrics on synthetic configurations, LAMMPS Hertz)", flush=True)
    t = time.time()
    rows = (selftest.metric_tests() + selftest.lammps_tests(str(work / "selftest"))
            + selftest.dem_law_tests(str(work / "selftest")))
    selftest.print_rows(rows)
    results["selftest"] = rows
    timings["self-tests"] = time.time() - t

    if prof["seed_velocities"]:
        print(f"== seed FE sweep ({'coarse' if prof['coarse'] else 'case resolution'})", flush=True)
    t = time.time()
    results["seed"] = splat_runs.seed_sweep(prof["seed_velocities"], work, prof["coarse"])
    timings["splat seed sweep"] = time.time() - t

    if prof["machdyn_velocities"]:
        print("== LAMMPS MACHDYN vs splat FE (thermal softening off)", flush=True)
    t = time.time()
    results["machdyn"] = machdyn(prof, work, a.reuse_machdyn)
    timings["LAMMPS MACHDYN"] = time.time() - t
    t = time.time()
    results["fe_nosoft"] = splat_runs.seed_sweep(
        prof["machdyn_velocities"], work, prof["coarse"],
        extra=["solver.thermal_softening=false"] + MACHDYN_BLOCK, tag="nosoft")
    results["machdyn_block"] = MACHDYN_BLOCK
    from .splat_io import fe_crater_at_depth, fe_shape_metrics

    for v, r in results["fe_nosoft"].items():
        p = Path(r["dir"]) / "fields.h5"
        f, c, k = fe_shape_metrics(p, 20e-6)
        # MACHDYN's crater is the sinking of its top layer of particle centres, l0/2 below the surface
        cd = fe_crater_at_depth(p, 0.5 * prof["machdyn_spacing"], 20e-6 / 8)
        r["shape"] = {"flattening_ratio": f, "crater_depth_m": cd, "crater_surface_m": c,
                      "compression_ratio": k}
        print(f"  splat nosoft {v} m/s, measured like MACHDYN: flattening {f:.4g}, crater {cd*1e6:.4g} um "
              f"at depth l0/2 (surface nodes {c*1e6:.4g} um)")
    for v, r in results["seed"].items():
        f, c, k = fe_shape_metrics(Path(r["dir"]) / "fields.h5", 20e-6)
        r["shape"] = {"flattening_ratio": f, "crater_depth_m": c, "compression_ratio": k}
    timings["splat FE (no softening)"] = time.time() - t

    print("== DEM limit: splat SPH (one particle per primary) vs LAMMPS pair granular", flush=True)
    t = time.time()
    results["metric_spacing"] = a.metric_spacing
    results["dem_splat_sets"] = DEM_SPLAT_SETS
    results["dem"] = dem_scenes(prof, work, a.metric_spacing)
    timings["DEM limit"] = time.time() - t
    if prof["dem_diagnostics"]:
        t = time.time()
        print("== DEM limit diagnostics (time steps, cohesion, sampling time, resolved primaries)", flush=True)
        results["dem_diag"] = dem_diagnostics(work, a.metric_spacing, reuse_resolved=a.reuse_resolved)
        timings["DEM diagnostics"] = time.time() - t

    timings["total"] = time.time() - t_start
    results["timings"] = timings
    results["platform"] = {"python": platform.python_version(), "machine": platform.machine()}
    (work / "results.json").write_text(json.dumps(results, indent=1, default=_json))
    ok = report.write(results, report_dir(mode, a.work))
    print(f"== report: {report_dir(mode, a.work) / 'README.md'}  ({timings['total']:.0f} s)")
    print("validation: " + ("all tolerances met" if ok else "a tolerance FAILED"))
    return 0 if ok else 1


def _json(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.bool_):
        return bool(o)
    return str(o)


if __name__ == "__main__":
    sys.exit(main())
