"""The Python package's costs (docs/benchmarks.md): the default scenario stepped from Python
in chunks of 100 steps, against one call for all of them and against `talus.run` (the
command's own loop, its outputs and all); and reading the positions of 10⁶ spheres.

    pip install ./crates/talus-py && python bench/python.py [--rounds 3] [--steps 40000]

Every side runs the same steps of the same scenario from its start (the pour, then the bed);
the rate is particle-steps per second, the particles counted step by step. The sides
alternate within each round (the machine is shared and noisy: compare the ratios of one run).
"""

import argparse
import pathlib
import shutil
import statistics
import tempfile
import time

import numpy as np

import talus


def particle_steps(steps: int, chunk: int) -> int:
    """The particle-steps of the default scenario's first `steps` steps."""
    sim = talus.Simulation()
    total = 0
    for _ in range(steps // chunk):
        n = len(sim)
        sim.step(chunk)
        total += chunk * (n + len(sim)) // 2
    return total


def time_python(steps: int, chunk: int) -> float:
    sim = talus.Simulation()
    t0 = time.perf_counter()
    for _ in range(steps // chunk):
        sim.step(chunk)
    return time.perf_counter() - t0


def time_run(steps: int, folder: pathlib.Path) -> float:
    out = folder / "run"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    talus.run(None, out, steps=steps)
    return time.perf_counter() - t0


def read_positions(particles: int):
    """Median and least time of 20 reads of the positions of a lattice of `particles`."""
    side = round(particles ** (1 / 3))
    count, length = side ** 3, side * 2.2e-3
    big = talus.Simulation({
        "domain": {"min": [0.0, 0.0, 0.0], "max": [length] * 3},
        "material": [{"name": "glass", "youngs_modulus": 5e7, "poisson": 0.24, "density": 2500.0,
                      "restitution": 0.8, "friction": 0.4}],
        "insert": [{"kind": "lattice", "material": "glass", "radius": 1e-3, "count": count,
                    "region": {"min": [0.0, 0.0, 0.0], "max": [length] * 3}}],
        "run": {"dt": 1e-6, "duration": 1e-6, "gravity": [0.0, 0.0, 0.0]},
    })
    reads = []
    for _ in range(20):
        t0 = time.perf_counter()
        x = big.positions
        reads.append(time.perf_counter() - t0)
    assert x.shape == (count, 3) and np.isfinite(x).all()
    return count, statistics.median(reads), min(reads)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=40000)
    ap.add_argument("--particles", type=int, default=1_000_000)
    a = ap.parse_args()
    folder = pathlib.Path(tempfile.mkdtemp(prefix="talus-bench-"))
    work = particle_steps(a.steps, 100)
    times = {"one call": [], "chunks of 100": [], "talus.run": []}
    for _ in range(a.rounds):
        times["one call"].append(time_python(a.steps, a.steps))
        times["chunks of 100"].append(time_python(a.steps, 100))
        times["talus.run"].append(time_run(a.steps, folder))
    print(f"default scenario, first {a.steps} steps ({work / a.steps:.0f} grains on average), "
          f"median of {a.rounds} rounds:")
    base = statistics.median(times["talus.run"])
    for side, t in times.items():
        m = statistics.median(t)
        print(f"  {side:14s} {work / m:12.4g} particle-steps/s   time {m / base:6.3f} of talus.run's")
    count, median, least = read_positions(a.particles)
    print(f"positions of {count} spheres: median {1e3 * median:.2f} ms, least {1e3 * least:.2f} ms of 20 reads")
    shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
