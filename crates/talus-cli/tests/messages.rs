//! The messages a user reads, exactly: the end-of-run summary (steps, times, where particles
//! went, the command that continues a run), errors in scenario values, placement errors,
//! `talus check` and `talus render`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod support;
use support::text;

fn talus() -> Command {
    Command::new(env!("CARGO_BIN_EXE_talus"))
}

/// A box of 27 grains on a floor, 3000 steps.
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
[analysis]
picture = { color = "height" }
"#;

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn lines(o: &Output) -> Vec<String> {
    text(o).lines().map(str::to_string).collect()
}

fn line_starting<'a>(o: &'a [String], start: &str) -> &'a str {
    o.iter()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starting {start:?} in:\n{}", o.join("\n")))
}

/// The command printed at the end continues the run when pasted as it is, from any folder.
#[test]
fn the_printed_continue_command_works_as_printed() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let o =
        talus().arg("run").arg(&scn).args(["--steps", "1000", "--out"]).arg(dir.path().join("out")).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o);
    let cmd = line_starting(&l, "Continue with:  ").trim_start_matches("Continue with:  ").to_string();
    assert!(cmd.contains(" --resume /") && cmd.contains("/checkpoint.bin --out /"), "absolute paths: {cmd}");
    // Pasted into a shell elsewhere (the paths are absolute; the program is named by its path
    // when `talus` on the PATH is not this build).
    let done = Command::new("sh").arg("-c").arg(format!("{cmd} --quiet")).current_dir("/").output().unwrap();
    assert!(done.status.success(), "{cmd}:\n{}", text(&done));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 3000);
    assert_eq!(summary["first_step_this_run"], 1000);
}

/// A resumed run says which steps it ran and which times they covered; a run of no steps says
/// so, without rates or shares of its time.
#[test]
fn summaries_name_this_runs_steps_and_times() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    let run = |extra: &[&str]| talus().arg("run").arg(&scn).arg("--out").arg(&out).args(extra).output().unwrap();
    let o = run(&["--steps", "1000"]);
    assert!(o.status.success());
    assert!(line_starting(&lines(&o), "Ran 1000 steps (t = 0 to 0.0").contains(" s) in "), "{}", text(&o));
    let ck = out.join("checkpoint.bin");
    let o = run(&["--steps", "500", "--resume", ck.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o);
    let ran = line_starting(&l, "Ran 500 steps (steps 1000 to 1500, t = 0.0");
    assert!(ran.contains(" to 0.0") && ran.contains("particle-steps/s"), "{ran}");
    assert_eq!(
        line_starting(&l, "Running "),
        format!("Running {}: 27 particles; steps 1000 to 1500 (of 3000), dt = 8.654e-6 s.", scn.display())
    );
    let o = run(&["--steps", "0", "--resume", ck.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o);
    assert_eq!(line_starting(&l, "Ran "), "Ran no steps: the run was at step 1500 of 3000 (t = 0.012981 s).");
    assert!(!text(&o).contains('%') && !text(&o).contains("particle-steps/s"), "{}", text(&o));
}

/// Particles that left are counted in the summary, by the face they crossed and the outlet.
#[test]
fn the_summary_says_where_particles_went() {
    let dir = tempfile::tempdir().unwrap();
    // The floor goes at once: every grain falls out through the domain's floor.
    let t = TINY.replace("material = \"m\"\n[[insert]]", "material = \"m\"\nuntil = 0.0001\n[[insert]]");
    let scn = write(dir.path(), "gone.toml", &t.replace("steps = 3000", "steps = 8000"));
    let o = talus().arg("run").arg(&scn).arg("--out").arg(dir.path().join("out")).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o);
    assert_eq!(
        line_starting(&l, "Particles: "),
        "Particles: 0 now; since the start 27 left the domain through its z min face."
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("out/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["lost_by_face"]["z min"], 27);
}

fn check_error(text_in: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "bad.toml", text_in);
    let o = talus().arg("check").arg(&scn).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    text(&o).replace(&scn.display().to_string(), "bad.toml")
}

#[test]
fn bad_values_read_plainly() {
    let e = check_error(&TINY.replace("friction = 0.5", "friction = -0.4"));
    assert!(
        e.starts_with(
            "error: bad.toml:13:1: field `material[0].friction`: -0.4 is invalid: must be a finite number >= 0"
        ),
        "{e}"
    );
    let e = check_error(&TINY.replace("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]"));
    assert!(
        e.starts_with(
            "error: bad.toml:17:1: field `wall[0].normal`: [0, 0, 0] is invalid: must not be the zero vector"
        ),
        "{e}"
    );
    let e = check_error(&TINY.replace("normal = [0.0, 0.0, 1.0]", "normal = [0.0, nan, 1.0]"));
    assert!(
        e.contains("field `wall[0].normal`: [0, NaN, 1] is invalid: every component must be a finite number"),
        "{e}"
    );
    let belt = "normal = [0.0, 0.0, 1.0]\nsurface_velocity = [inf, 0.0, 0.0]";
    let e = check_error(&TINY.replace("normal = [0.0, 0.0, 1.0]", belt));
    assert!(
        e.contains("field `wall[0].surface_velocity`: [inf, 0, 0] is invalid: every component must be a finite number"),
        "{e}"
    );
}

/// A grain placed behind a wall names the insertion and the wall; grains of two insertions
/// that overlap name both.
#[test]
fn placement_errors_name_the_insertion_and_the_wall() {
    let e = check_error(&TINY.replace("point = [0.0, 0.0, 0.0]", "point = [0.0, 0.0, 0.004]"));
    assert!(
        e.contains(
            "field `insert[0].region`: particle id 0 (radius 1.0000e-3 m) placed at (1.0000e-3, 1.0000e-3, 1.0000e-3) \
             m: its centre lies 3.0000e-3 m behind wall[0] (a plane)"
        ),
        "{e}"
    );
    let second = "[[insert]]\nkind = \"lattice\"\nmaterial = \"m\"\nradius = 1e-3\nregion = { min = [0.0005, 0.0, 0.0], max = [0.01, 0.01, 0.01] }\ncount = 8\n[run]";
    let e = check_error(&TINY.replacen("[run]", second, 1));
    assert!(
        e.contains("particles overlap at the start: particle id 2 of insert[0]")
            && e.contains("of insert[1] overlap by"),
        "{e}"
    );
    assert!(e.contains("keep the regions of insert[0] and insert[1] apart"), "{e}");
}

/// `talus check` estimates the run time from a trial of the scenario, says it for each
/// variant of a sweep and in all, and gives each wall's stiffness and rigidity.
#[test]
fn check_reports_run_time_and_walls() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(
        dir.path(),
        "sweep.toml",
        &format!("{TINY}\n[[variant]]\nname = \"a\"\nset = {{ \"material[0].friction\" = 0.3 }}\n[[variant]]\nname = \"b\"\nset = {{ \"material[0].friction\" = 0.6 }}\n"),
    );
    let o = talus().arg("check").arg(&scn).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o);
    assert!(line_starting(&l, "Estimated run time: ").contains(" for each variant on 1 thread"), "{}", text(&o));
    assert!(l.iter().any(|x| x.contains("for the 2 variants one after the other")), "{}", text(&o));
    assert!(l.iter().any(|x| x.starts_with("  from a ") && x.contains("trial of its first")), "{}", text(&o));
    assert_eq!(
        line_starting(&l, "  wall[0]: "),
        "  wall[0]: plane, material 'm'; not rigid (its own modulus enters E*)"
    );
    assert!(line_starting(&l, "    with 'm': ").starts_with("    with 'm': Hertz, E* = 5.495e6 Pa"), "{}", text(&o));
}

/// `talus render` prints the report's own title and says which frame it analysed.
#[test]
fn render_prints_the_title_and_the_frame() {
    let dir = tempfile::tempdir().unwrap();
    let scn = write(dir.path(), "tiny.toml", TINY);
    let out = dir.path().join("out");
    assert!(talus().arg("run").arg(&scn).arg("--out").arg(&out).arg("--quiet").status().unwrap().success());
    let o = talus().arg("render").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let l = lines(&o);
    assert_eq!(l[0], "# Report: tiny");
    assert_eq!(line_starting(&l, "Analysed frame "), "Analysed frame 13 of 13 (t = 0.0260 s), 27 particles.");
    let o = talus().arg("render").arg(&out).args(["--frame", "2"]).output().unwrap();
    assert!(
        line_starting(&lines(&o), "Analysed frame ").starts_with("Analysed frame 2 of 13 (t = 0.0040 s)"),
        "{}",
        text(&o)
    );
    let o = talus().arg("render").arg(&out).args(["--frame", "99"]).output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("--frame 99: the run has 14 frames, 0 to 13"), "{}", text(&o));
}

/// Mistakes a scenario can make in its structure are refused with the field that makes them.
#[test]
fn scenario_mistakes_name_their_field() {
    let pair = |materials: &str| {
        TINY.replacen(
            "[run]",
            &format!("[contact]\n[[contact.pair]]\nmaterials = {materials}\nfriction = 0.2\n[run]"),
            1,
        )
    };
    let e = check_error(&pair(r#"["m", "m", "m"]"#));
    assert!(e.contains("field `contact.pair[0].materials`: must name exactly two materials (3 given)"), "{e}");
    let twice = pair(r#"["m", "m"]"#).replacen(
        "[run]",
        "[[contact.pair]]\nmaterials = [\"m\", \"m\"]\nfriction = 0.3\n[run]",
        1,
    );
    let e = check_error(&twice);
    assert!(
        e.contains("field `contact.pair[1].materials`: this pair is also contact.pair[0]: give each pair once"),
        "{e}"
    );
    let e = check_error(&TINY.replace("material = \"m\"\n[[insert]]", "material = \"m\"\nuntil = 0.0\n[[insert]]"));
    assert!(
        e.contains("field `wall[0].until`: 0 is invalid: a wall removed at t <= 0 never exists (leave the wall out)"),
        "{e}"
    );
    let e = check_error(&TINY.replace("name = \"m\"", "name = \" \""));
    assert!(e.contains("field `material[0].name`: a material needs a name"), "{e}");
    let e = check_error(&TINY.replace("steps = 3000", "duration = 1e300"));
    assert!(e.contains("field `run.duration`: the run would need "), "{e}");
    assert!(e.contains(" steps of ") && e.contains("more than 10^12 steps is refused"), "{e}");
    let e = check_error(&TINY.replace("[analysis]", "[analysis]\nintruder = { id = 0, every_periods = 2 }"));
    assert!(e.contains("field `analysis.intruder.every_periods`: needs the shaking's `period` (s)"), "{e}");
}

/// Every field of `[domain.shear]` is checked, and refused naming the field.
#[test]
fn shear_mistakes_name_their_field() {
    let sheared = |shear: &str| {
        TINY.replace(
            "max = [0.01, 0.01, 0.02]",
            &format!("max = [0.01, 0.01, 0.02]\nperiodic = [true, true, true]\n{shear}"),
        )
        .replace(
            "[[wall]]\nkind = \"plane\"\npoint = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 1.0]\nmaterial = \"m\"\n",
            "",
        )
    };
    let cases = [
        (
            r#"shear = { rate = 10.0, flow = "x", gradient = "w" }"#,
            "field `domain.shear.gradient`: \"w\" is invalid: one of \"x\", \"y\", \"z\"",
        ),
        (
            r#"shear = { rate = 10.0, flow = "x", gradient = "x" }"#,
            "field `domain.shear.gradient`: the gradient axis must differ from the flow axis",
        ),
        (
            r#"shear = { rate = nan, flow = "x", gradient = "z" }"#,
            "field `domain.shear.rate`: NaN is invalid: must be a finite rate (1/s)",
        ),
        (
            r#"shear = { rate = 10.0, flow = "x", gradient = "z", pressure = 100.0 }"#,
            "field `domain.shear.pressure`: a shear pressure needs `max_speed` (m/s)",
        ),
        (
            r#"shear = { rate = 10.0, flow = "x", gradient = "z", pressure = -1.0, max_speed = 0.1 }"#,
            "field `domain.shear.pressure`: -1 is invalid: must be a finite pressure > 0 (Pa)",
        ),
        (
            r#"shear = { rate = 10.0, flow = "x", gradient = "z", pressure = 100.0, max_speed = 0.0 }"#,
            "field `domain.shear.max_speed`: 0 is invalid: must be a finite number > 0",
        ),
        (
            r#"shear = { rate = 10.0, flow = "x", gradient = "z", gain = 1.0 }"#,
            "field `domain.shear.gain`: only a shear with a `pressure` has a servo to set",
        ),
        (r#"shear = { rate = 10.0, flow = "x", gradient = "z", speed = 1.0 }"#, "unknown field `speed`"),
    ];
    for (shear, message) in cases {
        let e = check_error(&sheared(shear));
        assert!(e.contains(message), "{shear}: {e}");
    }
    let e = check_error(&TINY.replace("max = [0.01, 0.01, 0.02]", "max = [0.01, 0.01, 0.02]\nperiodic = [true, false, true]\nshear = { rate = 1.0, flow = \"y\", gradient = \"z\" }"));
    assert!(e.contains("field `domain.shear.flow`: Lees-Edwards shear needs the flow axis (y) periodic"), "{e}");
    let e = check_error(&TINY.replace("[analysis]", "[analysis]\nshear = { from = 0.1 }"));
    assert!(e.contains("field `analysis.shear`: the shear analysis needs a sheared domain ([domain.shear])"), "{e}");
}

/// JKR and DMT are normal laws: `normal = "jkr"` and the older spelling `cohesion = "jkr"` on
/// the Hertz law give the same law; on a linear spring, twice, or beside another cohesion
/// model they are refused, naming the field.
#[test]
fn adhesive_normal_laws_are_named_once() {
    let contact = |fields: &str| TINY.replacen("[run]", &format!("[contact]\n{fields}\n[run]"), 1);
    let law_line = |fields: &str| {
        let dir = tempfile::tempdir().unwrap();
        let scn = write(dir.path(), "s.toml", &contact(fields));
        let o = talus().arg("check").arg(&scn).output().unwrap();
        assert!(o.status.success(), "{}", text(&o));
        line_starting(&lines(&o), "  m-m: ").to_string()
    };
    let as_normal = law_line("normal = \"jkr\"\nwork_of_adhesion = 0.05");
    assert!(
        as_normal.starts_with("  m-m: normal JKR, work of adhesion 0.05 J/m2, damping from restitution; "),
        "{as_normal}"
    );
    assert_eq!(law_line("cohesion = \"jkr\"\nwork_of_adhesion = 0.05"), as_normal);
    assert!(law_line("cohesion = \"dmt\"\nwork_of_adhesion = 0.05").starts_with("  m-m: normal DMT, "));
    let e = check_error(&contact(
        "normal = \"linear\"\nnormal_stiffness = 1e4\ncohesion = \"jkr\"\nwork_of_adhesion = 0.05",
    ));
    assert!(e.contains("field `contact.cohesion`: JKR and DMT adhesion are built on the Hertz law"), "{e}");
    let e = check_error(&contact("normal = \"dmt\"\ncohesion = \"jkr\"\nwork_of_adhesion = 0.05"));
    assert!(e.contains("field `contact.cohesion`: the normal law is adhesive already"), "{e}");
    let e = check_error(&contact(
        "normal = \"jkr\"\ncohesion = \"sjkr\"\nwork_of_adhesion = 0.05\ncohesion_energy_density = 1e5",
    ));
    assert!(e.contains("the JKR normal law holds the bodies together itself: it takes no cohesion model"), "{e}");
    let e = check_error(&contact("normal = \"jkr\""));
    assert!(e.contains("field `contact.normal`: an adhesive normal law needs `work_of_adhesion` (J/m2)"), "{e}");
}

/// What a scenario may say but probably does not mean is run, with a warning from `check`
/// and from `run`.
#[test]
fn doubtful_scenarios_are_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let none = "[[insert]]\nkind = \"lattice\"\nmaterial = \"m\"\nradius = 1e-3\nregion = { min = [0.0, 0.0, 0.012], max = [0.01, 0.01, 0.02] }\ncount = 0\n[run]";
    let scn = write(dir.path(), "empty.toml", &TINY.replacen("[run]", none, 1));
    let o = talus().arg("check").arg(&scn).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert_eq!(line_starting(&lines(&o), "Warning: "), "Warning: insert[1] has count = 0: it inserts nothing");
    let o = talus().arg("run").arg(&scn).arg("--out").arg(dir.path().join("out")).arg("--quiet").output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains("warning: insert[1] has count = 0: it inserts nothing"));
    let late = TINY.replace(
        "[[insert]]\nkind = \"lattice\"",
        "[[insert]]\nkind = \"pour\"\nmaterial = \"m\"\nradius = 1e-3\nregion = { min = [0.0, 0.0, 0.015], max = [0.01, 0.01, 0.02] }\nrate = 1000.0\nstart = 5.0\nend = 6.0\n[[insert]]\nkind = \"lattice\"",
    );
    let scn = write(dir.path(), "late.toml", &late);
    let o = talus().arg("check").arg(&scn).output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        line_starting(&lines(&o), "Warning: ")
            .starts_with("Warning: insert[0] pours from t = 5 s, when the run has ended"),
        "{}",
        text(&o)
    );
}

/// `--jobs 0` would run nothing: refused as a usage error.
#[test]
fn zero_jobs_is_a_usage_error() {
    let o = talus().args(["run", "--jobs", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("--jobs"), "{}", text(&o));
}

/// A servo whose gain is too high for its contacts chatters between its speed limits, and the
/// run says so at its end, naming the wall and what to change; a well-tuned one says nothing.
#[test]
fn a_chattering_servo_is_named_at_the_end_of_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let press = include_str!("fixtures/servo-press.toml");
    let tuned = write(dir.path(), "tuned.toml", press);
    let loud = write(dir.path(), "loud.toml", &press.replace("max_speed = 0.05 }", "max_speed = 0.05, gain = 100.0 }"));
    let run = |scn: &Path, out: &str| {
        talus().arg("run").arg(scn).arg("-q").arg("--out").arg(dir.path().join(out)).output().unwrap()
    };
    let o = run(&tuned, "tuned");
    assert!(o.status.success() && !text(&o).contains("chattered"), "{}", text(&o));
    let o = run(&loud, "loud");
    assert!(o.status.success(), "{}", text(&o));
    let t = text(&o);
    assert!(
        t.contains("warning: wall[5]'s servo chattered: its speed flipped between -max_speed and +max_speed on "),
        "{t}"
    );
    assert!(t.contains("lower its gain (now 1.000e2 m/(N s)"), "{t}");
}
