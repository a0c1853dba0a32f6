//! LAMMPS's chute-flow benchmark (`bench/in.chute`): the simulation of a deck read from a
//! LAMMPS data file, and the deck itself, generated, so that the benchmark and its
//! cross-check with LAMMPS need no file from outside the project.

use glam::DVec3;
use rand::RngExt;
use rand_distr::{Distribution, Normal};

use crate::contact::{ContactLaw, Damping, NormalModel, TangentialModel};
use crate::error::Result;
use crate::insert::{rng, Region};
use crate::lammps::{Atom, DataFile};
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
    // LAMMPS's `fix nve/sphere` of the deck integrates no orientation.
    cfg.orientation = false;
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

/// The data file tiled `nx` × `ny` times in x and y (LAMMPS `replicate nx ny 1`): the chute
/// of 32,000 spheres becomes 256,000 with 4 × 2. Ids are renumbered copy after copy.
pub fn replicate(data: &DataFile, nx: usize, ny: usize) -> DataFile {
    let len = data.hi - data.lo;
    let mut atoms = Vec::with_capacity(data.atoms.len() * nx * ny);
    let per = data.atoms.len() as u64;
    for cy in 0..ny {
        for cx in 0..nx {
            let shift = DVec3::new(cx as f64 * len.x, cy as f64 * len.y, 0.0);
            let copy = (cy * nx + cx) as u64;
            atoms.extend(data.atoms.iter().map(|a| Atom { id: a.id + copy * per, position: a.position + shift, ..*a }));
        }
    }
    DataFile {
        lo: data.lo,
        hi: DVec3::new(data.lo.x + nx as f64 * len.x, data.lo.y + ny as f64 * len.y, data.hi.z),
        atoms,
    }
}

/// Atoms of the chute deck, base included.
pub const CHUTE_ATOMS: usize = 32_000;

/// Atoms of the chute deck's frozen rough base (type 2).
pub const CHUTE_BASE_ATOMS: usize = 912;

/// The chute's periodic cross-section along x and y, in sphere diameters.
const CHUTE_SPAN: [f64; 2] = [40.0, 20.0];

/// Base sphere centres lie at heights in [0, this) above the box's floor.
const BASE_DEPTH: f64 = 1.1;

/// The flowing spheres start on a face-centred cubic lattice of 26 × 13 × 23 cells (cell
/// side 1.538 d: nearest neighbours 1.088 d apart, solid fraction 0.56, as in LAMMPS's
/// published deck) above the base; the lattice holds 31,096 sites and the 8 highest stay empty.
const LATTICE_CELLS: [usize; 3] = [26, 13, 23];

/// Lowest lattice plane: one diameter above the highest base centre, so no sphere starts in
/// contact with the base.
const LATTICE_FLOOR: f64 = BASE_DEPTH + 1.0 + LATTICE_JITTER;

/// Each lattice site is moved by up to this much along each axis (the spheres stay at least
/// 1.088 − 2√3 · 0.02 = 1.019 d apart).
const LATTICE_JITTER: f64 = 0.02;

/// Speed of the flow's free surface (√(g d)): that of LAMMPS's published deck, a steady flow
/// of this depth at 26°.
const SURFACE_SPEED: f64 = 14.5;

/// Steps the generated deck has been run, from its lattice, with the Hooke law of
/// `bench/in.chute`, before it is taken as the deck: enough for the spheres to leave their
/// sites and touch (each sphere's neighbours close the lattice's gap of 0.088 d at the
/// fluctuating speeds, about 0.4 √(g d), within 0.25 time units).
pub const CHUTE_PREP_STEPS: u64 = 5000;

/// Spread (rms per component, √(g/d)) of the generated spins about the shear's ½ du/dh.
const SPIN_SPREAD: f64 = 0.5;

/// The seed of the deck's random base, jitter and velocities.
const CHUTE_SEED: u64 = 26;

/// LAMMPS's chute-flow deck, generated deterministically (the same bits on every machine):
/// 32,000 spheres of diameter 1 and density 1 in a box 40 × 20 across, periodic in x and y;
/// 912 of them (type 2) form a frozen rough base, centres at random in the box's floor
/// layer of depth 1.1; the other 31,088 (type 1) start on a jittered face-centred cubic
/// lattice (solid fraction 0.56) with the mean velocity of a steady chute flow, Bagnold's
/// profile u(h) = U [1 − (1 − h/H)^{3/2}] along x (Bagnold, Proc. R. Soc. A 225 (1954) 49;
/// Silbert et al., Phys. Rev. E 64 (2001) 051302, Eq. 9, measured on this very system), with
/// U = 14.5 √(g d) and h the height above the base's top, plus Gaussian fluctuations of
/// variance T(h) = 0.03 + 0.15 (1 − h/H) g d per component (the granular temperature falls
/// from base to surface) and random spins of 0.5 √(g/d) rms per component about the shear's
/// ½ du/dh; then the deck runs [`CHUTE_PREP_STEPS`] steps of the Hooke law (`ChuteModel::Hooke`)
/// and the state reached is the deck, positions wrapped into the box. The box reaches one
/// diameter above the highest sphere (LAMMPS's `boundary p p fm` lets it grow).
pub fn chute_deck() -> Result<DataFile> {
    let lattice = chute_lattice();
    let mut sim = chute(&lattice, ChuteModel::Hooke)?;
    // The same bits on any number of threads: use them all.
    sim.set_threads(std::thread::available_parallelism().map_or(1, |n| n.get()))?;
    sim.run(CHUTE_PREP_STEPS)?;
    let mut deck = lattice;
    let p = sim.particles();
    let span = DVec3::new(CHUTE_SPAN[0], CHUTE_SPAN[1], f64::INFINITY);
    for i in 0..p.len() {
        // Particles were added in the deck's order: id k is atom k.
        let a = &mut deck.atoms[p.ids()[i] as usize];
        let x = p.positions()[i];
        a.position = DVec3::new(x.x.rem_euclid(span.x), x.y.rem_euclid(span.y), x.z);
        a.velocity = p.velocities()[i];
        a.angular_velocity = p.angular_velocities()[i];
    }
    let top = deck.atoms.iter().map(|a| a.position.z).fold(f64::MIN, f64::max);
    deck.hi.z = (top + 1.0).ceil();
    Ok(deck)
}

/// The generated deck before its preparation run: the base, the jittered lattice and the
/// flow's velocities (see [`chute_deck`]).
fn chute_lattice() -> DataFile {
    let mut g = rng(CHUTE_SEED);
    let [lx, ly] = CHUTE_SPAN;
    let atom = |id: usize, kind: u32, position: DVec3| Atom {
        id: id as u64 + 1,
        kind,
        diameter: 1.0,
        density: 1.0,
        position,
        velocity: DVec3::ZERO,
        angular_velocity: DVec3::ZERO,
    };
    let mut atoms: Vec<Atom> = (0..CHUTE_BASE_ATOMS)
        .map(|k| {
            let x = DVec3::new(g.random_range(0.0..lx), g.random_range(0.0..ly), g.random_range(0.0..BASE_DEPTH));
            atom(k, 2, x)
        })
        .collect();
    let sites = fcc_sites(&mut g);
    let bottom = BASE_DEPTH + 0.5;
    let depth = sites.iter().map(|x| x.z).fold(f64::MIN, f64::max) + 0.5 - bottom;
    let unit = Normal::new(0.0, 1.0).expect("a valid normal distribution");
    for x in sites.into_iter().take(CHUTE_ATOMS - CHUTE_BASE_ATOMS) {
        let h = ((x.z - bottom) / depth).clamp(0.0, 1.0);
        let u = SURFACE_SPEED * (1.0 - (1.0 - h).powf(1.5));
        let shear = 1.5 * SURFACE_SPEED * (1.0 - h).sqrt() / depth;
        let sd = (0.03 + 0.15 * (1.0 - h)).sqrt();
        let mut noise = || unit.sample(&mut g);
        let v = DVec3::new(u + sd * noise(), sd * noise(), sd * noise());
        let w = SPIN_SPREAD * DVec3::new(noise(), noise(), noise()) + DVec3::new(0.0, 0.5 * shear, 0.0);
        atoms.push(Atom { velocity: v, angular_velocity: w, ..atom(atoms.len(), 1, x) });
    }
    DataFile { lo: DVec3::ZERO, hi: DVec3::new(lx, ly, 0.0), atoms }
}

/// The face-centred cubic sites of [`LATTICE_CELLS`] above [`LATTICE_FLOOR`], each jittered,
/// lowest first (plane by plane, in x then y within a plane).
fn fcc_sites(g: &mut crate::insert::InsertRng) -> Vec<DVec3> {
    let [nx, ny, nz] = LATTICE_CELLS;
    let cell = DVec3::new(CHUTE_SPAN[0] / nx as f64, CHUTE_SPAN[1] / ny as f64, CHUTE_SPAN[0] / nx as f64);
    let mut sites = Vec::with_capacity(4 * nx * ny * nz);
    // Two planes per cell along z: corners and face centres (0, 0), (½, ½), then (½, 0), (0, ½).
    for plane in 0..2 * nz {
        let basis: [[f64; 2]; 2] = if plane % 2 == 0 { [[0.0, 0.0], [0.5, 0.5]] } else { [[0.5, 0.0], [0.0, 0.5]] };
        for j in 0..ny {
            for i in 0..nx {
                for [bx, by] in basis {
                    let jitter = DVec3::new(
                        g.random_range(-LATTICE_JITTER..LATTICE_JITTER),
                        g.random_range(-LATTICE_JITTER..LATTICE_JITTER),
                        g.random_range(-LATTICE_JITTER..LATTICE_JITTER),
                    );
                    let site =
                        DVec3::new((i as f64 + bx) * cell.x, (j as f64 + by) * cell.y, 0.5 * plane as f64 * cell.z);
                    let x = site + DVec3::new(0.0, 0.0, LATTICE_FLOOR) + jitter;
                    sites.push(DVec3::new(x.x.rem_euclid(CHUTE_SPAN[0]), x.y.rem_euclid(CHUTE_SPAN[1]), x.z));
                }
            }
        }
    }
    sites
}
