//! Validation cases with known answers (docs/validation.md), defined once here and run
//! both by the test suite and by `talus validate`.
//!
//! Sources: Chung & Ooi, "Benchmark tests for verifying discrete element modelling codes at
//! particle impact level", Granular Matter 13 (2011) 643–656 (tests 1–4 and 7); Hertz theory
//! (Johnson, Contact Mechanics, 1985, §4.2 and §11.4); Schwager & Pöschel, Phys. Rev. E 78
//! (2008) 051304 for the linear spring–dashpot.

mod cohesion;
mod piles;
mod rigid;
mod rolling;
mod servo;
mod shear;

use glam::DVec3;

use crate::contact::{ContactLaw, Damping, NormalModel, TangentialModel};
use crate::error::Result;
use crate::material::{Material, MaterialId};
use crate::sim::{ParticleSpec, SimConfig, Simulation};
use crate::wall::Wall;

/// How close a measurement must be to its expected value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// |measured − expected| ≤ tol · |expected|.
    Relative(f64),
    /// |measured − expected| ≤ tol.
    Absolute(f64),
    /// measured ≥ expected: a floor (for effects whose direction and size are checked, such
    /// as a pile standing steeper).
    AtLeast,
}

/// One measured quantity against its expected value.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    /// Case and sub-case, e.g. `hertz impact / glass-glass`.
    pub case: String,
    /// The quantity and its unit, e.g. `F_max (kN)`.
    pub quantity: String,
    /// Expected (analytical or published) value.
    pub expected: f64,
    /// Measured value.
    pub measured: f64,
    /// Tolerance.
    pub tolerance: Tolerance,
}

impl Check {
    fn new(case: impl Into<String>, quantity: &str, expected: f64, measured: f64, tolerance: Tolerance) -> Self {
        Check { case: case.into(), quantity: quantity.into(), expected, measured, tolerance }
    }

    /// The error in the tolerance's own terms (relative or absolute).
    pub fn error(&self) -> f64 {
        let d = (self.measured - self.expected).abs();
        match self.tolerance {
            Tolerance::Relative(_) => d / self.expected.abs(),
            Tolerance::Absolute(_) => d,
            Tolerance::AtLeast => (self.expected - self.measured).max(0.0),
        }
    }

    /// Whether the measurement is inside the tolerance (a NaN never passes).
    pub fn passed(&self) -> bool {
        match self.tolerance {
            Tolerance::Relative(t) | Tolerance::Absolute(t) => self.error() <= t,
            Tolerance::AtLeast => self.measured >= self.expected,
        }
    }
}

/// A validation case: a name, its source and the function that runs it.
#[derive(Debug, Clone, Copy)]
pub struct Case {
    /// Short name, used to select it.
    pub name: &'static str,
    /// What it checks and where the expected values come from.
    pub description: &'static str,
    /// Runs the case and returns its checks.
    pub run: fn() -> Result<Vec<Check>>,
}

/// Every validation case, in the order of `VALIDATION.md`.
pub fn cases() -> Vec<Case> {
    vec![
        Case {
            name: "hertz-impact",
            description: "Chung & Ooi tests 1-2: elastic Hertz impacts, contact duration, max overlap, max force",
            run: hertz_impact,
        },
        Case {
            name: "restitution",
            description: "Chung & Ooi test 3: measured against requested restitution, Al oxide and cast iron",
            run: restitution_sweep,
        },
        Case {
            name: "linear-dashpot",
            description: "Linear spring-dashpot: contact duration and restitution against the closed forms",
            run: linear_dashpot,
        },
        Case {
            name: "oblique-impact",
            description:
                "Chung & Ooi test 4: oblique impact with gross sliding, rebound spin and tangential restitution",
            run: oblique_impact,
        },
        Case {
            name: "counter-rotating",
            description: "Chung & Ooi test 7: head-on spheres spinning so their contact points move together",
            run: counter_rotating,
        },
        Case {
            name: "sliding-to-rolling",
            description: "Sphere sliding on a plane: slip ends at 2v0/(7 mu g), then rolls at 5v0/7",
            run: sliding_to_rolling,
        },
        Case {
            name: "conveyor",
            description: "Sphere set on a moving belt: slips until 2v_b/(7 mu g), then rolls with its centre at 2v_b/7",
            run: conveyor,
        },
        Case {
            name: "servo-lid",
            description: "A bed pressed by a servo lid: the lid holds its load (1 %), the floor carries it plus the bed's weight",
            run: servo::servo_lid,
        },
        Case {
            name: "lees-edwards-gas",
            description: "A granular gas sheared by Lees-Edwards images: linear profile at the imposed rate (2 %), no jump at the faces",
            run: shear::lees_edwards_gas,
        },
        Case {
            name: "incline",
            description: "Sphere on an incline: rolls at 5/7 g sin(theta) or slides at g(sin - mu cos)",
            run: incline,
        },
        Case {
            name: "elastic-gas",
            description: "1000 elastic frictionless spheres in a box: total energy conserved over 1e5 steps",
            run: elastic_gas,
        },
        Case {
            name: "momentum",
            description: "A colliding frictional cloud without walls: linear and angular momentum conserved",
            run: momentum_cloud,
        },
        Case {
            name: "rolling-resistance",
            description:
                "Rolling resistance: stopping distance 7v0^2/(10 mu_r g) and time 7v0/(5 mu_r g); rest on an incline",
            run: rolling::rolling_resistance,
        },
        Case {
            name: "adhesion",
            description:
                "JKR pull-off (3/2) pi G R* and DMT pull-off 2 pi G R* under a gravity ramp; JKR hysteresis; SJKR k*A",
            run: cohesion::adhesion,
        },
        Case {
            name: "liquid-bridge",
            description: "Capillary bridge: Willett et al. (2000) force and rupture at (1 + theta/2) V^(1/3)",
            run: cohesion::liquid_bridge,
        },
        Case {
            name: "pile-steepness",
            description: "A collapsing column of 300 grains: rolling resistance and cohesion both steepen the heap",
            run: piles::pile_steepness,
        },
        Case {
            name: "torque-free-rotor",
            description: "A torque-free asymmetric clump: M and E conserved; intermediate-axis flips at the Landau-Lifshitz period",
            run: rigid::torque_free_rotor,
        },
        Case {
            name: "clump-impact",
            description: "A one-sphere clump moves as its sphere (Chung & Ooi test 4); an elastic dumbbell bounces as the impulse solution",
            run: rigid::clump_impacts,
        },
    ]
}

/// Looks a case up by name.
pub fn case(name: &str) -> Option<Case> {
    cases().into_iter().find(|c| c.name == name)
}

/// Hertz theory for a normal impact at relative speed v (Johnson 1985, §11.4):
/// δ_max = (15 m* v²/(16 E* √R*))^(2/5), F_max = (4/3) E* √R* δ_max^(3/2),
/// t_c = 2.868266 (m*²/(R* E*² v))^(1/5). Returns (t_c, δ_max, F_max).
pub fn hertz_impact_theory(m_eff: f64, r_eff: f64, e_star: f64, v: f64) -> (f64, f64, f64) {
    let d = (15.0 * m_eff * v * v / (16.0 * e_star * r_eff.sqrt())).powf(0.4);
    let f = 4.0 / 3.0 * e_star * r_eff.sqrt() * d.powf(1.5);
    let t = 2.868266 * (m_eff * m_eff / (r_eff * e_star * e_star * v)).powf(0.2);
    (t, d, f)
}

/// What one impact did.
struct ImpactRecord {
    duration: f64,
    max_overlap: f64,
    max_force: f64,
    ended: bool,
}

/// Steps `sim` until the contact measured by `overlap` ends (or `t_max`), recording the
/// duration (the end interpolated linearly between steps), peak overlap and peak |force| on
/// particle 0. The contact must begin at t = 0 with zero overlap.
fn record_impact(sim: &mut Simulation, t_max: f64, overlap: impl Fn(&Simulation) -> f64) -> Result<ImpactRecord> {
    let (mut max_overlap, mut max_force) = (0.0_f64, 0.0_f64);
    let mut prev = overlap(sim);
    while sim.time() < t_max {
        sim.step()?;
        let d = overlap(sim);
        max_overlap = max_overlap.max(d);
        max_force = max_force.max(sim.particles().forces()[0].length());
        if d <= 0.0 && sim.time() > sim.config().dt * 1.5 {
            let dt = sim.config().dt;
            let duration = sim.time() - dt + dt * prev / (prev - d);
            return Ok(ImpactRecord { duration, max_overlap, max_force, ended: true });
        }
        prev = d;
    }
    Ok(ImpactRecord { duration: f64::NAN, max_overlap, max_force, ended: false })
}

fn sphere_sphere_overlap(sim: &Simulation) -> f64 {
    let p = sim.particles();
    p.radii()[0] + p.radii()[1] - (p.positions()[0] - p.positions()[1]).length()
}

fn sphere_wall_overlap(sim: &Simulation) -> f64 {
    let p = sim.particles();
    p.radii()[0] - sim.walls()[0].distance(p.positions()[0], sim.time(), &[])
}

/// A simulation with one material and, when `wall`, a rigid floor z = 0 of the same material.
fn single_material(dt: f64, law: ContactLaw, mat: Material, wall: bool) -> Result<(Simulation, MaterialId)> {
    let mut sim = Simulation::new(SimConfig::new(dt).contact_law(law))?;
    let m = sim.add_material(mat)?;
    if wall {
        sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m)?.rigid())?;
    }
    Ok((sim, m))
}

fn sphere_mass(rho: f64, r: f64) -> f64 {
    rho * 4.0 / 3.0 * std::f64::consts::PI * r * r * r
}

fn hertz_impact() -> Result<Vec<Check>> {
    // Chung & Ooi (2011) tables 1-2 as quoted in VALIDATION.md: (name, E, ν, ρ, R, v, wall,
    // t_c µs, δ_max µm, F_max kN). Sphere pairs approach at ±v/2.
    let rows = [
        ("glass-glass", 4.8e10, 0.20, 2800.0, 0.010, 20.0, false, 40.34, 274.11, 10.697),
        ("limestone-limestone", 2.0e10, 0.25, 2500.0, 0.010, 20.0, false, 54.20, 368.30, 7.108),
        ("Al alloy-rigid plane", 7.0e10, 0.30, 2699.0, 0.10, 0.2, true, 731.7, 49.72, 11.370),
        ("Mg alloy-rigid plane", 4.0e10, 0.35, 1800.0, 0.10, 0.2, true, 767.1, 52.12, 7.233),
    ];
    let mut checks = Vec::new();
    let law = ContactLaw::hertz_mindlin();
    for (name, e, nu, rho, r, v, wall, tc, dmax, fmax) in rows {
        let mat = Material::new(name, e, nu, rho, 1.0, 0.0);
        let dt = tc * 1e-6 / 2000.0;
        let (mut sim, m) = single_material(dt, law, mat, wall)?;
        let rec = if wall {
            sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, m).velocity(DVec3::new(0.0, 0.0, -v)))?;
            record_impact(&mut sim, 3.0 * tc * 1e-6, sphere_wall_overlap)?
        } else {
            let half = 0.5 * v;
            sim.add_particle(ParticleSpec::new(DVec3::new(-r, 0.0, 0.0), r, m).velocity(DVec3::new(half, 0.0, 0.0)))?;
            sim.add_particle(ParticleSpec::new(DVec3::new(r, 0.0, 0.0), r, m).velocity(DVec3::new(-half, 0.0, 0.0)))?;
            record_impact(&mut sim, 3.0 * tc * 1e-6, sphere_sphere_overlap)?
        };
        let case = format!("hertz impact / {name}");
        checks.push(Check::new(&case, "t_c (us)", tc, rec.duration * 1e6, Tolerance::Relative(0.01)));
        checks.push(Check::new(&case, "delta_max (um)", dmax, rec.max_overlap * 1e6, Tolerance::Relative(0.005)));
        checks.push(Check::new(&case, "F_max (kN)", fmax, rec.max_force * 1e-3, Tolerance::Relative(0.005)));
    }
    Ok(checks)
}

fn restitution_sweep() -> Result<Vec<Check>> {
    // Chung & Ooi test 3: R = 2.5 mm onto a rigid plane at 3.9 m/s, e swept 0..1.
    let mats = [("Al oxide", 3.8e11, 0.23, 4000.0), ("cast iron", 1.0e11, 0.25, 7000.0)];
    let (r, v) = (2.5e-3, 3.9);
    let mut checks = Vec::new();
    for (name, e_mod, nu, rho) in mats {
        for clip in [false, true] {
            for k in 0..=5 {
                let e = 0.2 * k as f64;
                if clip && e < 0.2 {
                    continue; // e = 0 cannot be met with a clipped force (documented)
                }
                let mat = Material::new(name, e_mod, nu, rho, e, 0.0);
                let e_star = e_mod / (1.0 - nu * nu);
                let (tc, _, _) = hertz_impact_theory(sphere_mass(rho, r), r, e_star, v);
                let law = ContactLaw::hertz_mindlin().with_clipping(clip);
                let (mut sim, m) = single_material(tc / 1000.0, law, mat, true)?;
                sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, m).velocity(DVec3::new(0.0, 0.0, -v)))?;
                record_impact(&mut sim, 30.0 * tc, sphere_wall_overlap)?;
                let measured = sim.particles().velocities()[0].z.max(0.0) / v;
                let case = format!("restitution / {name}{}", if clip { " (clipped)" } else { "" });
                checks.push(Check::new(
                    case,
                    &format!("e for requested {e:.1}"),
                    e,
                    measured,
                    Tolerance::Absolute(0.01),
                ));
            }
        }
    }
    Ok(checks)
}

fn linear_dashpot() -> Result<Vec<Check>> {
    // Sphere (R = 2.5 mm, ρ = 2500) onto a rigid plane with kₙ = 1e5 N/m, m* = m.
    // ω₀ = √(kₙ/m*), ζ = β', t_c = π/(ω₀√(1−ζ²)), e = exp(−πζ/√(1−ζ²)).
    let (r, rho, kn, v) = (2.5e-3, 2500.0, 1.0e5, 1.0);
    let m = sphere_mass(rho, r);
    let w0 = (kn / m).sqrt();
    let mut checks = Vec::new();
    for clip in [false, true] {
        for &e in &[0.3, 0.5, 0.7, 0.9, 1.0] {
            let law = ContactLaw {
                normal: NormalModel::Linear { stiffness: kn, damping: Damping::Restitution },
                tangential: TangentialModel::Frictionless,
                clip_attractive: clip,
                ..ContactLaw::hertz_mindlin()
            };
            let zeta = crate::contact::damping_ratio(e);
            let tc = std::f64::consts::PI / (w0 * (1.0 - zeta * zeta).sqrt());
            let (mut sim, mid) =
                single_material(tc / 1000.0, law, Material::new("glass", 6e10, 0.25, rho, e, 0.0), true)?;
            sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, mid).velocity(DVec3::new(0.0, 0.0, -v)))?;
            let rec = record_impact(&mut sim, 5.0 * tc, sphere_wall_overlap)?;
            let measured = sim.particles().velocities()[0].z / v;
            let case = format!("linear dashpot{} / e = {e}", if clip { " (clipped, calibrated)" } else { "" });
            checks.push(Check::new(&case, "restitution", e, measured, Tolerance::Relative(0.005)));
            if !clip {
                let duration = if rec.ended { rec.duration } else { f64::NAN };
                checks.push(Check::new(&case, "t_c (ms)", tc * 1e3, duration * 1e3, Tolerance::Relative(0.005)));
            }
        }
    }
    Ok(checks)
}

fn al_oxide(e: f64, mu: f64) -> Material {
    Material::new("Al oxide", 3.8e11, 0.23, 4000.0, e, mu)
}

fn oblique_impact() -> Result<Vec<Check>> {
    // Chung & Ooi test 4: Al oxide, R = 2.5 mm, |v| = 3.9 m/s, μ = 0.092, e = 0.98, on a
    // rigid plane; incidence θ from the normal. Gross sliding (tan θ ≥ 3.5 μ(1+e)):
    // ω' = (5/2) μ (1+e) v cos θ / R and e_t = 1 − μ(1+e)/tan θ.
    let (r, v, mu, e) = (2.5e-3, 3.9, 0.092, 0.98);
    // Longest contact: the slowest normal approach, v cos 85° ≈ 0.1 v.
    let (tc, _, _) = hertz_impact_theory(sphere_mass(4000.0, r), r, 3.8e11 / (1.0 - 0.23 * 0.23), v * 0.1);
    let mut checks = Vec::new();
    for deg in [35.0_f64, 45.0, 55.0, 65.0, 75.0, 85.0] {
        let th = deg.to_radians();
        let (mut sim, m) = single_material(tc / 2000.0, ContactLaw::hertz_mindlin(), al_oxide(e, mu), true)?;
        let v0 = DVec3::new(v * th.sin(), 0.0, -v * th.cos());
        sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r), r, m).velocity(v0))?;
        record_impact(&mut sim, 10.0 * tc, sphere_wall_overlap)?;
        let p = sim.particles();
        let case = format!("oblique impact / {deg} deg");
        let w_exp = 2.5 * mu * (1.0 + e) * v * th.cos() / r;
        checks.push(Check::new(
            &case,
            "rebound spin (rad/s)",
            w_exp,
            p.angular_velocities()[0].y,
            Tolerance::Relative(0.01),
        ));
        let et_exp = 1.0 - mu * (1.0 + e) / th.tan();
        let et = p.velocities()[0].x / v0.x;
        checks.push(Check::new(&case, "tangential restitution", et_exp, et, Tolerance::Relative(0.01)));
    }
    Ok(checks)
}

fn counter_rotating() -> Result<Vec<Check>> {
    // Chung & Ooi test 7: identical glass spheres at ±0.2 m/s, spins ±ω about z, so the
    // contact points share the velocity R ω ŷ: no slip, no tangential force.
    let (r, v, w) = (0.01, 0.2, 5.0);
    let mat = Material::new("glass", 4.8e10, 0.20, 2800.0, 0.5, 0.35);
    let (mut sim, m) = single_material(2e-8 * 10.0, ContactLaw::hertz_mindlin(), mat, false)?;
    sim.add_particle(
        ParticleSpec::new(DVec3::new(-r, 0.0, 0.0), r, m).velocity(DVec3::X * v).angular_velocity(DVec3::Z * w),
    )?;
    sim.add_particle(
        ParticleSpec::new(DVec3::new(r, 0.0, 0.0), r, m).velocity(-DVec3::X * v).angular_velocity(-DVec3::Z * w),
    )?;
    let rec = record_impact(&mut sim, 1e-3, sphere_sphere_overlap)?;
    let p = sim.particles();
    let case = "counter-rotating spheres";
    let mut checks =
        vec![Check::new(case, "contact ended (1 = yes)", 1.0, rec.ended as u8 as f64, Tolerance::Absolute(0.0))];
    for i in 0..2 {
        let sign = if i == 0 { 1.0 } else { -1.0 };
        let w_now = p.angular_velocities()[i];
        checks.push(Check::new(
            case,
            &format!("spin z of sphere {i} (rad/s)"),
            sign * w,
            w_now.z,
            Tolerance::Relative(1e-12),
        ));
        let lateral = p.velocities()[i].y.abs() + p.velocities()[i].z.abs() + w_now.x.abs() + w_now.y.abs();
        checks.push(Check::new(
            case,
            &format!("lateral velocity + other spins of sphere {i}"),
            0.0,
            lateral,
            Tolerance::Absolute(1e-12),
        ));
    }
    Ok(checks)
}

/// A soft Hertz–Mindlin sphere (R = 5 mm, E = 1e7 Pa) resting on a rigid floor under gravity
/// `g_vec`, placed at its static overlap so that it starts at equilibrium.
fn resting_sphere(mu: f64, g_vec: DVec3, dt: f64) -> Result<Simulation> {
    resting_sphere_with(ContactLaw::hertz_mindlin(), Material::new("soft", 1e7, 0.3, 2500.0, 0.3, mu), g_vec, dt)
}

/// A sphere of radius 5 mm of `mat` resting on a rigid floor of the same material under `law`,
/// placed at its Hertz static overlap.
fn resting_sphere_with(law: ContactLaw, mat: Material, g_vec: DVec3, dt: f64) -> Result<Simulation> {
    resting_sphere_on(law, mat, (g_vec, dt), DVec3::ZERO)
}

/// [`resting_sphere_with`] on a floor that is a conveyor belt sliding at `belt`.
fn resting_sphere_on(law: ContactLaw, mat: Material, (g_vec, dt): (DVec3, f64), belt: DVec3) -> Result<Simulation> {
    let r = 5e-3;
    let (rho, e_mod, nu) = (mat.density, mat.youngs_modulus, mat.poisson);
    let mut sim = Simulation::new(SimConfig::new(dt).gravity(g_vec).contact_law(law))?;
    let m = sim.add_material(mat)?;
    sim.add_wall(Wall::plane(DVec3::ZERO, DVec3::Z, m)?.rigid().with_conveyor(belt)?)?;
    let e_star = e_mod / (1.0 - nu * nu);
    let weight = sphere_mass(rho, r) * (-g_vec.z);
    let delta = (weight / (4.0 / 3.0 * e_star * r.sqrt())).powf(2.0 / 3.0);
    sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, r - delta), r, m))?;
    Ok(sim)
}

/// Steps `sim` until `t_max` and returns when `slip` first reached zero (or changed sign),
/// interpolated linearly within its step; NaN when it never did.
fn slip_end_time(sim: &mut Simulation, slip: impl Fn(&Simulation) -> f64, t_max: f64) -> Result<f64> {
    let mut prev = (sim.time(), slip(sim));
    let mut t_stop = f64::NAN;
    while sim.time() < t_max {
        sim.step()?;
        let s = slip(sim);
        if t_stop.is_nan() && s * prev.1.signum() <= 0.0 {
            t_stop = prev.0 + (sim.time() - prev.0) * prev.1 / (prev.1 - s);
        }
        prev = (sim.time(), s);
    }
    Ok(t_stop)
}

fn sliding_to_rolling() -> Result<Vec<Check>> {
    let (v0, mu, g) = (1.0, 0.3, 9.81);
    let mut sim = resting_sphere(mu, DVec3::new(0.0, 0.0, -g), 1e-5)?;
    sim.set_velocity(0, DVec3::new(v0, 0.0, 0.0));
    let r = sim.particles().radii()[0];
    let slip = |s: &Simulation| s.particles().velocities()[0].x - r * s.particles().angular_velocities()[0].y;
    let t_stop = slip_end_time(&mut sim, slip, 0.25)?;
    let case = "sliding to rolling";
    Ok(vec![
        Check::new(case, "slip end time (s)", 2.0 * v0 / (7.0 * mu * g), t_stop, Tolerance::Relative(0.01)),
        Check::new(
            case,
            "rolling speed (m/s)",
            5.0 / 7.0 * v0,
            sim.particles().velocities()[0].x,
            Tolerance::Relative(0.005),
        ),
    ])
}

/// A sphere set at rest on a belt sliding at v_b: friction μmg drives it and spins it back
/// until its contact point moves with the belt, at t = 2v_b/(7μg) (the slip v − rω − v_b
/// closes at (1 + mr²/I) μg = 7μg/2), and it then rolls without slip with its centre at
/// (2/7) v_b (Coulomb friction on a solid sphere; the case above, seen from the belt).
fn conveyor() -> Result<Vec<Check>> {
    let (vb, mu, g) = (0.5, 0.3, 9.81);
    let mat = Material::new("soft", 1e7, 0.3, 2500.0, 0.3, mu);
    let mut sim = resting_sphere_on(ContactLaw::hertz_mindlin(), mat, (DVec3::new(0.0, 0.0, -g), 1e-5), vb * DVec3::X)?;
    let r = sim.particles().radii()[0];
    let slip = |s: &Simulation| s.particles().velocities()[0].x - r * s.particles().angular_velocities()[0].y - vb;
    let t_stop = slip_end_time(&mut sim, slip, 0.15)?;
    let case = "conveyor belt";
    Ok(vec![
        Check::new(case, "slip end time (s)", 2.0 * vb / (7.0 * mu * g), t_stop, Tolerance::Relative(0.01)),
        Check::new(
            case,
            "rolling speed (m/s)",
            2.0 / 7.0 * vb,
            sim.particles().velocities()[0].x,
            Tolerance::Relative(0.005),
        ),
    ])
}

fn incline() -> Result<Vec<Check>> {
    let g = 9.81;
    let mut checks = Vec::new();
    // (angle, μ): 20° with μ = 0.3 rolls (tan θ = 0.36 ≤ 3.5μ); 30° with μ = 0.1 slides.
    for (deg, mu) in [(20.0_f64, 0.3), (30.0, 0.1)] {
        let th = deg.to_radians();
        let g_vec = DVec3::new(g * th.sin(), 0.0, -g * th.cos());
        let mut sim = resting_sphere(mu, g_vec, 1e-5)?;
        let rolls = th.tan() <= 3.5 * mu;
        let expected = if rolls { 5.0 / 7.0 * g * th.sin() } else { g * (th.sin() - mu * th.cos()) };
        let mut v1 = None;
        while sim.time() < 0.2 {
            sim.step()?;
            if v1.is_none() && sim.time() >= 0.05 {
                v1 = Some((sim.time(), sim.particles().velocities()[0].x));
            }
        }
        let (t1, vx1) = v1.expect("reached t = 0.05");
        let a = (sim.particles().velocities()[0].x - vx1) / (sim.time() - t1);
        let label = if rolls { "rolls" } else { "slides" };
        checks.push(Check::new(
            format!("incline {deg} deg, mu {mu} ({label})"),
            "acceleration (m/s2)",
            expected,
            a,
            Tolerance::Relative(0.01),
        ));
    }
    Ok(checks)
}

/// A random vector uniform in [−1, 1]³ from the insertion generator.
fn unit(g: &mut crate::insert::InsertRng) -> DVec3 {
    use rand::RngExt;
    DVec3::new(g.random_range(-1.0..1.0), g.random_range(-1.0..1.0), g.random_range(-1.0..1.0))
}

fn elastic_gas() -> Result<Vec<Check>> {
    // 1000 spheres (R = 1 mm, E = 1e7 Pa) on a 10³ lattice in a box of six rigid planes,
    // random velocities up to 1 m/s, e = 1, μ = 0, no gravity; Δt ≈ t_c/100.
    let (r, n_side, spacing) = (1e-3, 10usize, 4.4e-3);
    let law = ContactLaw::hertz_mindlin().with_tangential(TangentialModel::Frictionless);
    let mut sim = Simulation::new(SimConfig::new(2e-6).contact_law(law))?;
    let m = sim.add_material(Material::new("elastic", 1e7, 0.3, 2500.0, 1.0, 0.0))?;
    let l = spacing * n_side as f64;
    for (p, nrm) in [(DVec3::ZERO, DVec3::X), (DVec3::ZERO, DVec3::Y), (DVec3::ZERO, DVec3::Z)] {
        sim.add_wall(Wall::plane(p, nrm, m)?.rigid())?;
        sim.add_wall(Wall::plane(DVec3::splat(l), -nrm, m)?.rigid())?;
    }
    let mut rng = crate::insert::rng(7);
    for ix in 0..n_side {
        for iy in 0..n_side {
            for iz in 0..n_side {
                let x = (DVec3::new(ix as f64, iy as f64, iz as f64) + 0.5) * spacing;
                sim.add_particle(ParticleSpec::new(x, r, m).velocity(unit(&mut rng) * 0.577))?;
            }
        }
    }
    let total = |s: &Simulation| {
        let (t, rot) = s.kinetic_energy();
        t + rot + s.elastic_energy()
    };
    sim.step()?;
    let e0 = total(&sim);
    let mut contacts_seen = 0;
    for _ in 0..100 {
        sim.run(1000)?;
        contacts_seen += sim.contact_count();
    }
    let e1 = total(&sim);
    let collisions_happened = contacts_seen > 10;
    Ok(vec![
        Check::new(
            "elastic gas",
            "relative energy change over 1e5 steps",
            0.0,
            (e1 - e0) / e0,
            Tolerance::Absolute(1e-4),
        ),
        Check::new(
            "elastic gas",
            "collisions seen (1 = yes)",
            1.0,
            collisions_happened as u8 as f64,
            Tolerance::Absolute(0.0),
        ),
    ])
}

fn momentum_cloud() -> Result<Vec<Check>> {
    // 343 frictional, damped, polydisperse spheres converging on a point: many collisions.
    let mut sim = Simulation::new(SimConfig::new(2e-6).contact_law(ContactLaw::hertz_mindlin()))?;
    let m = sim.add_material(Material::new("sand", 1e7, 0.3, 2600.0, 0.5, 0.5))?;
    let mut rng = crate::insert::rng(11);
    for ix in 0..7 {
        for iy in 0..7 {
            for iz in 0..7 {
                let x = DVec3::new(ix as f64, iy as f64, iz as f64) * 4.2e-3 + unit(&mut rng) * 2e-4;
                let r = 1e-3 * (1.0 + 0.9 * rand::RngExt::random::<f64>(&mut rng));
                let v = -x.normalize_or_zero() * 0.3 + unit(&mut rng) * 0.3;
                sim.add_particle(
                    ParticleSpec::new(x - DVec3::splat(12.6e-3), r, m)
                        .velocity(v)
                        .angular_velocity(unit(&mut rng) * 50.0),
                )?;
            }
        }
    }
    let p0 = sim.momentum();
    let l0 = sim.angular_momentum();
    let scale_p: f64 = (0..sim.particles().len())
        .map(|i| sim.particles().masses()[i] * sim.particles().velocities()[i].length())
        .sum();
    let scale_l = l0.length().max(1e-30);
    let mut contacts_seen = 0;
    for _ in 0..20 {
        sim.run(1000)?;
        contacts_seen += sim.contact_count();
    }
    let had_contacts = contacts_seen > 100;
    Ok(vec![
        Check::new(
            "momentum cloud",
            "|dP| / sum m|v|",
            0.0,
            (sim.momentum() - p0).length() / scale_p,
            Tolerance::Absolute(1e-12),
        ),
        Check::new(
            "momentum cloud",
            "|dL| / |L0|",
            0.0,
            (sim.angular_momentum() - l0).length() / scale_l,
            Tolerance::Absolute(1e-9),
        ),
        Check::new(
            "momentum cloud",
            "cloud collided (1 = yes)",
            1.0,
            had_contacts as u8 as f64,
            Tolerance::Absolute(0.0),
        ),
    ])
}
