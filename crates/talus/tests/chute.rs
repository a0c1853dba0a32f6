//! LAMMPS's chute-flow benchmark (`bench/in.chute`) reproduced from its data file
//! (`shared/bench/chute/data.chute`). LAMMPS reports, summed over all atoms, translational
//! kinetic energy 784139.13 and rotational 1601.1263 at step 0, and 784292.08 and 1571.0968
//! at step 100: matching the change of the first within 1 % and the second within 0.2 % needs
//! the normal, tangential and rotational parts all right.

use talus::benchmarks::{chute, ChuteModel};

#[path = "support/chute_data.rs"]
mod chute_data;
use chute_data::data;

#[test]
fn chute_energies_match_lammps() {
    let Some(d) = data() else { return };
    assert_eq!(d.atoms.len(), 32_000);
    assert_eq!(d.atoms.iter().filter(|a| a.kind == 2).count(), 912);
    let mut sim = chute(&d, ChuteModel::Hooke).unwrap();
    sim.setup().unwrap();
    let (t0, r0) = sim.kinetic_energy();
    assert!((t0 / 784139.13 - 1.0).abs() < 1e-6, "step 0 translational {t0}");
    assert!((r0 / 1601.1263 - 1.0).abs() < 1e-5, "step 0 rotational {r0}");
    sim.run(100).unwrap();
    let (t1, r1) = sim.kinetic_energy();
    let (d_lammps, d_talus) = (784292.08 - 784139.13, t1 - t0);
    eprintln!(
        "after 100 steps: translational {t1} (change {d_talus}, LAMMPS {d_lammps}), rotational {r1} (LAMMPS 1571.0968)"
    );
    assert!((d_talus / d_lammps - 1.0).abs() < 0.01, "change of translational energy {d_talus} vs {d_lammps}");
    assert!((r1 / 1571.0968 - 1.0).abs() < 0.002, "rotational energy {r1} vs 1571.0968");
    assert_eq!(sim.particles().len(), 32_000);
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
    assert_eq!(frozen, 912);
}

/// The Hertz–Mindlin variant against LAMMPS `pair_style granular hertz/material 1e5 0.9 0.3
/// tangential mindlin NULL 0.0 0.5 damping coeff_restitution` on the same state
/// (`bench/in.chute.hertz`, LAMMPS 2025.7.22 from PyPI): translational 784675.82 and rotational
/// 1575.6617 at step 100.
#[test]
fn hertz_chute_energies_match_lammps_granular() {
    let Some(d) = data() else { return };
    let mut sim = chute(&d, ChuteModel::HertzMindlin).unwrap();
    sim.setup().unwrap();
    let (t0, _) = sim.kinetic_energy();
    sim.run(100).unwrap();
    let (t1, r1) = sim.kinetic_energy();
    let (d_lammps, d_talus) = (784675.82 - 784139.13, t1 - t0);
    eprintln!("Hertz, after 100 steps: change {d_talus} (LAMMPS {d_lammps}), rotational {r1} (LAMMPS 1575.6617)");
    assert!((d_talus / d_lammps - 1.0).abs() < 0.01, "{d_talus} vs {d_lammps}");
    assert!((r1 / 1575.6617 - 1.0).abs() < 0.002, "{r1}");
}
