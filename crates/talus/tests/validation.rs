//! Every validation case of `talus::validation`, one test each: the same definitions that
//! `talus validate` runs.

fn run_case(name: &str) {
    let case = talus::validation::case(name).unwrap_or_else(|| panic!("no case {name}"));
    let checks = (case.run)().unwrap_or_else(|e| panic!("{name} failed to run: {e}"));
    assert!(!checks.is_empty(), "{name} produced no checks");
    let mut failed = Vec::new();
    for c in &checks {
        println!(
            "{:<45} {:<42} expected {:>14.6e} measured {:>14.6e} error {:>10.3e} {}",
            c.case,
            c.quantity,
            c.expected,
            c.measured,
            c.error(),
            if c.passed() { "ok" } else { "FAIL" }
        );
        if !c.passed() {
            failed.push(format!("{} / {}: expected {} measured {}", c.case, c.quantity, c.expected, c.measured));
        }
    }
    assert!(failed.is_empty(), "{name}: {} checks failed:\n{}", failed.len(), failed.join("\n"));
}

#[test]
fn chung_ooi_hertz_impact() {
    run_case("hertz-impact");
}

#[test]
fn chung_ooi_restitution() {
    run_case("restitution");
}

#[test]
fn linear_spring_dashpot() {
    run_case("linear-dashpot");
}

#[test]
fn chung_ooi_oblique_impact() {
    run_case("oblique-impact");
}

#[test]
fn chung_ooi_counter_rotating() {
    run_case("counter-rotating");
}

#[test]
fn sliding_sphere_starts_rolling() {
    run_case("sliding-to-rolling");
}

#[test]
fn sphere_on_a_conveyor_belt_starts_rolling() {
    run_case("conveyor");
}

#[test]
fn a_servo_lid_holds_its_load_on_a_bed() {
    run_case("servo-lid");
}

#[test]
fn a_sheared_gas_takes_the_imposed_profile() {
    run_case("lees-edwards-gas");
}

#[test]
fn sphere_on_incline() {
    run_case("incline");
}

#[test]
fn elastic_gas_conserves_energy() {
    run_case("elastic-gas");
}

#[test]
fn cloud_conserves_momentum() {
    run_case("momentum");
}

#[test]
fn every_case_has_a_test() {
    let names: Vec<_> = talus::validation::cases().iter().map(|c| c.name).collect();
    let this_file = include_str!("validation.rs");
    for n in names {
        assert!(this_file.contains(&format!("run_case(\"{n}\")")), "case {n} is not tested");
    }
}

#[test]
fn rolling_resistance_stops_and_holds() {
    run_case("rolling-resistance");
}

#[test]
fn adhesion_pull_off_and_hysteresis() {
    run_case("adhesion");
}

#[test]
fn liquid_bridge_force_and_rupture() {
    run_case("liquid-bridge");
}

#[test]
fn rolling_and_cohesion_steepen_a_pile() {
    run_case("pile-steepness");
}

#[test]
fn torque_free_clump_conserves_and_flips_on_time() {
    run_case("torque-free-rotor");
}

#[test]
fn clumps_hit_a_plane_as_spheres_and_rigid_bodies_do() {
    run_case("clump-impact");
}
