//! The pair stage's fast path: a batch of contacts computed lane by lane, for a simulation whose
//! particle pairs all share one plain law (no cohesion, rolling, twisting or clipping; see
//! [`ContactLaw::is_plain`]) with a linear–linear or Hertz–Mindlin spring pair.
//!
//! The force loop of [`super::pairs::pair_forces`] gathers the listed pairs that touch or hold
//! history into a [`Batch`] (structure of arrays, [`LANES`] pairs), and [`Batch::run`]
//! evaluates them all with straight-line arithmetic (every `if` a select), which the compiler
//! turns into SIMD across pairs (SSE2 two at a time everywhere; AVX four at a time where the
//! processor has it, chosen at run time). The contributions are then applied one pair after
//! another in list order, exactly as the general path does, so the sums keep their order.
//!
//! The law's arithmetic is the general path's own: the Hertz force and stiffnesses, the
//! restitution dashpot and the Coulomb-limited tangential spring are functions of `contact`
//! written over [`Real`] (`hertz_force`, `hertz_stiffness`, `mindlin_stiffness`,
//! `restitution_dashpot`, `coulomb_spring`), which [`crate::contact::contact_force`] calls with
//! `f64` and this kernel with lanes; what is left here (the separation, the contact's inputs
//! as `pair_kernel` and `pair_input` form them, the selects of `contact_force`'s early returns)
//! keeps their operations in the same order. IEEE addition, multiplication, division and
//! square root round the same in a SIMD lane as in a scalar register, and Rust never fuses a
//! multiply and an add on its own, so the fast path gives the same bits (test
//! `fast_path_is_the_general_path_to_the_bit` in `tests/engine.rs`). Formulas and their
//! sources: [`crate::contact`].

use glam::DVec3;

use crate::contact::damping::restitution_dashpot;
use crate::contact::normal::{hertz_force, hertz_stiffness};
use crate::contact::real::{Real, Vec3};
use crate::contact::tangential::{coulomb_spring, mindlin_stiffness};
use crate::contact::{ContactLaw, Damping, NormalModel, PairProps, TangentialModel, SQRT_5_6};
use crate::parallel::Shared;

use super::bodies::PairState;
use super::pairs::separation;

/// Pairs per batch.
pub(crate) const LANES: usize = 64;

/// How many listed pairs ahead [`Batch::fill`] asks for a partner's state.
const PREFETCH: usize = 16;

/// Asks the processor to bring the cache line of `s[i]` in (a hint: no effect on any value, and
/// none at all where `i` is out of range or off x86-64).
#[inline(always)]
fn prefetch<T>(s: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if i < s.len() {
        // SAFETY: a prefetch reads nothing into the program and cannot fault; the address is
        // inside the slice. SSE (which has it) is part of every x86-64 processor.
        #[allow(unused_unsafe)]
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(s.as_ptr().add(i).cast::<i8>());
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (s, i);
}

/// The coefficients of a plain law, and which of its [`Kind`]s applies.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Plain {
    kind: Kind,
    /// Linear: kₙ; Hertz: (4/3) E*.
    kn: f64,
    /// Hertz: 2E* (the normal dashpot's stiffness is 2E*√(R*δ)).
    e2: f64,
    /// Linear: kₜ; Mindlin: 8G*.
    kt: f64,
    /// Linear: 1/kₜ.
    inv_kt: f64,
    /// The normal dashpot: 2·factor·β' for restitution damping, γ for damping per mass.
    dn: f64,
    /// The tangential dashpot, as `dn`.
    dt: f64,
    /// Sliding friction μ.
    mu: f64,
}

/// The law's shape: spring pair and the form of each dashpot (restitution or per mass; no
/// dashpot is damping per mass with γ = 0, which gives the same bits).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Kind {
    hertz: bool,
    restitution_n: bool,
    restitution_t: bool,
}

impl Plain {
    /// The fast path's form of `p`, when its law is one it covers.
    pub(crate) fn of(p: &PairProps) -> Option<Plain> {
        let law: &ContactLaw = &p.law;
        if !law.is_plain() {
            return None;
        }
        // The dashpot coefficient's prefactor, as `Damping::coefficient` computes it.
        let dash = |d: Damping, factor: f64| match d {
            Damping::None => (false, 0.0),
            Damping::PerMass(g) => (false, g),
            Damping::Restitution => (true, 2.0 * factor * p.damping_ratio),
        };
        let (hertz, kn, e2, (rn, dn), kt, (rt, dt)) = match (law.normal, law.tangential) {
            (NormalModel::Linear { stiffness, damping }, TangentialModel::Linear { stiffness: kt, damping: dt }) => {
                (false, stiffness, 0.0, dash(damping, 1.0), kt, dash(dt, 1.0))
            }
            (NormalModel::Hertz { damping }, TangentialModel::Mindlin { damping: dt }) => (
                true,
                (4.0 / 3.0) * p.e_star,
                2.0 * p.e_star,
                dash(damping, SQRT_5_6),
                8.0 * p.g_star,
                dash(dt, SQRT_5_6),
            ),
            _ => return None,
        };
        // The spring must be stiff (for Mindlin, kₜ = 8G*√(R*δ) with G* > 0).
        if kt.is_nan() || kt <= 0.0 {
            return None;
        }
        let kind = Kind { hertz, restitution_n: rn, restitution_t: rt };
        Some(Plain { kind, kn, e2, kt, inv_kt: 1.0 / kt, dn, dt, mu: p.friction })
    }
}

/// Numbers of the batch's lanes, [`W`] at a time.
pub(crate) type Lanes = [[f64; W]; CHUNKS];
/// Chunks of [`W`] lanes in a batch.
const CHUNKS: usize = LANES / W;

/// A batch of listed pairs (i, j) with separation d = xᵢ − xⱼ (minimum image), and what each
/// needs and gives, lanes in chunks of [`W`].
#[derive(Clone)]
pub(crate) struct Batch {
    /// Pairs held.
    pub len: usize,
    // Filled by the candidate loop (room for a lane beyond `LANES`, written and not kept).
    pub i: [u32; 2 * LANES],
    pub j: [u32; 2 * LANES],
    pub k: [u32; 2 * LANES],
    /// Separations, gathered.
    d: [Lanes; 3],
    // Gathered from the particles and the history.
    pub ri: Lanes,
    pub rj: Lanes,
    mi: Lanes,
    mj: Lanes,
    fi: [[bool; W]; CHUNKS],
    fj: [[bool; W]; CHUNKS],
    v: [Lanes; 12],
    h: [Lanes; 3],
    // Results.
    /// dist² < (rᵢ + rⱼ)²: a contact (otherwise the pair only held history, now reset).
    pub inside: [[bool; W]; CHUNKS],
    pub overlap: Lanes,
    /// Force on i.
    pub f: [Lanes; 3],
    /// Torque on i, and the torque subtracted from j's.
    pub ti: [Lanes; 3],
    pub tj: [Lanes; 3],
    /// The tangential spring after the step.
    pub xi: [Lanes; 3],
}

impl std::fmt::Debug for Batch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Batch").field("len", &self.len).finish_non_exhaustive()
    }
}

impl Batch {
    pub(crate) fn new() -> Box<Batch> {
        const Z: Lanes = [[0.0; W]; CHUNKS];
        const B: [[bool; W]; CHUNKS] = [[false; W]; CHUNKS];
        // Zeros are a valid state of every field.
        Box::new(Batch {
            len: 0,
            i: [0; 2 * LANES],
            k: [0; 2 * LANES],
            j: [0; 2 * LANES],
            d: [Z; 3],
            ri: Z,
            rj: Z,
            mi: Z,
            mj: Z,
            fi: B,
            fj: B,
            v: [Z; 12],
            h: [Z; 3],
            inside: B,
            overlap: Z,
            f: [Z; 3],
            ti: [Z; 3],
            tj: [Z; 3],
            xi: [Z; 3],
        })
    }

    /// Lane `m` (below [`LANES`]) becomes listed pair k, (i, j).
    #[inline(always)]
    pub(crate) fn set_lane(&mut self, m: usize, i: u32, j: u32, k: u32) {
        // The mask only spares the bounds checks.
        let m = m & (2 * LANES - 1);
        (self.i[m], self.j[m], self.k[m]) = (i, j, k);
    }

    /// Writes the listed pairs `k0..k1` (rows `row[k]`, partners `partner[k]`, history flags
    /// `live[k - k0]`) to the lanes from `m` on, each to the next lane, the lane kept when the
    /// pair touches (|xᵢ − xⱼ| < rᵢ + rⱼ, [`separation`](super::pairs::separation)) or holds history:
    /// no branch to mispredict. Stops when the batch is full; returns the lanes taken and the
    /// next pair. A function of its own, so that its loop keeps everything in registers.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn fill(
        &mut self,
        mut m: usize,
        (k0, k1): (usize, usize),
        (row, partner, live): (&[u32], &[u32], &[bool]),
        pos: &[Shared<DVec3>],
        rad: &[f64],
        direct: &[bool],
        per: &crate::boundary::Image,
        (vel, spin): (&[Shared<DVec3>], &[Shared<DVec3>]),
    ) -> (usize, usize) {
        // Equal lengths, seen by the compiler: one bounds check covers the three arrays.
        let (rad, direct) = (&rad[..pos.len()], &direct[..pos.len()]);
        let pairs = row[k0..k1].iter().zip(&partner[k0..k1]).zip(&live[..k1 - k0]);
        for (k, ((&i, &j), &h)) in (k0..).zip(pairs) {
            // The partner PREFETCH pairs ahead: its position (read here) and velocity and spin
            // (read by `gather`) on their way from memory. A row's partners lie up to a slab
            // of cells ahead, where the particles are touched first in a step; at 10⁶ spheres
            // those lines come from memory, and the processor's own prefetchers, following
            // a dozen arrays at the rows and at the partners' front, miss them (docs/benchmarks.md:
            // the chute tiled to 10⁶ spheres gains, the deck of 32,000 is unchanged).
            if let Some(&a) = partner.get(k + PREFETCH) {
                let a = a as usize;
                prefetch(pos, a);
                prefetch(vel, a);
                prefetch(spin, a);
            }
            let (iu, ju) = (i as usize, j as usize);
            let rs = rad[iu] + rad[ju];
            let d = separation(pos, direct, per, iu, ju);
            let keep = (d.length_squared() < rs * rs) | h;
            self.set_lane(m, i, j, k as u32);
            m += keep as usize;
            if m == LANES {
                return (m, k + 1);
            }
        }
        (m, k1)
    }

    /// Takes in what the pairs need: separation (`sep(i, j)`, the minimum image of
    /// xᵢ − xⱼ as the candidate loop found it), radii, masses, fixed flags, velocities, spins,
    /// and the tangential spring (`hist(k)`, zero for a pair without history). The separation
    /// is computed again for the kept lanes: storing it in [`Batch::fill`] for every listed
    /// pair instead writes three numbers for each of the many pairs that do not touch, and
    /// measured slower.
    #[inline(always)]
    pub(crate) fn gather(
        &mut self,
        p: &PairState,
        sep: impl Fn(usize, usize) -> (DVec3, DVec3),
        hist: impl Fn(usize) -> DVec3,
    ) {
        let len = self.len.min(LANES);
        // The springs first, in a loop of their own: their loads (most miss the cache) are
        // then all under way together.
        for l in 0..len {
            let (c, q) = (l / W, l % W);
            let h = hist(self.k[l] as usize);
            (self.h[0][c][q], self.h[1][c][q], self.h[2][c][q]) = (h.x, h.y, h.z);
        }
        for l in 0..len {
            let (i, j) = (self.i[l] as usize, self.j[l] as usize);
            let (c, q) = (l / W, l % W);
            let (d, w) = sep(i, j);
            (self.d[0][c][q], self.d[1][c][q], self.d[2][c][q]) = (d.x, d.y, d.z);
            self.ri[c][q] = p.props.radius[i];
            self.rj[c][q] = p.props.radius[j];
            self.mi[c][q] = p.props.mass[i];
            self.mj[c][q] = p.props.mass[j];
            self.fi[c][q] = p.props.fixed[i];
            self.fj[c][q] = p.props.fixed[j];
            let (vi, wi, wj) = (p.velocity[i].get(), p.omega[i].get(), p.omega[j].get());
            // j's sliding image across sheared faces.
            let vj = super::bodies::image_velocity_of(p.velocity[j].get(), w);
            let v = &mut self.v;
            (v[0][c][q], v[1][c][q], v[2][c][q]) = (vi.x, vi.y, vi.z);
            (v[3][c][q], v[4][c][q], v[5][c][q]) = (vj.x, vj.y, vj.z);
            (v[6][c][q], v[7][c][q], v[8][c][q]) = (wi.x, wi.y, wi.z);
            (v[9][c][q], v[10][c][q], v[11][c][q]) = (wj.x, wj.y, wj.z);
        }
    }

    /// Evaluates every pair of the batch under `law` with time step `dt` (0 when the history
    /// is not advanced).
    pub(crate) fn run(&mut self, law: &Plain, dt: f64) {
        #[cfg(target_arch = "x86_64")]
        {
            if avx() {
                // SAFETY: the processor has AVX (checked at run time).
                unsafe { self.run_avx(law, dt) };
                return;
            }
        }
        self.run_any(law, dt);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn run_avx(&mut self, law: &Plain, dt: f64) {
        self.run_any(law, dt);
    }

    #[inline(always)]
    fn run_any(&mut self, law: &Plain, dt: f64) {
        let k = law.kind;
        match (k.hertz, k.restitution_n, k.restitution_t) {
            (false, false, false) => self.lanes::<false, false, false>(law, dt),
            (false, true, true) => self.lanes::<false, true, true>(law, dt),
            (false, true, false) => self.lanes::<false, true, false>(law, dt),
            (false, false, true) => self.lanes::<false, false, true>(law, dt),
            (true, true, true) => self.lanes::<true, true, true>(law, dt),
            (true, false, false) => self.lanes::<true, false, false>(law, dt),
            (true, true, false) => self.lanes::<true, true, false>(law, dt),
            (true, false, true) => self.lanes::<true, false, true>(law, dt),
        }
    }

    /// The contact of every lane: `pair_kernel`, `pair_input` and `contact_force` of the
    /// general path (normal force kₙδ (Cundall & Strack, Géotechnique 29 (1979) 47) or
    /// (4/3)E*√(R*δ)δ (Johnson, Contact Mechanics, 1985, eq. 4.22) less the dashpot m*γ δ̇ or
    /// 2√(5/6)β'√(S m*) δ̇ (Tsuji et al., Powder Technol. 71 (1992) 239); tangential spring kₜ or
    /// 8G*√(R*δ) (Di Renzo & Di Maio, Chem. Eng. Sci. 59 (2004) 525, eq. 6) rotated into the
    /// tangent plane, Coulomb-limited at μ|Fₙ| and trimmed to match) with every branch a select, [`W`] lanes at a time (the lanes past `len`
    /// compute what their stale inputs give, and are never read).
    #[inline(always)]
    fn lanes<const HERTZ: bool, const RN: bool, const RT: bool>(&mut self, law: &Plain, dt: f64) {
        let splat = |x: f64| V([x; W]);
        let (kn, e2, ktl, dn, dtl, mu, dt) =
            (splat(law.kn), splat(law.e2), splat(law.kt), splat(law.dn), splat(law.dt), splat(law.mu), splat(dt));
        let inv_ktl = splat(law.inv_kt);
        let (zero, half) = (splat(0.0), splat(0.5));
        let zero3 = V3 { x: zero, y: zero, z: zero };
        for c in 0..self.len.min(LANES).div_ceil(W) {
            let ld = |a: &Lanes| V(a[c]);
            let ld3 = |a: &[Lanes; 3]| V3 { x: ld(&a[0]), y: ld(&a[1]), z: ld(&a[2]) };
            let d = V3 { x: V(self.d[0][c]), y: V(self.d[1][c]), z: V(self.d[2][c]) };
            let (ri, rj) = (ld(&self.ri), ld(&self.rj));
            let rs = ri + rj;
            let dist2 = d.dot(d);
            let inside = dist2.lt(rs * rs);
            let dist = dist2.sqrt();
            let overlap = rs - dist;
            let has_dist = dist.gt(zero);
            let inv = splat(1.0) / dist;
            let n = V3 {
                x: V::select(has_dist, d.x * inv, splat(1.0)),
                y: V::select(has_dist, d.y * inv, zero),
                z: V::select(has_dist, d.z * inv, zero),
            };
            // pair_input: lever arms, effective mass (against a fixed body the moving one's own)
            // and the velocity of the contact point.
            let (ai, aj) = (ri - half * overlap, rj - half * overlap);
            let (mi, mj) = (ld(&self.mi), ld(&self.mj));
            let (fi, fj) = (self.fi[c], self.fj[c]);
            let both = mi * mj / (mi + mj);
            let m_eff = lanewise(|q| {
                if fi[q] && !fj[q] {
                    mj.0[q]
                } else if !fi[q] && fj[q] {
                    mi.0[q]
                } else {
                    both.0[q]
                }
            });
            let v = &self.v;
            let vi = V3 { x: ld(&v[0]), y: ld(&v[1]), z: ld(&v[2]) };
            let vj = V3 { x: ld(&v[3]), y: ld(&v[4]), z: ld(&v[5]) };
            let wi = V3 { x: ld(&v[6]), y: ld(&v[7]), z: ld(&v[8]) };
            let wj = V3 { x: ld(&v[9]), y: ld(&v[10]), z: ld(&v[11]) };
            let v_rel = vi - vj - (wi.scale(ai) + wj.scale(aj)).cross(n);
            // contact_force: normal.
            let touching = overlap.gt(zero);
            let s = if HERTZ { (ri * rj / (ri + rj) * overlap).sqrt() } else { zero };
            let f_el = if HERTZ { hertz_force(kn, s, overlap) } else { kn * overlap };
            let vn = v_rel.dot(n);
            let vt = v_rel - n.scale(vn);
            let c_n = if RN {
                restitution_dashpot(dn, m_eff, if HERTZ { hertz_stiffness(e2, s) } else { kn })
            } else {
                m_eff * dn
            };
            let normal = f_el - c_n * vn;
            let load = normal.abs();
            // Tangential spring, rotated into the tangent plane keeping its length.
            let kt = if HERTZ { mindlin_stiffness(ktl, s) } else { ktl };
            let ct = if RT { restitution_dashpot(dtl, m_eff, kt) } else { m_eff * dtl };
            let h = ld3(&self.h);
            let inv_kt = if HERTZ { splat(1.0) / kt } else { inv_ktl };
            let (ft_c, xi_c) = coulomb_spring(h, n, vt, kt, ct, inv_kt, mu * load, dt);
            // A spring of no stiffness (Mindlin at a vanishing overlap) holds nothing; neither
            // does a pair that does not touch (δ ≤ 0 at dist² < rs² by rounding).
            let acts = mask(|q| kt.0[q] > 0.0 && touching[q]);
            let ft = V3::select(acts, ft_c, zero3);
            let xi = V3::select(acts, xi_c, zero3);
            let force = V3::select(touching, n.scale(normal) + ft, zero3);
            let nxt = n.cross(ft);
            let ti = zero3 - nxt.scale(ai);
            let tj = zero3 + nxt.scale(aj);
            self.inside[c] = inside;
            self.overlap[c] = overlap.0;
            store(force, &mut self.f, c);
            store(ti, &mut self.ti, c);
            store(tj, &mut self.tj, c);
            store(xi, &mut self.xi, c);
        }
    }
}

/// Lanes of one vector: four pairs at a time (one AVX register, two SSE2 ones).
pub(crate) const W: usize = 4;

/// [`W`] numbers, one per lane; every operation acts lane by lane (what the compiler makes
/// vector instructions of).
#[derive(Clone, Copy)]
struct V([f64; W]);

/// `[f(0), f(1), f(2), f(3)]`, written out (not `std::array::from_fn`, whose inlining the
/// compiler decides case by case): straight-line code the vectoriser always sees whole.
#[inline(always)]
fn lanewise(f: impl Fn(usize) -> f64) -> V {
    V([f(0), f(1), f(2), f(3)])
}

/// [`lanewise`] for a mask.
#[inline(always)]
fn mask(f: impl Fn(usize) -> bool) -> [bool; W] {
    [f(0), f(1), f(2), f(3)]
}

macro_rules! lanewise_op {
    ($trait:ident, $f:ident, $op:tt) => {
        impl std::ops::$trait for V {
            type Output = V;
            #[inline(always)]
            fn $f(self, o: V) -> V {
                lanewise(|q| self.0[q] $op o.0[q])
            }
        }
    };
}
lanewise_op!(Add, add, +);
lanewise_op!(Sub, sub, -);
lanewise_op!(Mul, mul, *);
lanewise_op!(Div, div, /);
const _: () = assert!(W == 4, "lanewise and mask write out four lanes");

impl std::ops::Neg for V {
    type Output = V;
    #[inline(always)]
    fn neg(self) -> V {
        lanewise(|q| -self.0[q])
    }
}

impl V {
    #[inline(always)]
    fn abs(self) -> V {
        lanewise(|q| self.0[q].abs())
    }
    #[inline(always)]
    fn lt(self, o: V) -> [bool; W] {
        mask(|q| self.0[q] < o.0[q])
    }
}

impl Real for V {
    type Mask = [bool; W];
    #[inline(always)]
    fn splat(x: f64) -> V {
        V([x; W])
    }
    #[inline(always)]
    fn sqrt(self) -> V {
        lanewise(|q| self.0[q].sqrt())
    }
    #[inline(always)]
    fn gt(self, o: V) -> [bool; W] {
        mask(|q| self.0[q] > o.0[q])
    }
    #[inline(always)]
    fn eq(self, o: V) -> [bool; W] {
        mask(|q| self.0[q] == o.0[q])
    }
    #[inline(always)]
    fn select(m: [bool; W], a: V, b: V) -> V {
        lanewise(|q| if m[q] { a.0[q] } else { b.0[q] })
    }
}

/// A vector per lane ([`Vec3`] keeps glam's operation order, so every lane rounds as
/// [`DVec3`] does).
type V3 = Vec3<V>;

/// Writes the lanes of chunk `c` of `v` into `a`.
#[inline(always)]
fn store(v: V3, a: &mut [Lanes; 3], c: usize) {
    (a[0][c], a[1][c], a[2][c]) = (v.x.0, v.y.0, v.z.0);
}

/// Whether the processor has AVX (asked once). `TALUS_SIMD=sse2` in the environment keeps to
/// SSE2 (for tools that do not decode every AVX instruction, such as Valgrind 3.19).
#[cfg(target_arch = "x86_64")]
fn avx() -> bool {
    use std::sync::OnceLock;
    static AVX: OnceLock<bool> = OnceLock::new();
    *AVX.get_or_init(|| {
        std::env::var_os("TALUS_SIMD").is_none_or(|v| v != "sse2") && std::arch::is_x86_feature_detected!("avx")
    })
}
