//! Contact laws: the force and torque between two bodies as a pure function of the contact
//! geometry, the relative motion and the contact's history.
//!
//! A law ([`ContactLaw`]) is composed of sub-models, one file each, chosen per material pair
//! (see `docs/physics.md`):
//! * [`normal`]: the elastic law along the normal, [`NormalModel::Linear`] spring,
//!   [`NormalModel::Hertz`], or the adhesive [`NormalModel::Jkr`] and [`NormalModel::Dmt`];
//! * [`damping`]: the dashpots of the springs ([`Damping`]);
//! * [`tangential`]: [`TangentialModel::Linear`] or [`TangentialModel::Mindlin`] spring with
//!   history, Coulomb-limited, or [`TangentialModel::Frictionless`];
//! * [`rolling`]: rolling resistance ([`RollingModel`]); [`twisting`]: twisting resistance
//!   ([`TwistingModel`]);
//! * [`cohesion`]: an attraction added to the normal law ([`CohesionModel`]: simplified JKR,
//!   capillary bridges); [`adhesion`] holds the JKR and DMT formulas.
//!
//! Each sub-model is a plain `Copy` enum with a function per step of the law and a
//! declaration of what it asks of the engine ([`Needs`]: the full contact path, the whole
//! history, a bond across a gap; and its reach beyond contact). [`contact_force`] composes
//! them; dispatch is by `match`, so the inner loop is monomorphic: no trait object or string
//! is looked at per contact.
//!
//! Sign conventions: body 1 and body 2 touch; `n` is the unit normal pointing from body 2 to
//! body 1; `overlap` δ > 0 in contact; `v_rel` is the velocity of body 1's contact point minus
//! body 2's, `w_rel` = ω₁ − ω₂. The returned force and torque act on body 1; body 2 gets the
//! negative force and the negative of the returned torque (plus the lever-arm torques the
//! caller adds).

pub mod adhesion;
pub mod cohesion;
pub mod damping;
mod law;
pub mod normal;
pub(crate) mod real;
pub mod restitution;
pub mod rolling;
pub mod tangential;
pub mod twisting;

use glam::DVec3;

use cohesion::Attraction;
pub use cohesion::CohesionModel;
pub use damping::{Damping, SQRT_5_6};
pub use law::{ContactLaw, Needs, PairProps};
pub use normal::NormalModel;
pub use restitution::{calibrate_damping_ratio, damping_ratio, simulated_restitution};
pub use rolling::RollingModel;
pub use tangential::TangentialModel;
pub use twisting::TwistingModel;

/// The state a contact carries from step to step, keyed by the pair of stable ids.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct History {
    /// Tangential spring elongation ξ of body 1 relative to body 2 (m).
    pub tangential: DVec3,
    /// Rolling spring torque on body 1 (N m), EPSD only.
    pub rolling: DVec3,
    /// Twist angle of body 1 relative to body 2 about the normal (rad).
    pub twist: f64,
    /// A JKR contact or a liquid bridge that has formed and still holds, possibly across a gap.
    pub bonded: bool,
}

impl History {
    /// The same history seen from the other body: vectors change sign, the twist angle
    /// (measured about a normal that flips too) and the bond do not.
    pub fn reversed(self) -> Self {
        History { tangential: -self.tangential, rolling: -self.rolling, twist: self.twist, bonded: self.bonded }
    }

    /// True when there is nothing to carry over.
    pub fn is_empty(&self) -> bool {
        *self == History::default()
    }
}

/// Geometry and motion of one contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactInput {
    /// Unit normal from body 2 to body 1.
    pub n: DVec3,
    /// Overlap δ (m), negative for a gap.
    pub overlap: f64,
    /// Radius of body 1 (m).
    pub r1: f64,
    /// Radius of body 2 (m), infinite for a wall.
    pub r2: f64,
    /// Effective radius R* (m).
    pub r_eff: f64,
    /// Effective mass m* (kg).
    pub m_eff: f64,
    /// Velocity of body 1's contact point relative to body 2's (m/s).
    pub v_rel: DVec3,
    /// Angular velocity of body 1 relative to body 2 (rad/s).
    pub w_rel: DVec3,
    /// Effective rolling inertia I_r (kg m²), used by EPSD rolling.
    pub rolling_inertia: f64,
}

/// The force and torque of one contact on body 1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactForce {
    /// Total force on body 1 (N).
    pub force: DVec3,
    /// Signed normal force along `n` (N); positive is repulsive.
    pub normal: f64,
    /// Tangential force on body 1 (N).
    pub tangential: DVec3,
    /// Rolling and twisting torque on body 1 (N m); body 2 gets the negative.
    pub torque: DVec3,
    /// The bond broke this step (beyond the interaction range): the history was reset.
    pub broken: bool,
}

/// The contact force of one pair, updating its history.
///
/// Steps, in order (as LAMMPS `gran/*/history` and LIGGGHTS `tangential_history`):
/// 1. normal force Fₙ = F_el(δ) − F_coh + c δ̇ with δ̇ = −v_rel·n, where F_el is the normal law
///    (the JKR curve included) and F_coh the attraction of DMT or of the cohesion model;
///    clipped if the law says so;
/// 2. ξ rotated into the current tangent plane keeping its length, then ξ += vₜ Δt;
/// 3. Fₜ = −kₜ ξ − cₜ vₜ, limited to μ|Fₙ + F_adh| (F_adh the adhesion, 2F_c for JKR after
///    Thornton & Yin, Powder Technol. 65 (1991) 153) with the spring trimmed to match
///    (Coulomb sliding);
/// 4. rolling and twisting torques, limited by the same compressive load.
///
/// Out of contact (δ ≤ 0) only a bonded JKR contact or a liquid bridge acts; beyond its range
/// the bond breaks and the history is reset. `dt = 0` evaluates without advancing history.
#[inline(always)]
pub fn contact_force(p: &PairProps, c: &ContactInput, hist: &mut History, dt: f64) -> ContactForce {
    if p.law.is_plain() {
        contact_force_of::<false>(p, c, hist, dt)
    } else {
        contact_force_of::<true>(p, c, hist, dt)
    }
}

/// [`contact_force`]; without `FULL` the law [is plain](ContactLaw::is_plain) and the code of
/// cohesion, rolling, twisting and clipping is left out at compile time.
#[inline(always)]
fn contact_force_of<const FULL: bool>(p: &PairProps, c: &ContactInput, hist: &mut History, dt: f64) -> ContactForce {
    let law = &p.law;
    let touching = c.overlap > 0.0;
    if !touching && !hist.bonded {
        // A gap that was never closed: nothing acts (JKR and bridges form at contact).
        *hist = History::default();
        return ContactForce::default();
    }
    // 1. Normal.
    let Some(mut normal) = law.normal.force(p, c) else { return broken(hist) };
    if FULL {
        match law.cohesion.attraction(c) {
            Attraction::Nothing => {}
            Attraction::Pull(f) => normal.pulled_by(f),
            Attraction::Broken => return broken(hist),
        }
        if touching && law.needs().bond {
            hist.bonded = true;
        }
    }
    let vn = c.v_rel.dot(c.n);
    let vt = c.v_rel - vn * c.n;
    let c_n = if normal.has_area { law.normal.dashpot(p, c.m_eff, normal.length) } else { 0.0 };
    let elastic = normal.elastic - normal.attraction;
    let mut f_n = elastic - c_n * vn;
    if FULL && law.clip_attractive && f_n < elastic.min(0.0) {
        f_n = elastic.min(0.0);
    }
    if !normal.has_area {
        *hist = History { bonded: hist.bonded, ..History::default() };
        return ContactForce { force: f_n * c.n, normal: f_n, ..ContactForce::default() };
    }
    // 2–3. Tangential spring.
    let load = (f_n + normal.adhesion).abs();
    let spring = law.tangential.spring(p, c, normal.length);
    let tangential = spring.force(&mut hist.tangential, c.n, vt, p.friction * load, dt);
    let mut torque = DVec3::ZERO;
    if FULL {
        // 4. Rolling and twisting.
        let kn = law.normal.secant_stiffness(p, normal.length);
        torque += law.rolling.torque(p, c, kn, load, &mut hist.rolling, dt);
        if let Some(m) = law.twisting.torque(c, spring, normal.length, p.friction, load, &mut hist.twist, dt) {
            torque += m * c.n;
        }
    }
    ContactForce { force: f_n * c.n + tangential, normal: f_n, tangential, torque, broken: false }
}

#[inline]
fn broken(hist: &mut History) -> ContactForce {
    *hist = History::default();
    ContactForce { broken: true, ..Default::default() }
}

/// Elastic energy stored in one contact: the normal spring's (linear ½kₙδ², Hertzian
/// (8/15)E*√R* δ^(5/2), the integral of Johnson 1985 eq. 4.22) plus the tangential spring's
/// ½kₜ|ξ|². Cohesion energy is not included.
pub fn elastic_energy(p: &PairProps, overlap: f64, r_eff: f64, hist: &History) -> f64 {
    if overlap <= 0.0 {
        return 0.0;
    }
    let sqrt_rd = (r_eff * overlap).sqrt();
    let normal = p.law.normal.elastic_energy(p, overlap, sqrt_rd);
    let kt = p.law.tangential.stiffness_at(p, sqrt_rd);
    normal + 0.5 * kt * hist.tangential.length_squared()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn props(law: ContactLaw, friction: f64) -> PairProps {
        PairProps {
            law,
            e_star: 1e7,
            g_star: 4e6,
            restitution: 1.0,
            friction,
            rolling_friction: 0.1,
            damping_ratio: 0.0,
        }
    }

    /// The plain-law path leaves code out, never arithmetic: for plain laws it gives the full
    /// path's force, torque and history to the bit, in contact, sliding, sticking and apart.
    #[test]
    fn plain_path_is_the_full_path_to_the_bit() {
        let hooke = ContactLaw {
            normal: NormalModel::Linear { stiffness: 2e5, damping: Damping::PerMass(50.0) },
            tangential: TangentialModel::Linear { stiffness: 2.0 / 7.0 * 2e5, damping: Damping::None },
            ..ContactLaw::hertz_mindlin()
        };
        use rand::RngExt;
        let mut g = crate::insert::rng(11);
        let mut u = move || g.random_range(-1.0..1.0);
        let (mut slid, mut stuck, mut apart) = (0, 0, 0);
        for law in [hooke, ContactLaw::hertz_mindlin()] {
            assert!(law.is_plain());
            let mut p = props(law, 0.5);
            p.damping_ratio = 0.3;
            for _ in 0..2000 {
                let n = DVec3::new(u(), u(), u()).normalize();
                let mut c = input(n, 1e-3 * u());
                c.m_eff = 1.0 + u().abs();
                c.v_rel = DVec3::new(u(), u(), u()) * 0.1;
                c.w_rel = DVec3::new(u(), u(), u());
                // Springs from well inside to well beyond the Coulomb limit.
                let scale = 10f64.powf(-4.25 + 1.75 * u());
                let h0 = History { tangential: DVec3::new(u(), u(), u()) * scale, ..Default::default() };
                for dt in [1e-5, 0.0] {
                    let (mut a, mut b) = (h0, h0);
                    let fa = contact_force_of::<true>(&p, &c, &mut a, dt);
                    let fb = contact_force_of::<false>(&p, &c, &mut b, dt);
                    assert_eq!((fa, a), (fb, b), "{law:?} {c:?}");
                    if c.overlap <= 0.0 {
                        apart += 1;
                    } else if fa.tangential.length() >= 0.999 * 0.5 * fa.normal.abs() {
                        slid += 1;
                    } else {
                        stuck += 1;
                    }
                }
            }
        }
        assert!(slid > 500 && stuck > 500 && apart > 500, "sliding {slid}, sticking {stuck}, apart {apart}");
    }

    fn input(n: DVec3, overlap: f64) -> ContactInput {
        ContactInput {
            n,
            overlap,
            r1: 1.0,
            r2: 1.0,
            r_eff: 0.5,
            m_eff: 1.0,
            v_rel: DVec3::ZERO,
            w_rel: DVec3::ZERO,
            rolling_inertia: 1.0,
        }
    }

    #[test]
    fn coulomb_limit_trims_spring() {
        let p = props(ContactLaw::linear(1e5, 1e5), 0.5);
        let mut hist = History { tangential: DVec3::new(1.0, 0.0, 0.0), ..Default::default() }; // far beyond the limit
        let f = contact_force(&p, &input(DVec3::Z, 1e-3), &mut hist, 1e-4);
        let fn_ = 1e5 * 1e-3;
        assert!((f.tangential.length() - 0.5 * fn_).abs() < 1e-9);
        assert!((hist.tangential.length() * 1e5 - 0.5 * fn_).abs() < 1e-9);
        assert!(f.tangential.x < 0.0);
    }

    #[test]
    fn history_is_rotated_into_tangent_plane_keeping_length() {
        let p = props(ContactLaw::linear(1.0, 1.0), 1e9);
        let n = DVec3::new(0.0, 0.6, 0.8);
        let mut hist = History { tangential: DVec3::new(0.0, 1e-3, 0.0), ..Default::default() };
        contact_force(&p, &input(n, 1e-3), &mut hist, 1e-4);
        assert!(hist.tangential.dot(n).abs() < 1e-15);
        assert!((hist.tangential.length() - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn sjkr_attraction_is_energy_density_times_area() {
        let k = 3e5;
        let base = ContactLaw::hertz_mindlin();
        let (p0, p1) = (props(base, 0.5), props(base.with_cohesion(CohesionModel::Sjkr { energy_density: k }), 0.5));
        let c = input(DVec3::Z, 1e-3);
        let f0 = contact_force(&p0, &c, &mut History::default(), 0.0).normal;
        let f1 = contact_force(&p1, &c, &mut History::default(), 0.0).normal;
        let area = cohesion::intersection_area(1.0, 1.0, 1e-3);
        assert!(((f0 - f1) / (k * area) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn jkr_holds_beyond_contact_only_once_bonded() {
        let law = ContactLaw::hertz_mindlin()
            .with_normal(NormalModel::Jkr { damping: Damping::Restitution, work_of_adhesion: 0.5 });
        let p = props(law, 0.5);
        let reach = p.reach(0.5);
        assert!(reach > 0.0);
        let stretched = input(DVec3::Z, -0.5 * reach);
        // Approaching through a gap: no force before touching.
        let mut h = History::default();
        let f = contact_force(&p, &stretched, &mut h, 1e-6);
        assert!(!h.bonded && f.normal == 0.0);
        // Bonded by a contact, the same gap pulls.
        let mut h = History::default();
        contact_force(&p, &input(DVec3::Z, 1e-4), &mut h, 1e-6);
        assert!(h.bonded);
        let f = contact_force(&p, &stretched, &mut h, 1e-6);
        assert!(f.normal < 0.0 && !f.broken);
        // Beyond the separation overlap the bond breaks.
        let f = contact_force(&p, &input(DVec3::Z, -1.01 * reach), &mut h, 1e-6);
        assert!(f.broken && !h.bonded);
    }

    #[test]
    fn reversed_history_flips_vectors_only() {
        let h = History { tangential: DVec3::X, rolling: DVec3::Y, twist: 0.3, bonded: true };
        let r = h.reversed();
        assert_eq!((r.tangential, r.rolling, r.twist, r.bonded), (-DVec3::X, -DVec3::Y, 0.3, true));
        assert_eq!(r.reversed(), h);
    }
}
