//! The `talus` command as a user meets it: help, checks, errors, runs and their files, read
//! back by an independent VTK reader (PyPI `meshio`, installed by `./test.sh`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

fn talus() -> Command {
    Command::new(env!("CARGO_BIN_EXE_talus"))
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

mod support;
use support::{meshio, text};

#[test]
fn help_and_version_speak_to_a_newcomer() {
    let o = talus().arg("--help").output().unwrap();
    assert!(o.status.success());
    let t = text(&o);
    for word in ["talus run", "talus check", "talus validate", "docs/scenario.md", "--quiet"] {
        assert!(t.contains(word), "--help lacks {word}:\n{t}");
    }
    let o = talus().arg("--version").output().unwrap();
    assert!(o.status.success() && text(&o).contains(env!("CARGO_PKG_VERSION")));
}

#[test]
fn every_example_scenario_checks() {
    let mut n = 0;
    for entry in std::fs::read_dir(repo().join("scenarios")).unwrap() {
        let path = entry.unwrap().path();
        // A scenario that starts from another's saved state is checked once that state exists
        // (shipped.rs: `silo_discharge_starts_from_the_saved_fill`).
        let from_state = std::fs::read_to_string(&path).is_ok_and(|t| t.contains("kind = \"state\""));
        if path.extension().is_some_and(|e| e == "toml") && !from_state {
            let o = talus().arg("check").arg(&path).output().unwrap();
            assert!(o.status.success(), "talus check {} failed:\n{}", path.display(), text(&o));
            let t = text(&o);
            assert!(t.contains("critical") && t.contains("Estimated memory") && t.ends_with("OK\n"), "{t}");
            n += 1;
        }
    }
    assert!(n >= 4, "only {n} scenarios found");
    // The built-in default checks too.
    assert!(talus().arg("check").output().unwrap().status.success());
}

/// Writes the default scenario with one textual change and returns `talus check`'s output.
fn check_modified(dir: &Path, from: &str, to: &str) -> (Output, usize) {
    let base = std::fs::read_to_string(repo().join("scenarios/default.toml")).unwrap();
    assert!(base.contains(from), "default.toml no longer contains {from:?}");
    let changed = base.replacen(from, to, 1);
    let line = changed.lines().position(|l| l.contains(to.lines().next().unwrap())).unwrap() + 1;
    let path = dir.join("bad.toml");
    std::fs::write(&path, changed).unwrap();
    (talus().arg("check").arg(&path).output().unwrap(), line)
}

#[test]
fn misspelt_key_is_rejected_with_its_line_and_name() {
    let dir = tempfile::tempdir().unwrap();
    let (o, line) = check_modified(dir.path(), "restitution = 0.8\nfriction = 0.4", "restitution = 0.8\nfricton = 0.4");
    assert_eq!(o.status.code(), Some(2));
    let t = text(&o);
    assert!(t.contains(&format!("bad.toml:{}:", line + 1)) && t.contains("fricton"), "{t}");
}

#[test]
fn bad_values_are_rejected_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("poisson = 0.24", "poisson = 0.5", "material[0].poisson"),
        ("restitution = 0.8", "restitution = 1.2", "material[0].restitution"),
        ("min = 1.1e-3", "min = -1.1e-3", "insert[0].radius.min"),
        ("density = 2500.0", "density = nan", "material[0].density"),
        ("duration = 0.8", "duration = 0.0", "run.duration"),
        ("material = \"glass\"", "material = \"glas\"", "insert[0].material"),
        ("dt = \"auto\"", "dt = 1e-3", "run.dt"),
        ("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]", "wall[0].normal"),
    ];
    for (from, to, field) in cases {
        let (o, line) = check_modified(dir.path(), from, to);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{to}: {t}");
        assert!(!t.contains("panicked"), "{t}");
        assert!(t.contains(&format!("bad.toml:{line}:")), "{to}: no line {line}: {t}");
        assert!(t.contains(field), "{to}: no field {field}: {t}");
    }
    // A wrong type and a missing section are caught by the parser, with the line.
    let (o, line) = check_modified(dir.path(), "density = 2500.0", "density = \"heavy\"");
    assert!(o.status.code() == Some(2) && text(&o).contains(&format!("bad.toml:{line}:")), "{}", text(&o));
    let (o, _) = check_modified(dir.path(), "[run]", "[runn]");
    assert!(o.status.code() == Some(2) && text(&o).contains("runn"), "{}", text(&o));
}

const TINY: &str = include_str!("fixtures/tiny.toml");

#[test]
fn a_run_writes_files_an_independent_reader_opens() {
    let dir = tempfile::tempdir().unwrap();
    let scn = dir.path().join("tiny.toml");
    std::fs::write(&scn, TINY).unwrap();
    let out = dir.path().join("out");
    let o = talus().arg("run").arg(&scn).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("particles.pvd"), "the run says what it wrote: {}", text(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["particles"], 27);
    assert_eq!(summary["steps"], 3000);
    assert!(summary["particle_steps_per_second"].as_f64().unwrap() > 0.0);
    // The host's memory: the process's peak, over the particles (Linux says it).
    let (peak, per) = (&summary["host_memory"]["peak_bytes"], &summary["host_memory"]["peak_bytes_per_particle"]);
    assert!(peak.as_u64().unwrap() > 1 << 20 && (per.as_f64().unwrap() - peak.as_f64().unwrap() / 27.0).abs() < 1e-6);
    assert!(text(&o).contains("Host memory: "), "{}", text(&o));
    let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
    assert!(series.lines().next().unwrap().starts_with("time,step,particles,kinetic_translational"));
    assert!(series.lines().count() > 10);
    let finals = std::fs::read_to_string(out.join("final_state.csv")).unwrap();
    assert_eq!(finals.lines().count(), 28);
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    let frames = pvd.matches("<DataSet").count();
    assert!(frames >= 2, "{pvd}");
    let last = format!("particles_{:05}.vtu", frames - 1);
    let script = format!(
        "import meshio\nm = meshio.read({p:?})\nc = meshio.read({c:?})\n\
         assert m.cells[0].type == 'vertex'\n\
         print(len(m.points), sorted(m.point_data), float(m.point_data['radius'].min()), len(c.cells[0].data), float(c.cell_data['normal_force'][0].max()))",
        p = out.join(&last).display().to_string(),
        c = out.join(format!("contacts_{:05}.vtu", frames - 1)).display().to_string()
    );
    if let Some(res) = meshio(&script) {
        let parts: Vec<&str> = res.split_whitespace().collect();
        assert_eq!(parts[0], "27", "{res}");
        assert!(
            res.contains("'angular_velocity'")
                && res.contains("'force'")
                && res.contains("'id'")
                && res.contains("'velocity'"),
            "{res}"
        );
        assert_eq!(parts.iter().rev().nth(2).unwrap().parse::<f64>().unwrap(), 1e-3);
        assert!(parts[parts.len() - 2].parse::<usize>().unwrap() >= 9, "the bed touches the floor: {res}");
        assert!(parts[parts.len() - 1].parse::<f64>().unwrap() > 0.0, "{res}");
    }
}

#[test]
fn default_scenario_starts_and_writes_a_collection() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("default");
    let o = talus().args(["run", "--steps", "15000", "--quiet", "--out"]).arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let n = summary["particles"].as_u64().unwrap();
    assert!(n > 100, "particles poured by then: {n}");
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    let frames = pvd.matches("<DataSet").count();
    let script = format!(
        "import meshio\nprint(len(meshio.read({:?}).points))",
        out.join(format!("particles_{:05}.vtu", frames - 1)).display().to_string()
    );
    if let Some(res) = meshio(&script) {
        assert_eq!(res.parse::<u64>().unwrap(), n);
    }
}

#[test]
fn sigterm_stops_after_the_current_step_and_keeps_everything() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("interrupted");
    let mut child = talus()
        .args(["run", "--quiet", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is under way (its first frame exists), then ask it to stop.
    for _ in 0..200 {
        if out.join("particles.pvd").exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let st = Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(st.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true);
    let steps = summary["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < summary["steps_planned"].as_u64().unwrap());
    // The last frame is the state at the stop.
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    let t_last: f64 = pvd.rsplit("timestep=\"").next().unwrap().split('"').next().unwrap().parse().unwrap();
    let t_sim = summary["simulated_time"].as_f64().unwrap();
    assert!((t_last - t_sim).abs() < 1e-9 * t_sim.max(1.0), "{t_last} vs {t_sim}");
    assert!(out.join("final_state.csv").exists());
    // A checkpoint of the stopped state, to resume from.
    assert_eq!(summary["checkpoint"]["step"].as_u64(), Some(steps));
    assert!(out.join("checkpoint.bin").exists());
}

#[test]
fn validate_prints_a_table_and_passes() {
    let o = talus().args(["validate", "--case", "counter-rotating", "--case", "hertz-impact"]).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("expected") && t.contains("measured") && t.contains("pass") && !t.contains("FAIL"), "{t}");
    assert!(t.contains("glass-glass") && t.contains("F_max"), "{t}");
    let o = talus().args(["validate", "--case", "no-such-case"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = talus().args(["validate", "--list"]).output().unwrap();
    assert!(text(&o).contains("elastic-gas"));
}

/// `talus bench` with a list of thread counts times one deck once per entry, each run going on
/// from where the one before stopped; a count that is not a number is refused by name.
#[test]
fn bench_times_one_deck_once_per_thread_count() {
    let o =
        talus().args(["bench", "gas", "--particles", "1000", "--steps", "50", "--threads", "1,2"]).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let heads: Vec<&str> = t.lines().filter(|l| l.starts_with("gas")).collect();
    assert_eq!(heads.len(), 2, "{t}");
    assert!(heads[0].contains("1000 spheres, 50 steps timed in") && heads[0].ends_with("on 1 thread"), "{t}");
    assert!(heads[1].contains("timed after the runs above") && heads[1].ends_with("on 2 threads"), "{t}");
    // The second run starts from the energy the first ended with.
    let energies: Vec<(&str, &str)> = t
        .lines()
        .filter_map(|l| l.trim().strip_prefix("kinetic energy: translational "))
        .map(|l| l.split_once(',').unwrap().0.split_once(" -> ").unwrap())
        .collect();
    assert_eq!(energies.len(), 2, "{t}");
    assert_eq!(energies[0].1, energies[1].0, "{t}");
    for bad in ["0", "1,x", ""] {
        let o =
            talus().args(["bench", "gas", "--particles", "1000", "--steps", "5", "--threads", bad]).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "--threads {bad:?}: {}", text(&o));
        assert!(text(&o).contains("--threads"), "{}", text(&o));
    }
}

#[test]
fn resume_continues_exactly_where_the_run_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let (whole, split) = (dir.path().join("whole"), dir.path().join("split"));
    let ok = |args: &[&str], out: &Path| {
        let o = talus().args(args).arg("--out").arg(out).arg("--quiet").output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    };
    ok(&["run", "--steps", "4000"], &whole);
    ok(&["run", "--steps", "2000"], &split);
    let ck = split.join("checkpoint.bin");
    ok(&["run", "--steps", "2000", "--resume", ck.to_str().unwrap()], &split);
    // The states after 4000 steps are bitwise the same: their checkpoints are byte for byte.
    assert_eq!(std::fs::read(whole.join("checkpoint.bin")).unwrap(), std::fs::read(&ck).unwrap());
    assert_eq!(
        std::fs::read(whole.join("final_state.csv")).unwrap(),
        std::fs::read(split.join("final_state.csv")).unwrap()
    );
    // The series is the same, plus the row the first part wrote when it stopped at step 2000.
    let (a, b) = (
        std::fs::read_to_string(whole.join("series.csv")).unwrap(),
        std::fs::read_to_string(split.join("series.csv")).unwrap(),
    );
    let extra: Vec<&str> = b.lines().filter(|l| !a.lines().any(|m| m == *l)).collect();
    assert_eq!(extra.len(), 1, "{extra:?}");
    assert_eq!(extra[0].split(',').nth(1), Some("2000"));
    assert!(a.lines().all(|l| b.lines().any(|m| m == l)));
    // A damaged or foreign checkpoint is refused with the reason.
    let bytes = std::fs::read(&ck).unwrap();
    let cut = dir.path().join("cut.bin");
    std::fs::write(&cut, &bytes[..bytes.len() - 100]).unwrap();
    let o =
        talus().args(["run", "--quiet", "--resume"]).arg(&cut).arg("--out").arg(dir.path().join("x")).output().unwrap();
    assert!(!o.status.success() && text(&o).contains("truncated"), "{}", text(&o));
    let scn = dir.path().join("tiny.toml");
    std::fs::write(&scn, TINY).unwrap();
    let o = talus()
        .args(["run", "--quiet"])
        .arg(&scn)
        .arg("--resume")
        .arg(&ck)
        .arg("--out")
        .arg(dir.path().join("y"))
        .output()
        .unwrap();
    assert!(!o.status.success() && text(&o).contains("another scenario"), "{}", text(&o));
}

/// A finished run goes on when its scenario's duration is raised: resumed from its last
/// checkpoint, it ends in the state of the longer run, bit for bit, and keeps its series. A
/// resume at the end says how to go further, `--steps` past the end says where the run stops,
/// and a resume under other physics is refused naming the part that changed.
#[test]
fn a_finished_run_is_extended_by_raising_its_duration() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo().join("scenarios/default.toml")).unwrap();
    let with = |old: &str, new: &str, name: &str| {
        assert!(base.contains(old), "{old}");
        let path = dir.path().join(name);
        std::fs::write(&path, base.replace(old, new)).unwrap();
        path
    };
    let short = with("duration = 0.8 ", "duration = 0.02", "short.toml");
    let long = with("duration = 0.8 ", "duration = 0.04", "long.toml");
    let run = |scn: &Path, out: &Path, more: &[&str]| {
        let o = talus().arg("run").arg(scn).arg("--out").arg(out).args(more).output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
        text(&o)
    };
    let (whole, split) = (dir.path().join("whole"), dir.path().join("split"));
    run(&long, &whole, &["-q"]);
    let t = run(&short, &split, &["--steps", "100000"]);
    assert!(t.contains("would go") && t.contains("past the scenario's end"), "{t}");
    let ck = split.join("checkpoint.bin");
    let ck_arg = ck.to_str().unwrap();
    let t = run(&short, &split, &["--resume", ck_arg]);
    assert!(t.contains("the run is complete") && t.contains("raise [run] duration"), "{t}");
    run(&long, &split, &["-q", "--resume", ck_arg]);
    for file in ["checkpoint.bin", "final_state.csv"] {
        assert!(std::fs::read(whole.join(file)).unwrap() == std::fs::read(split.join(file)).unwrap(), "{file}");
    }
    // Every row of the longer run's series, and the row the short run wrote at its end when
    // that was not a sampled step.
    let (a, b) = (
        std::fs::read_to_string(whole.join("series.csv")).unwrap(),
        std::fs::read_to_string(split.join("series.csv")).unwrap(),
    );
    assert!(a.lines().all(|l| b.lines().any(|m| m == l)));
    assert!(b.lines().count() <= a.lines().count() + 1);
    let heavier = with("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, -5.0]", "heavier.toml");
    let o = talus().arg("run").arg(&heavier).args(["--resume", ck_arg, "--out"]).arg(&split).output().unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("written for another scenario: the scenario's [run] changed"), "{}", text(&o));
    assert!(text(&o).contains("not the physics"), "{}", text(&o));
}

#[test]
fn sigkill_leaves_every_written_frame_and_row_readable() {
    let dir = tempfile::tempdir().unwrap();
    let scn = dir.path().join("often.toml");
    // The default scenario with a frame every 200 steps.
    let text_in = std::fs::read_to_string(repo().join("scenarios/default.toml"))
        .unwrap()
        .replace("every = 0.02 ", "every_steps = 200 ");
    assert!(text_in.contains("every_steps = 200"));
    std::fs::write(&scn, text_in).unwrap();
    let out = dir.path().join("killed");
    let mut child = talus()
        .arg("run")
        .arg(&scn)
        .args(["--quiet", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    for _ in 0..400 {
        let n = std::fs::read_to_string(out.join("particles.pvd")).map(|t| t.matches("<DataSet").count()).unwrap_or(0);
        if n >= 6 {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let pvd = std::fs::read_to_string(out.join("particles.pvd")).unwrap();
    let listed = |pvd: &str| -> Vec<String> {
        pvd.lines().filter_map(|l| Some(l.split("file=\"").nth(1)?.split('"').next()?.to_string())).collect()
    };
    let mut files = listed(&pvd);
    assert!(files.len() >= 6, "{pvd}");
    files.extend(listed(&std::fs::read_to_string(out.join("contacts.pvd")).unwrap()));
    for f in &files {
        let bytes = std::fs::read(out.join(f)).unwrap();
        assert!(bytes.ends_with(b"</VTKFile>\n"), "{f} is complete");
    }
    let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let cols = series.lines().next().unwrap().split(',').count();
    for line in series.lines().filter(|l| !l.is_empty()) {
        assert_eq!(line.split(',').count(), cols, "a complete row: {line}");
    }
    // Every frame is readable by the independent reader, the first ones too (before the pour
    // starts they hold no particle, and no contact): each is read, and the particle counts
    // add up to what the frames declare.
    let names = files.iter().map(|f| format!("{:?}", out.join(f).display().to_string())).collect::<Vec<_>>().join(",");
    let declared: usize = files
        .iter()
        .filter(|f| f.starts_with("particles"))
        .map(|f| {
            let head = String::from_utf8_lossy(&std::fs::read(out.join(f)).unwrap()[..600]).to_string();
            head.split("NumberOfPoints=\"").nth(1).unwrap().split('"').next().unwrap().parse::<usize>().unwrap()
        })
        .sum();
    let script = format!(
        "import meshio\nfs = [{names}]\nms = [meshio.read(f) for f in fs]\n\
         print(len(ms), sum(len(m.points) for f, m in zip(fs, ms) if 'particles_' in f))"
    );
    if let Some(res) = meshio(&script) {
        assert_eq!(res, format!("{} {declared}", files.len()));
    }
}

#[test]
fn blow_up_names_step_particle_and_what_to_try_and_keeps_the_last_good_state() {
    let dir = tempfile::tempdir().unwrap();
    let scn = dir.path().join("unstable.toml");
    // A time step 60 times the critical one, allowed: the run must fail loudly, not drift on.
    let t = TINY.replace(
        "[run]\nsteps = 3000",
        "[run]\nsteps = 3000\ndt = 5e-3\nallow_unstable_dt = true\ngravity = [0.0, 0.0, -500.0]",
    );
    std::fs::write(&scn, t).unwrap();
    let out = dir.path().join("out");
    let o = talus().arg("run").arg(&scn).arg("--out").arg(&out).arg("--quiet").output().unwrap();
    let msg = text(&o);
    assert_eq!(o.status.code(), Some(1), "{msg}");
    for word in ["blew up at step", "particle id", "smaller time step", "checkpoint.bin"] {
        assert!(msg.contains(word), "missing {word:?}: {msg}");
    }
    assert!(out.join("checkpoint.bin").exists() && out.join("particles.pvd").exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["error"].as_str().unwrap().contains("blew up"));
}

#[test]
fn bad_input_catalogue_is_refused_without_a_panic() {
    let dir = tempfile::tempdir().unwrap();
    // (change to the default scenario, field the error must name)
    let cases = [
        ("youngs_modulus = 5.0e7", "youngs_modulus = inf", "material[0].youngs_modulus"),
        ("youngs_modulus = 5.0e7", "youngs_modulus = -1.0", "material[0].youngs_modulus"),
        ("friction = 0.4", "friction = -0.1", "material[0].friction"),
        ("friction = 0.4", "friction = nan", "material[0].friction"),
        ("max = [0.06, 0.06, 0.12]", "max = [0.06, 0.06, -0.12]", "domain.max"),
        ("max = [0.06, 0.06, 0.12]", "max = [0.0, 0.0, 0.0]", "domain.max"),
        ("max = [0.06, 0.06, 0.12]", "max = [0.06, 0.06, nan]", "domain.max"),
        (
            "region = { min = [0.002, 0.002, 0.06], max = [0.058, 0.058, 0.11] }",
            "region = { min = [0.002, 0.002, 0.06], max = [0.058, 0.058, 0.5] }",
            "insert[0].region",
        ),
        ("rate = 10000.0", "rate = 1e30", "insert[0].rate"),
        ("rate = 10000.0", "rate = -5.0", "insert[0].rate"),
        ("end = 0.3", "end = inf", "insert[0]"),
        ("velocity = [0.0, 0.0, -0.5]", "velocity = [0.0, inf, -0.5]", "insert[0].velocity"),
        ("gravity = [0.0, 0.0, -9.81]", "gravity = [0.0, 0.0, nan]", "run.gravity"),
        ("every = 0.02", "every = -1.0", "output.every"),
        ("point = [0.06, 0.0, 0.0]", "point = [inf, 0.0, 0.0]", "wall[2].point"),
        ("picture = { color = \"height\" }", "picture = { color = \"sped\" }", "analysis.picture.color"),
        ("picture = { color = \"height\" }", "discharge = { outlet = 0 }", "analysis.discharge.outlet"),
        ("picture = { color = \"height\" }", "repose = { flank = [0.9, 0.2] }", "analysis.repose.flank"),
        ("max = [0.05, 0.05, 0.008] } }", "max = [0.01, 0.05, 0.008] } }", "analysis.bulk.region"),
        ("picture = { color = \"height\" }", "forces = { lairs = 3 }", "lairs"),
        ("[output]", "[[variant]]\nname = \"a\"\nset = { \"material[3].friction\" = 0.1 }\n[output]", "variant[0].set"),
        ("[output]", "[[variant]]\nname = \"a\"\nset = { \"run.dt\" = -1.0 }\n[output]", "run.dt"),
        ("duration = 0.8 ", "backend = \"tpu\"\nduration = 0.8 ", "tpu"),
        ("[output]", "[gpu]\nslots = 0\n[output]", "gpu.slots"),
        ("[output]", "[gpu]\nmax_neighbors = 100000\n[output]", "gpu.max_neighbors"),
        ("[output]", "[gpu]\nslot = 4\n[output]", "slot"),
    ];
    for (from, to, field) in cases {
        let (o, _) = check_modified(dir.path(), from, to);
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{to}: {t}");
        assert!(!t.contains("panicked"), "{t}");
        assert!(t.contains(field), "{to}: no field {field}: {t}");
    }
    // The corpus of inputs that once broke something, or nearly: each refused cleanly.
    for entry in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/corpus")).unwrap() {
        let path = entry.unwrap().path();
        let o = talus().arg("check").arg(&path).output().unwrap();
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{}: {t}", path.display());
        assert!(t.contains(path.file_name().unwrap().to_str().unwrap()) && !t.contains("panicked"), "{t}");
    }
}

#[test]
fn render_draws_any_finished_run_and_refuses_other_folders() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let scn = repo().join("scenarios/lattice-drop.toml");
    let o =
        talus().args(["--quiet", "run"]).arg(&scn).arg("--out").arg(&out).args(["--steps", "300"]).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let o = talus().arg("render").arg(&out).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("snapshot.png"), "{t}");
    let png = std::fs::read(out.join("snapshot.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    assert!(report["particles"].as_u64().unwrap() > 0);
    // Not a run folder: a clear error, no panic.
    let o = talus().arg("render").arg(dir.path()).output().unwrap();
    let t = text(&o);
    assert_eq!(o.status.code(), Some(1), "{t}");
    assert!(t.contains("not a run folder") && !t.contains("panicked"), "{t}");
}

/// True when `talus` finds a GPU adapter (lavapipe in CI); otherwise says why the GPU run
/// tests skip (`TALUS_REQUIRE_TOOLS=1` makes that a failure).
fn gpu_available(dir: &Path) -> bool {
    let path = dir.join("probe.toml");
    std::fs::write(&path, TINY.replace("steps = 3000", "steps = 1")).unwrap();
    let o = talus()
        .args(["run", "--quiet", "--backend", "gpu"])
        .arg(&path)
        .arg("-o")
        .arg(dir.join("probe"))
        .output()
        .unwrap();
    if o.status.success() {
        return true;
    }
    let t = text(&o);
    assert!(t.contains("no GPU adapter") && !t.contains("panicked"), "{t}");
    support::tools::skipped("the GPU run tests", "a Vulkan device", &t);
    false
}

#[test]
fn gpu_backend_runs_a_scenario_file_unchanged_and_agrees_with_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    // 27 spheres dropped on a floor: same particles, same settled heights as the CPU run
    // within f32 round-off grown over 3000 steps (a settled lattice: 1 % of a radius).
    let path = dir.path().join("tiny.toml");
    std::fs::write(&path, TINY).unwrap();
    let mut finals = Vec::new();
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(backend);
        let o = talus().args(["run", "--backend", backend]).arg(&path).arg("-o").arg(&out).output().unwrap();
        let t = text(&o);
        assert!(o.status.success(), "{backend}: {t}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["backend"]["kind"], backend, "{summary}");
        assert_eq!(summary["steps"], 3000);
        if backend == "gpu" {
            assert!(t.contains("Backend: GPU"), "{t}");
            assert!(
                summary["backend"]["device_steps"] == 3000 && summary["backend"]["max_slots_used"].as_u64() > Some(0),
                "{summary}"
            );
        }
        let csv = std::fs::read_to_string(out.join("final_state.csv")).unwrap();
        let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        let (iid, iz) = (head.iter().position(|h| *h == "id").unwrap(), head.iter().position(|h| *h == "z").unwrap());
        let mut rows: Vec<(u64, f64)> = csv
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[iid].parse().unwrap(), f[iz].parse().unwrap())
            })
            .collect();
        rows.sort_by_key(|r| r.0);
        finals.push(rows);
    }
    assert_eq!(finals[0].len(), 27);
    assert_eq!(finals[0].iter().map(|r| r.0).collect::<Vec<_>>(), finals[1].iter().map(|r| r.0).collect::<Vec<_>>());
    for (c, g) in finals[0].iter().zip(&finals[1]) {
        assert!((c.1 - g.1).abs() < 1e-5, "particle {}: z {} on the CPU, {} on the GPU", c.0, c.1, g.1);
    }
    // A scenario feature the device lacks is refused before the first step, naming it.
    let sheared = repo().join("scenarios/simple-shear.toml");
    let o = talus()
        .args(["run", "--quiet", "--backend", "gpu"])
        .arg(&sheared)
        .arg("-o")
        .arg(dir.path().join("m"))
        .output()
        .unwrap();
    let t = text(&o);
    assert!(!o.status.success() && t.contains("Lees-Edwards shear") && !t.contains("panicked"), "{t}");
}

/// The columns `names` of every row of a run's `final_state.csv`.
fn final_columns(out: &Path, names: &[&str]) -> Vec<Vec<f64>> {
    let csv = std::fs::read_to_string(out.join("final_state.csv")).unwrap();
    let head: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let at: Vec<usize> = names.iter().map(|n| head.iter().position(|h| h == n).unwrap()).collect();
    csv.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            at.iter().map(|&k| f[k].parse().unwrap()).collect()
        })
        .collect()
}

#[test]
fn the_mesh_box_scenario_pours_on_the_device_as_on_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    // The shipped STL box, its first 0.15 s (760 grains poured, the first ones landed and
    // bouncing on the mesh floor): the same grains on both backends, their mean height within
    // 0.5 % and mean squared speed within 3 % (measured: 0.03 % and 0.2 %), every grain inside
    // the box on the device.
    let scenario = std::fs::read_to_string(repo().join("scenarios/mesh-box.toml")).unwrap();
    let stl = repo().join("scenarios/meshes/box.stl");
    let short = scenario
        .replace("duration = 0.5", "duration = 0.15")
        .replace("\"meshes/box.stl\"", &format!("{:?}", stl.display().to_string()));
    let path = dir.path().join("mesh-box.toml");
    std::fs::write(&path, short).unwrap();
    let mut stats = Vec::new();
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(backend);
        let o = talus().args(["run", "--quiet", "--backend", backend]).arg(&path).arg("-o").arg(&out).output().unwrap();
        assert!(o.status.success(), "{backend}: {}", text(&o));
        let rows = final_columns(&out, &["x", "y", "z", "vx", "vy", "vz"]);
        let n = rows.len() as f64;
        let height = rows.iter().map(|r| r[2]).sum::<f64>() / n;
        let speed2 = rows.iter().map(|r| r[3] * r[3] + r[4] * r[4] + r[5] * r[5]).sum::<f64>() / n;
        let landed = rows.iter().filter(|r| r[2] < 3e-3).count();
        if backend == "gpu" {
            let inside = |r: &Vec<f64>| (0.0..0.06).contains(&r[0]) && (0.0..0.06).contains(&r[1]) && r[2] > 0.0;
            assert!(rows.iter().all(inside), "a grain left the mesh box on the device");
            // The device counts its own stretches' particle-steps, each batch poured in one.
            let summary: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
            let work = summary["particle_steps"].as_u64().unwrap();
            let steps = summary["backend"]["device_steps"].as_u64().unwrap();
            assert!(work > steps && work < 760 * steps, "{work} particle-steps in {steps} steps");
        }
        eprintln!("{backend}: {} grains, mean height {height:.6} m, mean v² {speed2:.5}, {landed} landed", rows.len());
        stats.push((rows.len(), height, speed2, landed));
    }
    let (cpu, gpu) = (stats[0], stats[1]);
    assert_eq!(cpu.0, gpu.0, "grains poured");
    assert!(gpu.3 >= 20 && cpu.3 >= 20, "grains on the floor: {cpu:?} {gpu:?}");
    assert!((gpu.1 / cpu.1 - 1.0).abs() < 0.005 && (gpu.2 / cpu.2 - 1.0).abs() < 0.03, "CPU {cpu:?}, GPU {gpu:?}");
}

/// The rows of an output folder's `series.csv`, by column name.
fn series_rows(out: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(out.join("series.csv")).unwrap();
    let mut lines = text.lines();
    let names = lines.next().unwrap().split(',').map(str::to_string).collect();
    (names, lines.map(|l| l.split(',').map(str::to_string).collect()).collect())
}

#[test]
fn series_rows_observed_on_the_device_are_the_rows_of_its_state() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    // The shipped lattice drop, 3000 steps (the beads falling and the lower layers landing), a
    // row and a frame every 200 steps: the rows are observed on the device (the state stays
    // there, the frames written from its snapshot and recorded contacts), or, with a checkpoint
    // at every row, each row is the host's of the state the device gave back. The device steps
    // the same trajectory either way, so the rows agree as two sums of one state do: steps,
    // times, particles exactly, energies within 10⁻⁴, contacts within 1 % + 2.
    let scenario = std::fs::read_to_string(repo().join("scenarios/lattice-drop.toml")).unwrap();
    let (mut rows, mut outs) = (Vec::new(), Vec::new());
    for host in [false, true] {
        let checkpoints = if host { "\ncheckpoint_every_steps = 200" } else { "" };
        let output = format!("[output]\nevery_steps = 200\nseries_every_steps = 200{checkpoints}");
        let changed = scenario.replace("[output]\nevery = 0.01", &output);
        assert_ne!(changed, scenario, "the scenario's [output] changed");
        let path = dir.path().join(format!("drop-{host}.toml"));
        std::fs::write(&path, changed).unwrap();
        let out = dir.path().join(format!("out-{host}"));
        let mut run = talus();
        let o = run.args(["run", "--quiet", "--backend", "gpu", "--steps", "3000"]).arg(&path).arg("-o").arg(&out);
        let o = o.output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        let observed = summary["backend"]["rows_observed_on_device"].as_u64().unwrap();
        let recorded = summary["backend"]["contact_networks_recorded_on_device"].as_u64().unwrap();
        // Rows and frames at 200 … 2800 (3000 is the run's end, its state written).
        assert_eq!((observed, recorded), if host { (0, 0) } else { (14, 14) }, "{summary}");
        rows.push(series_rows(&out));
        outs.push(out);
    }
    // Each frame's contacts recorded on the device are those the host lists from the state
    // (their forces differ by the dashpots' half step: `vtk_frames_written_on_the_device_show_its_state`).
    let shown = same_contacts(&outs, 16, false);
    assert!(shown > 50, "the frames show the beads on the floor: {shown} contacts");
    let ((names, seen), (_, host)) = (&rows[0], &rows[1]);
    assert_eq!(seen.len(), 16, "rows 0 to 3000");
    let col = |name: &str| names.iter().position(|n| n == name).unwrap();
    for (a, b) in seen.iter().zip(host) {
        for exact in ["time", "step", "particles", "lost"] {
            assert_eq!(a[col(exact)], b[col(exact)], "{exact}");
        }
        for energy in ["kinetic_translational", "potential_gravity", "elastic"] {
            let (x, y): (f64, f64) = (a[col(energy)].parse().unwrap(), b[col(energy)].parse().unwrap());
            assert!((x - y).abs() <= 1e-4 * y.abs().max(1e-12), "step {}: {energy} {x} against {y}", a[col("step")]);
        }
        let (x, y): (u64, u64) = (a[col("contacts")].parse().unwrap(), b[col("contacts")].parse().unwrap());
        assert!(x.abs_diff(y) <= 2 + y / 100, "step {}: contacts {x} against {y}", a[col("step")]);
    }
    let landed: u64 = seen.last().unwrap()[col("contacts")].parse().unwrap();
    assert!(landed > 50, "the beads reached the floor: {landed} contacts");
}

/// The particles of each VTK frame in `out`, by id: position, velocity, angular velocity,
/// force, torque, then radius, mass and material.
fn frames_by_id(out: &Path) -> Vec<std::collections::BTreeMap<u64, [f64; 18]>> {
    let mut frames = Vec::new();
    for k in 0.. {
        let path = out.join(format!("particles_{k:05}.vtu"));
        if !path.exists() {
            break;
        }
        let f = talus_cli::vtk::read::read(&path).unwrap();
        let v = |name: &str| f.vector(name, &path).unwrap();
        let s = |name: &str| f.scalar(name, &path).unwrap().to_vec();
        let (vel, w, force, torque) = (v("velocity"), v("angular_velocity"), v("force"), v("torque"));
        let (ids, r, m, mat) = (s("id"), s("radius"), s("mass"), s("material"));
        let by_id = (0..ids.len()).map(|i| {
            let mut row = [0.0; 18];
            for (c, x) in [f.points[i], vel[i], w[i], force[i], torque[i]].iter().enumerate() {
                row[3 * c..3 * c + 3].copy_from_slice(x);
            }
            row[15..].copy_from_slice(&[r[i], m[i], mat[i]]);
            (ids[i] as u64, row)
        });
        frames.push(by_id.collect());
    }
    frames
}

#[test]
fn vtk_frames_written_on_the_device_show_its_state() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    // Frames are written from the device's snapshot and the contacts it recorded (the state
    // stays there), or, with a checkpoint at each frame, from the state taken back to the
    // host. The device steps one trajectory either way: each frame shows the same particles
    // with the same positions, velocities and angular velocities, radii, masses and
    // materials, the same clumps, the walls where the servos stand, all to the bit; its
    // forces, torques and contacts are the device's (f32) in the one, the host's f64
    // evaluation of the state in the other: forces within 10⁻³ of the frame's largest (f32
    // resolves the floor's overlaps of about 0.4 µm at grain-sized offsets to some 10⁻⁴ of
    // them; measured 1.5×10⁻⁴), the same contacts (but one in a hundred at the threshold of
    // touching), their overlaps within 2×10⁻³ + 1 nm. Undamped contacts (restitution 1): the
    // host's evaluation of a returned state sees the velocities at the step's end, where the
    // step's own evaluation (the device's, and a CPU run's) saw those of its middle.
    //
    // The shipped oedometer's first 1500 steps, a frame every 500: a bed settling under its
    // servo lid.
    let output = "[output]\nevery = 0.05\nseries_every = 0.002\ncontacts = false";
    let runs = frames_on_device_and_host(dir.path(), "oedometer", (output, "restitution = 0.3"), 1000);
    let (device, host) = (frames_by_id(&runs[0]), frames_by_id(&runs[1]));
    same_frames(&device, &host);
    // A frame without contacts holds one placeholder cell.
    assert!(same_contacts(&runs, 4, true) > 10, "the grains touch");
    for k in 0..device.len() {
        assert_eq!(walls_of(&runs[0], k), walls_of(&runs[1], k), "frame {k}: the walls");
    }
    // The servo walls are drawn where they stand in each frame, not once where they started.
    assert_ne!(walls_of(&runs[0], 0), walls_of(&runs[0], 3), "the servos moved the walls");
    // The shipped clumps (rods and tetrahedra) falling and landing: their members and the
    // bodies of the clumps.
    let runs = frames_on_device_and_host(dir.path(), "clumps", ("[output]\nevery = 0.02", "restitution = 0.5"), 500);
    // (Its clumps are still falling apart from each other in these steps: their frames hold
    // no contacts to compare.)
    same_frames(&frames_by_id(&runs[0]), &frames_by_id(&runs[1]));
    for k in 0..4 {
        let bodies = |out: &Path| talus_cli::vtk::read::read(&out.join(format!("bodies_{k:05}.vtu"))).unwrap();
        let (d, h) = (bodies(&runs[0]), bodies(&runs[1]));
        assert!(d.points.len() > 10, "frame {k} shows the clumps");
        assert_eq!(d.points, h.points, "frame {k}: the clumps' centres");
        for name in ["body", "template", "mass", "velocity", "angular_velocity", "orientation", "axis_1"] {
            assert_eq!(d.fields[name].values, h.fields[name].values, "frame {k}: the clumps' {name}");
        }
    }
}

/// Runs the shipped scenario `name` on the device for 1500 steps with a frame (contacts
/// included) every 500, its `[output]` (`output`, the text replaced) without checkpoints
/// between and with one at each frame, and its contacts undamped (`restitution`, replaced by
/// 1): the two output folders; frames at steps 0, 500, 1000 and 1500, those at 500 and 1000
/// written from the device in the first (its state returned to the host once, at the end),
/// from the host's state in the second (returned at each).
fn frames_on_device_and_host(dir: &Path, name: &str, (output, restitution): (&str, &str), every: u64) -> Vec<PathBuf> {
    let scenario = std::fs::read_to_string(repo().join(format!("scenarios/{name}.toml"))).unwrap();
    let mut runs = Vec::new();
    for host in [false, true] {
        let checkpoints = if host { format!("\ncheckpoint_every_steps = {every}") } else { String::new() };
        let frames = format!("[output]\nevery_steps = {every}\ncontacts = true{checkpoints}");
        let kept = output.lines().skip(2).filter(|l| l.starts_with("series")).collect::<Vec<_>>().join("\n");
        let changed = scenario.replace(output, &format!("{frames}\n{kept}")).replace(restitution, "restitution = 1.0");
        assert!(!changed.contains(output) && !changed.contains(restitution), "{name}: the scenario changed");
        let path = dir.join(format!("{name}-{host}.toml"));
        std::fs::write(&path, changed).unwrap();
        let out = dir.join(format!("{name}-out-{host}"));
        let steps = (3 * every).to_string();
        let args = ["run", "--quiet", "--backend", "gpu", "--steps", &steps];
        let o = talus().args(args).arg(&path).arg("-o").arg(&out).output().unwrap();
        assert!(o.status.success(), "{name}: {}", text(&o));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        let backend = &summary["backend"];
        let (returns, recorded) =
            (backend["host_returns"].as_u64(), backend["contact_networks_recorded_on_device"].as_u64());
        assert_eq!(
            (returns, recorded),
            if host { (Some(3), Some(0)) } else { (Some(1), Some(2)) },
            "{name}: {summary}"
        );
        runs.push(out);
    }
    runs
}

/// The contacts of frame `k` in `out` by their pair (particle ids, the lower first; or the
/// particle and −1 − the wall): overlap, normal force, tangential force's magnitude.
fn contacts_of(out: &Path, k: usize) -> std::collections::BTreeMap<(u64, i64), [f64; 3]> {
    let path = out.join(format!("contacts_{k:05}.vtu"));
    let f = talus_cli::vtk::read::read(&path).unwrap();
    let s = |name: &str| f.scalar(name, &path).unwrap().to_vec();
    let (a, b, wall, overlap, fnm) = (s("a"), s("b"), s("wall"), s("overlap"), s("normal_force_magnitude"));
    let ft = s("tangential_force_magnitude");
    let key = |i: usize| match wall[i] as i64 {
        -1 => ((a[i] as u64).min(b[i] as u64), a[i].max(b[i]) as i64),
        w => (a[i] as u64, -1 - w),
    };
    let shown: std::collections::BTreeMap<_, _> = (0..a.len()).map(|i| (key(i), [overlap[i], fnm[i], ft[i]])).collect();
    assert_eq!(shown.len(), a.len(), "{}: each contact once", path.display());
    shown
}

/// Asserts that the contact networks of the `frames` frames of one trajectory, written from
/// the device and from the host, are the same ([`vtk_frames_written_on_the_device_show_its_state`]);
/// their forces too where `forces` (contacts without dashpots). The number of contacts of the
/// last frame but one (the last is the host's in both).
fn same_contacts(runs: &[PathBuf], frames: usize, forces: bool) -> usize {
    assert!(!runs[0].join(format!("contacts_{frames:05}.vtu")).exists(), "{frames} frames");
    for k in 0..frames {
        let (d, h) = (contacts_of(&runs[0], k), contacts_of(&runs[1], k));
        let one_side =
            d.keys().filter(|c| !h.contains_key(c)).count() + h.keys().filter(|c| !d.contains_key(c)).count();
        assert!(one_side <= 2 + h.len() / 100, "frame {k}: {one_side} of {} contacts on one side only", h.len());
        let largest = h.values().map(|c| c[1]).fold(0.0, f64::max);
        for (c, (x, y)) in d.iter().filter_map(|(c, x)| Some((c, (x, h.get(c)?)))) {
            let (dx, dy) = (x[0], y[0]);
            assert!((dx - dy).abs() <= 2e-3 * dy + 1e-9, "frame {k}, contact {c:?}: overlap {dx} against {dy}");
            for m in (1..3).filter(|_| forces) {
                let (fx, fy) = (x[m], y[m]);
                assert!((fx - fy).abs() <= 1e-3 * largest, "frame {k}, contact {c:?}: force {fx} against {fy}");
            }
        }
    }
    contacts_of(&runs[1], frames - 2).len()
}

/// Asserts that the frames of one trajectory, written from the device and from the host,
/// show the same particles ([`vtk_frames_written_on_the_device_show_its_state`]).
fn same_frames(
    device: &[std::collections::BTreeMap<u64, [f64; 18]>],
    host: &[std::collections::BTreeMap<u64, [f64; 18]>],
) {
    assert_eq!(device.len(), 4, "frames at steps 0, 500, 1000, 1500");
    assert_eq!(device.len(), host.len());
    for (k, (d, h)) in device.iter().zip(host).enumerate() {
        assert!(d.len() > 100, "frame {k} shows the grains: {}", d.len());
        assert_eq!(d.keys().collect::<Vec<_>>(), h.keys().collect::<Vec<_>>(), "frame {k}: the same particles");
        let largest = |c: usize| h.values().flat_map(|r| r[c..c + 3].to_vec()).fold(0.0, |m, x| x.abs().max(m));
        let (f_max, t_max) = (largest(9), largest(12));
        for (id, (a, b)) in d.keys().map(|id| (id, (&d[id], &h[id]))) {
            for c in (0..9).chain(15..18) {
                // Equal values (a clump member's still spin is 0 on the one, −0 on the other).
                assert_eq!(a[c], b[c], "frame {k}, particle {id}, column {c}");
            }
            for c in 9..15 {
                let scale = if c < 12 { f_max } else { t_max };
                let (x, y) = (a[c], b[c]);
                assert!(
                    (x - y).abs() <= 1e-3 * scale,
                    "frame {k}, particle {id}, column {c}: {x} against {y} (largest {scale})"
                );
            }
        }
    }
}

/// The points of the moving walls' frame `k` in `out`.
fn walls_of(out: &Path, k: usize) -> Vec<[f64; 3]> {
    talus_cli::vtk::read::read(&out.join(format!("walls_{k:05}.vtu"))).unwrap().points
}

#[test]
fn servo_walls_steer_on_the_device_as_on_the_cpu() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    // The shipped triaxial preparation's first 1500 steps: five servo walls, each holding a
    // pressure over the face between two pairs of facing walls, their targets ramping up as
    // they close in on the sample. Each wall's offset on the device follows the CPU's within
    // 10⁻⁴ of it (f32 against f64; measured 2×10⁻⁶ after 3000 steps).
    let scenario = repo().join("scenarios/triaxial-prep.toml");
    let mut offsets = Vec::new();
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(backend);
        let mut run = talus();
        let args = ["run", "--quiet", "--backend", backend, "--variant", "dense", "--steps", "1500"];
        let o = run.args(args).arg(&scenario).arg("-o").arg(&out).output().unwrap();
        assert!(o.status.success(), "{backend}: {}", text(&o));
        // A variant's files go into its own folder.
        let (names, rows) = series_rows(&out.join("dense"));
        let servos: Vec<usize> = (0..names.len()).filter(|&k| names[k].ends_with("_servo")).collect();
        assert_eq!(servos.len(), 5, "{names:?}");
        offsets.push(
            rows.iter()
                .map(|r| servos.iter().map(|&k| r[k].parse::<f64>().unwrap()).collect::<Vec<_>>())
                .collect::<Vec<_>>(),
        );
    }
    assert_eq!(offsets[0].len(), offsets[1].len());
    let last = offsets[0].last().unwrap();
    assert!(last.iter().all(|o| *o > 5e-7), "the walls close in: {last:?}");
    for (c, g) in offsets[0].iter().zip(&offsets[1]) {
        for (a, b) in c.iter().zip(g) {
            assert!((a - b).abs() <= 1e-4 * a.abs() + 1e-12, "servo offset: CPU {a}, GPU {b}");
        }
    }
}

/// 60 grains poured in batches fall through an outlet (also run under mpirun by mpi_cli.rs).
const POUR_OUTLET: &str = include_str!("fixtures/pour-outlet.toml");

#[test]
fn gpu_backend_takes_pours_and_outlets_from_the_host() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    // 60 grains poured in batches fall through the outlet: on both backends every grain is
    // inserted once and removed once, by the host, between device steps.
    let path = dir.path().join("pour.toml");
    std::fs::write(&path, POUR_OUTLET).unwrap();
    for backend in ["cpu", "gpu"] {
        let out = dir.path().join(backend);
        let o = talus().args(["run", "--quiet", "--backend", backend]).arg(&path).arg("-o").arg(&out).output().unwrap();
        assert!(o.status.success(), "{backend}: {}", text(&o));
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["particles"], 0, "{backend}: {summary}");
        assert_eq!(summary["particles_still_to_pour"], 0, "{backend}: {summary}");
        let series = std::fs::read_to_string(out.join("series.csv")).unwrap();
        let head: Vec<&str> = series.lines().next().unwrap().split(',').collect();
        let col = head.iter().position(|h| *h == "outlet0_count").unwrap();
        let last: Vec<&str> = series.lines().last().unwrap().split(',').collect();
        assert_eq!(last[col], "60", "{backend}: removed by the outlet");
        if backend == "gpu" {
            assert!(summary["backend"]["uploads"].as_u64() > Some(3), "one upload per pour batch: {summary}");
        }
    }
}

/// The device machine's script (`bench/gpu-device.sh`) at small sizes on whatever adapter is
/// here: every bench it runs prints its rate, and the beds their contacts and listed
/// neighbours per sphere and a per-kernel profile of a rebuilding and of idle steps.
#[test]
fn the_gpu_device_script_runs_at_small_sizes() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    let out = dir.path().join("bench");
    let o = Command::new("bash")
        .arg(repo().join("bench/gpu-device.sh"))
        .arg("--small")
        .env("OUT", &out)
        .env("TALUS_BIN", env!("CARGO_BIN_EXE_talus"))
        .output()
        .unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    for name in ["chute", "chute-4x2", "bed-1e6", "bed-1e7", "mesh-box", "cpu-bed-1e6"] {
        let figures = std::fs::read_to_string(out.join(format!("{name}.txt"))).unwrap();
        assert!(figures.contains("particle-steps/s") && !figures.contains("panicked"), "{name}: {figures}");
    }
    let bed = std::fs::read_to_string(out.join("bed-1e6.txt")).unwrap();
    assert!(bed.contains("4 copies of a bed of 7500 settled on the host"), "{bed}");
    let coordination = bed
        .lines()
        .find_map(|l| l.trim().split_once(" contacts per sphere with other spheres"))
        .and_then(|(z, _)| z.parse::<f64>().ok())
        .unwrap_or_else(|| panic!("no coordination in {bed}"));
    // A settled bed: about four contacts per sphere (the CPU bed's 4.3), not a loose lattice.
    assert!((3.5..5.0).contains(&coordination), "{coordination}: {bed}");
    assert!(bed.contains("listed neighbours per sphere"), "{bed}");
    let build = bed.lines().find(|l| l.trim_start().starts_with("build_nbrs")).unwrap_or_else(|| panic!("{bed}"));
    let times: Vec<f64> = build.split_whitespace().skip(1).map(|x| x.parse().unwrap()).collect();
    // The neighbour build does its work in the rebuilding step and returns at once otherwise.
    assert!(times.len() == 2 && times[0] > times[1], "{build}");
}

/// `talus check` of a scenario that chose the GPU says whether it fits the adapter here: its
/// arrays' pieces and the storage bindings they take against the adapter's.
#[test]
fn check_says_whether_a_gpu_scenario_fits_the_adapter() {
    let dir = tempfile::tempdir().unwrap();
    if !gpu_available(dir.path()) {
        return;
    }
    let path = dir.path().join("gpu.toml");
    std::fs::write(&path, TINY.replace("[run]", "[run]\nbackend = \"gpu\"")).unwrap();
    let o = talus().arg("check").arg(&path).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains(": fits its binding limits (1 piece(s) of up to") && t.contains("storage bindings of its"),
        "{t}"
    );
}
