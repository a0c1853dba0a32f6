//! Benchmark decks of other codes, rebuilt exactly, for side-by-side speed and correctness
//! comparisons.

use glam::DVec3;

use crate::contact::{ContactLaw, Damping, NormalModel, TangentialModel};
use crate::error::Result;
use crate::insert::Region;
use crate::lammps::DataFile;
use crate::material::{Material, PairOverride};
use crate::sim::{ParticleSpec, SimConfig, Simulation};

/// The contact model of the chute deck.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChuteModel {
    /// LAMMPS `bench/in.chute` as published: `pair_style gran/hooke/history 200000.0 NULL
    /// 50.0 NULL 0.5 0`: kₙ = 2×10⁵, kₜ = 2/7 kₙ, normal damping m*·50·vₙ, no tangential
    /// damping, μ = 0.5.
    Hooke,
    /// The same deck with Hertz (E = 10⁵, ν = 0.3, e = 0.9) and Mindlin tangential, μ = 0.5.
    HertzMindlin,
}

/// LAMMPS's chute flow (`bench/in.chute`) from its data file, in reduced units: spheres of
/// the file's diameter and density, atoms of type 2 frozen (not integrated; base–base pairs
/// excluded), gravity of magnitude 1 along (sin 26°, 0, −cos 26°), periodic in x and y, open
/// above, skin 0.1, Δt = 10⁻⁴.
pub fn chute(data: &DataFile, model: ChuteModel) -> Result<Simulation> {
    let th = 26.0_f64.to_radians();
    let law = match model {
        ChuteModel::Hooke => ContactLaw {
            normal: NormalModel::Linear { stiffness: 2e5, damping: Damping::PerMass(50.0) },
            tangential: TangentialModel::Linear { stiffness: 2.0 / 7.0 * 2e5, damping: Damping::None },
            ..ContactLaw::hertz_mindlin()
        },
        ChuteModel::HertzMindlin => ContactLaw::hertz_mindlin(),
    };
    let mut cfg = SimConfig::new(1e-4).gravity(DVec3::new(th.sin(), 0.0, -th.cos())).contact_law(law).skin(0.1);
    // Open above (and below the frozen base, which nothing crosses): a tall box.
    cfg.domain = Some(Region {
        min: DVec3::new(data.lo.x, data.lo.y, data.lo.z - 10.0),
        max: DVec3::new(data.hi.x, data.hi.y, data.hi.z + 1e4),
    });
    cfg.periodic = [true, true, false];
    let mut sim = Simulation::new(cfg)?;
    let density = data.atoms.first().map_or(1.0, |a| a.density);
    let (e, restitution) = match model {
        ChuteModel::Hooke => (1e5, 1.0),
        ChuteModel::HertzMindlin => (1e5, 0.9),
    };
    let m = sim.add_material(Material::new("chute", e, 0.3, density, restitution, 0.5))?;
    sim.set_pair(m, m, PairOverride { law: Some(law), ..Default::default() })?;
    for a in &data.atoms {
        let mut spec = ParticleSpec::new(a.position, 0.5 * a.diameter, m)
            .velocity(a.velocity)
            .angular_velocity(a.angular_velocity);
        if a.kind == 2 {
            spec = spec.fixed();
        }
        sim.add_particle(spec)?;
    }
    Ok(sim)
}
