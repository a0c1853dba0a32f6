"""Shared scenarios of the Python tests: small, so that every test runs in a second or two."""

import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


def box_drop(count: int = 300) -> dict:
    """Glass beads on a lattice dropped into a box with a floor and four walls."""
    walls = [
        {"kind": "plane", "point": [0.0, 0.0, 0.0], "normal": n, "material": "glass"}
        for n in ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    ] + [
        {"kind": "plane", "point": [0.02, 0.02, 0.0], "normal": n, "material": "glass"}
        for n in ([-1.0, 0.0, 0.0], [0.0, -1.0, 0.0])
    ]
    return {
        "title": "box drop",
        "seed": 3,
        "domain": {"min": [0.0, 0.0, 0.0], "max": [0.02, 0.02, 0.04]},
        "material": [{"name": "glass", "youngs_modulus": 5e6, "poisson": 0.3, "density": 2500.0,
                      "restitution": 0.5, "friction": 0.5}],
        "wall": walls,
        "insert": [{"kind": "lattice", "material": "glass", "radius": 1e-3, "count": count, "jitter": 0.5,
                    "region": {"min": [0.001, 0.001, 0.002], "max": [0.019, 0.019, 0.038]}}],
        "run": {"dt": "auto", "duration": 0.2, "gravity": [0.0, 0.0, -9.81]},
        "output": {"every": 0.04},
    }


@pytest.fixture
def drop() -> dict:
    return box_drop()


@pytest.fixture
def repo() -> pathlib.Path:
    return REPO
