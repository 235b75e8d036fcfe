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

from . import agglomerate as agg
from . import lammps_granular as lg
from . import lammps_machdyn as md
from . import materials as mt
from . import report, selftest, splat_runs

HERE = Path(__file__).resolve().parents[1]

PROFILES = {
    "quick": {
        "seed_velocities": [500, 700], "coarse": True,
        "machdyn_velocities": [500], "machdyn_spacing": 2.0e-6,
        "granular_velocities": [500],
    },
    "full": {
        "seed_velocities": [300, 400, 500, 600, 700, 900], "coarse": False,
        "machdyn_velocities": [300, 500, 700, 900], "machdyn_spacing": 1.25e-6,
        "granular_velocities": [300, 500, 700],
    },
}
TOL = {"area_ratio": 0.03, "interface_layer_thickness_m": 0.10, "splash_fraction": 0.05,
       "flattening_ratio": 0.10, "crater_depth_m": 0.10}
PENDING = "pending (splat nano CLI not wired)"


def test_agglomerate(work, seed):
    """Seeded stand-in for splat's export (cached by seed)."""
    path = Path(work) / f"agglomerate_seed{seed}.data"
    if not path.exists():
        a = agg.agglomerate(seed=seed)
        b = agg.hcp_bed(first_id=len(a) + 1)
        agg.write_data(path, agg.merge(a, b),
                       title=f"splat validation test agglomerate, seed {seed} (stand-in for splat export)")
    return path


def granular(prof, work, data, spacing):
    fe, al = mt.granular("paper.fe"), mt.granular("paper.al2024")
    out = []
    for kind in ("wall", "bed"):
        for v in prof["granular_velocities"]:
            sc = lg.GranularScene(data=str(data), kind=kind, velocity=v, particle=fe,
                                  substrate=al, out=str(Path(work) / f"gran_{kind}_{v}"))
            res = lg.run_scene(sc)
            m = lg.scene_metrics(sc, res, spacing)
            print(f"  LAMMPS granular {kind} {v} m/s: " + ", ".join(f"{k} {m[k]:.4g}" for k in m)
                  + f"  ({res['atoms']} atoms, {res['steps']} steps, {res['wall_s']:.1f} s)", flush=True)
            out.append({"kind": kind, "velocity": v, "metrics": m, "run": res})
    return out


def splat_sph_metrics(run_dir, spacing, r0):
    from .splat_io import sph_cloud
    from .metrics import all_metrics

    cloud = sph_cloud(Path(run_dir) / "fields.h5")
    return all_metrics(cloud, 0.0, r0, spacing)


def machdyn(prof, work):
    out = []
    for v in prof["machdyn_velocities"]:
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
    ap.add_argument("--data", help="LAMMPS data file of the agglomerate's primaries (splat export); "
                    "default: a seeded test agglomerate")
    ap.add_argument("--splat-sph-wall", help="splat SPH run folder of the wall scene (DEM limit)")
    ap.add_argument("--splat-sph-bed", help="splat SPH run folder of the bed scene (DEM limit)")
    ap.add_argument("--metric-spacing", type=float, default=1e-6)
    ap.add_argument("--work", default=str(HERE / "work"))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the report from work/<mode>/results.json without running anything")
    a = ap.parse_args(argv)
    mode = "full" if a.full else "quick"
    if a.report_only:
        res = json.loads((Path(a.work) / mode / "results.json").read_text())
        for k in ("seed", "fe_nosoft"):
            res[k] = {int(v): r for v, r in res[k].items()}
        ok = report.write(res, HERE / "report")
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
    rows = selftest.metric_tests() + selftest.lammps_tests(str(work / "selftest"))
    selftest.print_rows(rows)
    results["selftest"] = rows
    timings["self-tests"] = time.time() - t

    print(f"== seed FE sweep ({'coarse' if prof['coarse'] else 'case resolution'})", flush=True)
    t = time.time()
    results["seed"] = splat_runs.seed_sweep(prof["seed_velocities"], work, prof["coarse"])
    timings["splat seed sweep"] = time.time() - t

    print("== LAMMPS MACHDYN vs splat FE (thermal softening off)", flush=True)
    t = time.time()
    results["machdyn"] = machdyn(prof, work)
    timings["LAMMPS MACHDYN"] = time.time() - t
    t = time.time()
    results["fe_nosoft"] = splat_runs.seed_sweep(
        prof["machdyn_velocities"], work, prof["coarse"],
        extra=["solver.thermal_softening=false"], tag="nosoft")
    from .splat_io import fe_shape_metrics

    for v, r in results["fe_nosoft"].items():
        f, c, k = fe_shape_metrics(Path(r["dir"]) / "fields.h5", 20e-6)
        r["shape"] = {"flattening_ratio": f, "crater_depth_m": c, "compression_ratio": k}
        print(f"  splat nosoft {v} m/s, measured like MACHDYN: flattening {f:.4g}, crater {c*1e6:.4g} um")
    for v, r in results["seed"].items():
        f, c, k = fe_shape_metrics(Path(r["dir"]) / "fields.h5", 20e-6)
        r["shape"] = {"flattening_ratio": f, "crater_depth_m": c, "compression_ratio": k}
    timings["splat FE (no softening)"] = time.time() - t

    print("== LAMMPS granular (DEM limit)", flush=True)
    t = time.time()
    data = Path(a.data) if a.data else test_agglomerate(work, a.seed)
    results["data"] = {"path": str(data), "source": "--data" if a.data else "seeded test agglomerate",
                       "seed": None if a.data else a.seed}
    results["granular"] = granular(prof, work, data, a.metric_spacing)
    results["metric_spacing"] = a.metric_spacing
    results["splat_sph"] = {}
    for kind, d in (("wall", a.splat_sph_wall), ("bed", a.splat_sph_bed)):
        if d:
            r0 = next(g["run"]["r0"] for g in results["granular"] if g["kind"] == kind)
            results["splat_sph"][kind] = splat_sph_metrics(d, a.metric_spacing, r0)
    timings["LAMMPS granular"] = time.time() - t

    timings["total"] = time.time() - t_start
    results["timings"] = timings
    results["platform"] = {"python": platform.python_version(), "machine": platform.machine()}
    ok = report.write(results, HERE / "report")
    (work / "results.json").write_text(json.dumps(results, indent=1, default=_json))
    print(f"== report: {HERE / 'report' / 'README.md'}  ({timings['total']:.0f} s)")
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
