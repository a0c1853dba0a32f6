"""A parameter sweep from Python: the angle of repose of a poured heap against the grains'
sliding friction, with a Matplotlib plot when Matplotlib is installed.

    python examples/python/sweep.py              # 0.1 to 0.9, about a minute a friction
    python examples/python/sweep.py --quick      # a small heap at two frictions (the test)

Each friction pours the same grains onto a rough base (a bed of fixed grains), lets the heap
come to rest and fits its flanks as `talus render` does (docs/analysis.md). The heap of the
full sweep is small (a few thousand grains): its angles scatter by a degree or two.
"""

import sys

import talus


def heap(friction: float, grains: int, seed: int = 11) -> talus.Scenario:
    """Glass beads of 1 mm poured at `grains` per second for one second onto a rough base."""
    pour_time = 1.0
    return talus.Scenario({
        "title": f"Heap, friction {friction}",
        "seed": seed,
        "domain": {"min": [-0.05, -0.05, -0.02], "max": [0.05, 0.05, 0.08]},
        "material": [{"name": "glass", "youngs_modulus": 5e6, "poisson": 0.3, "density": 2500.0,
                      "restitution": 0.3, "friction": friction}],
        "insert": [
            {"kind": "random", "material": "glass", "radius": 1e-3, "fixed": True, "solid_fraction": 0.3,
             "region": {"min": [-0.045, -0.045, 0.0], "max": [0.045, 0.045, 0.002]}},
            {"kind": "pour", "material": "glass", "radius": {"dist": "uniform", "min": 0.95e-3, "max": 1.05e-3},
             "region": {"min": [-0.006, -0.006, 0.04], "max": [0.006, 0.006, 0.05]},
             "rate": float(grains) / pour_time, "end": pour_time, "velocity": [0.0, 0.0, -0.3]},
        ],
        "run": {"dt": "auto", "dt_fraction": 0.2, "duration": pour_time + 0.6},
    })


def angle(friction: float, grains: int):
    """The fitted angle of repose and its uncertainty (degrees)."""
    sim = talus.Simulation(heap(friction, grains), threads=2)
    sim.run()  # the scenario's duration: the pour and the time to come to rest
    fit = sim.angle_of_repose(center=(0.0, 0.0), base=0.002)
    if fit is None:
        raise RuntimeError(f"no heap to fit at friction {friction}")
    return fit["angle_deg"], fit["uncertainty_deg"]


def main() -> int:
    quick = "--quick" in sys.argv
    frictions = [0.1, 0.8] if quick else [0.1, 0.2, 0.3, 0.5, 0.7, 0.9]
    grains = 1200 if quick else 4000
    results = []
    for mu in frictions:
        a, da = angle(mu, grains)
        results.append((mu, a, da))
        print(f"friction {mu:.2f}: angle of repose {a:5.1f} ± {da:.1f}°", flush=True)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib is not installed: no plot)")
    else:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.errorbar([r[0] for r in results], [r[1] for r in results], yerr=[r[2] for r in results], fmt="o-")
        ax.set_xlabel("sliding friction μ")
        ax.set_ylabel("angle of repose (°)")
        fig.tight_layout()
        fig.savefig("repose-sweep.png", dpi=120)
        print("plot: repose-sweep.png")
    # More friction, a steeper heap.
    return 0 if results[-1][1] > results[0][1] else 1


if __name__ == "__main__":
    sys.exit(main())
