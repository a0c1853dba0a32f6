//! What a hostile but realistic user does: stops at any moment (start-up, sweeps), runs into
//! a used folder, resumes what cannot or need not be resumed, edits inputs between a stop and
//! a resume, points inputs at devices, damages the series.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::text;

fn talus() -> Command {
    Command::new(env!("CARGO_BIN_EXE_talus"))
}

const TINY: &str = r#"
title = "tiny"
seed = 5
[domain]
min = [0.0, 0.0, 0.0]
max = [0.01, 0.01, 0.02]
[[material]]
name = "m"
youngs_modulus = 1e7
poisson = 0.3
density = 2500.0
restitution = 0.5
friction = 0.5
[[wall]]
kind = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
material = "m"
[[insert]]
kind = "lattice"
material = "m"
radius = 1e-3
region = { min = [0.0, 0.0, 0.0], max = [0.01, 0.01, 0.01] }
count = 27
[run]
steps = 3000
[output]
every = 0.002
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run(args: &[&std::ffi::OsStr]) -> Output {
    talus().arg("run").args(args).output().unwrap()
}

fn signal(child: &std::process::Child, sig: &str) {
    assert!(Command::new("kill").args([sig, &child.id().to_string()]).status().unwrap().success());
}

/// A Ctrl-C while a large random pack is being placed stops at once: exit 130, and not a file
/// is written (the output folder is not even made).
#[test]
fn a_stop_during_start_up_stops_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let big = TINY
        .replace("max = [0.01, 0.01, 0.02]", "max = [0.2, 0.2, 0.2]")
        .replace(
            "kind = \"lattice\"\nmaterial = \"m\"\nradius = 1e-3\nregion = { min = [0.0, 0.0, 0.0], max = [0.01, 0.01, 0.01] }\ncount = 27",
            "kind = \"random\"\nmaterial = \"m\"\nradius = 5e-4\nregion = { min = [0.0, 0.0, 0.0], max = [0.2, 0.2, 0.2] }\ncount = 2000000",
        );
    let scn = write(dir.path(), "big.toml", &big);
    let out = dir.path().join("out");
    let child = talus()
        .arg("run")
        .arg(&scn)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(700));
    let asked = Instant::now();
    signal(&child, "-INT");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    assert!(asked.elapsed() < Duration::from_secs(10), "stopped {:?} after the signal", asked.elapsed());
    assert!(text(&o).contains("Stopped during the start-up of"), "{}", text(&o));
    assert!(!out.exists(), "nothing written");
}

/// A stop during a sweep stops the variant running and starts no other, and says which
/// finished.
#[test]
fn a_stop_stops_the_whole_sweep() {
    let dir = tempfile::tempdir().unwrap();
    let sweep = format!(
        "{}\n[[variant]]\nname = \"a\"\nset = {{ \"run.steps\" = 400000 }}\n[[variant]]\nname = \"b\"\nset = {{ \"run.steps\" = 400000 }}\n[[variant]]\nname = \"c\"\nset = {{ \"run.steps\" = 400000 }}\n",
        TINY
    );
    let scn = write(dir.path(), "sweep.toml", &sweep);
    let out = dir.path().join("out");
    let child = talus()
        .arg("run")
        .arg(&scn)
        .args(["-j", "1", "--quiet", "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    for _ in 0..400 {
        if out.join("a/particles.pvd").exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    std::thread::sleep(Duration::from_millis(300));
    signal(&child, "-TERM");
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", text(&o));
    assert!(text(&o).contains("Sweep stopped: finished none; stopped a; not started b, c."), "{}", text(&o));
    assert!(!out.join("b").exists() && !out.join("c").exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("a/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true);
}

/// A new run into a used folder first removes what the earlier run owned there, and nothing
/// else: a shorter run leaves no frame of the longer one behind.
#[test]
fn a_new_run_into_a_used_folder_clears_the_earlier_runs_files_only() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    assert!(run(&[scn.as_os_str(), "--out".as_ref(), out.as_os_str(), "--quiet".as_ref()]).status.success());
    let frames = |d: &Path| {
        std::fs::read_dir(d)
            .unwrap()
            .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("particles_"))
            .count()
    };
    assert_eq!(frames(&out), 14);
    let owned = std::fs::read_dir(&out).unwrap().count();
    std::fs::write(out.join("my notes.txt"), "keep me").unwrap();
    let o = run(&[scn.as_os_str(), "--out".as_ref(), out.as_os_str(), "--steps".as_ref(), "1000".as_ref()]);
    assert!(o.status.success(), "{}", text(&o));
    let said = format!("Removed the {owned} files of an earlier run from {}.", out.display());
    assert!(text(&o).contains(&said), "{said}\n{}", text(&o));
    let listed = std::fs::read_to_string(out.join("particles.pvd")).unwrap().matches("<DataSet").count();
    assert_eq!(frames(&out), listed, "the frames of this run only, nothing of the longer one");
    assert!(listed < 14);
    assert_eq!(std::fs::read_to_string(out.join("my notes.txt")).unwrap(), "keep me");
}

/// A resume that is refused writes nothing: the folder keeps the text of the scenario that
/// ran, and a refused resume into a new folder does not make it.
#[test]
fn a_refused_resume_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    assert!(run(&[
        scn.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--steps".as_ref(),
        "500".as_ref(),
        "--quiet".as_ref()
    ])
    .status
    .success());
    let before: Vec<(PathBuf, Vec<u8>)> = {
        let mut v: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
            .collect();
        v.sort();
        v
    };
    let other = write(dir.path(), "other.toml", &TINY.replace("friction = 0.5", "friction = 0.6"));
    let ck = out.join("checkpoint.bin");
    let o = run(&[other.as_os_str(), "--resume".as_ref(), ck.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("written for another scenario: the scenario's [[material]] changed"), "{}", text(&o));
    let after: Vec<(PathBuf, Vec<u8>)> = {
        let mut v: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
            .collect();
        v.sort();
        v
    };
    assert!(before == after, "the folder is unchanged");
    let fresh = dir.path().join("fresh");
    let o = run(&[other.as_os_str(), "--resume".as_ref(), ck.as_os_str(), "--out".as_ref(), fresh.as_os_str()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(!fresh.exists());
}

/// Resuming a run that already reached its end says so and changes nothing.
#[test]
fn resuming_a_complete_run_changes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    assert!(run(&[scn.as_os_str(), "--out".as_ref(), out.as_os_str(), "--quiet".as_ref()]).status.success());
    let pvd = std::fs::read(out.join("particles.pvd")).unwrap();
    let series = std::fs::read(out.join("series.csv")).unwrap();
    let ck = out.join("checkpoint.bin");
    let o = run(&[scn.as_os_str(), "--resume".as_ref(), ck.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("the run is complete, at step 3000 of 3000"), "{}", text(&o));
    assert_eq!(std::fs::read(out.join("particles.pvd")).unwrap(), pvd);
    assert_eq!(std::fs::read(out.join("series.csv")).unwrap(), series);
}

/// A mesh edited between a stop and a resume is named by the refusal; a mesh "file" that is
/// a device is refused as one.
#[test]
fn an_edited_mesh_is_named_and_a_device_is_no_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mesh = std::fs::read(repo.join("scenarios/meshes/box.stl")).unwrap();
    std::fs::write(dir.path().join("box.stl"), &mesh).unwrap();
    let text_in =
        std::fs::read_to_string(repo.join("scenarios/mesh-box.toml")).unwrap().replace("meshes/box.stl", "box.stl");
    let scn = write(dir.path(), "mesh.toml", &text_in);
    let out = dir.path().join("out");
    assert!(run(&[
        scn.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--steps".as_ref(),
        "200".as_ref(),
        "--quiet".as_ref()
    ])
    .status
    .success());
    // The same box under another name: other bytes, the same triangles.
    let edited = String::from_utf8(mesh).unwrap().replacen("solid box", "solid box2", 1);
    std::fs::write(dir.path().join("box.stl"), &edited).unwrap();
    let ck = out.join("checkpoint.bin");
    let o = run(&[scn.as_os_str(), "--resume".as_ref(), ck.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("written for another scenario: the mesh file box.stl changed"), "{}", text(&o));
    let dev = write(dir.path(), "dev.toml", &text_in.replace("\"box.stl\"", "\"/dev/zero\""));
    let o = talus().arg("check").arg(&dev).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("field `wall[0].file`: /dev/zero: the mesh file is not a regular file"), "{}", text(&o));
}

/// A series damaged by a byte that is not text is not quietly rewritten on resume: the resume
/// is refused with the reason and the file keeps every row.
#[test]
fn a_damaged_series_is_refused_not_truncated() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    assert!(run(&[
        scn.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--steps".as_ref(),
        "1000".as_ref(),
        "--quiet".as_ref()
    ])
    .status
    .success());
    let mut series = std::fs::read(out.join("series.csv")).unwrap();
    let k = series.len() / 2;
    series[k] = 0xff;
    std::fs::write(out.join("series.csv"), &series).unwrap();
    let ck = out.join("checkpoint.bin");
    let o = run(&[scn.as_os_str(), "--resume".as_ref(), ck.as_os_str(), "--out".as_ref(), out.as_os_str()]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("is not text (UTF-8); resuming would lose the rows after it"), "{}", text(&o));
    assert_eq!(std::fs::read(out.join("series.csv")).unwrap(), series);
}

/// `--steps` as large as a u64 holds, on a resume (first step > 0), runs to the scenario's end
/// rather than overflowing.
#[test]
fn the_largest_steps_limit_runs_to_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    let o = run(&[
        scn.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--steps".as_ref(),
        "100".as_ref(),
        "--quiet".as_ref(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let ck = out.join("checkpoint.bin");
    let most = u64::MAX.to_string();
    let o = run(&[
        scn.as_os_str(),
        "--resume".as_ref(),
        ck.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--steps".as_ref(),
        most.as_ref(),
        "--quiet".as_ref(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"steps\": 3000"), "{summary}");
}

/// `talus check` on ten million particles (a random pack and a lattice) answers with a
/// count it calls an estimate, without placing them. The watchdog only catches a check that
/// places (minutes and gigabytes), far from any normal answer.
#[test]
fn check_counts_ten_million_particles_without_placing_them() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ["random", "lattice"] {
        let big = TINY
            .replace("kind = \"lattice\"", &format!("kind = \"{kind}\""))
            .replace("max = [0.01, 0.01, 0.02]", "max = [1.0, 1.0, 1.0]")
            .replace("max = [0.01, 0.01, 0.01] }", "max = [1.0, 1.0, 1.0] }")
            .replace("radius = 1e-3", "radius = 2e-3")
            .replace("count = 27", "count = 10000000");
        let scn = write(dir.path(), &format!("{kind}.toml"), &big);
        let mut child = talus().arg("check").arg(&scn).stdout(Stdio::piped()).spawn().unwrap();
        let started = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if started.elapsed() > Duration::from_secs(120) {
                child.kill().unwrap();
                panic!("talus check of 10^7 {kind} particles did not answer in 120 s");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
        assert!(text(&o).contains("Particles: about 10000000 to place at the start (an estimate"), "{}", text(&o));
    }
}
