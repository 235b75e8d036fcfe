"""Drive the splat CLI: `splat run CASE --out DIR --set k=v --threads N --quiet`."""
import subprocess
import time
from pathlib import Path

from . import splat_io

REPO = Path(__file__).resolve().parents[2]
SEED_CASE = REPO / "cases" / "seed" / "fe_fe_single_500.toml"
COARSE = ["particle.elements_across=16", 'substrate.fine_size="1.25 um"']


def binary():
    import os

    if os.environ.get("SPLAT_BIN") and Path(os.environ["SPLAT_BIN"]).exists():
        return Path(os.environ["SPLAT_BIN"])
    for d in ("target", "target-val"):
        p = REPO / d / "release" / "splat"
        if p.exists():
            return p
    raise FileNotFoundError("splat binary not built (validation/run builds it)")


def run(case, out, sets=(), threads=1, exe=None):
    """Run splat and return (summary dict, wall seconds, run folder)."""
    out = Path(out)
    cmd = [str(exe or binary()), "run", str(case), "--out", str(out),
           "--threads", str(threads), "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    t0 = time.time()
    p = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.time() - t0
    if not (out / "summary.json").exists():
        raise RuntimeError(f"splat failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    s = splat_io.read_summary(out)
    s["_cmd"] = " ".join(cmd)
    s["_stderr"] = p.stderr[-2000:]
    s["_returncode"] = p.returncode
    return s, wall, out


def seed_sweep(velocities, workdir, coarse, extra=(), tag="seed"):
    res = {}
    for v in velocities:
        sets = [f"particle.velocity={v}"] + (COARSE if coarse else []) + list(extra)
        s, wall, out = run(SEED_CASE, Path(workdir) / f"{tag}_{v}", sets)
        res[v] = {"summary": s, "wall_s": wall, "dir": str(out)}
        m = s.get("metrics", {})
        print(f"  splat {tag} {v} m/s: status {s.get('status')}, "
              + ", ".join(f"{k} {m[k]:.4g}" for k in sorted(m)) + f", wall {wall:.1f} s", flush=True)
    return res
