//! The classic phenomena, reduced to test size (`tests/phenomena/*.toml`): each test runs a
//! scenario with `talus run`, reads the report it wrote (`analysis.json`, `sweep.json`) and
//! checks the direction and rough size of the effect. The full versions are in `scenarios/`
//! and their results in docs/validation.md.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/phenomena").join(name)
}

/// Runs `talus run FILE --out DIR` quietly and returns DIR.
fn run(name: &str, dir: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_talus"))
        .args(["--quiet", "run"])
        .arg(scenario(name))
        .arg("--out")
        .arg(dir)
        // The tests already run side by side: one thread each.
        .args(["--threads", "1"])
        .output()
        .expect("talus runs");
    assert!(out.status.success(), "talus run {name} failed: {}", String::from_utf8_lossy(&out.stderr));
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("valid JSON")
}

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_f64().unwrap_or_else(|| panic!("{path:?} is not a number in {v}"))
}

fn variant<'a>(sweep: &'a Value, name: &str) -> &'a Value {
    sweep["variants"].as_array().unwrap().iter().find(|v| v["name"] == name).map(|v| &v["report"]).unwrap()
}

fn png(path: &Path) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{} is a PNG", path.display());
    assert!(bytes.len() > 2000, "{} has content", path.display());
}

/// Rolling resistance steepens a poured heap; without it the angle is a low 10–30°
/// (VALIDATION.md §5: about 20–25° for monodisperse spheres; this heap is small). Each setting
/// is poured with two seeds and the means compared: one small heap's angle is uncertain by
/// 2.5–3° (its wedges' scatter), so one heap of each differs by about two of its combined
/// uncertainties, and whether the difference passes that bar hung on the bits of the pour.
#[test]
fn repose_angle_grows_with_rolling_friction() {
    let dir = tempfile::tempdir().unwrap();
    run("repose-small.toml", dir.path());
    let s = json(&dir.path().join("sweep.json"));
    // The mean angle of a setting's two heaps and its uncertainty.
    let mean = |names: [&str; 2]| {
        let heaps = names.map(|n| {
            let a = variant(&s, n);
            (f(a, &["repose", "angle_deg"]), f(a, &["repose", "uncertainty_deg"]))
        });
        eprintln!("{names:?}: {heaps:.1?}");
        (0.5 * (heaps[0].0 + heaps[1].0), 0.5 * (heaps[0].1.powi(2) + heaps[1].1.powi(2)).sqrt())
    };
    let (t0, u0) = mean(["rolling-0", "rolling-0-seed-12"]);
    let (t1, u1) = mean(["rolling-0.2", "rolling-0.2-seed-12"]);
    eprintln!("angle of repose: {t0:.1} ± {u0:.1} without, {t1:.1} ± {u1:.1} with rolling resistance");
    assert!((10.0..=30.0).contains(&t0), "without rolling resistance: {t0}");
    // Steeper by at least 4°, and by more than twice the combined uncertainty.
    assert!(t1 - t0 > 4.0_f64.max(2.0 * (u0 * u0 + u1 * u1).sqrt()), "{t1} vs {t0}");
    png(&dir.path().join("rolling-0.2/heap_profile.png"));
    png(&dir.path().join("rolling-0.2/snapshot.png"));
}

/// A large intruder rises through a bed shaken at Γ = 2.5 and stays put at Γ = 0.5
/// (VALIDATION.md §5: rises above Γ ≈ 1.2, not below 1).
#[test]
fn brazil_nut_rises_above_gamma_2_and_not_at_half() {
    let dir = tempfile::tempdir().unwrap();
    run("brazil-nut-small.toml", dir.path());
    let s = json(&dir.path().join("sweep.json"));
    let (hi, lo) = (variant(&s, "gamma-2.5"), variant(&s, "gamma-0.5"));
    let (g_hi, g_lo) = (f(hi, &["intruder", "gain"]), f(lo, &["intruder", "gain"]));
    eprintln!("intruder rise: {:.1} mm at Γ = 2.5, {:.2} mm at Γ = 0.5", g_hi * 1e3, g_lo * 1e3);
    // Rises by more than its own radius (3 mm) in 2.7 s of shaking ...
    assert!(g_hi > 3e-3, "Γ = 2.5: {g_hi}");
    // ... and moves less than a tenth of a small grain's diameter at Γ = 0.5.
    assert!(g_lo.abs() < 0.2e-3, "Γ = 0.5: {g_lo}");
    png(&dir.path().join("intruder_sweep.png"));
}

/// A silo discharges at a steady rate, and near Beverloo's prediction with the published
/// constants (C = 0.58, k = 1.5: VALIDATION.md §5).
#[test]
fn hopper_discharge_rate_is_steady() {
    let dir = tempfile::tempdir().unwrap();
    run("hopper-small.toml", dir.path());
    let a = json(&dir.path().join("analysis.json"));
    let d = &a["discharge"];
    // The rate over the first and second halves of the flow, from the raw mass series.
    let m: Vec<(f64, f64)> =
        d["mass"].as_array().unwrap().iter().map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())).collect();
    let start = m.iter().find(|p| p.1 > 0.0).unwrap().0 + 0.1; // past the opening transient
    let end = m.last().unwrap().0;
    let mid = 0.5 * (start + end);
    let rate = |a: f64, b: f64| {
        let pts: Vec<&(f64, f64)> = m.iter().filter(|p| p.0 >= a && p.0 <= b).collect();
        let n = pts.len() as f64;
        let (st, sm) = (pts.iter().map(|p| p.0).sum::<f64>() / n, pts.iter().map(|p| p.1).sum::<f64>() / n);
        pts.iter().map(|p| (p.0 - st) * (p.1 - sm)).sum::<f64>() / pts.iter().map(|p| (p.0 - st).powi(2)).sum::<f64>()
    };
    let (w1, w2) = (rate(start, mid), rate(mid, end));
    eprintln!("discharge: {:.3} then {:.3} g/s", w1 * 1e3, w2 * 1e3);
    assert!((w1 / w2 - 1.0).abs() < 0.10, "{w1} vs {w2}");
    // The detected steady part covers most of the flow.
    let win = &d["window"];
    assert!(win[1].as_f64().unwrap() - win[0].as_f64().unwrap() > 0.8 * (end - start), "{win}");
    // Beverloo with the published constants, within 25 % (C and k are only known to that).
    let (w, rho_b, dd) = (f(d, &["rate"]), f(d, &["bulk_density"]), f(d, &["grain_diameter"]));
    let bev = 0.58 * rho_b * 9.81f64.sqrt() * (0.01 - 1.5 * dd).powf(2.5);
    eprintln!("W = {:.3} g/s, Beverloo {:.3} g/s, bulk density {rho_b:.0}", w * 1e3, bev * 1e3);
    assert!((w / bev - 1.0).abs() < 0.25, "{w} vs {bev}");
    png(&dir.path().join("discharge.png"));
}

/// Contact forces in a settled packing: exponential above the mean with β near the published
/// 1.2–1.9 (VALIDATION.md §5), roughly flat below it, a strong network of about 40 % of the
/// contacts carrying most of the load; a random loose-to-poured solid fraction.
#[test]
fn force_chains_have_an_exponential_tail() {
    let dir = tempfile::tempdir().unwrap();
    run("force-chains-small.toml", dir.path());
    let a = json(&dir.path().join("analysis.json"));
    let fo = &a["forces"];
    let (beta, frac, head, share) =
        (f(fo, &["beta"]), f(fo, &["fraction_above_mean"]), f(fo, &["head_ratio"]), f(fo, &["strong_force_share"]));
    eprintln!("beta {beta:.2}, above mean {frac:.3}, head ratio {head:.2}, strong share {share:.2}");
    assert!((1.0..=2.0).contains(&beta), "beta {beta}");
    assert!((0.3..=0.45).contains(&frac), "fraction above the mean {frac}");
    // Below the mean P varies by less than a factor 2.5 where above it falls by ~100.
    assert!((0.7..=2.5).contains(&head), "head ratio {head}");
    assert!(share > 0.6, "strong network share {share}");
    let phi = f(&a, &["bulk", "solid_fraction"]);
    assert!((0.55..=0.66).contains(&phi), "solid fraction {phi}");
    png(&dir.path().join("force_network.png"));
    png(&dir.path().join("force_pdf.png"));
    // The strong network exported for ParaView: one line per contact above the mean.
    let vtu = std::fs::read(dir.path().join("strong_network.vtu")).unwrap();
    let head = String::from_utf8_lossy(&vtu[..vtu.len().min(600)]).to_string();
    let cells: usize =
        head.split("NumberOfCells=\"").nth(1).and_then(|s| s.split('"').next()).unwrap().parse().unwrap();
    let contacts = f(fo, &["contacts"]);
    assert!((cells as f64 - frac * contacts).abs() < 1.5, "{cells} strong lines of {contacts} contacts");
}
