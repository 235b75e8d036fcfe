"""Material constants read from splat's own library (cases/materials/*.toml),
so the LAMMPS scenes use exactly what splat uses."""
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def load(key):
    """`paper.fe` -> dict with youngs, poisson, density, strength, eos, ..."""
    lib, name = key.split(".", 1)
    with open(REPO / "cases" / "materials" / f"{lib}.toml", "rb") as f:
        m = dict(tomllib.load(f)[name])
    el = m["elastic"]
    if "youngs_modulus" in el:
        E, nu = el["youngs_modulus"], el["poisson_ratio"]
    else:
        K, G = el["bulk_modulus"], el["shear_modulus"]
        E = 9 * K * G / (3 * K + G)
        nu = (3 * K - 2 * G) / (2 * (3 * K + G))
    m["youngs"], m["poisson"] = E, nu
    return m


def granular(key):
    from .lammps_granular import Material

    m = load(key)
    return Material(m["youngs"], m["poisson"], m["density"])
