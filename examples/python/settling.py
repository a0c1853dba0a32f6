"""Spheres settling in a quiescent viscous fluid, the drag applied from Python every step.

Each sphere (diameter d, density rho_p) in a fluid of viscosity eta and density rho_f feels
gravity, buoyancy and the Stokes drag F = -3 pi eta d v (Stokes, Trans. Camb. Phil. Soc. 9
(1851) 8; Batchelor, An Introduction to Fluid Dynamics, 1967, §4.9), so that

    m dv/dt = (m - rho_f V) g - 3 pi eta d v,

whose solution from rest is v(t) = v_t (1 - exp(-t / tau)) with the relaxation time
tau = m / (3 pi eta d) = rho_p d^2 / (18 eta) and the terminal velocity
v_t = (1 - rho_f / rho_p) g tau. The engine integrates gravity; the script adds buoyancy and
drag through the external-force hook (sim.set_external_forces), as a CFD-DEM coupling does.

    python examples/python/settling.py          # prints the comparison, exits 1 if off
"""

import math
import sys

import numpy as np

import talus

ETA = 1.0  # Pa s: glycerol
RHO_F = 1260.0  # kg/m3
RHO_P = 2500.0  # kg/m3: glass
G = 9.81  # m/s2
DIAMETERS = [0.6e-3, 0.8e-3, 1.0e-3, 1.2e-3, 1.5e-3]  # m


def scenario() -> talus.Scenario:
    """Glass in empty space: the particles are added from Python, far apart."""
    return talus.Scenario({
        "title": "Stokes settling",
        "domain": {"min": [-0.01, -0.01, -1.0], "max": [0.06, 0.01, 0.01]},
        "material": [{"name": "glass", "youngs_modulus": 5e7, "poisson": 0.24, "density": RHO_P,
                      "restitution": 0.8, "friction": 0.4}],
        # A five-hundredth of the shortest relaxation time.
        "run": {"dt": RHO_P * min(DIAMETERS) ** 2 / (18 * ETA) / 500, "duration": 1.0,
                "gravity": [0.0, 0.0, -G]},
    })


def settle(tau_multiples: float = 10.0):
    """Runs the settling; returns (times, vertical velocities (steps, spheres), diameters)."""
    sim = talus.Simulation(scenario())
    for k, d in enumerate(DIAMETERS):
        sim.add_particle([0.01 * k, 0.0, 0.0], d / 2, "glass")
    d = 2 * sim.radii
    volume = math.pi * d ** 3 / 6
    buoyancy = np.zeros((len(sim), 3))
    buoyancy[:, 2] = RHO_F * volume * G
    tau_max = RHO_P * max(DIAMETERS) ** 2 / (18 * ETA)
    steps = int(round(tau_multiples * tau_max / sim.dt))
    times, vz = [], []
    for _ in range(steps):
        drag = -3 * math.pi * ETA * d[:, None] * sim.velocities
        sim.set_external_forces(buoyancy + drag)
        sim.step(1)
        times.append(sim.time)
        vz.append(sim.velocities[:, 2].copy())
    return np.array(times), np.array(vz), d


def compare(times, vz, d):
    """For each sphere: the terminal velocity and the relaxation time measured, against
    Stokes's; returns rows (d, v_t expected, measured, tau expected, measured, worst relative
    error of v(t) over the approach)."""
    rows = []
    for k, dk in enumerate(d):
        tau = RHO_P * dk ** 2 / (18 * ETA)
        v_t = -(1 - RHO_F / RHO_P) * G * tau
        v = vz[:, k]
        expected = v_t * (1 - np.exp(-times / tau))
        # From one relaxation time on (earlier, v is small and its relative error large).
        later = times >= tau
        worst = float(np.max(np.abs(v[later] - expected[later]) / np.abs(expected[later])))
        # The exponential's rate: ln(1 - v/v_t) = -t / tau, fitted over 1 to 4 tau.
        window = (times >= tau) & (times <= 4 * tau)
        slope = np.polyfit(times[window], np.log(1 - v[window] / v_t), 1)[0]
        rows.append((dk, v_t, float(v[-1]), tau, -1 / slope, worst))
    return rows


def main() -> int:
    times, vz, d = settle()
    rows = compare(times, vz, d)
    print(f"{'d (mm)':>7} {'v_t Stokes':>12} {'v_t Talus':>12} {'tau Stokes':>11} {'tau fit':>11} {'worst |dv|/v':>12}")
    ok = True
    for dk, vt, vm, tau, tfit, worst in rows:
        print(f"{dk * 1e3:7.2f} {vt:12.5e} {vm:12.5e} {tau:11.4e} {tfit:11.4e} {worst:12.2e}")
        ok &= abs(vm / vt - 1) < 5e-3 and abs(tfit / tau - 1) < 5e-3 and worst < 5e-3
    print("within 0.5 % of Stokes's solution" if ok else "OFF by more than 0.5 %")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
