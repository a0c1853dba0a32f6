//! `talus-mpi-check`: the MPI correctness checks, run under `mpirun -np N` by the crate's
//! tests (`tests/mpi.rs`). Each check runs a case distributed and serially (on rank 0) and
//! compares; it prints one `RESULT key=value ...` line on rank 0 and exits non-zero when a
//! bound is broken.
//!
//! ```text
//! talus-mpi-check compare CASE STRICT_STEPS[,...] [LOOSE_STEPS[,...] MEAN_Z_BOUND]
//! talus-mpi-check momentum gas|clump-gas STEPS
//! talus-mpi-check determinism CASE STEPS
//! talus-mpi-check restart-write CASE FILE STEPS     (then, on another number of ranks)
//! talus-mpi-check restart-read CASE FILE STEPS MORE
//! ```

use std::collections::HashMap;

use mpi::traits::*;
use talus::benchmarks::{chute, ChuteModel};
use talus::glam::DVec3;
use talus::{Body, Simulation};
use talus_mpi::{all_gather_f64, Distributed};

/// The chute deck: the LAMMPS data file `TALUS_CHUTE_DATA` names (the tests write the
/// generated deck once for all ranks and runs), else generated here.
fn chute_data() -> talus::lammps::DataFile {
    match std::env::var_os("TALUS_CHUTE_DATA") {
        Some(path) => {
            let text = std::fs::read_to_string(&path).expect("TALUS_CHUTE_DATA names a readable file");
            talus::lammps::parse(&text).expect("TALUS_CHUTE_DATA is a LAMMPS data file")
        }
        None => talus::benchmarks::chute_deck().expect("the chute deck generates"),
    }
}

fn build(case: &str) -> Simulation {
    match case {
        "chute" => chute(&chute_data(), ChuteModel::Hooke).unwrap(),
        "hertz" => chute(&chute_data(), ChuteModel::HertzMindlin).unwrap(),
        // Pour onto a vibrating floor with rolling resistance (the restart test's system).
        "pour" => talus::benchmarks::shaken_pour().unwrap(),
        // A periodic gas without gravity: momentum is conserved by the pair forces alone.
        "gas" => talus::benchmarks::gas(3000, 7).unwrap(),
        // Dimers and tetrahedral clumps falling into a box and settling.
        "clumps" => talus::benchmarks::clump_deck(800, 5, talus::benchmarks::ClumpLaw::HertzMindlin).unwrap(),
        // The shaken pour of dimers: clumps poured on every rank, kept by their centre's owner.
        "clump-pour" => talus::benchmarks::shaken_dimer_pour().unwrap(),
        // Clumps across periodic faces between ranks.
        "clump-gas" => talus::benchmarks::clump_gas(1500, 3).unwrap(),
        other => panic!("unknown case {other}"),
    }
}

/// A contact's key: (smaller id, larger id) for a pair, (particle id, u64::MAX − wall) for a wall.
fn key(c: &talus::ContactInfo) -> (u64, u64) {
    match c.b {
        Body::Particle(b) => (c.a.min(b), c.a.max(b)),
        Body::Wall(w) => (c.a, u64::MAX - w as u64),
    }
}

/// The contacts of the whole system, keyed by [`key`], with
/// their overlaps; `dups` counts keys seen twice. On every rank. Collective.
fn global_contacts(d: &Distributed) -> (HashMap<(u64, u64), f64>, usize) {
    let mut local = Vec::new();
    for c in d.share().contacts() {
        let (a, b) = key(&c);
        // Wall w as −(w + 1): ids and wall indices are exact in an f64.
        let b = if b >= u64::MAX - 1_000_000 { -((u64::MAX - b) as f64 + 1.0) } else { b as f64 };
        local.extend_from_slice(&[a as f64, b, c.overlap]);
    }
    let all = all_gather_f64(d.world(), &local);
    let mut map = HashMap::new();
    let mut dups = 0;
    for c in all.chunks_exact(3) {
        let b = if c[1] < 0.0 { u64::MAX - (-c[1] - 1.0) as u64 } else { c[1] as u64 };
        if map.insert((c[0] as u64, b), c[2]).is_some() {
            dups += 1;
        }
    }
    (map, dups)
}

fn serial_contacts(s: &Simulation) -> HashMap<(u64, u64), f64> {
    s.contacts().iter().map(|c| (key(c), c.overlap)).collect()
}

/// Differences between the gathered distributed state and the serial simulation.
struct Diff {
    same_ids: bool,
    dx: f64,
    dv: f64,
    dw: f64,
    ekin_rel: f64,
    erot_rel: f64,
    dhist: f64,
    hist_missing: usize,
    contacts: usize,
    contacts_only_serial: usize,
    contacts_only_dist: usize,
    marginal: usize,
}

fn compare_states(d: &talus::checkpoint::Saved, s: &Simulation, dc: &HashMap<(u64, u64), f64>) -> Diff {
    let ss = s.state();
    let by_id: HashMap<u64, usize> = ss.particles.iter().enumerate().map(|(i, p)| (p.id, i)).collect();
    let same_ids = d.particles.len() == ss.particles.len() && d.particles.iter().all(|p| by_id.contains_key(&p.id));
    // The same clumps, of the same members (the gathered ones in id order, the serial run's
    // in its particles' order).
    let shapes = |bodies: &[talus::checkpoint::SavedBody]| {
        let mut v: Vec<(Vec<u64>, u32)> = bodies.iter().map(|b| (b.members.clone(), b.template)).collect();
        v.sort_unstable();
        v
    };
    let same_bodies = shapes(&d.bodies) == shapes(&ss.bodies);
    let per = s.config().periodic;
    let boxlen = s.config().domain.map(|r| r.max - r.min).unwrap_or(DVec3::ZERO);
    let (mut dx, mut dv, mut dw) = (0.0f64, 0.0f64, 0.0f64);
    for p in &d.particles {
        let Some(&i) = by_id.get(&p.id) else { continue };
        let q = &ss.particles[i];
        let mut delta = p.x - q.x;
        for k in 0..3 {
            if per[k] {
                delta[k] -= boxlen[k] * (delta[k] / boxlen[k]).round();
            }
        }
        dx = dx.max(delta.abs().max_element());
        dv = dv.max((p.v - q.v).abs().max_element());
        dw = dw.max((p.w - q.w).abs().max_element());
    }
    // The gathered state in a copy of the serial simulation, for the engine's own energies.
    let mut whole = s.clone();
    whole.apply_state(d.clone()).expect("the gathered state applies");
    let ((t1, r1), (t0, r0)) = (whole.kinetic_energy(), s.kinetic_energy());
    let dh: HashMap<(u64, u64), talus::contact::History> = d.pair_hist.iter().copied().collect();
    let (mut dhist, mut hist_missing) = (0.0f64, 0usize);
    for (k, h) in &ss.pair_hist {
        match dh.get(k) {
            Some(g) => dhist = dhist.max((g.tangential - h.tangential).abs().max_element()),
            None if h.tangential.length() > 0.0 => hist_missing += 1,
            None => {}
        }
    }
    let sc = serial_contacts(s);
    // A contact whose overlap is within round-off of zero may be on one side only.
    let r_min = ss.particles.iter().map(|p| p.r).fold(f64::INFINITY, f64::min);
    let marginal_at = 1e-9 * r_min;
    let (mut only_s, mut only_d, mut marginal) = (0, 0, 0);
    for (k, o) in &sc {
        if !dc.contains_key(k) {
            if o.abs() < marginal_at {
                marginal += 1;
            } else {
                only_s += 1;
            }
        }
    }
    for (k, o) in dc {
        if !sc.contains_key(k) {
            if o.abs() < marginal_at {
                marginal += 1;
            } else {
                only_d += 1;
            }
        }
    }
    Diff {
        same_ids: same_ids && same_bodies,
        dx,
        dv,
        dw,
        ekin_rel: (t1 - t0).abs() / t0.abs().max(1e-300),
        erot_rel: (r1 - r0).abs() / r0.abs().max(1e-300),
        dhist,
        hist_missing,
        contacts: sc.len(),
        contacts_only_serial: only_s,
        contacts_only_dist: only_d,
        marginal,
    }
}

/// Runs `case` distributed and serially, comparing at each step count of `strict` (the
/// round-off contract: same particles, the same contacts and histories, positions within
/// 1e-9 radii, translational and rotational kinetic energy within 1e-9) and then of `loose` (after chaotic flow has
/// amplified round-off: the same particles and ids, no contact or history held twice, mean
/// height within `loose_z` of the serial run's, relative to the system's height).
fn compare(world: mpi::topology::SimpleCommunicator, case: &str, strict: &[u64], loose: &[u64], loose_z: f64) -> bool {
    let rank = world.rank();
    let serial = (rank == 0).then_some(());
    // `CASE+balance`: the cuts move to balance particle counts (every 500 steps when the
    // most loaded rank holds 10 % more than the mean), so particles migrate to ranks that
    // are not neighbours and sub-domains narrow.
    let balance = case.ends_with("+balance").then_some(talus_mpi::Balance { threshold: 1.1, every: 500 });
    let case = case.trim_end_matches("+balance");
    // `CASE+external`: a force and torque on every particle from outside, set by id on the
    // ranks and by index serially, followed through migrations.
    let external = case.ends_with("+external").then(|| external_field(&build(case.trim_end_matches("+external"))));
    let case = case.trim_end_matches("+external");
    let mut serial = serial.map(|_| {
        let mut s = build(case);
        s.setup().unwrap();
        if let Some(field) = &external {
            let (f, t): (Vec<DVec3>, Vec<DVec3>) = s.particles().ids().iter().map(|id| field_of(field, *id)).unzip();
            s.set_external_forces(&f, Some(&t)).expect("serial external forces");
        }
        s
    });
    let mut d = Distributed::new(world, build(case), balance).expect("distributed start");
    if let Some(field) = &external {
        d.set_external_forces(field).expect("distributed external forces");
    }
    let mut ok = true;
    let mut done = 0;
    let plan: Vec<(u64, bool)> = strict.iter().map(|&k| (k, true)).chain(loose.iter().map(|&k| (k, false))).collect();
    for (k, is_strict) in plan {
        d.run(k - done).expect("distributed run");
        if let Some(s) = serial.as_mut() {
            s.run(k - done).expect("serial run");
            // A step that poured leaves the list to the next step's setup: do it now (the
            // next step would do the same at the same time), so that contacts are listed.
            s.setup().expect("serial setup");
        }
        done = k;
        let (dc, dups) = global_contacts(&d);
        let counts = d.counts();
        let balances = d.stats.balances;
        let gathered = d.gather_state();
        let (Some(s), Some(g)) = (serial.as_ref(), gathered) else { continue };
        let diff = compare_states(&g, s, &dc);
        // The gathered state holds each particle's external force as it was set.
        let external_kept = external.as_ref().is_none_or(|field| {
            g.external.len() == g.particles.len()
                && g.particles.iter().zip(&g.external).all(|(p, e)| *e == field_of(field, p.id))
        });
        let size = counts.len();
        let mut keys: Vec<(u64, u64)> = g.pair_hist.iter().map(|(k, _)| *k).collect();
        keys.sort_unstable();
        let hist_dups = keys.windows(2).filter(|w| w[0] == w[1]).count();
        let scale = s.state().particles.iter().map(|p| p.r).fold(0.0, f64::max);
        let mean_z = |ps: &[talus::checkpoint::SavedParticle]| ps.iter().map(|p| p.x.z).sum::<f64>() / ps.len() as f64;
        let ss = s.state();
        let (zd, zs) = (mean_z(&g.particles), mean_z(&ss.particles));
        let height = ss.particles.iter().map(|p| p.x.z).fold(f64::NEG_INFINITY, f64::max)
            - ss.particles.iter().map(|p| p.x.z).fold(f64::INFINITY, f64::min);
        let dz = (zd - zs).abs() / height.max(1e-300);
        println!(
            "RESULT case={case}{}{} ranks={size} step={k} {} particles={} same_ids={} dx={:.3e} dv={:.3e} dw={:.3e} \
             ekin_rel={:.3e} erot_rel={:.3e} dhist={:.3e} hist_missing={} contacts={} only_serial={} only_dist={} \
             marginal={} duplicates={dups} history_duplicates={hist_dups} mean_z_rel={dz:.3e} per_rank={counts:?} \
             balances={balances}",
            if balance.is_some() { "+balance" } else { "" },
            if external.is_some() { "+external" } else { "" },
            if is_strict { "strict" } else { "loose" },
            g.particles.len(),
            diff.same_ids,
            diff.dx,
            diff.dv,
            diff.dw,
            diff.ekin_rel,
            diff.erot_rel,
            diff.dhist,
            diff.hist_missing,
            diff.contacts,
            diff.contacts_only_serial,
            diff.contacts_only_dist,
            diff.marginal,
        );
        let bound_x = 1e-9 * scale;
        let common = diff.same_ids && dups == 0 && hist_dups == 0 && external_kept;
        let good = if is_strict {
            common
                && diff.contacts_only_serial == 0
                && diff.contacts_only_dist == 0
                && diff.hist_missing == 0
                && diff.dx <= bound_x
                && diff.ekin_rel < 1e-9
                && diff.erot_rel < 1e-9
        } else {
            // Balanced: the most loaded rank within 30 % of the mean (the settled bed sits
            // below where the pour began, so unbalanced cuts leave ranks empty).
            let mean = counts.iter().sum::<u64>() as f64 / size as f64;
            let max = *counts.iter().max().expect("ranks") as f64;
            common && dz < loose_z && (balance.is_none() || max <= 1.3 * mean)
        };
        if !good {
            println!("FAILED case={case} step={k} (bound on positions {bound_x:.3e}, on mean height {loose_z})");
        }
        ok &= good;
    }
    ok
}

/// A force and torque for every particle of `s`, by id: each grain pushed by a tenth of its
/// weight on Earth along a direction that differs from grain to grain, and spun.
fn external_field(s: &Simulation) -> Vec<(u64, DVec3, DVec3)> {
    let p = s.particles();
    (0..p.len())
        .map(|i| {
            let id = p.ids()[i] as f64;
            let dir = DVec3::new(id.sin(), (1.7 * id).cos(), (0.3 * id).sin());
            let (m, r) = (p.masses()[i], p.radii()[i]);
            (p.ids()[i], 0.981 * m * dir, 0.981 * m * r * dir.cross(DVec3::Z))
        })
        .collect()
}

/// The force and torque of `field` on particle `id`.
fn field_of(field: &[(u64, DVec3, DVec3)], id: u64) -> (DVec3, DVec3) {
    field.iter().find(|e| e.0 == id).map_or((DVec3::ZERO, DVec3::ZERO), |e| (e.1, e.2))
}

/// The gas without gravity in a periodic box: the particle count stays and the momentum
/// changes by round-off only (every pair force is applied equal and opposite, on one rank).
fn momentum(world: mpi::topology::SimpleCommunicator, case: &str, steps: u64) -> bool {
    let mut d = Distributed::new(world, build(case), None).expect("distributed start");
    let t0 = d.totals();
    // Σ m |v| of spheres and bodies: the scale of the momentum's round-off.
    let s = d.share();
    let n = s.owned_count();
    let p = s.particles();
    let spheres = (0..n).filter(|&i| p.body_of(i).is_none());
    let local: f64 = spheres.map(|i| p.masses()[i] * p.velocities()[i].length()).sum::<f64>()
        + s.clumps().bodies().iter().map(|b| b.mass * b.velocity.length()).sum::<f64>();
    let scale: f64 = all_gather_f64(d.world(), &[local]).iter().sum();
    d.run(steps).expect("distributed run");
    let t1 = d.totals();
    let drift = (t1.momentum - t0.momentum).length() / scale;
    let rebuilds = d.stats.rebuilds;
    let migrated: f64 = all_gather_f64(d.world(), &[d.stats.migrated as f64]).iter().sum();
    // With several ranks the gas must have crossed sub-domain faces (periodic ones included).
    let ok = t1.particles == t0.particles && drift < 1e-13 && (d.size() == 1 || migrated > 0.0);
    if d.rank() == 0 {
        println!(
            "RESULT case={case} ranks={} steps={steps} particles={} -> {} momentum_drift_rel={drift:.3e} contacts={} \
             rebuilds={rebuilds} migrated={migrated}",
            d.size(),
            t0.particles,
            t1.particles,
            t1.pair_contacts
        );
    }
    ok
}

/// The same distributed run twice with 1 thread per rank and once with 2: every particle's
/// state (position, velocity, spin, orientation, force, torque) bitwise the same, and the
/// pair histories too.
fn determinism(world: mpi::topology::SimpleCommunicator, case: &str, steps: u64) -> bool {
    let mut runs = Vec::new();
    for threads in [1, 1, 2] {
        let mut sim = build(case);
        sim.set_threads(threads).expect("threads");
        let mut d = Distributed::new(world.duplicate(), sim, None).expect("distributed start");
        d.run(steps).expect("distributed run");
        runs.push(d.gather_state());
    }
    let Some(first) = runs[0].clone() else { return true };
    let same = runs.iter().all(|r| {
        let r = r.as_ref().expect("rank 0 gathers");
        r.particles == first.particles && r.pair_hist == first.pair_hist && r.wall_hist == first.wall_hist
    });
    println!(
        "RESULT determinism case={case} ranks={} steps={steps} particles={} bitwise_same={same}",
        world.size(),
        first.particles.len()
    );
    same
}

const HASH: u64 = 0x5eed;

/// Runs `case` `steps` steps distributed and writes its checkpoint (rank 0).
fn restart_write(world: mpi::topology::SimpleCommunicator, case: &str, file: &str, steps: u64) -> bool {
    let mut d = Distributed::new(world, build(case), None).expect("distributed start");
    d.run(steps).expect("distributed run");
    if let Some(bytes) = d.checkpoint(&talus::checkpoint::Provenance::hash_only(HASH)) {
        std::fs::write(file, bytes).expect("checkpoint written");
        println!("RESULT wrote {file} at step {steps} from {} ranks", d.size());
    }
    true
}

/// Restores that checkpoint of `case` on this number of ranks, runs `more` steps and
/// compares with a serial run of `steps + more` (the strict contract).
fn restart_read(world: mpi::topology::SimpleCommunicator, case: &str, file: &str, steps: u64, more: u64) -> bool {
    let rank = world.rank();
    let bytes = std::fs::read(file).expect("the checkpoint");
    let mut sim = build(case);
    sim.restore(&bytes, &talus::checkpoint::Provenance::hash_only(HASH)).expect("restores");
    assert_eq!(sim.step_count(), steps);
    let mut d = Distributed::new(world, sim, None).expect("distributed start");
    d.run(more).expect("distributed run");
    let (dc, dups) = global_contacts(&d);
    let g = d.gather_state();
    if rank != 0 {
        return true;
    }
    let g = g.expect("rank 0 gathers");
    let mut s = build(case);
    s.run(steps + more).expect("serial run");
    s.setup().expect("serial setup");
    let diff = compare_states(&g, &s, &dc);
    let scale = g.particles.iter().map(|p| p.r).fold(0.0, f64::max);
    println!(
        "RESULT restart ranks={} step={} particles={} same_ids={} dx={:.3e} ekin_rel={:.3e} hist_missing={} \
         only_serial={} only_dist={} duplicates={dups}",
        d.size(),
        steps + more,
        g.particles.len(),
        diff.same_ids,
        diff.dx,
        diff.ekin_rel,
        diff.hist_missing,
        diff.contacts_only_serial,
        diff.contacts_only_dist
    );
    diff.same_ids
        && dups == 0
        && diff.hist_missing == 0
        && diff.contacts_only_serial == 0
        && diff.contacts_only_dist == 0
        && diff.dx <= 1e-9 * scale
        && diff.ekin_rel < 1e-9
        && diff.erot_rel < 1e-9
}

fn main() {
    let universe = mpi::initialize().expect("MPI initialises");
    let world = universe.world();
    let rank = world.rank();
    let args: Vec<String> = std::env::args().collect();
    let steps = |s: &str| -> Vec<u64> { s.split(',').map(|x| x.parse().expect("a step count")).collect() };
    let ok = match args.get(1).map(String::as_str) {
        Some("compare") => {
            let loose = args.get(4).map(|a| steps(a)).unwrap_or_default();
            let z = args.get(5).map_or(0.0, |a| a.parse().expect("a bound"));
            compare(world, &args[2], &steps(&args[3]), &loose, z)
        }
        Some("determinism") => determinism(world, &args[2], args[3].parse().expect("steps")),
        Some("momentum") => momentum(world, &args[2], args[3].parse().expect("steps")),
        Some("restart-write") => restart_write(world, &args[2], &args[3], args[4].parse().expect("steps")),
        Some("restart-read") => {
            let (steps, more) = (args[4].parse().expect("steps"), args[5].parse().expect("steps"));
            restart_read(world, &args[2], &args[3], steps, more)
        }
        other => {
            eprintln!("unknown check {other:?}");
            false
        }
    };
    let mut all = 0i32;
    universe.world().all_reduce_into(&(!ok as i32), &mut all, mpi::collective::SystemOperation::max());
    drop(universe);
    if rank == 0 {
        println!("{}", if all == 0 { "PASSED" } else { "FAILED" });
    }
    std::process::exit(all);
}
