"""Readers for a splat run folder: summary.json, history.csv, fields.h5.

fields.h5 holds either an FE mesh (`/mesh`, `/frames/NNNNNN/{coords, eps_p, ...}`)
or SPH particles (`/particles/{mass, body, primary, radius}`, `/frames/NNNNNN/...`);
see src/output/h5.rs for the FE layout.
"""
import csv
import json
from pathlib import Path

import numpy as np


def read_summary(run_dir):
    with open(Path(run_dir) / "summary.json") as f:
        return json.load(f)


def read_history(run_dir):
    """history.csv as a dict of column name -> numpy array."""
    with open(Path(run_dir) / "history.csv", newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    cols = {}
    for k, name in enumerate(header):
        vals = []
        for r in body:
            try:
                vals.append(float(r[k]))
            except (ValueError, IndexError):
                vals.append(np.nan)
        cols[name.strip()] = np.array(vals)
    return cols


def probe_names(history):
    return sorted({k.rsplit(".", 1)[0] for k in history if k.endswith(".temperature_k")})


def frame_names(h5):
    return sorted(h5["frames"].keys())


def read_frame(path, frame=-1):
    """One frame of fields.h5 as a dict of numpy arrays (plus `time`, `step`)
    and the static groups (`mesh` or `particles`; `substrate` and
    `substrate_mesh` for SPH particles on an FE block)."""
    import h5py

    with h5py.File(path, "r") as h5:
        names = frame_names(h5)
        g = h5["frames"][names[frame]]
        out = {k: np.array(v) for k, v in g.items() if isinstance(v, h5py.Dataset)}
        out["time"] = float(g.attrs.get("time", np.nan))
        out["step"] = int(g.attrs.get("step", -1))
        for static in ("mesh", "particles"):
            if static in h5:
                out[static] = {k: np.array(h5[static][k]) for k in h5[static].keys()}
        # State 2 on the FE block: the block's fields and mesh beside the particles.
        if "substrate" in g:
            out["substrate"] = {k: np.array(v) for k, v in g["substrate"].items()}
            out["substrate_mesh"] = {k: np.array(v) for k, v in h5["substrate"]["mesh"].items()}
        out["attrs"] = {k: _attr(v) for k, v in h5.attrs.items()}
    return out


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    return v.decode() if hasattr(v, "decode") else (str(v) if not np.isscalar(v) else v)


def sph_cloud(path, frame=-1):
    """A splat SPH frame as a metrics.Cloud (positions, volume, body, primary,
    mass, velocity). Volume is mass / density."""
    from .metrics import Cloud

    fr = read_frame(path, frame)
    p = fr["particles"]
    return Cloud(
        positions=fr["coords"],
        volume=p["mass"] / fr["density"],
        body=p["body"].astype(int),
        primary=p["primary"].astype(int),
        mass=p["mass"],
        velocity=fr["velocity"],
    )


def fe_shape_metrics(path, d0, frame=-1, particle_body=0, substrate_body=1):
    """Flattening ratio and crater depth of an FE run, measured like the MACHDYN
    reference: only nodes that still belong to a live (non-eroded) element
    count (nodes of eroded elements fly free), flattening = 2 max lateral
    radius / D0, crater = metrics.crater_floor_depth over a central column of
    radius D0/8, compression = 1 - particle height / D0.
    Returns (flattening_ratio, crater_depth_m, compression_ratio)."""
    import h5py

    from .metrics import crater_floor_depth

    with h5py.File(path, "r") as h5:
        kind = _attr(h5.attrs.get("cell_kind", "hex8"))
        zi = 1 if str(kind).startswith("axisymmetric") else 2
        mesh = h5["mesh"]
        c0 = np.array(mesh["coords0"])
        cells = np.array(mesh["cells"])
        nb = np.array(mesh["node_body"])
        g = h5["frames"][frame_names(h5)[frame]]
        c = np.array(g["coords"])
        eroded = np.array(g["eroded"]).astype(bool)
    live = np.zeros(len(c0), bool)
    live[np.unique(cells[~eroded].ravel())] = True

    def lat(x):
        return np.abs(x[:, 0]) if zi == 1 else np.hypot(x[:, 0], x[:, 1])

    sub = (nb == substrate_body) & live
    crater = crater_floor_depth(c0[nb == substrate_body, zi].max(), lat(c[sub]), c[sub, zi], d0 / 8)
    par = (nb == particle_body) & live
    height = float(c[par, zi].max() - c[par, zi].min())
    return 2.0 * float(lat(c[par]).max()) / d0, crater, 1.0 - height / d0


def fe_diagnostics(path, d0, particle_body=0, substrate_body=1):
    """Per-frame state of an FE impact: eroded elements per body, extent of the
    particle's live nodes along the axis and its mean axial velocity. Flags
    `tunnelling` when over the last quarter of the run the particle keeps
    moving into the substrate without
    slowing (< 5 % change) while its bottom is deeper than D0/2 and it moves in
    faster than 100 m/s: the substrate no longer resists it, i.e. contact was
    lost where elements eroded."""
    import h5py

    rows = []
    with h5py.File(path, "r") as h5:
        kind = _attr(h5.attrs.get("cell_kind", "hex8"))
        zi = 1 if str(kind).startswith("axisymmetric") else 2
        mesh = h5["mesh"]
        c0 = np.array(mesh["coords0"])
        cells = np.array(mesh["cells"])
        cb = np.array(mesh["cell_body"])
        nb = np.array(mesh["node_body"])
        top0 = c0[nb == substrate_body, zi].max()
        for name in frame_names(h5):
            g = h5["frames"][name]
            c = np.array(g["coords"])
            v = np.array(g["velocity"])
            er = np.array(g["eroded"]).astype(bool)
            live = np.zeros(len(c0), bool)
            live[np.unique(cells[~er].ravel())] = True
            p = (nb == particle_body) & live
            rows.append({"time": float(g.attrs["time"]),
                         "eroded_particle": int(er[cb == particle_body].sum()),
                         "eroded_substrate": int(er[cb == substrate_body].sum()),
                         "particle_bottom": float(c[p, zi].min() - top0),
                         "particle_top": float(c[p, zi].max() - top0),
                         "vz": float(v[nb == particle_body, zi].mean())})
    last = rows[-1]
    q = min(range(len(rows)), key=lambda i: abs(rows[i]["time"] - 0.75 * last["time"]))
    v_q, v_l = rows[q]["vz"], last["vz"]
    tunnelling = bool(v_l < -100.0 and last["particle_bottom"] < -0.5 * d0
                      and abs(v_l - v_q) < 0.05 * abs(v_q))
    return {"frames": rows, "tunnelling": tunnelling, "vz_3q": v_q, "vz_end": v_l}


def fe_crater_at_depth(path, depth, column_radius, frame=-1, substrate_body=1):
    """Crater depth sampled like MACHDYN's particle centres: the sinking of the
    substrate material that started `depth` below the surface (MACHDYN's top
    layer of centres sits l0/2 below it), by metrics.crater_floor_depth on each
    node layer (live elements only), interpolated linearly between the node
    layers above and below `depth`."""
    import h5py

    from .metrics import crater_floor_depth

    with h5py.File(path, "r") as h5:
        kind = _attr(h5.attrs.get("cell_kind", "hex8"))
        zi = 1 if str(kind).startswith("axisymmetric") else 2
        mesh = h5["mesh"]
        c0 = np.array(mesh["coords0"])
        cells = np.array(mesh["cells"])
        nb = np.array(mesh["node_body"])
        g = h5["frames"][frame_names(h5)[frame]]
        c = np.array(g["coords"])
        eroded = np.array(g["eroded"]).astype(bool)
    live = np.zeros(len(c0), bool)
    live[np.unique(cells[~eroded].ravel())] = True
    sub = (nb == substrate_body) & live
    top = c0[nb == substrate_body, zi].max()

    def lat(x):
        return np.abs(x[:, 0]) if zi == 1 else np.hypot(x[:, 0], x[:, 1])

    near = sub & (lat(c0) < 2 * column_radius) & (c0[:, zi] > top - depth - 5e-6)
    layers = np.unique(np.round(top - c0[near, zi], 12))
    d, cr = [], []
    for z in layers:
        lay = sub & (np.abs(top - c0[:, zi] - z) < 1e-12 + 1e-9 * abs(z))
        d.append(z)
        cr.append(crater_floor_depth(top - z, lat(c[lay]), c[lay, zi], column_radius))
    return float(np.interp(depth, d, cr))
