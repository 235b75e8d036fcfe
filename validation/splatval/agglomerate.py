"""Seeded test agglomerate and granular Al bed, written as a LAMMPS data file
(atom_style sphere: `id type diameter density x y z`; type 1 = particle (Fe),
type 2 = substrate bed (Al)).

This stands in for splat's own export of an agglomerate's primaries until the
nano CLI writes one; `lammps_granular` takes either through `--data FILE`.
Defaults follow nano's AgglomerateSpec (a 20 µm sphere of log-normal primaries,
arithmetic mean diameter 2 µm, σ_ln 0.25) except the porosity: 0.45 instead of
0.4, because this simple relaxation does not remove the overlaps at 0.4 (the
largest left is 15 % of a radius); at 0.45 it stops below 0.5 %.
"""
from dataclasses import dataclass

import numpy as np


@dataclass
class Spheres:
    ids: np.ndarray
    types: np.ndarray
    diameters: np.ndarray
    densities: np.ndarray
    positions: np.ndarray  # (N, 3)

    def __len__(self):
        return len(self.ids)

    def select(self, mask):
        return Spheres(*(a[mask] for a in (self.ids, self.types, self.diameters,
                                          self.densities, self.positions)))


def agglomerate(seed=1, envelope_diameter=20e-6, mean_diameter=2e-6, sigma_ln=0.25,
                porosity=0.45, density=7850.0, iterations=20000, tol=5e-3):
    """Random close packing of log-normal spheres inside a spherical envelope
    centred at the origin: random centres, then overlap relaxation."""
    rng = np.random.default_rng(seed)
    R = 0.5 * envelope_diameter
    target = (1.0 - porosity) * R**3  # solid volume / (4π/3)
    # ln d ~ N(mu, s) with arithmetic mean exp(mu + s²/2) = mean_diameter
    mu = np.log(mean_diameter) - 0.5 * sigma_ln**2
    n = max(1, int(round(target / np.mean((0.5 * np.exp(mu + sigma_ln * rng.standard_normal(20000)))**3))))
    z = rng.standard_normal(n)
    z = (z - z.mean()) / (z.std() if n > 1 else 1.0)
    d = np.exp(mu + sigma_ln * z)
    d *= (target / np.sum((0.5 * d) ** 3)) ** (1.0 / 3.0)
    r = 0.5 * d
    # random centres inside the envelope (shrunk by each radius)
    u = rng.standard_normal((n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    x = u * (np.maximum(R - r, 0.0) * rng.random(n) ** (1 / 3))[:, None]
    x = _relax(x, r, R, iterations, tol)
    return Spheres(np.arange(1, n + 1), np.ones(n, int), d, np.full(n, density), x)


def _relax(x, r, R, iterations, tol):
    """Push overlapping pairs apart along their line of centres (shares weighted
    by the partner's volume) and project spheres back inside the envelope,
    with radii grown from 90 % to full size over the first half."""
    pairs = None
    for it in range(iterations):
        g = min(1.0, 0.9 + 0.2 * it / iterations)
        rr = r * g
        if it % 10 == 0:
            dist = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
            i, j = np.nonzero(np.triu(dist < (r[:, None] + r[None, :]) * 1.2, 1))
            pairs = (i, j)
        i, j = pairs
        dx = x[i] - x[j]
        dist = np.linalg.norm(dx, axis=1)
        ov = np.maximum(rr[i] + rr[j] - dist, 0.0)
        worst = (ov / np.minimum(rr[i], rr[j])).max() if len(i) else 0.0
        if g >= 1.0 and worst < tol:
            break
        vi, vj = rr[i] ** 3, rr[j] ** 3
        f = (ov / np.maximum(dist, 1e-30))[:, None] * dx
        np.add.at(x, i, f * (vj / (vi + vj))[:, None])
        np.add.at(x, j, -f * (vi / (vi + vj))[:, None])
        rad = np.linalg.norm(x, axis=1)
        out = rad + rr > R
        x[out] *= ((R - rr[out]) / rad[out])[:, None]
    return x


def max_overlap(spheres):
    """Largest overlap over the smaller radius, over all pairs."""
    x, r = spheres.positions, 0.5 * spheres.diameters
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    np.fill_diagonal(d, np.inf)
    return float(((r[:, None] + r[None] - d) / np.minimum(r[:, None], r[None])).max())


def hcp_bed(half_width=20e-6, depth=8e-6, diameter=2e-6, density=2780.0, first_id=1):
    """Hexagonal close-packed bed of equal spheres filling |x|, |y| < half_width,
    -depth < z < 0; the top of the highest layer touches z = 0."""
    d = diameter
    a = d
    dz = d * np.sqrt(2.0 / 3.0)
    layers = max(1, int(np.floor((depth - d) / dz)) + 1)
    pts = []
    nx = int(np.floor(2 * half_width / a))
    ny = int(np.floor(2 * half_width / (a * np.sqrt(3) / 2)))
    for L in range(layers):
        sx = (L % 3) * a / 2.0
        sy = (L % 3) * a * np.sqrt(3) / 6.0
        z = -0.5 * d - L * dz
        for j in range(ny):
            for i in range(nx):
                xx = -half_width + 0.5 * a + i * a + (j % 2) * a / 2 + sx
                yy = -half_width + 0.5 * a + j * a * np.sqrt(3) / 2 + sy
                if abs(xx) <= half_width - 0.5 * d and abs(yy) <= half_width - 0.5 * d:
                    pts.append((xx, yy, z))
    pts = np.array(pts)
    n = len(pts)
    return Spheres(np.arange(first_id, first_id + n), np.full(n, 2), np.full(n, d),
                   np.full(n, density), pts)


def merge(a, b):
    return Spheres(*(np.concatenate([x, y]) for x, y in zip(
        (a.ids, a.types, a.diameters, a.densities, a.positions),
        (b.ids, b.types, b.diameters, b.densities, b.positions))))


def write_data(path, spheres, title="splat validation spheres", margin=None):
    x = spheres.positions
    r = 0.5 * spheres.diameters
    if margin is None:
        margin = float(spheres.diameters.max())
    lo = (x - r[:, None]).min(0) - margin
    hi = (x + r[:, None]).max(0) + margin
    with open(path, "w") as f:
        f.write(f"{title}\n\n{len(spheres)} atoms\n2 atom types\n\n")
        for k, ax in enumerate("xyz"):
            f.write(f"{lo[k]:.9e} {hi[k]:.9e} {ax}lo {ax}hi\n")
        f.write("\nAtoms # sphere\n\n")
        for i in range(len(spheres)):
            f.write(f"{spheres.ids[i]} {spheres.types[i]} {spheres.diameters[i]:.9e} "
                    f"{spheres.densities[i]:.6g} {x[i,0]:.9e} {x[i,1]:.9e} {x[i,2]:.9e}\n")


def read_data(path):
    """Read the Atoms section of an atom_style sphere data file."""
    rows = []
    with open(path) as f:
        lines = f.read().splitlines()
    k = next(i for i, l in enumerate(lines) if l.strip().startswith("Atoms"))
    for l in lines[k + 1:]:
        s = l.split("#")[0].split()
        if not s:
            if rows:
                break
            continue
        if s[0][0].isalpha():
            break
        rows.append([float(v) for v in s[:7]])
    a = np.array(rows)
    return Spheres(a[:, 0].astype(int), a[:, 1].astype(int), a[:, 2], a[:, 3], a[:, 4:7])
