// Types, parameters and the contact law shared by every kernel of the Talus GPU backend.
// The physics is the CPU engine's (crates/talus/src/contact/mod.rs, whose doc comments cite
// the sources), in f32. Positions are an integer cell plus an offset inside the cell, so that
// the round-off of a distance is relative to the cell size, not to the domain size.

struct Params {
    n: u32,
    n_cells: u32,
    n_walls: u32,
    n_mat: u32,
    dims: vec3<i32>,
    per_mask: u32,
    h: vec3<f32>,
    dt: f32,
    g: vec3<f32>,
    half_skin2: f32,
    cut_extra: f32,
    t0: f32,         // the host's time at the clock's start (information; kernels use relative time)
    max_overlap: f32,
    row: u32,
    n_clumps: u32,
    turn: u32,       // 1 when the spheres' orientations turn
    gap_laws: u32,   // 1 when some law holds a contact across a gap (holds_across_gap)
    range: f32,      // the farthest reach of a contact beyond touching (m)
}

struct Body {
    o: vec3<f32>,
    r: f32,
    c: vec3<i32>,
    mat: u32,
    v: vec3<f32>,
    m: f32,
    w: vec3<f32>,
    inv_i: f32,
    inv_m: f32,
    fixed: u32,
    id: u32,
    clump: u32,      // 1 + the index of the clump it is a member of; 0: a sphere of its own
}

// A rigid clump (crates/talus/src/clump/bodies.rs): its centre of mass as cell c and offset o,
// velocity v, mass m, orientation q (x, y, z, w; body to space), angular momentum l in the
// body frame, principal moments, the force and torque of the last evaluation; its members
// are cmem[first .. first + nm].
struct CBody {
    c: vec3<i32>,
    nm: u32,
    o: vec3<f32>,
    m: f32,
    v: vec3<f32>,
    first: u32,
    q: vec4<f32>,
    l: vec3<f32>,
    pad0: u32,
    inertia: vec3<f32>,
    pad1: u32,
    f: vec3<f32>,
    pad2: u32,
    t: vec3<f32>,
    pad3: u32,
}

// A clump's member: its centre in the body frame (the template's, times the clump's scale)
// and its particle index.
struct CMem {
    arm: vec3<f32>,
    i: u32,
}

// History of one contact: tangential spring (t.xyz), rolling spring (t.w, r.x, r.y), twist
// (r.z), and in r.w the integer bonded + 2 × (a wall contact's normal as `octahedral_code`, 0
// for a grain pair), below 2²⁴ and so exact in f32 (src/slots.rs).
struct SlotH {
    t: vec4<f32>,
    r: vec4<f32>,
}

// One triangle of a mesh wall (src/meshes.rs): its first vertex as cell c and offset o of the
// particles' grid, its edges b − a and c − a, its unit face normal (nx, ny, nz), and
// |b − a| + |c − a|.
struct Tri {
    c: vec3<i32>,
    nx: f32,
    o: vec3<f32>,
    ny: f32,
    ab: vec3<f32>,
    nz: f32,
    ac: vec3<f32>,
    span: f32,
}

// One material pair (or wall-material pair): the sub-models as codes, their constants.
struct Law {
    normal: u32,     // 0 linear, 1 Hertz, 2 DMT, 3 JKR (the last two Hertzian)
    n_damp: u32,     // 0 none, 1 restitution, 2 per unit mass
    tang: u32,       // 0 frictionless, 1 linear, 2 Mindlin
    t_damp: u32,
    kn: f32,
    gn: f32,
    kt: f32,
    gt: f32,
    e_star: f32,
    g_star: f32,
    beta: f32,
    mu: f32,
    mu_r: f32,
    rolling: u32,    // 0 none, 1 constant torque, 2 elastic-plastic spring-dashpot
    eta_r: f32,
    twisting: u32,
    sjkr: f32,       // cohesion energy density (J/m^3), 0: none
    clip: u32,
    work: f32,       // work of adhesion Γ (J/m^2) of DMT and JKR
    cap_tension: f32, // liquid bridge: γ cos θ (N/m), 0: no bridge
    cap_volume: f32,  // its liquid volume V (m^3)
    cap_rupture: f32, // its rupture distance S_c (m)
    pad1: u32,
    pad2: u32,
}

// Whether a contact of law L holds across a gap once it has touched: a JKR contact until it
// separates, a liquid bridge until it ruptures.
fn holds_across_gap(L: Law) -> bool {
    return L.normal == 3u || L.cap_tension > 0.0;
}

struct Wall {
    kind: u32,       // 0 plane, 1 surface of revolution, 2 rectangle, 3 triangle mesh
    inside: u32,
    until: f32,      // removal time (s) after the device clock's start, a huge value for never
    row: u32,        // first row of this wall in the wall law table
    mc: vec3<i32>,   // the wall's reference point: cell mc, offset a
    turn: u32,       // 1: its rotation turns its shape (positions go into its body frame)
    a: vec3<f32>,
    spin0: f32,      // the rotation's angle |ω| t at the device clock's start, in [0, 4π)
    nrm: vec3<f32>,  // plane normal or revolution axis; a mesh's half-extent about its reference
    bucket0: u32,    // a mesh's first bucket of the mesh hash
    r0: f32,         // a rectangle's half-sides along u and along nrm × u in r0, h0; a mesh's hash cell
    h0: f32,
    r1: f32,
    h1: f32,
    vel: vec3<f32>,
    amp: f32,
    dir: vec3<f32>,
    omega_t: f32,    // 2 pi f of the vibration
    omega: vec3<f32>,
    phase0: f32,     // 2 pi f t at the device clock's start, reduced to [0, 2 pi)
    center: vec3<f32>, // rotation centre relative to the reference point
    mask: u32,       // a mesh's buckets less one (their count is a power of two)
    s0: vec3<f32>,   // translation velocity x time at the clock's start
    pad5: u32,
    belt: vec3<f32>, // a conveyor's surface velocity (its tangential part counts)
    pad6: u32,
    u: vec3<f32>,    // a rectangle's first side direction
    pad7: u32,
}

struct Hist {
    t: vec3<f32>,
    r: vec3<f32>,
    tw: f32,
    bonded: f32,     // 1: a JKR contact or a bridge that has touched, holding across a gap
}

struct Out {
    force: vec3<f32>,
    torque: vec3<f32>,
    ft: vec3<f32>,
    broken: bool,    // a stretched JKR contact separated or a bridge ruptured: nothing acts
}

// Control words (atomics in the kernels that write them).
const C_REBUILD: u32 = 0u;
const C_STEP: u32 = 1u;
const C_REBUILDS: u32 = 2u;
const C_NBR_OVER: u32 = 3u;
const C_NBR_ID: u32 = 4u;
const C_SLOT_OVER: u32 = 5u;
const C_SLOT_ID: u32 = 6u;
const C_BAD: u32 = 7u;
const C_BAD_ID: u32 = 8u;
const C_DEEP: u32 = 9u;
const C_DEEP_ID: u32 = 10u;
const C_NBR_MAX: u32 = 11u;
const C_SLOT_MAX: u32 = 12u;

// The observation of a step's end (the kernels observe_*): per workgroup a record of f32
// fields, translational and rotational kinetic energy, potential energy about the grid's
// origin, mass, elastic energy, then per wall its force and torque; integer tallies in the
// control block after its control words (no binding more: the observing force kernel binds
// as many buffers as lavapipe allows with its arrays in four pieces).
const O_ELASTIC: u32 = 4u;
const O_WALLS: u32 = 5u;
const T_CONTACTS: u32 = 16u;
const T_PAIRS: u32 = 17u;
const T_WORST: u32 = 18u;
const T_LOST: u32 = 19u;
// Contacts recorded for a frame's contact network (`forces_recorded`), records beyond the
// buffer's length counted but not written.
const T_RECS: u32 = 20u;

// One contact of a frame's contact network, recorded by the body that counts it (a pair from
// the lower id's side, or the free body's; every wall contact): the unit normal from the
// other body to this one, the normal force on this one (positive repulsive), the tangential
// force on it, the overlap, the body's index, the other's key (its id, or WALL_KEY + the
// wall's index) and the contact's rank among the body's records (their order in its pass).
struct CRec {
    n: vec3<f32>,
    fn_: f32,
    ft: vec3<f32>,
    overlap: f32,
    i: u32,
    key: u32,
    seq: u32,
    pad: u32,
}

fn obs_fields(n_walls: u32) -> u32 {
    return O_WALLS + 6u * n_walls;
}

// The observation's own parameters: the domain relative to the grid's origin (domain 0: none),
// the records of a step's observation and their fields.
struct OParams {
    lo: vec3<f32>,
    domain: u32,
    hi: vec3<f32>,
    records: u32,
    fields: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

// A servo wall's settings and state (`src/servos.rs`): times relative to the device clock's
// start, but `start`, the host's time then.
struct Servo {
    wall: u32,
    face: u32,       // 1: the goal is `pressure` times the face between the walls `pairs`
    flips: u32,      // speed flips between the limits since the clock's start
    drive: u32,      // 1: a drive takes over at drive_at
    pairs: vec4<u32>,
    goal: f32,       // the load to hold (N)
    ramp: f32,
    gain: f32,       // 0: the speed limit over the goal
    max_speed: f32,
    pressure: f32,
    start: f32,
    drive_at: f32,
    drive_speed: f32,
    speed: f32,
    load: f32,
    pad0: f32,
    pad1: f32,
}

const EMPTY: u32 = 0xffffffffu;
const WALL_KEY: u32 = 0xffffff00u;
const SQRT_5_6: f32 = 0.9128709291752769;
const PI: f32 = 3.141592653589793;
const TAU: f32 = 6.283185307179586;

fn is_periodic(p: Params, k: u32) -> bool {
    return (p.per_mask & (1u << k)) != 0u;
}

// Vector from body j to body i: integer cell difference (nearest periodic image) times the
// cell size, plus the offset difference.
fn rel(p: Params, ci: vec3<i32>, oi: vec3<f32>, cj: vec3<i32>, oj: vec3<f32>) -> vec3<f32> {
    var dc = ci - cj;
    var d = vec3<f32>(0.0);
    for (var k = 0u; k < 3u; k++) {
        var x: f32;
        if (is_periodic(p, k)) {
            let n = p.dims[k];
            var e = dc[k];
            if (2 * e > n) { e -= n; }
            if (2 * e < -n) { e += n; }
            x = f32(e) * p.h[k] + (oi[k] - oj[k]);
            let len = f32(n) * p.h[k];
            if (x > 0.5 * len) { x -= len; }
            if (x < -0.5 * len) { x += len; }
        } else {
            x = f32(dc[k]) * p.h[k] + (oi[k] - oj[k]);
        }
        d[k] = x;
    }
    return d;
}

// Bin of a cell (cells outside the grid go to its border cells: still correct, as the
// clamp never brings two cells further apart).
fn bin_of(p: Params, c: vec3<i32>) -> vec3<i32> {
    return clamp(c, vec3<i32>(0), p.dims - vec3<i32>(1));
}

fn flat(p: Params, b: vec3<i32>) -> u32 {
    return u32(b.x + p.dims.x * (b.y + p.dims.y * b.z));
}

fn dashpot(kind: u32, gamma: f32, beta: f32, m_eff: f32, k: f32, factor: f32) -> f32 {
    if (kind == 1u) { return 2.0 * factor * beta * sqrt(m_eff * k); }
    if (kind == 2u) { return m_eff * gamma; }
    return 0.0;
}

// Drops the normal part of h and restores its length (first-order rotation into the plane).
fn into_plane(h: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let hn = dot(h, n);
    if (hn == 0.0) { return h; }
    let mag2 = dot(h, h);
    let proj = h - hn * n;
    let pl2 = dot(proj, proj);
    if (pl2 > 0.0) { return proj * sqrt(mag2 / pl2); }
    return vec3<f32>(0.0);
}

// Area of the intersection circle of two spheres (r2 < 0: a plane), LIGGGHTS sjkr; the
// factors are written so that f32 does not cancel: s^2 - d^2 = delta (2s - delta).
fn intersection_area(r1: f32, r2: f32, overlap: f32) -> f32 {
    if (overlap <= 0.0) { return 0.0; }
    if (r2 < 0.0) { return max(PI * overlap * (2.0 * r1 - overlap), 0.0); }
    let s = r1 + r2;
    let d = s - overlap;
    // |r1 − r2|, so that the two sides of a pair multiply the same factors in the same order.
    let dr = abs(r1 - r2);
    return max(PI * (d - dr) * (d + dr) * overlap * (2.0 * s - overlap) / (4.0 * d * d), 0.0);
}

// The contact radius a of a JKR contact at overlap δ on its stable branch, from δ = a²/R* −
// √(2πΓa/E*), or −1 below the separation overlap δ_c = −(3/4)(π²Γ²R*/E*²)^(1/3): Newton's
// method on x = √a from above the root, as the CPU's `jkr_contact_radius` (contact/adhesion.rs;
// Johnson, Kendall & Roberts, Proc. R. Soc. Lond. A 324 (1971) 301; Johnson, Contact Mechanics
// 1985, §5.5), converged to f32 round-off.
fn jkr_radius(overlap: f32, r_eff: f32, e_star: f32, work: f32) -> f32 {
    let sep = -0.75 * pow(PI * PI * work * work * r_eff / (e_star * e_star), 1.0 / 3.0);
    if (overlap < sep) { return -1.0; }
    let c = sqrt(2.0 * PI * work / e_star);
    var x = sqrt(sqrt(r_eff * max(overlap, 0.0))) + pow(r_eff * c, 1.0 / 3.0);
    for (var k = 0u; k < 40u; k++) {
        let x3 = x * x * x;
        let dg = 4.0 * x3 / r_eff - c;
        if (dg <= 0.0) { break; }
        let step = (x3 * x / r_eff - c * x - overlap) / dg;
        x -= step;
        if (abs(step) <= 1e-7 * x) { break; }
    }
    return x * x;
}

// The contact law of the CPU engine's `contact_force` for the models the device supports
// (the host refuses the others): normal linear, Hertz, DMT or JKR with dashpot, SJKR cohesion,
// linear or Mindlin tangential spring with history and the Coulomb limit, rolling resistance
// (constant torque or EPSD), twisting, liquid bridges. `r2 < 0` marks a wall. At a gap
// (overlap ≤ 0) only a contact that holds across one (`holds_across_gap`) and has touched is
// evaluated.
fn contact(L: Law, overlap: f32, n: vec3<f32>, r1: f32, r2: f32, r_eff: f32, m_eff: f32,
           v_rel: vec3<f32>, w_rel: vec3<f32>, i_r: f32, h: ptr<function, Hist>, dt: f32) -> Out {
    var out: Out;
    out.broken = false;
    let hertz = L.normal >= 1u;
    let touching = overlap > 0.0;
    // s: the contact radius (Hertz's √(R*δ), or JKR's a); f_att: an attraction taken from the
    // elastic force; f_load: the adhesion added to the Coulomb limit's load (Thornton & Yin,
    // Powder Technol. 65 (1991) 153: 2F_c for JKR).
    var s = 0.0;
    var f_el: f32;
    var f_att = 0.0;
    var f_load = 0.0;
    if (L.normal == 3u) {
        s = jkr_radius(overlap, r_eff, L.e_star, L.work);
        if (s < 0.0) {
            out.broken = true;
            return out;
        }
        let s3 = s * s * s;
        f_el = 4.0 * L.e_star * s3 / (3.0 * r_eff) - sqrt(8.0 * PI * L.work * L.e_star * s3);
        f_load = 3.0 * PI * L.work * r_eff;
        if (touching) { (*h).bonded = 1.0; }
    } else if (hertz) {
        s = sqrt(r_eff * max(overlap, 0.0));
        f_el = (4.0 / 3.0) * L.e_star * s * max(overlap, 0.0);
        if (L.normal == 2u && touching) {
            f_att = 2.0 * PI * L.work * r_eff;
            f_load = f_att;
        }
    } else {
        f_el = L.kn * max(overlap, 0.0);
    }
    // A cohesion model's pull replaces the DMT adhesion, as the CPU's `pulled_by` does.
    if (L.sjkr > 0.0) {
        f_att = L.sjkr * intersection_area(r1, r2, overlap);
        f_load = f_att;
    }
    if (L.cap_tension > 0.0) {
        // A liquid bridge at the gap S (Willett, Adams, Johnson & Seville, Langmuir 16 (2000)
        // 9396: F = 2πRγ cos θ/(1 + 2.1Ŝ + 10Ŝ²), Ŝ = (S/2)√(R/V), R = 2R*), ruptured beyond
        // S_c (Lian, Thornton & Adams 1993): the CPU's `capillary_force`.
        let gap = max(-overlap, 0.0);
        if (gap > L.cap_rupture) {
            out.broken = true;
            return out;
        }
        let r = 2.0 * r_eff;
        let s_hat = 0.5 * gap * sqrt(r / L.cap_volume);
        f_att = 2.0 * PI * r * L.cap_tension / (1.0 + 2.1 * s_hat + 10.0 * s_hat * s_hat);
        f_load = f_att;
        if (touching) { (*h).bonded = 1.0; }
    }
    let vn = dot(v_rel, n);
    let vt = v_rel - vn * n;
    // A contact area (and with it a dashpot, friction and rolling) while touching, and for a
    // stretched JKR contact; a bridge across a gap only pulls.
    let has_area = touching || L.normal == 3u;
    var c_n = 0.0;
    if (has_area && hertz) {
        c_n = dashpot(L.n_damp, L.gn, L.beta, m_eff, 2.0 * L.e_star * s, SQRT_5_6);
    } else if (has_area) {
        c_n = dashpot(L.n_damp, L.gn, L.beta, m_eff, L.kn, 1.0);
    }
    let elastic = f_el - f_att;
    var normal = elastic - c_n * vn;
    if (L.clip != 0u && normal < min(elastic, 0.0)) { normal = min(elastic, 0.0); }
    if (!has_area) {
        (*h).t = vec3<f32>(0.0);
        (*h).r = vec3<f32>(0.0);
        (*h).tw = 0.0;
        out.force = normal * n;
        out.torque = vec3<f32>(0.0);
        out.ft = vec3<f32>(0.0);
        return out;
    }

    let load = abs(normal + f_load);
    var kt = 0.0;
    var ct = 0.0;
    if (L.tang == 1u) {
        kt = L.kt;
        ct = dashpot(L.t_damp, L.gt, L.beta, m_eff, kt, 1.0);
    } else if (L.tang == 2u) {
        if (s == 0.0) { s = sqrt(r_eff * overlap); }
        kt = 8.0 * L.g_star * s;
        ct = dashpot(L.t_damp, L.gt, L.beta, m_eff, kt, SQRT_5_6);
    }
    var ft = vec3<f32>(0.0);
    if (kt > 0.0) {
        var xi = into_plane((*h).t, n) + vt * dt;
        ft = -kt * xi - ct * vt;
        let f_max = L.mu * load;
        let ft2 = dot(ft, ft);
        if (ft2 > f_max * f_max) {
            ft *= f_max / sqrt(ft2);
            xi = -(ft + ct * vt) / kt;
        }
        (*h).t = xi;
    } else {
        (*h).t = vec3<f32>(0.0);
    }

    var torque = vec3<f32>(0.0);
    let w_roll = w_rel - dot(w_rel, n) * n;
    let m_max = L.mu_r * r_eff * load;
    if (L.rolling == 1u) {
        let w = length(w_roll);
        if (w > 0.0) {
            let cap = i_r * w / dt;
            torque -= w_roll * (min(m_max, cap) / w);
        }
    } else if (L.rolling == 2u) {
        var kn: f32;
        if (hertz) { kn = (4.0 / 3.0) * L.e_star * s; } else { kn = L.kn; }
        let kr = 2.25 * kn * L.mu_r * L.mu_r * r_eff * r_eff;
        var mk = into_plane((*h).r, n) - kr * w_roll * dt;
        let full = dot(mk, mk) >= m_max * m_max;
        if (full) {
            let l = length(mk);
            if (l > 0.0) { mk = mk * (m_max / l); } else { mk = vec3<f32>(0.0); }
        }
        (*h).r = mk;
        var md = vec3<f32>(0.0);
        if (!full) { md = -L.eta_r * 2.0 * sqrt(i_r * kr) * w_roll; }
        torque += mk + md;
    }
    if (L.twisting != 0u && kt > 0.0) {
        let a = max(s, sqrt(r_eff * max(overlap, 0.0)));
        let k_tw = 0.5 * kt * a * a;
        let c_tw = 0.5 * ct * a * a;
        let limit = 2.0 / 3.0 * a * L.mu * load;
        let w_tw = dot(w_rel, n);
        var psi = (*h).tw + w_tw * dt;
        var m = -k_tw * psi - c_tw * w_tw;
        if (abs(m) > limit) {
            m = sign(m) * limit;
            if (k_tw > 0.0) { psi = -(m + c_tw * w_tw) / k_tw; } else { psi = 0.0; }
        }
        (*h).tw = psi;
        torque += m * n;
    }
    out.force = normal * n + ft;
    out.torque = torque;
    out.ft = ft;
    return out;
}

// Half kick v += h F/m, w += h T/I (velocity Verlet, Allen & Tildesley 2017 eq. 3.13, 3.15).
// A position as a grid cell and the offset in it.
struct CellPos {
    c: vec3<i32>,
    o: vec3<f32>,
}

// The cell `c` and offset `o` of a position whose offset left its cell, carried back into
// one (and the cell wrapped along periodic axes).
fn carried(p: Params, c: vec3<i32>, o: vec3<f32>) -> CellPos {
    var cc = c;
    var oo = o;
    for (var k = 0u; k < 3u; k++) {
        let s = floor(oo[k] / p.h[k]);
        if (s != 0.0) {
            oo[k] -= s * p.h[k];
            cc[k] += i32(s);
        }
        if (is_periodic(p, k)) {
            let n = p.dims[k];
            cc[k] = ((cc[k] % n) + n) % n;
        }
    }
    return CellPos(cc, oo);
}

// q·v for the unit quaternion q = (u, w): q v q* expanded, v + 2w (u × v) + 2 u × (u × v)
// (Kuipers, Quaternions and Rotation Sequences, 1999, ch. 5).
fn rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

// q⁻¹·v.
fn rotate_back(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    return rotate(vec4<f32>(-q.xyz, q.w), v);
}

// sin(x)/x and cos x from x² < 0.01 (the small angles of a time step): their Taylor series to
// x⁶ and x⁸ (the first term left out below 3e-16), which every device evaluates alike.
fn small_sinc_cos(x2: f32) -> vec2<f32> {
    let s = 1.0 - x2 * (1.0 / 6.0) * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0)));
    let c = 1.0 - x2 * 0.5 * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2 * (1.0 / 56.0))));
    return vec2<f32>(s, c);
}

// sin x and cos x: `small_sinc_cos` for |x| < 0.1, the builtins otherwise.
fn sin_cos(x: f32) -> vec2<f32> {
    let x2 = x * x;
    if (x2 < 0.01) {
        let t = small_sinc_cos(x2);
        return vec2<f32>(x * t.x, t.y);
    }
    return vec2<f32>(sin(x), cos(x));
}

// q turned by the rotation vector θ = ω Δt, exp(θ)·q with exp(θ) = (sin(h) θ/|θ|, cos h),
// h = |θ|/2 (Kuipers 1999, ch. 5), renormalised: the CPU's `rotate_by` (integrate.rs).
fn turned(q: vec4<f32>, theta: vec3<f32>) -> vec4<f32> {
    let h2 = 0.25 * dot(theta, theta);
    var t: vec2<f32>;
    if (h2 < 0.01) {
        t = small_sinc_cos(h2);
    } else {
        let h = sqrt(h2);
        t = vec2<f32>(sin(h) / h, cos(h));
    }
    let u = 0.5 * t.x * theta;
    let c = t.y;
    // (u, c)·(v, w) = (c v + w u + u × v, c w − u·v).
    let r = vec4<f32>(c * q.xyz + q.w * u + cross(u, q.xyz), c * q.w - dot(u, q.xyz));
    return r * inverseSqrt(dot(r, r));
}

// A clump's orientation and angular momentum in the body frame.
struct Spin {
    q: vec4<f32>,
    l: vec3<f32>,
}

// The exact flow of L_k²/(2 I_k) over the time whose `t_over_i` is t/I_k: the body turns by
// φ = t L_k / I_k about its axis k, its angular momentum by −φ (Dullweber, Leimkuhler &
// McLachlan, J. Chem. Phys. 107 (1997) 5840, eq. 4.6; the CPU's clump::rotation).
fn turned_about(s0: Spin, k: u32, t_over_i: f32) -> Spin {
    var l = s0.l;
    let phi = t_over_i * l[k];
    let half = sin_cos(0.5 * phi);
    let sh = half.x;
    let ch = half.y;
    let s = 2.0 * sh * ch;
    let c = 1.0 - 2.0 * sh * sh;
    let i = (k + 1u) % 3u;
    let j = (k + 2u) % 3u;
    let li = l[i];
    let lj = l[j];
    l[i] = c * li + s * lj;
    l[j] = -s * li + c * lj;
    // q·(sh e_k, ch).
    var v = s0.q.xyz;
    let w = s0.q.w;
    let vi = v[i];
    let vj = v[j];
    let vk = v[k];
    v[i] = ch * vi + sh * vj;
    v[j] = ch * vj - sh * vi;
    v[k] = ch * vk + sh * w;
    return Spin(vec4<f32>(v, ch * w - sh * vk), l);
}

// The free rotation over dt: 1(dt/2) 2(dt/2) 3(dt) 2(dt/2) 1(dt/2), renormalised.
fn free_rotation(s0: Spin, inertia: vec3<f32>, dt: f32) -> Spin {
    let rate = 1.0 / inertia;
    let h = 0.5 * dt;
    var s = turned_about(s0, 0u, h * rate.x);
    s = turned_about(s, 1u, h * rate.y);
    s = turned_about(s, 2u, dt * rate.z);
    s = turned_about(s, 1u, h * rate.y);
    s = turned_about(s, 0u, h * rate.x);
    return Spin(s.q * inverseSqrt(dot(s.q, s.q)), s.l);
}

// The angular velocity in space of a clump, q·(L/I).
fn clump_omega(b: CBody) -> vec3<f32> {
    return rotate(b.q, b.l / b.inertia);
}

// True when a component of `v` is not finite (its exponent all ones).
fn not_finite(v: vec3<f32>) -> bool {
    let e = vec3<u32>(bitcast<u32>(v.x), bitcast<u32>(v.y), bitcast<u32>(v.z)) & vec3<u32>(0x7f800000u);
    return any(e == vec3<u32>(0x7f800000u));
}

fn half_kick(b: ptr<function, Body>, f: vec3<f32>, t: vec3<f32>, h: f32) {
    (*b).v += f * (h * (*b).inv_m);
    (*b).w += t * (h * (*b).inv_i);
}

// Rolling inertia of one body, 1/(I + m r^2) (Ai et al. 2011), 0 for a frozen body.
// `mine + theirs` for the two evaluations of one pair, `mine` this body's term: the lower
// id's term first on both sides. naga marks no expression as not to be contracted, so a
// driver may fuse a product into an addition; chosen through `select`, neither operand is a
// product any more, and both sides add the same two values in the same order: their results
// stay exact mirrors (the third law and the histories' symmetry rest on it).
fn sum_by_id(mine: vec3<f32>, theirs: vec3<f32>, my_id: u32, their_id: u32) -> vec3<f32> {
    let lower_first = my_id < their_id;
    return select(theirs, mine, lower_first) + select(mine, theirs, lower_first);
}

fn roll_inv(b: Body) -> f32 {
    if (b.fixed != 0u) { return 0.0; }
    return 1.0 / (1.0 / b.inv_i + b.m * b.r * b.r);
}

struct WallHit {
    dist: f32,
    n: vec3<f32>,
    point: vec3<f32>,  // closest point relative to the wall's reference point
}

// Signed distance, normal and closest point of a body at `x` (relative to the wall's
// reference point, in the wall's frame: walls move by translation and by rotation about
// their own axis only, which leaves the shape in place). Mirrors `Wall::analytic`.
fn wall_hit(W: Wall, x: vec3<f32>) -> WallHit {
    var hit: WallHit;
    if (W.kind == 0u) {
        let d = dot(x, W.nrm);
        hit.dist = d;
        hit.n = W.nrm;
        hit.point = x - d * W.nrm;
        return hit;
    }
    if (W.kind == 2u) {
        // The rectangle's closest point (its face, edges or corners): the distance is
        // unsigned, grains may touch either side (the CPU's `Wall::analytic`).
        let v = cross(W.nrm, W.u);
        let p = clamp(dot(x, W.u), -W.r0, W.r0) * W.u + clamp(dot(x, v), -W.h0, W.h0) * v;
        let d = length(x - p);
        hit.dist = d;
        hit.n = W.nrm;
        if (d > 1e-30) { hit.n = (x - p) / d; }
        hit.point = p;
        return hit;
    }
    let axis = W.nrm;
    let hh = dot(x, axis);
    let radial = x - hh * axis;
    let rho = length(radial);
    var e_r: vec3<f32>;
    if (rho > 1e-30) {
        e_r = radial / rho;
    } else {
        var o = vec3<f32>(1.0, 0.0, 0.0);
        if (abs(axis.x) > 0.9) { o = vec3<f32>(0.0, 1.0, 0.0); }
        e_r = normalize(o - dot(o, axis) * axis);
    }
    let unbounded = W.h0 < -1e37 || W.h1 > 1e37;
    var gr = W.r1 - W.r0;
    var gh = W.h1 - W.h0;
    var sa: f32;
    var cr: f32;
    var on_rim: bool;
    if (unbounded) {
        gr = 0.0;
        gh = 1.0;
        sa = clamp(hh, W.h0, W.h1);
        cr = W.r0;
        on_rim = hh < W.h0 || hh > W.h1;
    } else {
        let t = ((rho - W.r0) * gr + (hh - W.h0) * gh) / (gr * gr + gh * gh);
        let tc = clamp(t, 0.0, 1.0);
        sa = W.h0 + tc * gh;
        cr = W.r0 + tc * gr;
        on_rim = t < 0.0 || t > 1.0;
    }
    let dr = rho - cr;
    let dh = hh - sa;
    let dist = sqrt(dr * dr + dh * dh);
    let l = sqrt(gr * gr + gh * gh);
    var nr = gh / l;
    var nh = -gr / l;
    if (W.inside != 0u) { nr = -nr; nh = -nh; }
    let side = dr * nr + dh * nh;
    var n2r = nr;
    var n2h = nh;
    if (dist > 1e-30) { n2r = dr / dist; n2h = dh / dist; }
    var d = dist;
    let two_sided = gh == 0.0;
    if (side < 0.0 && !on_rim && !two_sided) { n2r = -n2r; n2h = -n2h; d = -dist; }
    hit.dist = d;
    hit.n = n2r * e_r + n2h * axis;
    hit.point = sa * axis + cr * e_r;
    return hit;
}

// The closest point to p of the triangle (0, ab, ac), by the Voronoi region of p among its
// vertices, edges and face (Ericson, Real-Time Collision Detection, 2005, §5.1.5; the CPU's
// `closest_point_on_triangle` with the first vertex at the origin).
fn triangle_closest(p: vec3<f32>, ab: vec3<f32>, ac: vec3<f32>) -> vec3<f32> {
    let d1 = dot(ab, p);
    let d2 = dot(ac, p);
    if (d1 <= 0.0 && d2 <= 0.0) { return vec3<f32>(0.0); }
    let bp = p - ab;
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if (d3 >= 0.0 && d4 <= d3) { return ab; }
    let vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) { return (d1 / (d1 - d3)) * ab; }
    let cp = p - ac;
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if (d6 >= 0.0 && d5 <= d6) { return ac; }
    let vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) { return (d2 / (d2 - d6)) * ac; }
    let va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return ab + w * (ac - ab);
    }
    let denom = 1.0 / (va + vb + vc);
    return ab * (vb * denom) + ac * (vc * denom);
}

// The bucket of a mesh's hash cell k before masking (Teschner et al., VMV 2003: the cell's
// coordinates times three large primes, exclusive-ored; src/meshes.rs `cell_hash`).
fn cell_hash(k: vec3<i32>) -> u32 {
    let u = bitcast<vec3<u32>>(k);
    return (u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u);
}

// sign(v) with +1 at zero, per component.
fn sign_not_zero(v: vec2<f32>) -> vec2<f32> {
    return select(vec2<f32>(-1.0), vec2<f32>(1.0), v >= vec2<f32>(0.0));
}

// A unit vector in octahedral form at 11 bits per coordinate, plus one (Cigolle et al., JCGT
// 3(2) 2014, §3.1; src/slots.rs `normal_code`, which the host decodes).
fn octahedral_code(n: vec3<f32>) -> u32 {
    var p = n.xy / (abs(n.x) + abs(n.y) + abs(n.z));
    if (n.z < 0.0) { p = (1.0 - abs(p.yx)) * sign_not_zero(p); }
    let q = round((clamp(p, vec2<f32>(-1.0), vec2<f32>(1.0)) * 0.5 + 0.5) * 2047.0);
    return 1u + u32(q.x) * 2048u + u32(q.y);
}

// The unit vector of an `octahedral_code`.
fn octahedral_normal(code: u32) -> vec3<f32> {
    let c = code - 1u;
    let p = vec2<f32>(f32(c / 2048u), f32(c % 2048u)) * (2.0 / 2047.0) - 1.0;
    let z = 1.0 - abs(p.x) - abs(p.y);
    var xy = p;
    if (z < 0.0) { xy = (1.0 - abs(p.yx)) * sign_not_zero(p); }
    return normalize(vec3<f32>(xy, z));
}

// The wall's rotation `t` after the device clock's start, the unit quaternion of the angle
// |ω| t about ω (`WallMotion::rotation`), its half angle reduced to [−π, π] as in wall_phase.
fn wall_turn(W: Wall, t: f32) -> vec4<f32> {
    let rate = length(W.omega);
    let half = 0.5 * (W.spin0 + rate * t);
    let sc = sin_cos(half - TAU * floor(half / TAU + 0.5));
    return vec4<f32>(sc.x * (W.omega / rate), sc.y);
}

// `wall_hit` of a wall whose rotation turns its shape: the position taken into the body frame
// about the rotation centre, x_b = c + q⁻¹(x − c), the hit brought back (the CPU's
// `Wall::to_body` and `Wall::contacts`); `x` is relative to the reference point, the wall's
// translation taken off.
fn wall_hit_at(W: Wall, x: vec3<f32>, t: f32) -> WallHit {
    if (W.turn == 0u) { return wall_hit(W, x); }
    let q = wall_turn(W, t);
    var hit = wall_hit(W, W.center + rotate_back(q, x - W.center));
    hit.n = rotate(q, hit.n);
    hit.point = W.center + rotate(q, hit.point - W.center);
    return hit;
}

// Translation of a wall `t` after the device clock's start (`WallMotion::shift` with the
// start's part computed on the host in f64, so that f32 time stays small), and its velocity.
fn wall_shift(W: Wall, t: f32) -> vec3<f32> {
    return W.s0 + W.vel * t + W.dir * (W.amp * sin(wall_phase(W, t)));
}

fn wall_shift_velocity(W: Wall, t: f32) -> vec3<f32> {
    return W.vel + W.dir * (W.amp * W.omega_t * cos(wall_phase(W, t)));
}

// The oscillation's phase, reduced to [−π, π]: WGSL bounds the error of sin and cos only
// there (an absolute 2⁻¹¹), and ω t grows through the steps of one submission. The host
// reduces the start's phase in f64 (WallG::at); taking the whole turns off here costs a few
// rounding errors of the phase itself, which f32 time already carries.
fn wall_phase(W: Wall, t: f32) -> f32 {
    let a = W.phase0 + W.omega_t * t;
    return a - TAU * floor(a / TAU + 0.5);
}
