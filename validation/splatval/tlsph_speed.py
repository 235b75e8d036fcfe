"""Speed of splat's SPH step against LAMMPS `smd/tlsph` on the same scene.

The scene is `splat bench`'s SPH block (nano::bench::bench_model): a cube of
n³ particles on a simple cubic lattice of spacing 1 µm, elastic steel
(ρ 7850 kg/m³, E 200 GPa, ν 0.3, linear EOS), moving at 200 m/s onto a
stop. splat's kernel support is 2h = 2.4 Δx (about 56 neighbours); the LAMMPS
kernel diameter is set to 2.4 Δx, since tlsph pairs two particles when their
distance is below the sum of their kernel radii. splat's block hits a rigid
wall; in LAMMPS its bottom layer is held (`smd/setvel 0 0 0`), the same
impact seen from the wall. LAMMPS runs the `lmp` binary of the wheel, one
MPI rank and then two (`mpirun -np 2`); splat runs `splat bench --kernels sph`
with 1 and 2 threads. Both report wall time per particle-step of the timed
steps only (LAMMPS's "Loop time" of its second `run`).

    validation/run --speed [--particles N] [--steps S]

Writes work/speed/speed.json and prints the table and the ratios. The issue's
target is splat at least 5 times faster. Wall time on a shared machine is
noisy: the load average is printed with the figures.
"""
import json
import os
import re
import subprocess
import time
from pathlib import Path

LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms")
NEIGH = re.compile(r"^\s*mean neighbours\s+([0-9.eE+-]+)", re.M)


def lammps_input(n_side, steps, warmup, dx=1e-6, kernel=2.4):
    """The benchmark block as a LAMMPS input deck."""
    l = n_side * dx
    pad = 3 * dx
    return "\n".join([
        "units si", "dimension 3", "boundary m m m", "atom_style smd",
        "comm_modify vel yes", "newton off", "atom_modify map array",
        f"neighbor {0.5 * dx:.6e} bin", "neigh_modify every 10 delay 0 check yes",
        f"region box block {-pad:.6e} {l + pad:.6e} {-pad:.6e} {l + pad:.6e} {-pad:.6e} {l + pad:.6e} units box",
        "create_box 1 box",
        f"lattice sc {dx:.6e} origin 0.5 0.5 0.5",
        f"region cube block 0 {l:.6e} 0 {l:.6e} 0 {l:.6e} units box",
        "create_atoms 1 region cube",
        f"set group all volume {dx**3:.6e}",
        "set group all smd/mass/density 7850",
        f"set group all diameter {kernel * dx:.6e}",
        f"set group all smd/contact/radius {0.5 * dx:.6e}",
        f"region bottom block INF INF INF INF INF {0.6 * dx:.6e} units box",
        "group bottom region bottom",
        "group moving subtract all bottom",
        "group tlsph type 1",
        "velocity moving set 0 0 -200 units box",
        "pair_style smd/tlsph",
        "pair_coeff 1 1 *COMMON 7850 200e9 0.3 0.56 0.0 10.0 452 *STRENGTH_LINEAR *EOS_LINEAR *END",
        "fix int tlsph smd/integrate_tlsph",
        "fix dtfix tlsph smd/adjust_dt 0.1",
        "fix hold bottom smd/setvel 0 0 0",
        "compute nn all smd/tlsph/num/neighs",
        "compute nnsum all reduce ave c_nn",
        "thermo_style custom step time dt c_nnsum", "thermo 1000",
        "timestep 1e-12",
        f"run {warmup}",
        'print "mean neighbours $(c_nnsum)"',
        f"run {steps}",
        "",
    ])


def run_lammps(venv, work, n_side, steps, warmup, ranks):
    work.mkdir(parents=True, exist_ok=True)
    deck = work / "in.tlsph_speed"
    deck.write_text(lammps_input(n_side, steps, warmup))
    cmd = [str(venv / "bin" / "lmp"), "-in", str(deck), "-log", str(work / f"log.{ranks}")]
    if ranks > 1:
        cmd = [str(venv / "bin" / "mpirun"), "-np", str(ranks)] + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True, check=True).stdout
    loops = LOOP.findall(out)
    if len(loops) < 2:
        raise RuntimeError(f"LAMMPS printed no timed loop:\n{out[-2000:]}")
    wall, procs, s, atoms = loops[-1]
    nn = NEIGH.search(out)
    return {
        "code": "LAMMPS smd/tlsph", "ranks": int(procs), "steps": int(s), "particles": int(atoms),
        "wall_s": float(wall), "ns_per_particle_step": 1e9 * float(wall) / (int(s) * int(atoms)),
        "mean_neighbours": float(nn.group(1)) if nn else None,
    }


def run_splat(bin_, n, steps, threads):
    out = subprocess.run([bin_, "bench", "--kernels", "sph", "--elements", str(n), "--steps", str(steps),
                          "--threads", ",".join(str(t) for t in threads)],
                         capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        f = line.split()
        if len(f) == 7 and f[0] == "sph":
            rows.append({"code": "splat SPH", "threads": int(f[2]), "particles": int(f[1]),
                         "steps": int(f[3]), "ns_per_particle_step": float(f[4]),
                         "bytes_per_particle": float(f[6])})
    if not rows:
        raise RuntimeError(f"splat bench printed no sph row:\n{out}")
    return rows


def main(venv, work, splat_bin, particles=100_000, steps=20, warmup=5):
    n_side = max(2, round(particles ** (1 / 3)))
    work = Path(work)
    load0 = os.getloadavg()[0]
    t0 = time.time()
    splat = run_splat(splat_bin, n_side ** 3, steps, [1, 2])
    lmp = [run_lammps(Path(venv), work, n_side, steps, warmup, r) for r in (1, 2)]
    result = {"particles": n_side ** 3, "spacing_m": 1e-6, "kernel_support_over_spacing": 2.4,
              "steps": steps, "load_average_start": load0, "load_average_end": os.getloadavg()[0],
              "wall_s": time.time() - t0, "splat": splat, "lammps": lmp}
    print(f"SPH speed, {n_side ** 3} particles (cube {n_side}³, spacing 1 µm, support 2.4 Δx), "
          f"{steps} timed steps; load average {load0:.1f} -> {result['load_average_end']:.1f}")
    print(f"LAMMPS mean neighbours {lmp[0]['mean_neighbours']}")
    print(f"{'code':<18} {'threads/ranks':>13} {'ns/particle-step':>17}")
    for r in splat:
        print(f"{r['code']:<18} {r['threads']:>13} {r['ns_per_particle_step']:>17.1f}")
    for r in lmp:
        print(f"{r['code']:<18} {r['ranks']:>13} {r['ns_per_particle_step']:>17.1f}")
    ratios = {}
    for s, l in zip(splat, lmp):
        ratio = l["ns_per_particle_step"] / s["ns_per_particle_step"]
        ratios[str(s["threads"])] = ratio
        verdict = "meets" if ratio >= 5.0 else "misses"
        print(f"{s['threads']} thread(s) / rank(s): splat is {ratio:.2f} times faster than LAMMPS "
              f"(target >= 5: {verdict})")
    result["ratio_lammps_over_splat"] = ratios
    work.mkdir(parents=True, exist_ok=True)
    (work / "speed.json").write_text(json.dumps(result, indent=2))
    return result
