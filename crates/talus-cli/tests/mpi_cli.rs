//! `mpirun -np N talus run scenario.toml` (the `mpi` feature): the same scenario file,
//! unchanged, on 1, 2 and 4 processes gives the serial run's series, one VTK piece per
//! process (read back by meshio), and a checkpoint that resumes serially or on another
//! number of processes. Needs Open MPI's `mpirun` (`.ci/run` installs it).
#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// `talus ARGS` on `np` processes (`np` = 0: plain, without mpirun).
fn talus(np: usize, args: &[&str]) -> Output {
    let exe = env!("CARGO_BIN_EXE_talus");
    let o = if np == 0 {
        Command::new(exe).args(args).output().expect("talus runs")
    } else {
        Command::new("mpirun")
            .args(["--allow-run-as-root", "--oversubscribe", "-np", &np.to_string(), exe])
            .args(args)
            .output()
            .expect("mpirun runs (apt-get install openmpi-bin libopenmpi-dev)")
    };
    assert!(o.status.success(), "talus {args:?} on {np} processes failed:\n{}", text(&o));
    o
}

/// The rows of series.csv as numbers.
fn series(dir: &Path) -> Vec<Vec<f64>> {
    let t = std::fs::read_to_string(dir.join("series.csv")).unwrap();
    t.lines().skip(1).map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect()
}

/// Every row: the same step, particle count, lost count and contacts, energies within 1e-9
/// (relative, floored at 1e-12 J): the pour of the default scenario stays within round-off
/// over these steps.
fn assert_same_series(a: &[Vec<f64>], b: &[Vec<f64>], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: rows");
    for (ra, rb) in a.iter().zip(b) {
        for c in [1, 2, 7, 10] {
            assert_eq!(ra[c], rb[c], "{what}: column {c} at step {}", ra[1]);
        }
        for c in [3, 4, 5, 6] {
            let tol = 1e-9 * ra[c].abs().max(1e-3);
            assert!((ra[c] - rb[c]).abs() <= tol, "{what}: column {c} at step {}: {} vs {}", ra[1], ra[c], rb[c]);
        }
    }
}

#[test]
fn mpirun_runs_the_scenario_unchanged_with_the_serial_results() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/default.toml");
    let sc = scenario.to_str().unwrap();
    let out = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    talus(0, &["run", sc, "--steps", "8000", "-q", "--out", &out("serial")]);
    let reference = series(&dir.path().join("serial"));
    assert!(reference.last().unwrap()[2] > 100.0, "the pour is under way");
    for np in [1, 2, 4] {
        let name = format!("np{np}");
        let o = talus(np, &["run", sc, "--steps", "8000", "--out", &out(&name)]);
        let t = text(&o);
        assert!(t.contains(&format!("Distributed over {np} processes")), "{t}");
        let run = dir.path().join(&name);
        assert_same_series(&reference, &series(&run), &name);
        // One piece per process in every frame, joined by a .pvtu the .pvd lists.
        let pvd = std::fs::read_to_string(run.join("particles.pvd")).unwrap();
        let last = pvd.lines().filter_map(|l| l.split("file=\"").nth(1)?.split('"').next()).next_back().unwrap();
        assert!(last.ends_with(".pvtu"), "{last}");
        let pvtu = std::fs::read_to_string(run.join(last)).unwrap();
        assert_eq!(pvtu.matches("<Piece Source=").count(), np);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["mpi"]["ranks"], np);
        let counts: u64 =
            summary["mpi"]["particles_per_rank"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).sum();
        assert_eq!(counts as f64, reference.last().unwrap()[2]);
        // The final state gathered by id equals the serial one's ids.
        let ids = |d: &Path| -> Vec<String> {
            std::fs::read_to_string(d.join("final_state.csv"))
                .unwrap()
                .lines()
                .skip(1)
                .map(|l| l.split(',').next().unwrap().to_string())
                .collect()
        };
        assert_eq!(ids(&run), ids(&dir.path().join("serial")), "{name}: final_state ids");
        // An independent reader (meshio) sees every particle once across the pieces.
        let script = format!(
            "import meshio, re, os\nd = {:?}\nt = open(os.path.join(d, {:?})).read()\nids = []\n\
             for s in re.findall(r'Source=\"([^\"]+)\"', t):\n    m = meshio.read(os.path.join(d, s))\n    \
             ids += [int(i) for i in m.point_data['id']]\nprint(len(ids), len(set(ids)))",
            run.to_str().unwrap(),
            last
        );
        if let Some(r) = meshio(&script) {
            let n = reference.last().unwrap()[2] as u64;
            assert_eq!(r, format!("{n} {n}"), "{name}: pieces read by meshio");
        }
    }
}

#[test]
fn checkpoint_of_a_distributed_run_resumes_serially_and_on_other_counts() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = repo().join("scenarios/default.toml");
    let sc = scenario.to_str().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    talus(0, &["run", sc, "--steps", "6000", "-q", "--out", &p("whole")]);
    // 4000 steps on 2 processes, then 2000 more: on 4 processes, and serially.
    talus(2, &["run", sc, "--steps", "4000", "-q", "--out", &p("a")]);
    for (np, name) in [(4, "b"), (0, "c")] {
        let from = dir.path().join(name);
        std::fs::create_dir_all(&from).unwrap();
        std::fs::copy(dir.path().join("a/checkpoint.bin"), from.join("checkpoint.bin")).unwrap();
        std::fs::copy(dir.path().join("a/series.csv"), from.join("series.csv")).unwrap();
        let ck = from.join("checkpoint.bin");
        talus(np, &["run", sc, "--steps", "2000", "-q", "--out", &p(name), "--resume", ck.to_str().unwrap()]);
        let (whole, resumed) = (series(&dir.path().join("whole")), series(&from));
        // The stop at step 4000 added a row the uninterrupted run does not have.
        let resumed: Vec<Vec<f64>> = resumed.into_iter().filter(|r| whole.iter().any(|w| w[1] == r[1])).collect();
        assert_same_series(&whole, &resumed, &format!("resumed on {np} processes"));
    }
}

/// Runs `script` with python3 and meshio; `None` (with a message) when missing outside CI.
fn meshio(script: &str) -> Option<String> {
    let ok =
        Command::new("python3").args(["-c", "import meshio"]).output().map(|o| o.status.success()).unwrap_or(false);
    if !ok {
        assert!(std::env::var_os("CI").is_none(), "python3 with meshio is required in CI (pip install meshio)");
        eprintln!("SKIPPED the independent VTK check: python3 -m pip install meshio to run it");
        return None;
    }
    let o = Command::new("python3").args(["-c", script]).output().expect("python3 runs");
    assert!(o.status.success(), "meshio script failed:\n{}", text(&o));
    Some(String::from_utf8_lossy(&o.stdout).trim().to_string())
}
