"""The Python API against the engine: shapes, dtypes and values, the same errors as the
`talus` command, a Python-driven run bitwise the same as `talus run`, checkpoints, Ctrl-C."""

import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import talus
from conftest import REPO, box_drop


# Scenarios.

def test_a_scenario_comes_from_a_file_a_string_a_dict_or_the_default(tmp_path, drop):
    assert "Glass beads poured" in talus.Scenario().text
    from_dict = talus.Scenario(drop)
    path = tmp_path / "drop.toml"
    path.write_text(from_dict.text)
    from_file = talus.Scenario(path)
    assert from_file.path == path and from_file.base_dir == str(tmp_path)
    assert talus.Scenario(str(path)).text == from_dict.text
    from_text = talus.Scenario.from_toml(from_dict.text)
    a, b = talus.Simulation(from_file), talus.Simulation(from_text)
    assert len(a) == len(b) == 300
    np.testing.assert_array_equal(a.positions, b.positions)


def test_a_bad_field_raises_the_located_message_of_the_command(tmp_path, drop):
    drop["material"][0]["friction"] = -0.5
    path = tmp_path / "bad.toml"
    path.write_text(talus.Scenario.from_toml(talus._talus.toml_of(drop), name="x").text)
    with pytest.raises(talus.ScenarioError) as e:
        talus.Simulation(talus.Scenario(path))
    text = str(e.value)
    assert str(path) in text and "friction" in text, text
    # The same words as `talus check`.
    with pytest.raises(talus.ScenarioError, match="unknown field `frction`"):
        talus.Scenario.from_toml(path.read_text().replace("friction", "frction"))
    with pytest.raises(talus.ScenarioError, match="cannot read"):
        talus.Scenario(tmp_path / "missing.toml")


def test_a_dict_that_toml_cannot_hold_is_refused_naming_the_key(drop):
    drop["run"]["duration"] = None
    with pytest.raises(ValueError, match=r"run.duration is None"):
        talus.Scenario(drop)
    drop["run"]["duration"] = object()
    with pytest.raises(TypeError, match="run.duration"):
        talus.Scenario(drop)
    drop["run"]["duration"] = np.float64(0.05)
    assert talus.Scenario(drop)


def test_a_gpu_scenario_is_refused_before_the_run(drop):
    drop["run"]["backend"] = "gpu"
    with pytest.raises(NotImplementedError, match="talus run --backend gpu"):
        talus.Simulation(drop)


# The state.

def test_arrays_have_numpy_shapes_and_dtypes(drop):
    sim = talus.Simulation(drop)
    sim.step(10)
    n = len(sim)
    for name in ["positions", "velocities", "angular_velocities", "forces", "torques",
                 "external_forces", "external_torques"]:
        a = getattr(sim, name)
        assert a.shape == (n, 3) and a.dtype == np.float64, name
    assert sim.orientations.shape == (n, 4)
    np.testing.assert_allclose(np.linalg.norm(sim.orientations, axis=1), 1.0, rtol=1e-12)
    for name, dtype in [("radii", np.float64), ("masses", np.float64), ("ids", np.int64),
                        ("materials", np.int64), ("fixed", np.bool_), ("bodies", np.int64)]:
        a = getattr(sim, name)
        assert a.shape == (n,) and a.dtype == dtype, name
    assert sim.wall_forces.shape == (5, 3) and sim.wall_torques.shape == (5, 3)
    assert sim.material_names == ["glass"]
    assert sorted(sim.ids) == list(range(n))
    np.testing.assert_allclose(sim.masses, 2500.0 * 4 / 3 * np.pi * sim.radii ** 3, rtol=1e-14)


def test_arrays_are_copies_that_stay_valid_after_steps(drop):
    sim = talus.Simulation(drop)
    x = sim.positions
    x_before = x.copy()
    sim.step(200)
    np.testing.assert_array_equal(x, x_before)
    assert not np.array_equal(sim.positions, x_before)


def test_values_agree_with_the_engines_own_output(tmp_path, drop):
    sim = talus.Simulation(drop)
    sim.step(300)
    sim.write_state(tmp_path / "final_state.csv")
    state = talus.Run(tmp_path).final_state
    order = np.argsort(sim.ids)
    np.testing.assert_array_equal(state["id"], sim.ids[order])
    np.testing.assert_allclose(state["x"], sim.positions[order, 0], rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(state["vz"], sim.velocities[order, 2], rtol=1e-8, atol=1e-15)
    t, r = sim.kinetic_energy()
    assert abs(t - 0.5 * np.sum(sim.masses * np.sum(sim.velocities ** 2, axis=1))) <= 1e-12 * t


def test_setters_change_the_state_and_refuse_bad_arrays(drop):
    sim = talus.Simulation(drop)
    n = len(sim)
    v = np.tile([0.1, 0.0, 0.0], (n, 1))
    sim.set_velocities(v)
    np.testing.assert_array_equal(sim.velocities, v)
    sim.set_angular_velocities(np.zeros((n, 3)))
    with pytest.raises(ValueError, match=r"shape \(300, 3\)"):
        sim.set_velocities(np.zeros((n - 1, 3)))
    bad = v.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="row 7 is not finite"):
        sim.set_velocities(bad)
    with pytest.raises(ValueError, match="not finite"):
        sim._sim.set_velocities(bad)  # the extension checks too
    x = sim.positions
    x[0] += [0.0, 0.0, 1e-4]
    sim.set_positions(x)
    np.testing.assert_array_equal(sim.positions[0], x[0])
    with pytest.raises(ValueError):
        sim.set_external_forces(np.zeros((n, 2)))


def test_particles_are_added_and_removed_by_id(drop):
    sim = talus.Simulation(drop)
    new = sim.add_particle([0.01, 0.01, 0.035], 1e-3, "glass", velocity=[0, 0, -1])
    assert new == 300 and len(sim) == 301
    with pytest.raises(ValueError, match="no material 'sand'"):
        sim.add_particle([0.01, 0.01, 0.035], 1e-3, "sand")
    with pytest.raises(ValueError, match="radius"):
        sim.add_particle([0.01, 0.01, 0.035], -1.0, 0)
    sim.step(5)
    assert sim.remove_particles([new, 0, 1]) == 3
    assert len(sim) == 298 and not set(sim.ids) & {new, 0, 1}
    with pytest.raises(ValueError, match="no particle with id 12345"):
        sim.remove_particles([12345])
    sim.step(5)


def test_contacts_and_walls_as_arrays(drop):
    sim = talus.Simulation(drop)
    sim.run(duration=0.15)
    c = sim.contacts()
    k = len(c["i"])
    assert k > 100
    assert c["normal"].shape == (k, 3) and c["tangential_force"].shape == (k, 3) and c["overlap"].shape == (k,)
    on_walls = c["wall"] >= 0
    assert np.all((c["j"] >= 0) != on_walls)
    np.testing.assert_allclose(np.linalg.norm(c["normal"], axis=1), 1.0, rtol=1e-12)
    assert np.all(c["overlap"] > 0)
    # The floor carries what its contacts push on it: the contacts as seen now, their
    # damping at the velocities of the step's end, the wall's force as the step evaluated it,
    # at its half-step velocities (velocity Verlet); the bed is at rest to a part in 10^3.
    floor = c["wall"] == 0
    assert -sim.wall_forces[0, 2] == pytest.approx(c["normal_force"][floor, 2].sum(), rel=1e-3)
    assert 0 < sim.coordination_number() < 12


def test_a_moved_wall_is_felt(drop):
    sim = talus.Simulation(drop)
    sim.run(duration=0.15)
    assert sim.wall_forces[0, 2] < 0
    sim.move_wall(0, [0.0, 0.0, -0.01])
    sim.step(1)
    assert sim.wall_forces[0, 2] == 0.0
    sim.set_wall_velocity(0, [0.0, 0.0, 0.1])
    with pytest.raises(IndexError, match="no wall 9"):
        sim.move_wall(9, [0.0, 0.0, 0.0])


# External forces.

def test_a_constant_external_force_is_integrated_exactly():
    scn = {"domain": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0]},
           "material": [{"name": "glass", "youngs_modulus": 5e7, "poisson": 0.24, "density": 2500.0,
                         "restitution": 0.8, "friction": 0.4}],
           "run": {"dt": 1e-6, "duration": 1.0, "gravity": [0.0, 0.0, 0.0]}}
    sim = talus.Simulation(scn)
    sim.add_particle([0.0, 0.0, 0.0], 1e-3, 0)
    f = np.array([[1e-5, 0.0, -2e-5]])
    sim.set_external_forces(f)
    np.testing.assert_array_equal(sim.external_forces, f)
    sim.step(1000)
    t, m = sim.time, sim.masses[0]
    np.testing.assert_allclose(sim.positions[0], f[0] * t * t / (2 * m), rtol=1e-9)
    sim.clear_external_forces()
    assert not sim.external_forces.any()


def test_stokes_settling_follows_the_analytical_solution(repo):
    sys.path.insert(0, str(repo / "examples" / "python"))
    try:
        import settling
    finally:
        sys.path.pop(0)
    rows = settling.compare(*settling.settle())
    for d, vt, vm, tau, tfit, worst in rows:
        assert abs(vm / vt - 1) < 5e-3, (d, vm, vt)
        assert abs(tfit / tau - 1) < 5e-3, (d, tfit, tau)
        assert worst < 5e-3, (d, worst)


# Runs, checkpoints and the command.

def test_a_python_driven_run_is_bitwise_the_same_as_talus_run(tmp_path):
    steps = 4000
    run = talus.run(None, tmp_path / "cli", steps=steps)
    sim = talus.Simulation()
    sim.step(steps)
    sim.save_checkpoint(tmp_path / "py.bin")
    assert (tmp_path / "py.bin").read_bytes() == (run.dir / "checkpoint.bin").read_bytes()
    binary = os.environ.get("TALUS_BIN")
    if binary:
        subprocess.run([binary, "run", "--steps", str(steps), "--out", str(tmp_path / "bin"), "-q"], check=True)
        assert (tmp_path / "bin" / "checkpoint.bin").read_bytes() == (tmp_path / "py.bin").read_bytes()


def test_threads_give_the_same_bits(drop):
    states = []
    for threads in (1, 2):
        sim = talus.Simulation(drop, threads=threads)
        sim.step(500)
        states.append((sim.positions, sim.velocities))
    np.testing.assert_array_equal(states[0][0], states[1][0])
    np.testing.assert_array_equal(states[0][1], states[1][1])


def test_a_checkpoint_continues_bitwise(tmp_path, drop):
    a = talus.Simulation(drop)
    a.step(200)
    forces = np.tile([0.0, 1e-6, 0.0], (len(a), 1))
    a.set_external_forces(forces)
    a.step(100)
    a.save_checkpoint(tmp_path / "c.bin")
    b = talus.Simulation(drop)
    b.load_checkpoint(tmp_path / "c.bin")
    assert b.steps == 300 and b.time == a.time
    np.testing.assert_array_equal(b.external_forces, a.external_forces)
    a.step(300)
    b.step(300)
    np.testing.assert_array_equal(a.positions, b.positions)
    other = talus.Simulation(dict(drop, seed=4))
    with pytest.raises(talus.TalusError, match="another scenario"):
        other.load_checkpoint(tmp_path / "c.bin")


def test_run_writes_what_the_command_writes_and_read_run_reads_it(tmp_path, drop):
    drop["analysis"] = {"bulk": {"region": {"min": [0.004, 0.004, 0.001], "max": [0.016, 0.016, 0.004]}}}
    run = talus.run(drop, tmp_path / "r")
    for name in ["series.csv", "final_state.csv", "checkpoint.bin", "particles.pvd", "report.md", "analysis.json"]:
        assert (run.dir / name).exists(), name
    s = run.series
    assert s["time"].dtype == np.float64 and len(s["time"]) > 10 and np.all(np.diff(s["time"]) > 0)
    frames = run.frames
    assert len(frames) == 6 and frames[0][0] == 0.0
    last = run.frame()
    assert last["points"].shape == (300, 3) and "radius" in last
    assert run.analysis["bulk"]["solid_fraction"] > 0.3
    assert talus.render(run.dir)["bulk"] == run.analysis["bulk"]
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError):
            run.dataframe()
    else:
        assert list(run.dataframe().columns) == list(s)


def test_a_failed_run_raises(tmp_path):
    with pytest.raises(talus.ScenarioError):
        talus.run("title = 'no domain'", tmp_path / "x")
    with pytest.raises(FileNotFoundError):
        talus.read_run(tmp_path / "nothing")


def test_frames_written_from_python_read_back(tmp_path, drop):
    sim = talus.Simulation(drop)
    sim.write_frame(tmp_path)
    sim.step(100)
    sim.write_frame(tmp_path)
    run = talus.Run(tmp_path)
    assert [round(t / sim.dt) for t, _ in run.frames] == [0, 100]
    frame = run.frame(-1)
    order = np.argsort(sim.ids)
    np.testing.assert_allclose(frame["points"][np.argsort(frame["id"])], sim.positions[order], rtol=1e-6)


def test_analyses_of_a_live_simulation(drop):
    sim = talus.Simulation(drop)
    sim.run()
    b = sim.bulk([0.004, 0.004, 0.001], [0.016, 0.016, 0.004])
    assert 0.3 < b["solid_fraction"] < 0.75 and b["contacts"]["coordination"] > 2
    f = sim.force_statistics()
    assert f["contacts"] > 100 and f["mean"] > 0
    # The mean normal force of the bed's pairs, as the contacts list them.
    c = sim.contacts()
    pairs = c["j"] >= 0
    assert f["contacts"] == pairs.sum()
    assert f["mean"] == pytest.approx(np.linalg.norm(c["normal_force"][pairs], axis=1).mean(), rel=1e-12)
    # (The angle of repose is measured on heaps: the sweep example's test.)


# Threads and signals.

def test_stepping_releases_the_gil(drop):
    sim = talus.Simulation(drop)
    ticks = []
    worker = threading.Thread(target=sim.step, args=(10000,))
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    worker.join()
    assert sim.steps == 10000 and len(ticks) > 20


@pytest.fixture
def sigint_raises():
    """Python's own SIGINT handler, whatever the test runner inherited: a process started in
    the background of a non-interactive shell (CI) has SIGINT ignored, and Python then leaves
    it so."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def interrupt_in(seconds: float) -> threading.Timer:
    """Ctrl-C to the main thread in `seconds`."""
    timer = threading.Timer(seconds, lambda: signal.pthread_kill(threading.main_thread().ident, signal.SIGINT))
    timer.start()
    return timer


@pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="needs POSIX signals")
def test_ctrl_c_stops_between_steps_and_leaves_a_valid_state(drop, sigint_raises):
    sim = talus.Simulation(drop)
    timer = interrupt_in(0.3)
    with pytest.raises(KeyboardInterrupt):
        sim.step(10 ** 6)  # about a minute, were it not stopped
    timer.join()
    done = sim.steps
    assert 0 < done < 10 ** 6
    sim.step(10)
    assert sim.steps == done + 10 and np.isfinite(sim.positions).all()


def test_run_durations_and_times(drop):
    sim = talus.Simulation(drop)
    sim.run(duration=10 * sim.dt)
    assert sim.steps == 10
    sim.run(until=25 * sim.dt)
    assert sim.steps == 25
    sim.run(steps=5)
    assert sim.steps == 30
    sim.run()
    assert sim.steps == sim.scenario_steps
    with pytest.raises(ValueError, match="one of"):
        sim.run(duration=1.0, steps=3)
    with pytest.raises(ValueError, match="finite time"):
        sim.run(duration=-1.0)


def test_the_remaining_calls(tmp_path, drop):
    path = tmp_path / "drop.toml"
    path.write_text(talus.Scenario(drop).text)
    assert talus.Scenario.from_file(path).name == str(path)
    assert talus.Scenario.from_dict(drop, name="d").name == "d"
    sim = talus.Simulation(talus.Scenario.from_file(path))
    sim.set_gravity([0.0, 0.0, 0.0])
    np.testing.assert_array_equal(sim.gravity, [0.0, 0.0, 0.0])
    sim.step(10)
    # The forces of the state it was changed in keep the old gravity for the first half kick.
    np.testing.assert_allclose(sim.velocities[:, 2], -9.81 * sim.dt / 2, rtol=1e-12)
    v = sim.velocities
    sim.step(10)
    np.testing.assert_array_equal(sim.velocities, v)
    with pytest.raises(ValueError, match="three numbers"):
        sim.set_gravity([0.0, 1.0])
    with pytest.raises(IndexError, match="no material 3"):
        sim.add_particle([0.01, 0.01, 0.03], 1e-3, 3)
    with pytest.raises(ValueError, match="not a particle id"):
        sim.remove_particles([-4])
    sim.write_frame(tmp_path / "f")
    frame = talus.read_frame(tmp_path / "f" / "particles_00000.vtu")
    assert frame["points"].shape == (300, 3) and frame["velocity"].shape == (300, 3)
    assert repr(sim).startswith("Simulation(") and repr(talus.Run(tmp_path / "f")).startswith("Run(")
    with pytest.raises(TypeError, match="not a int"):
        talus.Scenario(5)


def test_the_sweep_example_runs_and_friction_steepens_the_heap(repo, tmp_path):
    out = subprocess.run([sys.executable, str(repo / "examples" / "python" / "sweep.py"), "--quick"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.count("angle of repose") == 2


@pytest.mark.skipif(not hasattr(signal, "pthread_kill"), reason="needs POSIX signals")
def test_ctrl_c_stops_talus_run_with_its_outputs_written(tmp_path, sigint_raises):
    timer = interrupt_in(1.0)
    with pytest.raises(KeyboardInterrupt):
        talus.run(None, tmp_path / "stopped")
    timer.join()
    run = talus.Run(tmp_path / "stopped")
    assert (run.dir / "checkpoint.bin").exists() and len(run.series["time"]) > 1
    # Stopped early: a later run in the same process is not stopped by the old request.
    assert run.series["time"][-1] < 0.8
    talus.run(None, tmp_path / "after", steps=10)
