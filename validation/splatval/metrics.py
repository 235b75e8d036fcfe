"""Deposit metrics, one implementation for splat SPH output and LAMMPS dumps.

Everything works on a `Cloud` of volume-carrying points: SPH particles as they
are, DEM spheres (LAMMPS primaries) through `Cloud.from_spheres`, which fills
each sphere with lattice points whose volumes add up to the sphere's volume.
The substrate surface is the plane z = substrate_z and +z points away from
the substrate, towards the incoming particle. Definitions follow
nano/src/metrics.rs so that splat and LAMMPS are measured alike:

- area_ratio: lateral cells (size `spacing`) holding particle material less
  than one spacing above the surface, times spacing², over π R0².
- interface_layer_thickness_m: z-slabs (size `spacing`) over the deposit's
  lateral cells in which the volume fractions of particle *and* substrate
  material both exceed `threshold` (10 %); thickness = count × spacing.
- splash_fraction: mass fraction of particle primaries whose centre of mass
  moves away from the surface faster than `splash_speed` relative to the
  deposit's rebound (`rebound_velocity`: the lowest quarter of the mass; a
  deposit that bounces off as a whole is not splash) or sits more than
  `detach_distance` above it.
"""
from dataclasses import dataclass

import numpy as np


@dataclass
class Cloud:
    positions: np.ndarray  # (N, 3) m
    volume: np.ndarray  # (N,) m^3
    body: np.ndarray  # (N,) 0 = particle material, 1 = substrate
    primary: np.ndarray  # (N,) primary id
    mass: np.ndarray  # (N,) kg
    velocity: np.ndarray  # (N, 3) m/s

    def __len__(self):
        return len(self.volume)

    @staticmethod
    def from_spheres(centres, radii, body, density, velocity, primary=None, h=None):
        """Fill each sphere with points on a lattice of spacing h (default: a
        third of the smallest radius) centred on the sphere; each sphere's
        points share its volume and mass exactly and move with its velocity."""
        centres = np.asarray(centres, float).reshape(-1, 3)
        radii = np.asarray(radii, float).ravel()
        body = np.asarray(body, int).ravel()
        density = np.broadcast_to(np.asarray(density, float), radii.shape)
        velocity = np.asarray(velocity, float).reshape(-1, 3)
        primary = np.arange(len(radii)) if primary is None else np.asarray(primary, int)
        if h is None:
            h = radii.min() / 3.0
        nsub = np.maximum(np.ceil(radii / h - 0.5), 0).astype(int)
        out = {k: [] for k in ("x", "v", "b", "p", "vol", "m")}
        for n in np.unique(nsub):
            idx = np.nonzero(nsub == n)[0]
            g = np.arange(-n, n + 1) * h
            off = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
            d = np.linalg.norm(off, axis=1)
            for i in idx:
                o = off[d <= radii[i]]
                if len(o) == 0:
                    o = np.zeros((1, 3))
                vol = 4.0 / 3.0 * np.pi * radii[i] ** 3
                k = len(o)
                out["x"].append(centres[i] + o)
                out["v"].append(np.repeat(velocity[i][None], k, 0))
                out["b"].append(np.full(k, body[i]))
                out["p"].append(np.full(k, primary[i]))
                out["vol"].append(np.full(k, vol / k))
                out["m"].append(np.full(k, density[i] * vol / k))
        cat = {k: np.concatenate(v) for k, v in out.items()}
        return Cloud(cat["x"], cat["vol"], cat["b"], cat["p"], cat["m"], cat["v"])


def _cells(xy, s):
    return np.floor(xy / s).astype(np.int64)


def _cell_keys(c):
    """Lateral cell indices packed into one int64 each (unique, sorted)."""
    off = 1 << 30
    return np.unique((c[:, 0] + off) * (1 << 31) + (c[:, 1] + off))


def _cell_keys_all(c):
    off = 1 << 30
    return (c[:, 0] + off) * (1 << 31) + (c[:, 1] + off)


def area_ratio(cloud, substrate_z, r0, spacing, particle_body=0):
    sel = cloud.body == particle_body
    x = cloud.positions[sel]
    near = x[:, 2] - substrate_z < spacing
    foot = _cell_keys(_cells(x[near, :2], spacing))
    return foot.size * spacing**2 / (np.pi * r0**2)


def interface_layer_thickness_m(
    cloud, substrate_z, spacing, particle_body=0, substrate_body=1, threshold=0.1
):
    s = spacing
    part = cloud.body == particle_body
    deposit = _cell_keys(_cells(cloud.positions[part, :2], s))
    if deposit.size == 0:
        return 0.0
    keep = np.isin(cloud.body, [particle_body, substrate_body])
    inside = np.isin(_cell_keys_all(_cells(cloud.positions[:, :2], s)), deposit) & keep
    k = np.floor((cloud.positions[inside, 2] - substrate_z) / s).astype(np.int64)
    is_p = cloud.body[inside] == particle_body
    vol = cloud.volume[inside]
    slab_vol = deposit.size * s**3
    ks = np.unique(k)
    count = 0
    for kk in ks:
        m = k == kk
        fp = vol[m & is_p].sum() / slab_vol
        fs = vol[m & ~is_p].sum() / slab_vol
        if fp > threshold and fs > threshold:
            count += 1
    return count * s


def _primaries(cloud, particle_body):
    """Per primary (sorted by id): mass, z and vz of its centre of mass."""
    sel = cloud.body == particle_body
    ids, inv = np.unique(cloud.primary[sel], return_inverse=True)
    m = cloud.mass[sel]
    mp = np.bincount(inv, m)
    zc = np.bincount(inv, m * cloud.positions[sel, 2]) / mp
    vc = np.bincount(inv, m * cloud.velocity[sel, 2]) / mp
    return mp, zc, vc


def rebound_velocity(cloud, particle_body=0):
    """The deposit's rebound velocity, as splat's nano::metrics: the
    mass-weighted mean vz of the primaries lowest by centre of mass that make
    up the first quarter of the mass (ties by id; the lowest one always)."""
    mp, zc, vc = _primaries(cloud, particle_body)
    if mp.size == 0 or mp.sum() <= 0:
        return 0.0
    order = np.argsort(zc, kind="stable")
    m = mv = 0.0
    for i in order:
        if m > 0 and m + mp[i] > 0.25 * mp.sum():
            break
        m += mp[i]
        mv += mp[i] * vc[i]
    return float(mv / m)


def splash_fraction(
    cloud, substrate_z, r0, particle_body=0, splash_speed=50.0, detach_distance=None
):
    """Mass fraction of primaries whose centre of mass moves away from the
    substrate faster than `splash_speed` relative to the deposit's rebound
    (taken as 0 while the deposit still moves down), or sits more than
    `detach_distance` above the substrate."""
    if detach_distance is None:
        detach_distance = 2.0 * r0
    mp, zc, vc = _primaries(cloud, particle_body)
    if mp.size == 0 or mp.sum() <= 0:
        return 0.0
    rebound = max(rebound_velocity(cloud, particle_body), 0.0)
    gone = (vc - rebound > splash_speed) | (zc - substrate_z > detach_distance)
    return float(mp[gone].sum() / mp.sum())


def all_metrics(cloud, substrate_z, r0, spacing, substrate_body=1, **kw):
    return {
        "area_ratio": area_ratio(cloud, substrate_z, r0, spacing),
        "interface_layer_thickness_m": interface_layer_thickness_m(
            cloud, substrate_z, spacing, substrate_body=substrate_body
        ),
        "splash_fraction": splash_fraction(cloud, substrate_z, r0, **kw),
    }


def crater_floor_depth(z0_top, lateral_r, z, column_radius):
    """Crater depth, the same for FE nodes and SPH particle centres: the
    initial substrate top z0_top minus the highest substrate point left in the
    central column lateral_r < column_radius. Taking the highest point ignores
    isolated downward spikes (distorted axis elements, orphaned nodes); eroded
    material is simply absent, so the floor is what remains under the particle."""
    sel = lateral_r < column_radius
    if not np.any(sel):
        return float("nan")
    return float(z0_top - z[sel].max())


def slab_fractions(cloud, substrate_z, spacing, particle_body=0, substrate_body=1):
    """Per z-slab volume fractions (particle, substrate) over the deposit's
    lateral cells, the quantities interface_layer_thickness_m thresholds.
    Returns {slab index: (f_particle, f_substrate)}."""
    s = spacing
    part = cloud.body == particle_body
    deposit = _cell_keys(_cells(cloud.positions[part, :2], s))
    inside = np.isin(_cell_keys_all(_cells(cloud.positions[:, :2], s)), deposit)
    k = np.floor((cloud.positions[:, 2] - substrate_z) / s).astype(np.int64)
    slab_vol = deposit.size * s**3
    out = {}
    for kk in np.unique(k[inside]):
        m = inside & (k == kk)
        out[int(kk)] = (float(cloud.volume[m & part].sum() / slab_vol),
                        float(cloud.volume[m & (cloud.body == substrate_body)].sum() / slab_vol))
    return out


def interface_layer_thickness_interp_m(cloud, substrate_z, spacing, particle_body=0, substrate_body=1,
                                       threshold=0.1):
    """The 10 % rule of interface_layer_thickness_m without its slab
    quantisation: the slab fractions (slab_fractions) are taken at the slab
    centres and interpolated linearly in z; the thickness is the length of z
    over which both the particle and the substrate fraction exceed
    `threshold`. A slab whose fraction sits at the threshold then changes the
    thickness continuously instead of by a whole slab."""
    sf = slab_fractions(cloud, substrate_z, spacing, particle_body, substrate_body)
    if not sf:
        return 0.0
    k = np.arange(min(sf) - 1, max(sf) + 2)
    g = np.array([min(sf.get(int(i), (0.0, 0.0))) - threshold for i in k])
    total = 0.0
    for a, b in zip(g[:-1], g[1:]):  # one slab-centre interval each, length `spacing`
        if a > 0 and b > 0:
            total += 1.0
        elif a > 0 or b > 0:
            total += max(a, b) / (abs(a) + abs(b))
    return total * spacing
