//! The clump bed: dimers and tetrahedral clumps settled in the beds' box, with the beds'
//! Hertz–Mindlin glass or with the linear spring-dashpot law of LAMMPS's
//! `pair_style gran/hooke/history` (for the side-by-side deck `bench/in.clumps`, which
//! LAMMPS runs with `fix rigid/small` on the data file [`clump_lammps_data`] writes).

use glam::DVec3;

use super::{bed_sim_with, settle};
use crate::clump::{shapes, ClumpSpec, ClumpTemplate};
use crate::contact::{ContactLaw, Damping, NormalModel, TangentialModel};
use crate::error::Result;
use crate::insert::{random_pack, rng, PackTarget, Region, SizeDistribution};
use crate::io::lammps::{Atom, DataFile};
use crate::sim::{SimConfig, Simulation};

/// The contact law of a clump bed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClumpLaw {
    /// The beds' glass (E = 10⁷ Pa, ν = 0.3, e = 0.5, μ = 0.5), Δt a tenth of the critical
    /// step.
    HertzMindlin,
    /// [`CLUMP_HOOKE`]'s linear law, as `bench/in.clumps` gives it to LAMMPS.
    Hooke,
}

/// The linear deck's constants, which `bench/in.clumps` repeats for LAMMPS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HookeDeck {
    /// Normal stiffness k_n (N/m).
    pub kn: f64,
    /// Tangential stiffness k_t (N/m): 2/7 k_n, LAMMPS's default.
    pub kt: f64,
    /// Normal damping γ_n per unit effective mass (1/s): F_d = −m_eff γ_n v_n.
    pub gamma_n: f64,
    /// Coulomb friction coefficient (the beds' glass's).
    pub friction: f64,
    /// Time step (s).
    pub dt: f64,
    /// Verlet skin (m).
    pub skin: f64,
}

/// The linear deck: with the lightest body (a dimer of bounding radius 0.5 mm, about
/// 7×10⁻⁷ kg) the contact lasts t_c = π (k_n / m_eff)^(−1/2) ≈ 6×10⁻⁵ s, which Δt = 2×10⁻⁶ s
/// resolves in some 30 steps.
pub const CLUMP_HOOKE: HookeDeck =
    HookeDeck { kn: 2000.0, kt: 2.0 / 7.0 * 2000.0, gamma_n: 1.0e4, friction: 0.5, dt: 2.0e-6, skin: 1.0e-4 };

/// The linear spring-dashpot law of `pair_style gran/hooke/history` with its tangential
/// damping off (`dampflag` 0): Silbert et al., Phys. Rev. E 64, 051302 (2001), eqs. (1)–(3).
fn hooke_law(d: &HookeDeck) -> ContactLaw {
    ContactLaw {
        normal: NormalModel::Linear { stiffness: d.kn, damping: Damping::PerMass(d.gamma_n) },
        tangential: TangentialModel::Linear { stiffness: d.kt, damping: Damping::None },
        ..ContactLaw::hertz_mindlin()
    }
}

/// The unsettled bed of `n` clumps, half of them dimers (two spheres, aspect ratio 1.5) and
/// half tetrahedral clumps (four overlapping spheres, edge 1.2 r), bounding radii uniform in
/// [0.5, 1] mm, in the [`super::bed`]'s box under gravity: placed at the sites of a random
/// loose pack of spheres of those radii, each turned at random. Its spheres number 3n.
pub fn clump_deck(n: usize, seed: u64, law: ClumpLaw) -> Result<Simulation> {
    let sizes = SizeDistribution::Uniform { min: 0.5e-3, max: 1e-3 };
    let volume = n as f64 * sizes.mean_volume();
    let width = (volume / 0.6).cbrt();
    let height = volume / 0.33 / (width * width);
    let region = Region { min: DVec3::ZERO, max: DVec3::new(width, width, height) };
    let mut g = rng(seed);
    let sites = random_pack(&region, &sizes, PackTarget::Count(n), &[], &mut g, "clump bed")?;
    let cfg = match law {
        ClumpLaw::HertzMindlin => SimConfig::new(1.0),
        ClumpLaw::Hooke => SimConfig::new(CLUMP_HOOKE.dt).contact_law(hooke_law(&CLUMP_HOOKE)).skin(CLUMP_HOOKE.skin),
    };
    let (mut sim, m) = bed_sim_with(width, height, cfg)?;
    let to_template = |spheres: std::result::Result<Vec<_>, String>| {
        spheres.and_then(|s| ClumpTemplate::new(&s)).map_err(crate::TalusError::Setup)
    };
    let dimer = to_template(shapes::rod(2, 1.0, 1.5))?;
    let tetra = to_template(shapes::tetrahedron(1.0, 1.2))?;
    let bounds = [dimer.bounding_radius(), tetra.bounding_radius()];
    let templates = [sim.add_clump_template(dimer), sim.add_clump_template(tetra)];
    for (k, site) in sites.iter().enumerate() {
        let q = shapes::random_orientation(&mut g);
        let spec = ClumpSpec::new(templates[k % 2], site.position, m).scale(site.radius / bounds[k % 2]);
        sim.add_clump(spec.orientation(q))?;
    }
    if law == ClumpLaw::HertzMindlin {
        let c = sim.critical_step()?.expect("clumps present");
        sim.set_dt(0.1 * c.dt)?;
    }
    Ok(sim)
}

/// A gas of `n` clumps without gravity in a box periodic on every axis, half dimers and half
/// tetrahedral clumps of bounding radius 1 mm at a solid fraction of about 0.1 (of their
/// bounding spheres), moving and spinning at random: bodies cross periodic faces, with
/// members on both sides of one. The distributed-run tests' periodic clumps.
pub fn clump_gas(n: usize, seed: u64) -> Result<Simulation> {
    use rand_distr::{Distribution, Normal};
    let r = 1e-3;
    let l = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r / 0.1).cbrt();
    let region = Region { min: DVec3::ZERO, max: DVec3::splat(l) };
    let mut g = rng(seed);
    let sizes = SizeDistribution::Constant(r);
    let sites = random_pack(&region, &sizes, PackTarget::Count(n), &[], &mut g, "clump gas")?;
    let mut cfg = SimConfig::new(1.0);
    cfg.domain = Some(region);
    cfg.periodic = [true, true, true];
    let mut sim = Simulation::new(cfg)?;
    let m = sim.add_material(crate::material::Material::new("glass", 5e7, 0.3, 2500.0, 0.9, 0.3))?;
    let templates = [shapes::rod(2, 1.0, 1.5), shapes::tetrahedron(1.0, 1.2)]
        .map(|t| t.and_then(|s| ClumpTemplate::new(&s)).map_err(crate::TalusError::Setup));
    let mut kinds = Vec::new();
    for t in templates {
        let t = t?;
        let scale = r / t.bounding_radius();
        kinds.push((sim.add_clump_template(t), scale));
    }
    let speed = Normal::new(0.0, 0.5).expect("valid");
    let draw = |g: &mut crate::insert::InsertRng| DVec3::new(speed.sample(g), speed.sample(g), speed.sample(g));
    for (k, site) in sites.iter().enumerate() {
        let (t, scale) = kinds[k % 2];
        let (q, v, w) = (shapes::random_orientation(&mut g), draw(&mut g), draw(&mut g) / r);
        let spec = ClumpSpec::new(t, site.position, m).scale(scale).orientation(q);
        sim.add_clump(spec.velocity(v).angular_velocity(w))?;
    }
    let c = sim.critical_step()?.expect("clumps present");
    sim.set_dt(0.1 * c.dt)?;
    Ok(sim)
}

/// The [`clump_deck`] on `threads`, settled by [`settle`].
pub fn clump_bed(n: usize, seed: u64, threads: usize, law: ClumpLaw) -> Result<Simulation> {
    let mut sim = clump_deck(n, seed, law)?;
    sim.set_threads(threads)?;
    settle(&mut sim)?;
    Ok(sim)
}

/// The clumps of `sim` as a LAMMPS data file for `fix rigid/small molecule`: an atom per
/// component sphere (type 1, ids from 1), the molecule id of each (its body, from 1), and
/// the box of the beds' walls, [0, w]² × [0, top of the domain]. LAMMPS sums a rigid body's
/// mass from its atoms', so each atom carries an equal share of its body's mass (its density
/// set to match); LAMMPS's inertia is then that of point masses plus their spheres, not the
/// union's that Talus integrates, which changes the motion a little but not the work a step
/// costs. Returns the file and the molecule of each atom.
pub fn clump_lammps_data(sim: &Simulation) -> (DataFile, Vec<u64>) {
    let p = sim.particles();
    let bodies = sim.clumps().bodies();
    let mut atoms = Vec::with_capacity(p.len());
    let mut molecules = Vec::with_capacity(p.len());
    for i in 0..p.len() {
        let (diameter, mass) = (2.0 * p.radii()[i], p.masses()[i]);
        let (mass, molecule) = match p.body_of(i) {
            Some(b) => (mass / bodies[b as usize].members.len() as f64, u64::from(b) + 1),
            None => (mass, 0),
        };
        let volume = std::f64::consts::PI / 6.0 * diameter.powi(3);
        atoms.push(Atom {
            id: i as u64 + 1,
            kind: 1,
            diameter,
            density: mass / volume,
            position: p.positions()[i],
            velocity: p.velocities()[i],
            angular_velocity: p.angular_velocities()[i],
        });
        molecules.push(molecule);
    }
    let domain = sim.config().domain.expect("the bed has a domain");
    let w = domain.max.x - super::BED_MARGIN;
    (DataFile { lo: DVec3::ZERO, hi: DVec3::new(w, w, domain.max.z), atoms }, molecules)
}
