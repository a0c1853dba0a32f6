//! kernel clock uses ctrl
// Advances the step counter (one thread): the kernels of a step read the time from it, as
// steps since the host last set the clock.
@compute @workgroup_size(1)
fn main() {
    atomicAdd(&ctrl[C_STEP], 1u);
}

//! kernel first_half uses params ctrl body frc trq disp quat
// Half kick v += (dt/2) F/m, w += (dt/2) T/I, then drift x += v dt (velocity Verlet, Allen &
// Tildesley 2017 eq. 3.13-3.15) and the orientation turned by w dt (`turned`); the offset is
// carried into the integer cell; the displacement since the last build decides the rebuild
// (half the skin).
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row;
    if (i >= params.n) { return; }
    var b = body_get(i);
    // A clump's member moves with its clump (clump_open).
    if (b.fixed != 0u || b.clump != 0u) { return; }
    half_kick(&b, frc_get(i).xyz, trq_get(i).xyz, 0.5 * params.dt);
    let dx = b.v * params.dt;
    let at = carried(params, b.c, b.o + dx);
    b.c = at.c;
    b.o = at.o;
    if (params.turn != 0u && any(b.w != vec3<f32>(0.0))) {
        quat_set(i, turned(quat_get(i), b.w * params.dt));
    }
    if (not_finite(b.v) || not_finite(b.w)) {
        atomicAdd(&ctrl[C_BAD], 1u);
        atomicMin(&ctrl[C_BAD_ID], b.id);
    }
    var d = disp_get(i);
    d = vec4<f32>(d.xyz + dx, 0.0);
    disp_set(i, d);
    if (dot(d.xyz, d.xyz) > params.half_skin2) {
        atomicMax(&ctrl[C_REBUILD], 1u);
    }
    body_set(i, b);
}

//! kernel clump_open uses params ctrl cbody cmem body disp
// The clumps' opening, one thread per clump (crates/talus/src/clump/bodies.rs): the half
// kick of its velocity and of its angular momentum in the body frame, L += (dt/2) q⁻¹·T; the
// drift of its centre; its free rotation (free_rotation); then its members placed rigidly,
// x = X + q·a, moving with it, v = V + ω × q·a, spinning at ω, each member's displacement
// since the last build deciding the rebuild as a sphere's does. Only this thread writes its
// members, so the order of the threads changes nothing.
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x + gid.y * params.row;
    if (k >= params.n_clumps) { return; }
    var b = cbody[k];
    let h = 0.5 * params.dt;
    b.v += b.f * (h / b.m);
    b.l += h * rotate_back(b.q, b.t);
    let at = carried(params, b.c, b.o + b.v * params.dt);
    b.c = at.c;
    b.o = at.o;
    let spin = free_rotation(Spin(b.q, b.l), b.inertia, params.dt);
    b.q = spin.q;
    b.l = spin.l;
    let omega = clump_omega(b);
    for (var m = 0u; m < b.nm; m++) {
        let cm = cmem[b.first + m];
        var p = body_get(cm.i);
        let r = rotate(b.q, cm.arm);
        let to = carried(params, b.c, b.o + r);
        let dx = rel(params, to.c, to.o, p.c, p.o);
        p.c = to.c;
        p.o = to.o;
        p.v = b.v + cross(omega, r);
        p.w = omega;
        if (not_finite(p.v) || not_finite(p.w) || not_finite(p.o)) {
            atomicAdd(&ctrl[C_BAD], 1u);
            atomicMin(&ctrl[C_BAD_ID], p.id);
        }
        var d = disp_get(cm.i);
        d = vec4<f32>(d.xyz + dx, 0.0);
        disp_set(cm.i, d);
        if (dot(d.xyz, d.xyz) > params.half_skin2) {
            atomicMax(&ctrl[C_REBUILD], 1u);
        }
        body_set(cm.i, p);
    }
    cbody[k] = b;
}

//! kernel second_half uses params body frc trq
// The second half kick with the new forces.
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row;
    if (i >= params.n) { return; }
    var b = body_get(i);
    if (b.fixed != 0u || b.clump != 0u) { return; }
    half_kick(&b, frc_get(i).xyz, trq_get(i).xyz, 0.5 * params.dt);
    body_set(i, b);
}

//! kernel clump_close uses params cbody cmem body frc trq
// The clumps' close, one thread per clump: its members' forces and torques gathered into its
// force and its torque about its centre of mass, T = Σ (q·a) × F_m + T_m (each member's
// m g taken back, since a member carries its clump's mass, and the clump's M g added once);
// the closing half kick; its members' velocities and spins from its own.
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let k = gid.x + gid.y * params.row;
    if (k >= params.n_clumps) { return; }
    var b = cbody[k];
    // Each member carries the clump's mass, the one the forces kernel started it at.
    let weight = b.m * params.g;
    var f = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    for (var m = 0u; m < b.nm; m++) {
        let cm = cmem[b.first + m];
        let contact = frc_get(cm.i).xyz - weight;
        f += contact;
        t += cross(rotate(b.q, cm.arm), contact) + trq_get(cm.i).xyz;
    }
    b.f = f + weight;
    b.t = t;
    let h = 0.5 * params.dt;
    b.v += b.f * (h / b.m);
    b.l += h * rotate_back(b.q, b.t);
    let omega = clump_omega(b);
    for (var m = 0u; m < b.nm; m++) {
        let cm = cmem[b.first + m];
        var p = body_get(cm.i);
        p.v = b.v + cross(omega, rotate(b.q, cm.arm));
        p.w = omega;
        body_set(cm.i, p);
    }
    cbody[k] = b;
}

//! kernel rebuild_args uses ctrl nbgroups nbargs
// The workgroups of the neighbour build's launches (dispatched indirectly from `nbargs`):
// each its own count (`nbgroups`, set by the host) in a step that rebuilds, none in a step
// that does not, so that an idle step launches no neighbour-build work at all.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    if (j >= arrayLength(&nbgroups) / 4u) { return; }
    let on = atomicLoad(&ctrl[C_REBUILD]) != 0u;
    for (var k = 0u; k < 3u; k++) {
        nbargs[3u * j + k] = select(0u, nbgroups[4u * j + k], on);
    }
}

//! kernel grid_clear uses params ctrl gcount
// Counting sort, 1: empty every cell (only in a step that rebuilds).
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (atomicLoad(&ctrl[C_REBUILD]) == 0u) { return; }
    let c = gid.x + gid.y * params.row;
    if (c >= params.n_cells) { return; }
    atomicStore(&gcount[c], 0u);
}

//! kernel grid_count uses params ctrl body rank gcount
// Counting sort, 2: count the bodies of every cell; each body keeps its rank in its cell.
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (atomicLoad(&ctrl[C_REBUILD]) == 0u) { return; }
    let i = gid.x + gid.y * params.row;
    if (i >= params.n) { return; }
    let b = body_get(i);
    let c = flat(params, bin_of(params, b.c));
    rank_set(i, atomicAdd(&gcount[c], 1u));
}

//! kernel scan_block uses ctrl scan src dst sums
// Exclusive prefix sum, one block of 4 * WG_SCAN elements per workgroup (Blelloch, "Prefix
// sums and their applications", 1990): each thread sums 4 elements, the workgroup scans the
// thread sums in shared memory, the block total goes to `sums` for the next level.
var<workgroup> part: array<u32, WG_SCAN>;
@compute @workgroup_size(WG_SCAN)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    if (atomicLoad(&ctrl[C_REBUILD]) == 0u) { return; }
    let block = wid.x + wid.y * scan.groups_x;
    let base = block * (4u * WG_SCAN) + 4u * lid.x;
    var v: array<u32, 4>;
    var total = 0u;
    for (var k = 0u; k < 4u; k++) {
        var x = 0u;
        if (base + k < scan.m) { x = src[base + k]; }
        v[k] = total;
        total += x;
    }
    part[lid.x] = total;
    workgroupBarrier();
    // Hillis-Steele inclusive scan of the thread totals.
    for (var off = 1u; off < WG_SCAN; off = off * 2u) {
        var add = 0u;
        if (lid.x >= off) { add = part[lid.x - off]; }
        workgroupBarrier();
        part[lid.x] += add;
        workgroupBarrier();
    }
    var before = 0u;
    if (lid.x > 0u) { before = part[lid.x - 1u]; }
    for (var k = 0u; k < 4u; k++) {
        if (base + k < scan.m) { dst[base + k] = before + v[k]; }
    }
    if (lid.x == WG_SCAN - 1u && block < scan.blocks) { sums[block] = part[lid.x]; }
}

//! kernel scan_add uses ctrl scan dst sums
// Adds the scanned block totals back to every element of their block.
@compute @workgroup_size(WG_SCAN)
fn main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_id) lid: vec3<u32>) {
    if (atomicLoad(&ctrl[C_REBUILD]) == 0u) { return; }
    let block = wid.x + wid.y * scan.groups_x;
    let base = block * (4u * WG_SCAN) + 4u * lid.x;
    let add = sums[block];
    for (var k = 0u; k < 4u; k++) {
        if (base + k < scan.m) { dst[base + k] += add; }
    }
}

//! kernel grid_scatter uses params ctrl body rank gstart sorted
// Counting sort, 3: every body to its place (cell start + rank).
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (atomicLoad(&ctrl[C_REBUILD]) == 0u) { return; }
    let i = gid.x + gid.y * params.row;
    if (i >= params.n) { return; }
    let b = body_get(i);
    let c = flat(params, bin_of(params, b.c));
    sorted_set(gstart[c] + rank_get(i), i);
}

//! kernel build_nbrs uses params ctrl body gcount gstart sorted nbr nbrn disp
// Verlet list of every free body: the bodies of the 27 cells around its own closer than
// r_i + r_j + skin + range, sorted by index (so the force sum has a fixed order whatever the
// order the counting sort left inside a cell) without repeats (a periodic axis of two cells
// reaches the same cell twice). Overflow is counted and reported, never dropped silently.
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (atomicLoad(&ctrl[C_REBUILD]) == 0u) { return; }
    let i = gid.x + gid.y * params.row;
    if (i >= params.n) { return; }
    disp_set(i, vec4<f32>(0.0));
    let bi = body_get(i);
    if (bi.fixed != 0u) {
        nbrn_set(i, 0u);
        return;
    }
    let home = bin_of(params, bi.c);
    var list: array<u32, MAX_NBR>;
    var count = 0u;
    var over = 0u;
    for (var dz = -1; dz <= 1; dz++) {
        for (var dy = -1; dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                var cc = home + vec3<i32>(dx, dy, dz);
                var outside = false;
                for (var k = 0u; k < 3u; k++) {
                    let n = params.dims[k];
                    if (is_periodic(params, k)) {
                        cc[k] = ((cc[k] % n) + n) % n;
                    } else if (cc[k] < 0 || cc[k] >= n) {
                        outside = true;
                    }
                }
                if (outside) { continue; }
                let c = flat(params, cc);
                let s0 = gstart[c];
                let s1 = s0 + gcount[c];
                for (var s = s0; s < s1; s++) {
                    let j = sorted_get(s);
                    if (j == i) { continue; }
                    let bj = body_get(j);
                    // Two members of one clump never touch.
                    if (bi.clump != 0u && bj.clump == bi.clump) { continue; }
                    let d = rel(params, bi.c, bi.o, bj.c, bj.o);
                    let cut = bi.r + bj.r + params.cut_extra;
                    if (dot(d, d) < cut * cut) {
                        if (count < MAX_NBR) {
                            list[count] = j;
                            count++;
                        } else {
                            over++;
                        }
                    }
                }
            }
        }
    }
    // Insertion sort by index, then drop repeats.
    for (var a = 1u; a < count; a++) {
        let x = list[a];
        var b = a;
        while (b > 0u && list[b - 1u] > x) {
            list[b] = list[b - 1u];
            b--;
        }
        list[b] = x;
    }
    var m = 0u;
    for (var a = 0u; a < count; a++) {
        if (m == 0u || list[a] != list[m - 1u]) {
            nbr_set(i, m, list[a]);
            m++;
        }
    }
    nbrn_set(i, m);
    if (m + over > atomicLoad(&ctrl[C_NBR_MAX])) { atomicMax(&ctrl[C_NBR_MAX], m + over); }
    if (over > 0u) {
        atomicAdd(&ctrl[C_NBR_OVER], 1u);
        atomicMin(&ctrl[C_NBR_ID], bi.id);
    }
}

//! kernel rebuild_done uses ctrl
// Ends a rebuild (one thread): clears the request and counts it.
@compute @workgroup_size(1)
fn main() {
    if (atomicLoad(&ctrl[C_REBUILD]) != 0u) {
        atomicStore(&ctrl[C_REBUILD], 0u);
        atomicAdd(&ctrl[C_REBUILDS], 1u);
    }
}

//! part force_parts
// What the force kernels share: one free body's forces and torques, gathered over its own
// list in list order, then its walls (one thread per body, no float atomics: each pair is
// evaluated once from each side, and the sum has a fixed order, so a run is the same run to
// run). The contact history lives in SLOTS slots per body keyed by the partner's stable id
// (walls: WALL_KEY + wall index, one slot per contact, told apart by the normal it keeps); a
// slot whose contact ended is freed at the end of the step; a new contact takes a free slot
// at once, or, when none is free yet, waits (at most PENDING per step) for one freed in the
// same step; a body that still finds none is counted and reported. A kernel that includes
// these parts declares OBSERVE: with it, the sums also take what a series row reports, and
// `record`, which each counted contact is given to (for a frame's contact network:
// `forces_recorded`; elsewhere it does nothing).

// One body's slots during its force loop.
struct Slots {
    keys: array<u32, SLOTS>,
    touched: u32,
    pend_key: array<u32, PENDING>,
    pend: array<SlotH, PENDING>,
    np: u32,
    lost: u32,
}

// A history in a slot's words, with its normal's code (0 for a grain pair).
fn pack(h: Hist, code: u32) -> SlotH {
    return SlotH(vec4<f32>(h.t, h.r.x), vec4<f32>(h.r.y, h.r.z, h.tw, h.bonded + 2.0 * f32(code)));
}

fn unpack(s: SlotH) -> Hist {
    return Hist(s.t.xyz, vec3<f32>(s.t.w, s.r.x, s.r.y), s.r.z, f32(u32(s.r.w) & 1u));
}

// The slot of `key` (SLOTS when none) and its history (zero when none).
fn slot_find(i: u32, st: ptr<function, Slots>, key: u32, h: ptr<function, Hist>) -> u32 {
    var sk = SLOTS;
    for (var q = 0u; q < SLOTS; q++) {
        if ((*st).keys[q] == key) { sk = q; }
    }
    *h = Hist(vec3<f32>(0.0), vec3<f32>(0.0), 0.0, 0.0);
    if (sk < SLOTS) { *h = unpack(shist_get(i, sk)); }
    return sk;
}

// The slot of a contact with wall `key` whose normal is closest to n within 45° (SLOTS when
// none) and its history: the CPU's `WallSlots::matching`, so that a history follows its
// surface patch from triangle to triangle of a mesh.
fn wall_slot_find(i: u32, st: ptr<function, Slots>, key: u32, n: vec3<f32>, h: ptr<function, Hist>) -> u32 {
    var sk = SLOTS;
    var best = 0.7071067811865476;
    for (var q = 0u; q < SLOTS; q++) {
        if ((*st).keys[q] != key) { continue; }
        let code = u32(shist_get(i, q).r.w) >> 1u;
        var c = 1.0;
        if (code != 0u) { c = dot(octahedral_normal(code), n); }
        if (c > best) {
            best = c;
            sk = q;
        }
    }
    *h = Hist(vec3<f32>(0.0), vec3<f32>(0.0), 0.0, 0.0);
    if (sk < SLOTS) { *h = unpack(shist_get(i, sk)); }
    return sk;
}

// Stores the updated history of a contact found (sk < SLOTS) or new (sk = SLOTS), with its
// normal's code for a wall's.
fn slot_store(i: u32, st: ptr<function, Slots>, key: u32, found: u32, h: Hist, code: u32) {
    var sk = found;
    if (sk == SLOTS) {
        // A new contact: the first free slot, if any is free now.
        for (var q = 0u; q < SLOTS; q++) {
            if (sk == SLOTS && (*st).keys[q] == EMPTY) { sk = q; }
        }
        if (sk < SLOTS) {
            (*st).keys[sk] = key;
            skey_set(i, sk, key);
        }
    }
    if (sk < SLOTS) {
        shist_set(i, sk, pack(h, code));
        (*st).touched |= 1u << sk;
    } else if ((*st).np < PENDING) {
        (*st).pend_key[(*st).np] = key;
        (*st).pend[(*st).np] = pack(h, code);
        (*st).np++;
    } else {
        (*st).lost++;
    }
}

// End of the step: contacts that ended free their slot; waiting new ones take free slots.
// Returns the slots in use (plus any contact that found none).
fn slot_finish(i: u32, st: ptr<function, Slots>) -> u32 {
    for (var q = 0u; q < SLOTS; q++) {
        if ((*st).keys[q] != EMPTY && ((*st).touched & (1u << q)) == 0u) {
            (*st).keys[q] = EMPTY;
            skey_set(i, q, EMPTY);
        }
    }
    var p = 0u;
    for (var q = 0u; q < SLOTS && p < (*st).np; q++) {
        if ((*st).keys[q] == EMPTY) {
            (*st).keys[q] = (*st).pend_key[p];
            skey_set(i, q, (*st).pend_key[p]);
            shist_set(i, q, (*st).pend[p]);
            p++;
        }
    }
    (*st).lost += (*st).np - p;
    var used = 0u;
    for (var q = 0u; q < SLOTS; q++) {
        if ((*st).keys[q] != EMPTY) { used++; }
    }
    return used + (*st).lost;
}

// The contacts of one body with one wall: one for an analytic wall, up to WALL_HITS (the
// CPU's MAX_WALL_CONTACTS where some wall is a mesh, else one) for a mesh.
struct WallHits {
    n: u32,
    hit: array<WallHit, WALL_HITS>,
}

// A sphere centre's nearest point on one triangle: the offset from that point to the centre,
// its length, the contact normal, and the scale of the round-off in the offset.
struct Near {
    gap: vec3<f32>,
    dist: f32,
    n: vec3<f32>,
    scale: f32,
}

// The nearest point of triangle T to the centre of body `bi`, whose position in the mesh's
// frame is xb (relative to the reference point) and whose wall has moved by `shift`. A mesh
// that does not turn measures the centre from the triangle's own anchor, cell and offset, as
// exactly as one sphere from another; a turning one from xb.
fn mesh_near(W: Wall, T: Tri, bi: Body, xb: vec3<f32>, shift: vec3<f32>) -> Near {
    var ap: vec3<f32>;
    var scale = 0.0;
    if (W.turn != 0u) {
        ap = xb - (vec3<f32>(T.c - W.mc) * params.h + (T.o - W.a));
        scale = length(xb);
    } else {
        ap = vec3<f32>(bi.c - T.c) * params.h + (bi.o - T.o) - shift;
    }
    let gap = ap - triangle_closest(ap, T.ab, T.ac);
    let d = length(gap);
    let face = vec3<f32>(T.nx, T.ny, T.nz);
    var n = select(-face, face, dot(face, ap) >= 0.0);
    if (d > 1e-30) { n = gap / d; }
    return Near(gap, d, n, scale + length(ap) + T.span);
}

// How far from contact k's tangent plane the nearest point of candidate c may lie and still
// count as in it: the CPU's 1e-9 × reach, the round-off of the two offsets (a few ε₃₂ of their
// scale), and the tilt of k's normal that f32 cannot resolve. Two points whose distances agree
// to a few ulps (4ε₃₂ d) may lie √(8ε₃₂) ≈ 10⁻³ rad apart as seen from the centre, so a face
// point and an edge point beside it can tie and the edge's normal be kept; points of the same
// plane then seem off it by up to 10⁻³ of their distance apart. A fold flatter than that
// (0.1°) is taken for flat, where the CPU keeps one contact per face.
fn plane_tolerance(c: Near, k: Near, apart: vec3<f32>, reach: f32) -> f32 {
    return 1e-9 * reach + 1e-6 * (c.scale + k.scale) + 2e-3 * length(apart);
}

// The contacts of body `bi` (at x: relative to the reference point, the wall's translation
// taken off) with mesh wall W closer than `reach`, at most one per touching surface patch:
// the CPU's `TriMesh::contacts`, which takes the triangles' nearest points nearest first
// (ties by triangle) and keeps one unless it lies in the tangent plane of one kept. Here each
// round picks the nearest not yet taken that lies in no kept contact's plane, which keeps the
// same ones without a list of candidates. The triangles are those of the hash buckets of the
// cells around xb.
fn mesh_hits(W: Wall, bi: Body, x: vec3<f32>, t: f32, reach: f32) -> WallHits {
    var out: WallHits;
    out.n = 0u;
    var q = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    var xb = x;
    if (W.turn != 0u) {
        q = wall_turn(W, t);
        xb = W.center + rotate_back(q, x - W.center);
    }
    // The box of cells around xb, widened against round-off; none beyond the mesh's box.
    let pad = 1.0001 * reach + 1e-6 * length(xb);
    if (any(abs(xb) > W.nrm + pad)) { return out; }
    let shift = wall_shift(W, t);
    let lo = vec3<i32>(floor((xb - pad) / W.r0));
    let hi = vec3<i32>(floor((xb + pad) / W.r0));
    var kept: array<Near, WALL_HITS>;
    var last_d = -1.0;
    var last_k = 0u;
    for (var pick = 0u; pick < WALL_HITS; pick++) {
        var best: Near;
        var best_d = reach;
        var best_k = EMPTY;
        for (var kz = lo.z; kz <= hi.z; kz++) {
            for (var ky = lo.y; ky <= hi.y; ky++) {
                for (var kx = lo.x; kx <= hi.x; kx++) {
                    let b = mbucket[W.bucket0 + (cell_hash(vec3<i32>(kx, ky, kz)) & W.mask)];
                    for (var s = b.x; s < b.x + b.y; s++) {
                        let k = midx[s];
                        let c = mesh_near(W, mtri[k], bi, xb, shift);
                        // Taken already, or not nearer than the best of this round.
                        if (c.dist < last_d || (c.dist == last_d && k <= last_k)) { continue; }
                        if (c.dist > best_d || (c.dist == best_d && k >= best_k)) { continue; }
                        var in_plane = false;
                        for (var m = 0u; m < out.n; m++) {
                            let apart = kept[m].gap - c.gap;
                            in_plane = in_plane || abs(dot(apart, kept[m].n)) <= plane_tolerance(c, kept[m], apart, reach);
                        }
                        if (in_plane) { continue; }
                        best = c;
                        best_d = c.dist;
                        best_k = k;
                    }
                }
            }
        }
        if (best_k == EMPTY) { break; }
        kept[out.n] = best;
        var hit: WallHit;
        hit.dist = best.dist;
        hit.n = best.n;
        hit.point = xb - best.gap;
        if (W.turn != 0u) {
            hit.n = rotate(q, hit.n);
            hit.point = W.center + rotate(q, hit.point - W.center);
        }
        out.hit[out.n] = hit;
        out.n++;
        last_d = best_d;
        last_k = best_k;
    }
    return out;
}

// One body's sums over its contacts in a force pass; with OBSERVE also the elastic energy of
// the contacts it counts and their number.
struct Sums {
    force: vec3<f32>,
    torque: vec3<f32>,
    worst: f32,
    elastic: f32,
    contacts: u32,
    pairs: u32,
}

// What one body's contacts with one wall do to the wall: force, and torque about the wall's
// centre of motion (N, N m).
struct Load {
    force: vec3<f32>,
    torque: vec3<f32>,
}

// Elastic energy stored in one contact (the CPU's `contact::elastic_energy`): the normal
// spring's ½ kₙ δ² (linear) or (8/15) E* √(R* δ) δ² (Hertzian, the integral of Johnson 1985
// eq. 4.22 over the overlap), plus the tangential spring's ½ kₜ |ξ|² (kₜ = 8 G* √(R* δ) for
// Mindlin, Mindlin 1949); the energy of cohesion is not included.
fn elastic_energy(L: Law, overlap: f32, r_eff: f32, h: Hist) -> f32 {
    if (overlap <= 0.0) { return 0.0; }
    let s = sqrt(r_eff * overlap);
    var e = 0.5 * L.kn * overlap * overlap;
    if (L.normal >= 1u) { e = (8.0 / 15.0) * L.e_star * s * overlap * overlap; }
    var kt = 0.0;
    if (L.tang == 1u) {
        kt = L.kt;
    } else if (L.tang == 2u) {
        kt = 8.0 * L.g_star * s;
    }
    return e + 0.5 * kt * dot(h.t, h.t);
}

// The slots of body i as the step begins.
fn slots_of(i: u32) -> Slots {
    var st: Slots;
    for (var k = 0u; k < SLOTS; k++) { st.keys[k] = skey_get(i, k); }
    st.touched = 0u;
    st.np = 0u;
    st.lost = 0u;
    return st;
}

// Body i's contacts with the bodies of its list, added to its sums. A pair of free bodies is
// counted (OBSERVE) from the side of the lower id, a pair with a fixed body from the free one,
// so that each counts once.
fn pair_sums(i: u32, bi: Body, st: ptr<function, Slots>, sums: ptr<function, Sums>) {
    let dt = params.dt;
    let nn = nbrn_get(i);
    for (var k = 0u; k < nn; k++) {
        let j = nbr_get(i, k);
        let bj = body_get(j);
        let d = rel(params, bi.c, bi.o, bj.c, bj.o);
        let rs = bi.r + bj.r;
        let dist2 = dot(d, d);
        let touching = dist2 < rs * rs;
        // Without a law that holds across a gap, a pair apart is passed over unread.
        if (!touching && params.gap_laws == 0u) { continue; }
        let L = laws[bi.mat * params.n_mat + bj.mat];
        if (!touching && !holds_across_gap(L)) { continue; }
        var h: Hist;
        let sk = slot_find(i, st, bj.id, &h);
        // Across a gap only a contact that has touched acts; the slot of one that has not
        // stays free.
        if (!touching && h.bonded == 0.0) { continue; }
        let dist = sqrt(dist2);
        let overlap = rs - dist;
        var n = vec3<f32>(1.0, 0.0, 0.0);
        if (dist > 0.0) { n = d * (1.0 / dist); }
        (*sums).worst = max((*sums).worst, overlap / min(bi.r, bj.r));
        let ai = bi.r - 0.5 * overlap;
        let aj = bj.r - 0.5 * overlap;
        var m_eff = bi.m * bj.m / (bi.m + bj.m);
        if (bj.fixed != 0u) { m_eff = bi.m; }
        let v_rel = bi.v - bj.v - cross(sum_by_id(ai * bi.w, aj * bj.w, bi.id, bj.id), n);
        var i_r = 0.0;
        if (L.rolling != 0u) { i_r = 1.0 / (roll_inv(bi) + roll_inv(bj)); }
        let r_eff = bi.r * bj.r / (bi.r + bj.r);
        let o = contact(L, overlap, n, bi.r, bj.r, r_eff, m_eff, v_rel, bi.w - bj.w, i_r, &h, dt);
        // A contact that separated keeps no slot (it is left untouched, so freed).
        if (o.broken) { continue; }
        (*sums).force += o.force;
        (*sums).torque += o.torque - ai * cross(n, o.ft);
        slot_store(i, st, bj.id, sk, h, 0u);
        if (OBSERVE && (bj.fixed != 0u || bi.id < bj.id)) {
            record(i, bj.id, n, o.force, o.ft, overlap, (*sums).contacts + (*sums).pairs);
            (*sums).pairs++;
            (*sums).elastic += elastic_energy(L, overlap, r_eff, h);
        }
    }
}

// Body i's contacts with wall w at time t (since the device clock's start), added to its
// sums; what they do to the wall (the opposite force, and its torque about the wall's
// centre of motion, as the CPU's `wall_forces`).
fn wall_sums(i: u32, bi: Body, w: u32, t: f32, st: ptr<function, Slots>, sums: ptr<function, Sums>) -> Load {
    var load = Load(vec3<f32>(0.0), vec3<f32>(0.0));
    let W = walls[w];
    if (t >= W.until) { return load; }
    let x = vec3<f32>(bi.c - W.mc) * params.h + (bi.o - W.a) - wall_shift(W, t);
    var hits: WallHits;
    if (MESHES && W.kind == 3u) {
        hits = mesh_hits(W, bi, x, t, bi.r + params.range);
    } else {
        let hit = wall_hit_at(W, x, t);
        if (hit.dist >= bi.r && params.gap_laws == 0u) { return load; }
        hits.n = 1u;
        hits.hit[0] = hit;
    }
    if (hits.n == 0u) { return load; }
    let L = laws[W.row + bi.mat];
    let key = WALL_KEY + w;
    // Every contact's history is read before any is stored: two contacts may continue
    // one history (as the CPU's `matching` may give both the same).
    var hist: array<Hist, WALL_HITS>;
    var found: array<u32, WALL_HITS>;
    for (var c = 0u; c < hits.n; c++) {
        var h: Hist;
        found[c] = wall_slot_find(i, st, key, hits.hit[c].n, &h);
        hist[c] = h;
    }
    for (var c = 0u; c < hits.n; c++) {
        let hit = hits.hit[c];
        let overlap = bi.r - hit.dist;
        var h = hist[c];
        // Across a gap only a contact that holds across one and has touched acts.
        if (overlap <= 0.0 && (!holds_across_gap(L) || h.bonded == 0.0)) { continue; }
        (*sums).worst = max((*sums).worst, overlap / bi.r);
        let n = hit.n;
        var vs = wall_shift_velocity(W, t) + cross(W.omega, hit.point - W.center);
        if (any(W.belt != vec3<f32>(0.0))) { vs += W.belt - dot(W.belt, n) * n; }
        let ai = bi.r - 0.5 * overlap;
        let v_rel = bi.v - cross(ai * bi.w, n) - vs;
        var i_r = 0.0;
        if (L.rolling != 0u) { i_r = 1.0 / roll_inv(bi); }
        let o = contact(L, overlap, n, bi.r, -1.0, bi.r, bi.m, v_rel, bi.w - W.omega, i_r, &h, params.dt);
        if (o.broken) { continue; }
        (*sums).force += o.force;
        (*sums).torque += o.torque - ai * cross(n, o.ft);
        // A slot another contact of this wall already continued: this one takes its own.
        var sk = found[c];
        if (sk < SLOTS && ((*st).touched & (1u << sk)) != 0u) { sk = SLOTS; }
        slot_store(i, st, key, sk, h, octahedral_code(n));
        if (OBSERVE) {
            record(i, key, n, o.force, o.ft, overlap, (*sums).contacts + (*sums).pairs);
            (*sums).contacts++;
            (*sums).elastic += elastic_energy(L, overlap, bi.r, h);
            load.force -= o.force;
            load.torque -= cross(hit.point - W.center, o.force) + o.torque;
        }
    }
    return load;
}

// The end of body i's force pass: its slots settled, its flags raised, its force and torque
// stored.
fn finish_body(i: u32, bi: Body, st: ptr<function, Slots>, sums: Sums) {
    let used = slot_finish(i, st);
    if (used > atomicLoad(&ctrl[C_SLOT_MAX])) { atomicMax(&ctrl[C_SLOT_MAX], used); }
    if ((*st).lost > 0u) {
        atomicAdd(&ctrl[C_SLOT_OVER], 1u);
        atomicMin(&ctrl[C_SLOT_ID], bi.id);
    }
    if (sums.worst > params.max_overlap) {
        atomicAdd(&ctrl[C_DEEP], 1u);
        atomicMin(&ctrl[C_DEEP_ID], bi.id);
    }
    frc_set(i, vec4<f32>(sums.force, 0.0));
    trq_set(i, vec4<f32>(sums.torque, 0.0));
}

// A body's sums before its contacts: its weight.
fn opening_sums(bi: Body) -> Sums {
    return Sums(bi.m * params.g, vec3<f32>(0.0), 0.0, 0.0, 0u, 0u);
}

//! kernel forces uses params ctrl body frc trq nbr nbrn skey shist laws walls mtri mbucket midx with force_parts
// The forces of a step.
const OBSERVE: bool = false;

fn record(i: u32, key: u32, n: vec3<f32>, f: vec3<f32>, ft: vec3<f32>, overlap: f32, seq: u32) {}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * params.row;
    if (i >= params.n) { return; }
    let bi = body_get(i);
    if (bi.fixed != 0u) {
        frc_set(i, vec4<f32>(0.0));
        trq_set(i, vec4<f32>(0.0));
        return;
    }
    // Time since the device clock's start (the host restarts it at every return).
    let t = f32(atomicLoad(&ctrl[C_STEP])) * params.dt;
    var st = slots_of(i);
    var sums = opening_sums(bi);
    pair_sums(i, bi, &st, &sums);
    for (var w = 0u; w < params.n_walls; w++) {
        wall_sums(i, bi, w, t, &st, &sums);
    }
    finish_body(i, bi, &st, sums);
}

//! kernel forces_observed uses params ctrl body frc trq nbr nbrn skey shist laws walls mtri mbucket midx obs with force_parts observed_force_pass
// The forces of a step whose end a series row reports (`observed_force_pass`).
const OBSERVE: bool = true;

fn record(i: u32, key: u32, n: vec3<f32>, f: vec3<f32>, ft: vec3<f32>, overlap: f32, seq: u32) {}

//! kernel forces_recorded uses params ctrl body frc trq nbr nbrn skey shist laws walls mtri mbucket midx obs crec with force_parts observed_force_pass
// The forces of a step whose end a frame with the contact network shows, observed as for a
// series row: each counted contact is also recorded into `crec`, at the place a tally gives
// it (in no fixed order: the host sorts the records by body and rank).
const OBSERVE: bool = true;

fn record(i: u32, key: u32, n: vec3<f32>, f: vec3<f32>, ft: vec3<f32>, overlap: f32, seq: u32) {
    let at = atomicAdd(&ctrl[T_RECS], 1u);
    if (at < arrayLength(&crec)) {
        crec[at] = CRec(n, dot(f - ft, n), ft, overlap, i, key, seq, 0u);
    }
}

//! part observed_force_pass
// The observed force pass, the same arithmetic as `forces` (OBSERVE only adds sums beside
// it): each workgroup also sums its bodies' elastic energy and, wall by wall, what they do to
// the wall, in a fixed tree (so the same bits every run), into its record of `obs` (fields
// from O_ELASTIC on; `observe_bodies` writes the first ones); contacts, grain pairs and the
// largest overlap go into the control block's tallies (integers, exact in any order).

var<workgroup> red_a: array<vec4<f32>, WG>;
var<workgroup> red_b: array<vec4<f32>, WG>;

// The workgroup's sums of a and b, in thread 0 (every thread calls it).
fn group_sum(li: u32, a: vec4<f32>, b: vec4<f32>) -> array<vec4<f32>, 2> {
    red_a[li] = a;
    red_b[li] = b;
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        workgroupBarrier();
        if (li < s) {
            red_a[li] += red_a[li + s];
            red_b[li] += red_b[li + s];
        }
    }
    // No thread writes again before thread 0 has added the last pair.
    workgroupBarrier();
    var out = array<vec4<f32>, 2>(vec4<f32>(0.0), vec4<f32>(0.0));
    if (li == 0u) { out = array<vec4<f32>, 2>(red_a[0], red_b[0]); }
    return out;
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let i = gid.x + gid.y * params.row;
    let record = (i / WG) * obs_fields(params.n_walls);
    var live = false;
    var bi: Body;
    if (i < params.n) {
        bi = body_get(i);
        live = bi.fixed == 0u;
        if (!live) {
            frc_set(i, vec4<f32>(0.0));
            trq_set(i, vec4<f32>(0.0));
        }
    }
    let t = f32(atomicLoad(&ctrl[C_STEP])) * params.dt;
    var st: Slots;
    var sums = Sums(vec3<f32>(0.0), vec3<f32>(0.0), 0.0, 0.0, 0u, 0u);
    if (live) {
        st = slots_of(i);
        sums = opening_sums(bi);
        pair_sums(i, bi, &st, &sums);
    }
    for (var w = 0u; w < params.n_walls; w++) {
        var load = Load(vec3<f32>(0.0), vec3<f32>(0.0));
        if (live) { load = wall_sums(i, bi, w, t, &st, &sums); }
        let s = group_sum(li, vec4<f32>(load.force, 0.0), vec4<f32>(load.torque, 0.0));
        if (li == 0u) {
            let f = record + O_WALLS + 6u * w;
            obs[f] = s[0].x;
            obs[f + 1u] = s[0].y;
            obs[f + 2u] = s[0].z;
            obs[f + 3u] = s[1].x;
            obs[f + 4u] = s[1].y;
            obs[f + 5u] = s[1].z;
        }
    }
    if (live) { finish_body(i, bi, &st, sums); }
    let counts = vec4<f32>(f32(sums.contacts + sums.pairs), f32(sums.pairs), 0.0, 0.0);
    let s = group_sum(li, vec4<f32>(sums.elastic, 0.0, 0.0, 0.0), counts);
    if (li == 0u) {
        obs[record + O_ELASTIC] = s[0].x;
        // At most WG bodies' contacts: exact in f32, then exact in the integer tally.
        atomicAdd(&ctrl[T_CONTACTS], u32(s[1].x));
        atomicAdd(&ctrl[T_PAIRS], u32(s[1].y));
    }
    // Overlaps are positive or zero here (the worst starts at 0): their bits order as numbers.
    if (live && sums.worst > 0.0) { atomicMax(&ctrl[T_WORST], bitcast<u32>(sums.worst)); }
}

//! kernel observe_bodies uses params ctrl oparams body cbody obs
// A series row's figures of the bodies at the step's end (after the second half kick): each
// workgroup sums its bodies' kinetic energy ½ m v², ½ ω²/I⁻¹ (a clump's ½ M V² and ½ Σ Lₖ²/Iₖ
// in its principal frame, Goldstein, Classical Mechanics, 3rd ed. 2002, §5.3, as the CPU's
// `Rotor::energy`; counted once, by the thread of the clump's own index), their potential
// energy −m g·(x − origin) and their mass, in a fixed tree, into
// fields 0 to 3 of its record. A body whose centre (a member: its clump's centre) left the
// domain along a non-periodic axis is counted in the tallies as lost and left out, as the host
// removes it at its next return (the CPU's `escaped`).
var<workgroup> red_c: array<vec4<f32>, WG>;

// Whether a centre at x (relative to the grid's origin) is outside the domain.
fn outside(x: vec3<f32>) -> bool {
    if (oparams.domain == 0u) { return false; }
    for (var k = 0u; k < 3u; k++) {
        if ((params.per_mask & (1u << k)) == 0u && (x[k] < oparams.lo[k] || x[k] > oparams.hi[k])) { return true; }
    }
    return false;
}

fn position(c: vec3<i32>, o: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(c) * params.h + o;
}

@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) li: u32) {
    let i = gid.x + gid.y * params.row;
    var e = vec4<f32>(0.0);
    if (i < params.n) {
        let b = body_get(i);
        if (b.clump != 0u) {
            let k = b.clump - 1u;
            if (outside(position(cbody[k].c, cbody[k].o))) { atomicAdd(&ctrl[T_LOST], 1u); }
        } else {
            let x = position(b.c, b.o);
            if (outside(x)) {
                atomicAdd(&ctrl[T_LOST], 1u);
            } else {
                e.x = 0.5 * b.m * dot(b.v, b.v);
                if (b.inv_i > 0.0) { e.y = 0.5 * dot(b.w, b.w) / b.inv_i; }
                if (b.fixed == 0u) {
                    e.z = -b.m * dot(params.g, x);
                    e.w = b.m;
                }
            }
        }
    }
    if (i < params.n_clumps) {
        let c = cbody[i];
        let x = position(c.c, c.o);
        if (!outside(x)) {
            e.x += 0.5 * c.m * dot(c.v, c.v);
            e.y += 0.5 * dot(c.l * c.l, 1.0 / c.inertia);
            e.z -= c.m * dot(params.g, x);
            e.w += c.m;
        }
    }
    red_c[li] = e;
    for (var s = WG / 2u; s > 0u; s >>= 1u) {
        workgroupBarrier();
        if (li < s) { red_c[li] += red_c[li + s]; }
    }
    if (li == 0u) {
        let record = (i / WG) * obs_fields(params.n_walls);
        obs[record] = red_c[0].x;
        obs[record + 1u] = red_c[0].y;
        obs[record + 2u] = red_c[0].z;
        obs[record + 3u] = red_c[0].w;
    }
}

//! kernel observe_sum uses oparams obs obs_sum
// The records of OBS_BLOCK workgroups summed field by field (one thread per block and field,
// Kahan's compensated sum, Higham 2002 §4.3, in record order: the same bits every run), for
// the host to download and add up in f64.
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let fields = oparams.fields;
    let blocks = (oparams.records + OBS_BLOCK - 1u) / OBS_BLOCK;
    if (gid.x >= blocks * fields) { return; }
    let b = gid.x / fields;
    let f = gid.x % fields;
    let end = min(oparams.records, (b + 1u) * OBS_BLOCK);
    var sum = 0.0;
    var lost = 0.0;
    for (var r = b * OBS_BLOCK; r < end; r++) {
        let y = obs[r * fields + f] - lost;
        let t = sum + y;
        lost = (t - sum) - y;
        sum = t;
    }
    obs_sum[gid.x] = sum;
}

//! kernel servo_steer uses params ctrl walls servo oparams obs_sum
// The servo walls steered after the step's force evaluation (one thread, the servos in wall
// order; the CPU's `Simulation::steer_servos` and `Servo::steer`, in f32): each wall's load
// along its normal, −F·n, from the walls' sums of `observe_sum` added over the blocks in
// block order; a pressure servo's goal from the face between its two pairs of facing walls,
// every face measured before any wall is steered; the speed v = clamp(G (F_target(t) − F),
// −v_max, v_max), or the drive's once it has begun; the wall's shift kept continuous at this
// step's time, s(t) = s0 + v t with its velocity the new speed along its normal.
// The spacing of facing walls a and b at time t: (x_b − x_a)·n_a.
fn spacing(a: u32, b: u32, t: f32) -> f32 {
    let A = walls[a];
    let B = walls[b];
    let d = vec3<f32>(B.mc - A.mc) * params.h + (B.a - A.a) + wall_shift(B, t) - wall_shift(A, t);
    return dot(d, A.nrm);
}

// The load the servo holds at the host's time `at`: risen linearly over its ramp.
fn goal_at(s: Servo, at: f32) -> f32 {
    if (s.ramp > 0.0 && at < s.ramp) { return s.goal * max(at / s.ramp, 0.0); }
    return s.goal;
}

@compute @workgroup_size(1)
fn main() {
    let t = f32(atomicLoad(&ctrl[C_STEP])) * params.dt;
    let n = arrayLength(&servo);
    let fields = oparams.fields;
    let blocks = (oparams.records + OBS_BLOCK - 1u) / OBS_BLOCK;
    for (var k = 0u; k < n; k++) {
        if (servo[k].face != 0u) {
            let p = servo[k].pairs;
            servo[k].goal = servo[k].pressure * spacing(p.x, p.y, t) * spacing(p.z, p.w, t);
        }
    }
    for (var k = 0u; k < n; k++) {
        var s = servo[k];
        var W = walls[s.wall];
        var f = vec3<f32>(0.0);
        for (var b = 0u; b < blocks; b++) {
            let at = b * fields + O_WALLS + 6u * s.wall;
            f += vec3<f32>(obs_sum[at], obs_sum[at + 1u], obs_sum[at + 2u]);
        }
        let load = -dot(f, W.nrm);
        let shift = wall_shift(W, t);
        let before = s.speed;
        if (s.drive != 0u && t >= s.drive_at) {
            s.speed = s.drive_speed;
        } else {
            var gain = s.gain;
            if (gain == 0.0) { gain = s.max_speed / s.goal; }
            let v = gain * (goal_at(s, s.start + t) - load);
            // A speed that is not finite (NaN fails every comparison) stops the wall.
            s.speed = 0.0;
            if (abs(v) <= 3.4e38) { s.speed = clamp(v, -s.max_speed, s.max_speed); }
            if (abs(s.speed) == s.max_speed && before == -s.speed) { s.flips++; }
        }
        s.load = load;
        W.vel = s.speed * W.nrm;
        W.s0 = shift - W.vel * t;
        walls[s.wall] = W;
        servo[k] = s;
    }
}
