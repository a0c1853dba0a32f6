//! Clumps in scenario files: `[[shape]]` templates checked and reported, clumps inserted
//! by lattices and packs, the same bits on one and two threads and across a resume, their
//! members marked in the frames; a bad shape refused with its line and field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn talus() -> Command {
    Command::new(env!("CARGO_BIN_EXE_talus"))
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

/// The shipped clump scenario, cut to `steps`, into `out` on `threads`, maybe resumed.
fn run(out: &Path, steps: u64, threads: u32, resume: Option<&Path>) {
    let mut c = talus();
    c.arg("run").arg(repo().join("scenarios/clumps.toml")).arg("--out").arg(out).arg("--quiet");
    c.args(["--steps", &steps.to_string(), "--threads", &threads.to_string()]);
    if let Some(ck) = resume {
        c.arg("--resume").arg(ck);
    }
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
}

#[test]
fn clumps_run_with_the_same_bits_on_any_threads_and_across_a_resume() {
    let dir = tempfile::tempdir().unwrap();
    let (one, two, split) = (dir.path().join("one"), dir.path().join("two"), dir.path().join("split"));
    run(&one, 3000, 1, None);
    run(&two, 3000, 2, None);
    run(&split, 1500, 1, None);
    let ck = split.join("checkpoint.bin");
    run(&split, 1500, 2, Some(&ck));
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(&one, "final_state.csv"), read(&two, "final_state.csv"), "1 and 2 threads differ");
    assert_eq!(read(&one, "checkpoint.bin"), read(&split, "checkpoint.bin"), "the resumed run differs");
    // The frames mark each sphere's clump (−1: a plain sphere).
    let frame = String::from_utf8_lossy(&read(&one, "particles_00000.vtu")).to_string();
    assert!(frame.contains("Name=\"body\""), "no body array in the frame");
    // final_state.csv names each sphere's clump: 148 clumps, 40 plain spheres.
    let finals = String::from_utf8_lossy(&read(&one, "final_state.csv")).to_string();
    assert!(finals.lines().next().unwrap().ends_with(",body"));
    let bodies: std::collections::HashSet<&str> =
        finals.lines().skip(1).map(|l| l.rsplit(',').next().unwrap()).collect();
    assert_eq!(bodies.len(), 149, "148 clumps and -1");
    // And the bodies have their own collection, a point per clump.
    let bodies = String::from_utf8_lossy(&read(&one, "bodies_00000.vtu")).to_string();
    assert!(
        bodies.contains("NumberOfPoints=\"148\"") && bodies.contains("Name=\"axis_1\""),
        "{}",
        &bodies[..400.min(bodies.len())]
    );
    assert!(String::from_utf8_lossy(&read(&one, "bodies.pvd")).contains("bodies_00000.vtu"));
}

#[test]
fn check_reports_the_shapes_and_their_clumps() {
    let o = talus().arg("check").arg(repo().join("scenarios/clumps.toml")).output().unwrap();
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("Clumps: 148 placed"), "{t}");
    assert!(t.contains("shape dimer: 2 spheres") && t.contains("(exact)"), "{t}");
    assert!(t.contains("shape tetra: 4 spheres") && t.contains("by 512x512 lines"), "{t}");
    assert!(t.contains("GPU backend: supported") && t.contains("B per clump"), "{t}");
}

#[test]
fn a_bad_shape_is_refused_with_its_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo().join("scenarios/clumps.toml")).unwrap();
    let cases = [
        (
            "shape = \"dimer\"",
            "shape = \"trimer\"",
            "insert[0].shape",
            "no [[shape]] named 'trimer' (shapes: dimer, tetra)",
        ),
        ("aspect_ratio = 1.5", "aspect_ratio = 0.5", "shape[0].aspect_ratio", "a rod is longer than wide"),
        ("edge = 0.0012", "edge = -1.0", "shape[1].edge", "edge -1: must be > 0"),
        ("name = \"tetra\"", "name = \"dimer\"", "shape[1].name", "a second shape named 'dimer'"),
    ];
    for (from, to, field, says) in cases {
        assert!(base.contains(from), "{from}");
        let p = dir.path().join("bad.toml");
        std::fs::write(&p, base.replacen(from, to, 1)).unwrap();
        let o = talus().arg("check").arg(&p).output().unwrap();
        let t = text(&o);
        assert_eq!(o.status.code(), Some(2), "{to}: {t}");
        assert!(t.contains(field) && t.contains(says) && t.contains("bad.toml:"), "{to}: {t}");
    }
}

#[test]
fn a_pour_of_clumps_pours_whole_clumps_and_resumes_bitwise() {
    let dir = tempfile::tempdir().unwrap();
    let base = std::fs::read_to_string(repo().join("scenarios/clumps.toml")).unwrap();
    // The tetrahedra poured, of the sizes they were packed at.
    let pour = base
        .replacen(
            "kind = \"random\"\nshape = \"tetra\"",
            "kind = \"pour\"\nshape = \"tetra\"\nrate = 2000.0\nend = 0.01",
            1,
        )
        .replacen("max = 0.0014 }\ncount = 40\n", "max = 0.0014 }\n", 1);
    let scn = dir.path().join("pour.toml");
    std::fs::write(&scn, pour).unwrap();
    let go = |out: &Path, steps: u64, resume: Option<&Path>| {
        let mut c = talus();
        c.arg("run").arg(&scn).arg("--out").arg(out).args(["--quiet", "--steps", &steps.to_string()]);
        if let Some(ck) = resume {
            c.arg("--resume").arg(ck);
        }
        let o = c.output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
    };
    let (whole, split) = (dir.path().join("whole"), dir.path().join("split"));
    go(&whole, 6000, None);
    go(&split, 2500, None);
    go(&split, 3500, Some(&split.join("checkpoint.bin")));
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(&whole, "checkpoint.bin"), read(&split, "checkpoint.bin"), "the resumed pour differs");
    // 20 tetrahedra poured (2000/s for 0.01 s), 4 spheres each, with the lattice's 108 dimers and
    // the spheres.
    let rows = String::from_utf8_lossy(&read(&whole, "final_state.csv")).lines().count() - 1;
    assert_eq!(rows, 108 * 2 + 20 * 4 + 40, "final_state.csv rows");
    // Of several sizes: each poured clump scaled to the radius drawn for it, in [1, 1.4] mm,
    // its members with it (the four members of a clump alike).
    let text = String::from_utf8_lossy(&read(&whole, "final_state.csv")).into_owned();
    let mut member_radii: std::collections::BTreeMap<i64, Vec<f64>> = Default::default();
    for row in text.lines().skip(1) {
        let f: Vec<&str> = row.split(',').collect();
        let (radius, body): (f64, i64) = (f[1].parse().unwrap(), f[14].parse().unwrap());
        member_radii.entry(body).or_default().push(radius);
    }
    let tetra: Vec<f64> = member_radii.values().filter(|r| r.len() == 4).map(|r| r[0]).collect();
    assert_eq!(tetra.len(), 20);
    assert!(member_radii.values().all(|r| r.iter().all(|&x| x == r[0]) || r.len() == 40), "{member_radii:?}");
    let (lo, hi) = tetra.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
    assert!(hi / lo > 1.05 && hi / lo <= 1.4 + 1e-9, "members of radii {lo} to {hi}");
}

/// `talus bench clumps --model hooke --write-data` writes the settled bed for LAMMPS and
/// Talus's own state of it beside; `--data` times that state, the same steps with the same
/// bits as the bed settled afresh; a state of another deck is refused, naming its file.
#[test]
fn the_clump_bench_writes_its_deck_and_times_it_again_from_the_state() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("c.data");
    let bench = |args: &[&str]| {
        let mut c = talus();
        c.args(["bench", "clumps", "--model", "hooke", "--steps", "20"]).args(args);
        c.output().unwrap()
    };
    let o = bench(&["--particles", "100", "--write-data", data.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let written = std::fs::read_to_string(&data).unwrap();
    assert!(written.contains("\n300 atoms\n") && written.contains("\nMolecules\n\n"), "{written:.300}");
    assert!(dir.path().join("c.data.talus").is_file());
    // The kinetic energy after the timed steps: from the state, and settled here.
    let energies = |o: &Output| text(o).lines().find(|l| l.contains("kinetic energy")).map(str::to_owned);
    let restored = bench(&["--particles", "100", "--data", data.to_str().unwrap()]);
    assert!(restored.status.success(), "{}", text(&restored));
    assert!(text(&restored).contains("c.data.talus"), "{}", text(&restored));
    let afresh = bench(&["--particles", "100"]);
    assert_eq!(energies(&restored), energies(&afresh));
    assert!(energies(&afresh).is_some(), "{}", text(&afresh));
    let other = bench(&["--particles", "120", "--data", data.to_str().unwrap()]);
    assert_eq!(other.status.code(), Some(2), "{}", text(&other));
    assert!(text(&other).contains("c.data.talus: not the state of this deck"), "{}", text(&other));
}
