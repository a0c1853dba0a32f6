//! LAMMPS's chute-flow benchmark (`bench/in.chute`) on the deck Talus generates
//! (`talus::benchmarks::chute_deck`): the deck itself (counts, base, packing, flow), and
//! Talus against LAMMPS run on the same data file. LAMMPS reports, summed over all atoms,
//! translational and rotational kinetic energy: matching the change of the first over 100
//! steps within 1 % and the second within 0.2 % needs the normal, tangential and rotational
//! parts of the contact law all right.

use talus::benchmarks::{chute, ChuteModel, CHUTE_ATOMS, CHUTE_BASE_ATOMS};
use talus::glam::DVec3;

#[path = "support/chute_data.rs"]
mod chute_data;
#[path = "support/lammps.rs"]
mod lammps;
use chute_data::{data, data_file};

/// The generated deck is LAMMPS's: 32,000 spheres of diameter 1 and density 1 in a box of
/// 40 × 20 periodic across, 912 of them a base at the floor; the flowing layer as dense as
/// LAMMPS's published steady flow (solid fraction about 0.56) and moving downhill.
#[test]
fn generated_deck_is_the_chute_of_lammps() {
    let d = data();
    assert_eq!(d.atoms.len(), CHUTE_ATOMS);
    assert_eq!((d.lo, d.hi.x, d.hi.y), (DVec3::ZERO, 40.0, 20.0));
    assert!(d.atoms.iter().all(|a| a.diameter == 1.0 && a.density == 1.0));
    assert!(d.atoms.iter().enumerate().all(|(k, a)| a.id == k as u64 + 1), "ids 1..=32000 in order");
    let base: Vec<_> = d.atoms.iter().filter(|a| a.kind == 2).collect();
    assert_eq!(base.len(), CHUTE_BASE_ATOMS);
    assert!(base.iter().all(|a| (0.0..1.1).contains(&a.position.z) && a.velocity == DVec3::ZERO));
    let flow: Vec<_> = d.atoms.iter().filter(|a| a.kind == 1).collect();
    assert!(flow
        .iter()
        .all(|a| a.position.x >= 0.0 && a.position.x < 40.0 && a.position.y >= 0.0 && a.position.y < 20.0));
    assert!(
        flow.iter().all(|a| a.position.z > 0.5 && a.position.z < d.hi.z),
        "the flow lies above the floor, in the box"
    );
    // Solid fraction of the flowing layer between 5 and 25 diameters up.
    let slab = flow.iter().filter(|a| (5.0..25.0).contains(&a.position.z)).count();
    let phi = slab as f64 * std::f64::consts::PI / 6.0 / (40.0 * 20.0 * 20.0);
    assert!((0.53..0.62).contains(&phi), "solid fraction {phi}");
    // Faster at the top than near the base, and along +x only.
    let mean_vx = |lo: f64, hi: f64| {
        let v: Vec<f64> = flow.iter().filter(|a| (lo..hi).contains(&a.position.z)).map(|a| a.velocity.x).collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (low, high) = (mean_vx(2.0, 6.0), mean_vx(30.0, 34.0));
    assert!(low > 1.0 && high > 12.0 && high > 3.0 * low, "downhill speeds {low} near the base, {high} near the top");
    let mean_vy = flow.iter().map(|a| a.velocity.y).sum::<f64>() / flow.len() as f64;
    assert!(mean_vy.abs() < 0.05, "mean cross-slope speed {mean_vy}");
    // In contact, as a dense flow is: about one contact per sphere.
    let mut sim = chute(d, ChuteModel::Hooke).unwrap();
    sim.setup().unwrap();
    let per = 2.0 * sim.contact_count() as f64 / d.atoms.len() as f64;
    assert!((0.5..1.5).contains(&per), "{per} contacts per sphere");
}

/// Talus's chute (Hooke, as `bench/in.chute`) against LAMMPS on the same data file.
#[test]
fn chute_energies_match_lammps() {
    let d = data();
    let Some(rows) = lammps::thermo("in.chute", &data_file(), 100) else { return };
    let (l0, l100) = (rows[0], rows[1]);
    assert_eq!((l0.step, l100.step), (0, 100));
    let mut sim = chute(d, ChuteModel::Hooke).unwrap();
    sim.setup().unwrap();
    let (t0, r0) = sim.kinetic_energy();
    assert!((t0 / l0.kinetic - 1.0).abs() < 1e-12, "step 0 translational {t0} vs {}", l0.kinetic);
    assert!((r0 / l0.rotational - 1.0).abs() < 1e-12, "step 0 rotational {r0} vs {}", l0.rotational);
    sim.run(100).unwrap();
    let (t1, r1) = sim.kinetic_energy();
    let (d_lammps, d_talus) = (l100.kinetic - l0.kinetic, t1 - t0);
    eprintln!(
        "after 100 steps: translational change {d_talus} (LAMMPS {d_lammps}), rotational {r1} (LAMMPS {})",
        l100.rotational
    );
    assert!((d_talus / d_lammps - 1.0).abs() < 0.01, "change of translational energy {d_talus} vs {d_lammps}");
    assert!((r1 / l100.rotational - 1.0).abs() < 0.002, "rotational energy {r1} vs {}", l100.rotational);
    assert_eq!(sim.particles().len(), CHUTE_ATOMS);
    // The system was reordered in memory for locality (ids no longer in index order), and the
    // frozen base still is the 912 atoms of type 2, by id, exactly where they started.
    let p = sim.particles();
    assert!(p.ids().windows(2).any(|w| w[0] > w[1]), "reordered");
    let mut frozen = 0;
    for i in 0..p.len() {
        let atom = &d.atoms[(p.ids()[i]) as usize];
        assert_eq!(p.fixed()[i], atom.kind == 2);
        if atom.kind == 2 {
            frozen += 1;
            assert_eq!(p.positions()[i], atom.position);
        }
    }
    assert_eq!(frozen, CHUTE_BASE_ATOMS);
}

/// The Hertz–Mindlin variant against LAMMPS `pair_style granular hertz/material 1e5 0.9 0.3
/// tangential mindlin NULL 0.0 0.5 damping coeff_restitution` (`bench/in.chute.hertz`) on the
/// same data file.
#[test]
fn hertz_chute_energies_match_lammps_granular() {
    let Some(rows) = lammps::thermo("in.chute.hertz", &data_file(), 100) else { return };
    let (l0, l100) = (rows[0], rows[1]);
    let mut sim = chute(data(), ChuteModel::HertzMindlin).unwrap();
    sim.setup().unwrap();
    let (t0, _) = sim.kinetic_energy();
    sim.run(100).unwrap();
    let (t1, r1) = sim.kinetic_energy();
    let (d_lammps, d_talus) = (l100.kinetic - l0.kinetic, t1 - t0);
    eprintln!(
        "Hertz, after 100 steps: change {d_talus} (LAMMPS {d_lammps}), rotational {r1} (LAMMPS {})",
        l100.rotational
    );
    assert!((d_talus / d_lammps - 1.0).abs() < 0.01, "{d_talus} vs {d_lammps}");
    assert!((r1 / l100.rotational - 1.0).abs() < 0.002, "{r1} vs {}", l100.rotational);
}
