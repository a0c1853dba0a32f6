"""Talus: discrete element simulation of granular materials, driven from Python.

    import talus
    sim = talus.Simulation(talus.Scenario("scenarios/default.toml"))
    sim.run(duration=0.01)
    print(sim.time, sim.positions.shape)

The scenario files are the ones the ``talus`` command reads (docs/scenario.md), checked by the
same code; the engine is the same CPU engine (bitwise the same trajectory as ``talus run``).
docs/python.md documents every function.
"""

from __future__ import annotations

import csv
import json
import math
import os
import pathlib
import re
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _talus
from ._talus import DEFAULT_SCENARIO, ScenarioError, TalusError

__all__ = [
    "Scenario",
    "Simulation",
    "Run",
    "run",
    "render",
    "read_run",
    "read_frame",
    "TalusError",
    "ScenarioError",
    "DEFAULT_SCENARIO",
]

PathLike = Union[str, "os.PathLike[str]"]


class Scenario:
    """A scenario: the TOML text the ``talus`` command reads, checked on creation.

    ``Scenario()`` is the built-in default (3000 glass beads poured into a box);
    ``Scenario("path/to/file.toml")`` (or a ``pathlib.Path``) reads a file; a string that is not
    a file's name is taken as TOML text; a dict is the same schema as nested dicts and lists.
    Relative paths inside it (meshes, saved states) are read from the file's folder, or from
    ``base_dir``. A bad field raises :class:`ScenarioError` with the file, line and field.
    """

    def __init__(self, source: Union[None, PathLike, str, Dict[str, Any]] = None, *,
                 name: Optional[str] = None, base_dir: Optional[PathLike] = None):
        path = None
        if source is None:
            text, label = DEFAULT_SCENARIO, "default (built in)"
        elif isinstance(source, dict):
            text, label = _talus.toml_of(source), name or "scenario (dict)"
        elif isinstance(source, os.PathLike) or (isinstance(source, str) and _names_a_file(source)):
            path = pathlib.Path(source)
            try:
                text = path.read_text(encoding="utf-8")
            except OSError as e:
                raise ScenarioError(f"{path}: cannot read the scenario: {e.strerror}") from None
            label = name or str(path)
            if base_dir is None:
                base_dir = path.parent
        elif isinstance(source, str):
            text, label = source, name or "scenario (text)"
        else:
            raise TypeError(f"a scenario is a path, TOML text or a dict, not a {type(source).__name__}")
        self._set(text, label, base_dir, path)

    def _set(self, text: str, label: str, base_dir: Optional[PathLike], path: Optional[pathlib.Path]) -> None:
        _talus.check_scenario(label, text)
        self.text: str = text
        self.name: str = label
        self.base_dir: Optional[str] = None if base_dir is None else os.fspath(base_dir)
        self.path: Optional[pathlib.Path] = path

    @classmethod
    def from_file(cls, path: PathLike) -> "Scenario":
        """The scenario in the TOML file ``path``."""
        return cls(pathlib.Path(path))

    @classmethod
    def from_toml(cls, text: str, *, name: Optional[str] = None,
                  base_dir: Optional[PathLike] = None) -> "Scenario":
        """A scenario from TOML text (never taken for a file name)."""
        s = cls.__new__(cls)
        s._set(text, name or "scenario (text)", base_dir, None)
        return s

    @classmethod
    def from_dict(cls, d: Dict[str, Any], *, name: Optional[str] = None,
                  base_dir: Optional[PathLike] = None) -> "Scenario":
        """A scenario from a dict of the TOML schema."""
        return cls(d, name=name, base_dir=base_dir)

    def __repr__(self) -> str:
        return f"Scenario({self.name!r})"


def _names_a_file(s: str) -> bool:
    # TOML text holds a line break or an `=`; a file name rarely does.
    return s.endswith(".toml") or ("\n" not in s and "=" not in s and os.path.exists(s))


def _scenario(s: Union[Scenario, PathLike, str, Dict[str, Any], None]) -> Scenario:
    return s if isinstance(s, Scenario) else Scenario(s)


def _vectors(a: Any, n: int, what: str) -> np.ndarray:
    """``a`` as a C-contiguous float64 array of shape (n, 3), or ValueError naming ``what``."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n, 3):
        raise ValueError(f"{what} must have shape ({n}, 3), not {a.shape}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        raise ValueError(f"{what}: row {int(np.argmax(bad))} is not finite")
    return a


def _vector(v: Sequence[float], what: str) -> Tuple[float, float, float]:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,):
        raise ValueError(f"{what} must be three numbers, not shape {a.shape}")
    return (float(a[0]), float(a[1]), float(a[2]))


class Simulation:
    """A scenario built into the engine, stepped from Python.

    Arrays come out as copies (float64, one row per particle in the engine's order, which
    changes when it reorders or removes particles: ``ids`` names the rows). Set them back with
    the ``set_*`` methods between steps.
    """

    def __init__(self, scenario: Union[Scenario, PathLike, str, Dict[str, Any], None] = None, *,
                 threads: int = 1):
        self.scenario = _scenario(scenario)
        if threads < 1:
            raise ValueError(f"threads must be at least 1, not {threads}")
        self._sim = _talus.Simulation(self.scenario.name, self.scenario.text,
                                      self.scenario.base_dir, threads)

    # Stepping.
    def step(self, n: int = 1) -> None:
        """Advances ``n`` steps (the GIL released; Ctrl-C raises KeyboardInterrupt between steps,
        the state valid)."""
        if n < 0:
            raise ValueError(f"cannot step {n} times")
        self._sim.step(int(n))

    def run(self, duration: Optional[float] = None, *, until: Optional[float] = None,
            steps: Optional[int] = None) -> None:
        """Advances by ``duration`` seconds, to the time ``until``, by ``steps`` steps, or, with
        none of them, to the end of the scenario's ``run.duration``."""
        given = [x is not None for x in (duration, until, steps)]
        if sum(given) > 1:
            raise ValueError("give one of duration, until and steps")
        dt = self._sim.dt
        if duration is not None:
            n = _steps_for(duration, dt, "duration")
        elif until is not None:
            n = _steps_for(until - self.time, dt, "until - time")
        elif steps is not None:
            n = int(steps)
        else:
            n = max(self._sim.scenario_steps - self._sim.steps, 0)
        self.step(n)

    # The clock and settings.
    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return self._sim.time

    @property
    def steps(self) -> int:
        """Steps taken."""
        return self._sim.steps

    @property
    def dt(self) -> float:
        """Time step (s)."""
        return self._sim.dt

    @property
    def scenario_steps(self) -> int:
        """The scenario's step count (``run.duration`` over the time step)."""
        return self._sim.scenario_steps

    @property
    def warnings(self) -> List[str]:
        """What the scenario says but probably does not mean."""
        return self._sim.warnings

    @property
    def gravity(self) -> np.ndarray:
        """Gravity (m/s²)."""
        return np.array(self._sim.gravity)

    def set_gravity(self, g: Sequence[float]) -> None:
        """Changes gravity (m/s²) from the next force evaluation on (the half kick that opens
        the next step still uses the forces of the state as it is)."""
        self._sim.set_gravity(_vector(g, "gravity"))

    def __len__(self) -> int:
        return len(self._sim)

    # The state (copies).
    positions = property(lambda self: self._sim.positions, doc="Centres (m), (N, 3).")
    velocities = property(lambda self: self._sim.velocities, doc="Velocities (m/s), (N, 3).")
    angular_velocities = property(lambda self: self._sim.angular_velocities,
                                  doc="Angular velocities (rad/s), (N, 3).")
    orientations = property(lambda self: self._sim.orientations,
                            doc="Unit quaternions body to world, scalar last (x, y, z, w), (N, 4).")
    forces = property(lambda self: self._sim.forces,
                      doc="Forces of the last evaluation, gravity and external forces included (N), (N, 3).")
    torques = property(lambda self: self._sim.torques, doc="Torques of the last evaluation (N m), (N, 3).")
    radii = property(lambda self: self._sim.radii, doc="Radii (m), (N,).")
    masses = property(lambda self: self._sim.masses, doc="Masses (kg), (N,); a clump member's is its clump's.")
    ids = property(lambda self: self._sim.ids, doc="Stable ids, int64 (N,).")
    materials = property(lambda self: self._sim.materials, doc="Material indices, int64 (N,).")
    material_names = property(lambda self: self._sim.material_names, doc="Material names by index.")
    fixed = property(lambda self: self._sim.fixed, doc="Frozen particles, bool (N,).")
    bodies = property(lambda self: self._sim.bodies, doc="The clump of each particle (-1: none), int64 (N,).")
    external_forces = property(lambda self: self._sim.external_forces,
                               doc="External forces held now (N), (N, 3).")
    external_torques = property(lambda self: self._sim.external_torques,
                                doc="External torques held now (N m), (N, 3).")
    wall_forces = property(lambda self: self._sim.wall_forces,
                           doc="Force the particles exert on each wall (N), (W, 3).")
    wall_torques = property(lambda self: self._sim.wall_torques,
                            doc="Torque on each wall about its centre of motion (N m), (W, 3).")

    # Changes between steps.
    def set_velocities(self, v: Any) -> None:
        """Sets every velocity (m/s), (N, 3)."""
        self._sim.set_velocities(_vectors(v, len(self), "velocities"))

    def set_angular_velocities(self, w: Any) -> None:
        """Sets every angular velocity (rad/s), (N, 3)."""
        self._sim.set_angular_velocities(_vectors(w, len(self), "angular_velocities"))

    def set_positions(self, x: Any) -> None:
        """Moves the particles (m), (N, 3); a clump's members move only with their body."""
        self._sim.set_positions(_vectors(x, len(self), "positions"))

    def set_external_forces(self, forces: Any, torques: Any = None) -> None:
        """Holds these forces (N) and torques (N m), (N, 3) each, on the particles, added to
        every step's forces until changed (the hook of a coupled fluid solver)."""
        f = _vectors(forces, len(self), "forces")
        t = None if torques is None else _vectors(torques, len(self), "torques")
        self._sim.set_external_forces(f, t)

    def clear_external_forces(self) -> None:
        """Removes every external force and torque."""
        self._sim.clear_external_forces()

    def add_particle(self, position: Sequence[float], radius: float, material: Union[int, str] = 0, *,
                     velocity: Sequence[float] = (0.0, 0.0, 0.0),
                     angular_velocity: Sequence[float] = (0.0, 0.0, 0.0), fixed: bool = False) -> int:
        """Adds a sphere; returns its id."""
        return self._sim.add_particle(_vector(position, "position"), float(radius), material,
                                      _vector(velocity, "velocity"),
                                      _vector(angular_velocity, "angular_velocity"), bool(fixed))

    def remove_particles(self, ids: Any) -> int:
        """Removes the particles with these ids (their contact histories go with them)."""
        ids = np.ascontiguousarray(np.atleast_1d(ids), dtype=np.int64)
        return self._sim.remove_particles(ids)

    def move_wall(self, wall: int, displacement: Sequence[float]) -> None:
        """Moves wall ``wall`` (its index in the scenario's order) by ``displacement`` (m)."""
        self._sim.move_wall(int(wall), _vector(displacement, "displacement"))

    def set_wall_velocity(self, wall: int, velocity: Sequence[float]) -> None:
        """Sets wall ``wall``'s translational velocity (m/s) from now on, from where it stands."""
        self._sim.set_wall_velocity(int(wall), _vector(velocity, "velocity"))

    # What it finds.
    def contacts(self) -> Dict[str, np.ndarray]:
        """The contacts now: ``i`` (id), ``j`` (id, -1 for a wall), ``wall`` (index, -1 for a
        particle), ``point``, ``normal`` (unit, from j or the wall to i), ``overlap`` (m),
        ``normal_force`` and ``tangential_force`` (on i, N)."""
        return self._sim.contacts()

    def kinetic_energy(self) -> Tuple[float, float]:
        """Translational and rotational kinetic energy (J)."""
        return self._sim.kinetic_energy()

    def coordination_number(self) -> float:
        """Mean particle–particle contacts per particle."""
        return self._sim.coordination_number()

    def angle_of_repose(self, *, center: Optional[Sequence[float]] = None, base: Optional[float] = None,
                        sectors: int = 8) -> Optional[Dict[str, Any]]:
        """The heap's angle of repose as ``talus render`` fits it (docs/analysis.md), or None."""
        opts: Dict[str, Any] = {"sectors": int(sectors)}
        if center is not None:
            opts["center"] = [float(center[0]), float(center[1])]
        if base is not None:
            opts["base"] = float(base)
        return _json(self._sim.analyse("repose", opts))

    def force_statistics(self, *, bin: float = 0.2) -> Optional[Dict[str, Any]]:
        """Statistics of the normal contact forces (P(f/<f>), its exponential tail), or None
        for fewer than 20 contacts."""
        return _json(self._sim.analyse("forces", {"bin": float(bin)}))

    def bulk(self, min: Sequence[float], max: Sequence[float], *, points: int = 60) -> Dict[str, Any]:
        """Solid fraction and coordination of the grains in the box [min, max] (m)."""
        opts = {"min": list(_vector(min, "min")), "max": list(_vector(max, "max")), "points": int(points)}
        return _json(self._sim.analyse("bulk", opts))

    # Files.
    def write_frame(self, dir: PathLike) -> None:
        """Writes a VTK frame into ``dir`` (continuing its .pvd collections), as ``talus run``."""
        self._sim.write_frame(os.fspath(dir))

    def write_state(self, path: PathLike) -> None:
        """Writes every particle as ``talus run``'s final_state.csv."""
        self._sim.write_state(os.fspath(path))

    def save_checkpoint(self, path: PathLike) -> None:
        """Writes a checkpoint (``talus run``'s checkpoint.bin format)."""
        self._sim.save_checkpoint(os.fspath(path))

    def load_checkpoint(self, path: PathLike) -> None:
        """Replaces the state by a checkpoint's of this scenario (from Python or ``talus run``)."""
        self._sim.load_checkpoint(os.fspath(path))

    def __repr__(self) -> str:
        return f"Simulation({self.scenario.name!r}, particles={len(self)}, t={self.time:.6g} s)"


def _steps_for(seconds: float, dt: float, what: str) -> int:
    if not math.isfinite(seconds) or seconds < 0:
        raise ValueError(f"{what} must be a finite time >= 0, not {seconds}")
    # The nearest whole number of steps: a duration of k dt is k steps despite round-off.
    return int(round(seconds / dt))


def _json(text: Optional[str]) -> Any:
    return None if text is None else json.loads(text)


def run(scenario: Union[Scenario, PathLike, str, Dict[str, Any], None] = None, out: Optional[PathLike] = None, *,
        threads: int = 1, steps: Optional[int] = None, seed: Optional[int] = None,
        resume: Optional[PathLike] = None, variant: Optional[str] = None, jobs: int = 1,
        quiet: bool = True) -> "Run":
    """Runs a scenario into ``out`` exactly as ``talus run`` does (frames, series.csv,
    checkpoints, final_state.csv, and the report when the scenario has ``[analysis]``);
    returns the finished :class:`Run`. Raises TalusError when the run fails (what it wrote is
    kept) and KeyboardInterrupt on Ctrl-C (the run stopped after its current step, its outputs
    written)."""
    s = _scenario(scenario)
    if out is None:
        stem = s.path.stem if s.path is not None else "default"
        out = pathlib.Path("out") / stem
    code = _talus.run(s.name, s.text, os.fspath(out), s.base_dir,
                      None if s.path is None else os.fspath(s.path), int(threads), steps, seed,
                      None if resume is None else os.fspath(resume), variant, int(jobs), bool(quiet))
    if code != 0:
        raise TalusError(f"the run of {s.name} ended with exit code {code} (its message is on stderr)")
    return Run(out)


def render(dir: PathLike) -> Dict[str, Any]:
    """Analyses a finished run's folder as ``talus render`` does (report.md, analysis.json,
    pictures) and returns analysis.json as a dict."""
    return json.loads(_talus.render(os.fspath(dir)))


def read_frame(path: PathLike) -> Dict[str, Any]:
    """A VTK frame written by Talus as arrays: ``points`` (N, 3), each data array by name,
    and the grid's ``field_data`` (a dict)."""
    return _talus.read_frame(os.fspath(path))


class Run:
    """A run's folder, as ``talus run`` (or :func:`run`) left it."""

    def __init__(self, dir: PathLike):
        self.dir = pathlib.Path(dir)
        if not self.dir.is_dir():
            raise FileNotFoundError(f"{self.dir} is not a run's folder")

    @property
    def series(self) -> Dict[str, np.ndarray]:
        """series.csv as one float64 array per column (``time``, ``step``, energies, wall forces, ...;
        docs/output.md lists them)."""
        return _read_columns(self.dir / "series.csv")

    def dataframe(self):
        """series.csv as a pandas DataFrame (pandas must be installed)."""
        import pandas  # noqa: PLC0415 (optional dependency)
        return pandas.DataFrame(self.series)

    @property
    def final_state(self) -> Dict[str, np.ndarray]:
        """final_state.csv as arrays by column (``id``, ``x``, ``vx``, ..., ``material_name``)."""
        return _read_columns(self.dir / "final_state.csv")

    @property
    def frames(self) -> List[Tuple[float, pathlib.Path]]:
        """The particle frames: (time, file) in order, from particles.pvd."""
        pvd = self.dir / "particles.pvd"
        if not pvd.exists():
            return []
        found = re.findall(r'timestep="([^"]+)"[^>]*file="([^"]+)"', pvd.read_text())
        return [(float(t), self.dir / f) for t, f in found]

    def frame(self, k: int = -1) -> Dict[str, Any]:
        """Particle frame ``k`` (default the last) as arrays (see :func:`read_frame`)."""
        frames = self.frames
        if not frames:
            raise FileNotFoundError(f"{self.dir} holds no particle frames")
        return read_frame(frames[k][1])

    @property
    def analysis(self) -> Optional[Dict[str, Any]]:
        """analysis.json, when the run was analysed."""
        p = self.dir / "analysis.json"
        return json.loads(p.read_text()) if p.exists() else None

    def render(self) -> Dict[str, Any]:
        """Analyses the run (see :func:`render`)."""
        return render(self.dir)

    def __repr__(self) -> str:
        return f"Run({str(self.dir)!r})"


def read_run(dir: PathLike) -> Run:
    """The run in folder ``dir``: its series, frames, final state and analysis."""
    return Run(dir)


def _read_columns(path: pathlib.Path) -> Dict[str, np.ndarray]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path} is empty")
    header, body = rows[0], rows[1:]
    out: Dict[str, np.ndarray] = {}
    for k, name in enumerate(header):
        col = [r[k] if k < len(r) else "" for r in body]
        try:
            out[name] = np.array([float(x) if x != "" else math.nan for x in col], dtype=np.float64)
        except ValueError:
            out[name] = np.array(col, dtype=object)
    return out
