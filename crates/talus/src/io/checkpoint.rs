//! Checkpoints: the complete persistent state of a simulation in a versioned binary format
//! (documented in `docs/output.md`), and its exact restoration.
//!
//! A checkpoint holds what cannot be rebuilt: particles (with the forces of the last
//! evaluation, which the next half kick uses), contact histories keyed by stable ids, pour
//! progress, outlet counters, time and step, and the neighbour-list schedule (reference
//! positions and build time, so that the next rebuild happens at the same step as in an
//! uninterrupted run). The neighbour list itself is scratch: it is rebuilt on restore. Since
//! every particle sums its forces in an order fixed by the set of contacts alone, a restored
//! run continues bitwise identically.
//!
//! Layout (little endian): magic `TALUSCKP`, format version u32, payload length u64, the hash
//! of the inputs that built the simulation ([`Provenance`]) u64, the payload, then an FNV-1a
//! 64 checksum of everything before it. The payload ends with the inputs one by one, so that a
//! refusal can name the one that changed. A decoded state is checked as any untrusted input
//! is (ids unique, numbers finite, quaternions of unit length, histories of particles that
//! exist), since a checksum recomputed after an edit would pass.

use glam::{DMat3, DQuat, DVec3};

use crate::clump::{ClumpTemplate, Component, Integration};

use crate::contact::History;
use crate::neighbor::{WallSlots, MAX_WALL_CONTACTS};

/// First bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"TALUSCKP";
/// The format version this build writes.
pub const VERSION: u32 = 7;

/// The earliest format version this build reads: version 4 lacks the materials' names and
/// the walls' fingerprints (a state started from one maps materials by index, and keeps no
/// wall history).
pub const OLDEST_READ: u32 = 4;

/// Why a checkpoint was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CheckpointError {
    /// Not a checkpoint at all.
    #[error("not a Talus checkpoint (the file does not start with TALUSCKP)")]
    NotACheckpoint,
    /// Another format version.
    #[error(
        "written in checkpoint format version {found}; this build of Talus reads versions {OLDEST_READ} to {expected}"
    )]
    Version {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        expected: u32,
    },
    /// Shorter than it says.
    #[error("truncated: {have} of {need} bytes")]
    Truncated {
        /// Bytes present.
        have: usize,
        /// Bytes needed.
        need: usize,
    },
    /// Checksum mismatch.
    #[error("corrupted: the checksum does not match (a bit was flipped or the file was altered)")]
    Corrupted,
    /// Written for a different scenario.
    #[error("written for another scenario: {changed} (hash {found:016x}, now {expected:016x})")]
    OtherScenario {
        /// Hash in the file.
        found: u64,
        /// Hash of the inputs given.
        expected: u64,
        /// Which inputs differ, in words.
        changed: String,
    },
    /// The checksum holds but the bytes do not follow the layout (written by another program,
    /// or edited and resealed).
    #[error("is malformed: {0}")]
    Malformed(String),
    /// The checksum holds but the state is not one a simulation can have.
    #[error("holds an impossible state: {0}")]
    Invalid(String),
    /// The simulation it is restored into is built differently.
    #[error("does not match this simulation: {0}")]
    Mismatch(String),
}

/// What a checkpoint was written for: the inputs that built the simulation (the scenario's
/// text, each file it reads), each with a hash of its bytes. Their combined [`hash`] is
/// checked on restore; the list says which changed.
///
/// [`hash`]: Provenance::hash
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Provenance {
    /// (what it is, e.g. `the scenario text` or `the mesh file meshes/box.stl`; FNV-1a of its
    /// bytes).
    pub inputs: Vec<(String, u64)>,
}

impl Provenance {
    /// An input, and its bytes.
    pub fn with(mut self, what: impl Into<String>, bytes: &[u8]) -> Self {
        self.inputs.push((what.into(), fnv1a(bytes)));
        self
    }

    /// A single hash, for a simulation built otherwise than from files.
    pub fn hash_only(hash: u64) -> Self {
        Provenance { inputs: vec![("the inputs".into(), hash)] }
    }

    /// The combined hash: FNV-1a of every input's name and hash, in order.
    pub fn hash(&self) -> u64 {
        let mut bytes = Vec::new();
        for (what, h) in &self.inputs {
            bytes.extend_from_slice(what.as_bytes());
            bytes.push(0);
            bytes.extend_from_slice(&h.to_le_bytes());
        }
        fnv1a(&bytes)
    }

    /// In words, what differs between `self` (the checkpoint's) and `now`.
    fn changes(&self, now: &Provenance) -> String {
        let mut out: Vec<String> = Vec::new();
        for (what, h) in &now.inputs {
            match self.inputs.iter().find(|(w, _)| w == what) {
                Some((_, old)) if old == h => {}
                Some(_) => out.push(format!("{what} changed")),
                None => out.push(format!("{what} is new")),
            }
        }
        for (what, _) in &self.inputs {
            if !now.inputs.iter().any(|(w, _)| w == what) {
                out.push(format!("{what} is gone"));
            }
        }
        if out.is_empty() {
            "its inputs differ".into()
        } else {
            out.join(", ")
        }
    }
}

/// FNV-1a 64-bit hash (Fowler, Noll & Vo), used for the checksum and for scenario hashes.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    fnv1a_more(FNV_OFFSET, bytes)
}

/// The FNV-1a 64 offset basis: the hash of no bytes.
pub const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// The FNV-1a 64 hash `h` of some bytes continued over `bytes` (a long input hashed in
/// pieces).
pub fn fnv1a_more(mut h: u64, bytes: &[u8]) -> u64 {
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Appends the items of the checkpoint format, little endian: what [`encode`] writes, and
/// what a distributed run sends when particles change owner.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

/// Bytes of one particle in the format.
pub const PARTICLE_BYTES: usize = 8 + 8 * 20 + 4 + 1;

/// Bytes of a clump's state without its members' ids.
const BODY_BYTES: usize = 4 + 8 * 23 + 8;

impl Writer {
    /// A byte.
    pub fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    /// A u32.
    pub fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// A u64.
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// An f64.
    pub fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// Three f64.
    pub fn vec3(&mut self, v: DVec3) {
        for x in v.to_array() {
            self.f64(x);
        }
    }
    /// A text: its length in bytes (u64), then its UTF-8 bytes.
    pub fn text(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
    /// A contact history (57 bytes).
    pub fn hist(&mut self, h: &History) {
        self.vec3(h.tangential);
        self.vec3(h.rolling);
        self.f64(h.twist);
        self.u8(h.bonded as u8);
    }
    /// A particle's state ([`PARTICLE_BYTES`]).
    pub fn particle(&mut self, p: &SavedParticle) {
        self.u64(p.id);
        self.vec3(p.x);
        self.vec3(p.v);
        self.vec3(p.w);
        for c in p.q.to_array() {
            self.f64(c);
        }
        self.vec3(p.f);
        self.vec3(p.t);
        self.f64(p.r);
        self.u32(p.material);
        self.u8(p.fixed as u8);
    }
    /// A clump's state.
    pub fn body(&mut self, b: &SavedBody) {
        self.u32(b.template);
        self.f64(b.scale);
        self.vec3(b.x);
        self.vec3(b.v);
        for c in b.q.to_array() {
            self.f64(c);
        }
        for v in [b.momentum, b.inertia] {
            self.vec3(v);
        }
        self.f64(b.mass);
        self.vec3(b.force);
        self.vec3(b.torque);
        self.u64(b.members.len() as u64);
        for (&id, image) in b.members.iter().zip(&b.images) {
            self.u64(id);
            for &k in image {
                self.u32(k as u32);
            }
        }
    }
    /// A clump template: its components, then what was integrated of them (so that a
    /// template read back is the same bits, without integrating again).
    pub fn template(&mut self, t: &ClumpTemplate) {
        self.u64(t.components.len() as u64);
        for c in &t.components {
            self.vec3(c.centre);
            self.f64(c.radius);
        }
        self.f64(t.volume);
        self.vec3(t.principal);
        t.to_given.to_cols_array().iter().for_each(|x| self.f64(*x));
        self.vec3(t.centroid);
        self.u64(match t.integration {
            Integration::Exact => 0,
            Integration::Lines(n) => n as u64,
        });
    }
    /// A pair history with its key (ids, smaller first).
    pub fn pair(&mut self, key: (u64, u64), h: &History) {
        self.u64(key.0);
        self.u64(key.1);
        self.hist(h);
    }
    /// A wall history with its key (particle id, wall): its stored contacts only.
    pub fn wall(&mut self, key: (u64, u32), slots: &WallSlots) {
        self.u64(key.0);
        self.u32(key.1);
        self.u8(slots.n);
        for k in 0..slots.n as usize {
            self.vec3(slots.normal[k]);
            self.hist(&slots.hist[k]);
        }
    }
}

/// Reads what [`Writer`] wrote; a short or malformed buffer is an error, never a panic.
pub struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// Reads `b` from its start.
    pub fn new(b: &'a [u8]) -> Self {
        Reader { b, at: 0 }
    }
    /// True when everything was read.
    pub fn done(&self) -> bool {
        self.at >= self.b.len()
    }
    /// A particle's state.
    pub fn particle(&mut self) -> Result<SavedParticle, CheckpointError> {
        let id = self.u64()?;
        let (x, v, w) = (self.vec3()?, self.vec3()?, self.vec3()?);
        let q = DQuat::from_array([self.f64()?, self.f64()?, self.f64()?, self.f64()?]);
        let (f, t) = (self.vec3()?, self.vec3()?);
        let r = self.f64()?;
        let material = self.u32()?;
        let fixed = self.u8()? != 0;
        Ok(SavedParticle { id, x, v, w, q, f, t, r, material, fixed })
    }
    /// A clump's state.
    pub fn body(&mut self) -> Result<SavedBody, CheckpointError> {
        let (template, scale) = (self.u32()?, self.f64()?);
        let (x, v) = (self.vec3()?, self.vec3()?);
        let q = DQuat::from_array([self.f64()?, self.f64()?, self.f64()?, self.f64()?]);
        let (momentum, inertia) = (self.vec3()?, self.vec3()?);
        let mass = self.f64()?;
        let (force, torque) = (self.vec3()?, self.vec3()?);
        let n = self.count(8 + 12)?;
        let (mut members, mut images) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for _ in 0..n {
            members.push(self.u64()?);
            images.push([self.u32()? as i32, self.u32()? as i32, self.u32()? as i32]);
        }
        Ok(SavedBody { template, scale, x, v, q, momentum, inertia, mass, force, torque, members, images })
    }
    /// The next template ([`Writer::template`]), checked to be one a clump can have.
    pub fn template(&mut self) -> Result<ClumpTemplate, CheckpointError> {
        let n = self.count(32)?;
        let components = (0..n)
            .map(|_| Ok(Component { centre: self.vec3()?, radius: self.f64()? }))
            .collect::<Result<Vec<_>, CheckpointError>>()?;
        let (volume, principal) = (self.f64()?, self.vec3()?);
        let mut m = [0.0; 9];
        for x in &mut m {
            *x = self.f64()?;
        }
        let centroid = self.vec3()?;
        let integration = match self.u64()? {
            0 => Integration::Exact,
            n => Integration::Lines(n as usize),
        };
        let sound = !components.is_empty()
            && components.iter().all(|c| c.centre.is_finite() && c.radius > 0.0 && c.radius.is_finite())
            && volume > 0.0
            && volume.is_finite()
            && principal.min_element() > 0.0
            && principal.is_finite()
            && m.iter().all(|x| x.is_finite())
            && centroid.is_finite();
        if !sound {
            return Err(CheckpointError::Invalid("a clump template no clump can have".into()));
        }
        Ok(ClumpTemplate { components, volume, principal, to_given: DMat3::from_cols_array(&m), centroid, integration })
    }
    /// A keyed pair history.
    pub fn pair(&mut self) -> Result<((u64, u64), History), CheckpointError> {
        let key = (self.u64()?, self.u64()?);
        Ok((key, self.hist()?))
    }
    /// A keyed wall history.
    pub fn wall(&mut self) -> Result<((u64, u32), WallSlots), CheckpointError> {
        let key = (self.u64()?, self.u32()?);
        let k = self.u8()? as usize;
        if k > MAX_WALL_CONTACTS {
            return Err(CheckpointError::Malformed(format!(
                "a wall history of {k} contacts (at most {MAX_WALL_CONTACTS})"
            )));
        }
        let mut slots = WallSlots::default();
        for _ in 0..k {
            let nrm = self.vec3()?;
            let h = self.hist()?;
            slots.push(nrm, h);
        }
        Ok((key, slots))
    }
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Result<&[u8], CheckpointError> {
        if self.at + n > self.b.len() {
            return Err(CheckpointError::Truncated { have: self.b.len(), need: self.at + n });
        }
        let s = &self.b[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }
    /// The next item.
    pub fn u8(&mut self) -> Result<u8, CheckpointError> {
        Ok(self.take(1)?[0])
    }
    /// The next item.
    pub fn u32(&mut self) -> Result<u32, CheckpointError> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    /// The next item.
    pub fn u64(&mut self) -> Result<u64, CheckpointError> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    /// The next item.
    pub fn f64(&mut self) -> Result<f64, CheckpointError> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    /// The next item.
    pub fn vec3(&mut self) -> Result<DVec3, CheckpointError> {
        Ok(DVec3::new(self.f64()?, self.f64()?, self.f64()?))
    }
    /// The next text ([`Writer::text`]).
    pub fn text(&mut self) -> Result<String, CheckpointError> {
        let len = self.count(1)?;
        String::from_utf8(self.take(len)?.to_vec())
            .map_err(|_| CheckpointError::Malformed("a name is not UTF-8".into()))
    }
    /// The next item.
    pub fn hist(&mut self) -> Result<History, CheckpointError> {
        Ok(History { tangential: self.vec3()?, rolling: self.vec3()?, twist: self.f64()?, bonded: self.u8()? != 0 })
    }
    /// A count of items of at least `size` bytes each, checked against what is left.
    /// The inputs list at the end of the payload.
    fn provenance(&mut self) -> Result<Provenance, CheckpointError> {
        let n = self.count(16)?;
        let mut inputs = Vec::with_capacity(n);
        for _ in 0..n {
            inputs.push((self.text()?, self.u64()?));
        }
        Ok(Provenance { inputs })
    }

    fn count(&mut self, size: usize) -> Result<usize, CheckpointError> {
        let n = self.u64()? as usize;
        let left = self.b.len() - self.at;
        if n.checked_mul(size).is_none_or(|need| need > left) {
            return Err(CheckpointError::Truncated {
                have: self.b.len(),
                need: self.at.saturating_add(n.saturating_mul(size)),
            });
        }
        Ok(n)
    }
}

/// The persistent state of a simulation (what a checkpoint holds), by stable id.
///
/// `Simulation::state` gives it, [`encode`] writes it, [`decode`] reads it and
/// `Simulation::restore` applies it. A distributed run writes one for the whole system by
/// merging its processes' shares. The default is an empty state at time zero (to fill with
/// grains read from elsewhere, for `Simulation::add_state`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Saved {
    /// Simulated time (s).
    pub time: f64,
    /// Steps taken.
    pub step: u64,
    /// The id the next particle gets.
    pub next_id: u64,
    /// Particles lost through open domain faces, by face (`sim::DOMAIN_FACES`).
    pub lost: [u64; 6],
    /// Neighbour-list builds so far.
    pub rebuilds: u64,
    /// Time step (s).
    pub dt: f64,
    /// Gravity (m/s²).
    pub gravity: DVec3,
    /// Every particle.
    pub particles: Vec<SavedParticle>,
    /// Neighbour-list skin (m).
    pub skin: f64,
    /// Time of the last neighbour build (s).
    pub t_build: f64,
    /// Reference positions of the last build, one per particle (empty: rebuild at once).
    pub x_ref: Vec<DVec3>,
    /// Pair histories keyed by ids (smaller first).
    pub pair_hist: Vec<((u64, u64), History)>,
    /// Wall histories keyed by (particle id, wall).
    pub wall_hist: Vec<((u64, u32), WallSlots)>,
    /// Per pour: inserted, deferred, next batch time, batches.
    pub pours: Vec<(u64, u64, f64, u64)>,
    /// Per outlet: particles removed and their mass (kg).
    pub outlets: Vec<(u64, f64)>,
    /// Walls of the simulation that wrote it.
    pub n_walls: usize,
    /// Materials of the simulation that wrote it.
    pub n_materials: usize,
    /// Clump templates of the simulation that wrote it.
    pub n_templates: usize,
    /// Every clump.
    pub bodies: Vec<SavedBody>,
    /// The clump templates (empty from a version-4 checkpoint, which counts them only).
    pub templates: Vec<ClumpTemplate>,
    /// The names of the materials, in order (empty from a version-4 checkpoint).
    pub material_names: Vec<String>,
    /// Each wall's fingerprint ([`crate::Wall::fingerprint`]; empty from a version-4
    /// checkpoint): a state started in another scenario keeps its contact histories with the
    /// walls that are the same there.
    pub wall_prints: Vec<u64>,
    /// The servo walls' states: wall, then its displacement (m), speed (m/s), the time its
    /// speed was set (s) and the load it measured (N) (none from a version-4 checkpoint).
    pub wall_servos: Vec<(u32, [f64; 4])>,
    /// A sheared box's state (none before version 6, or without Lees–Edwards shear).
    pub shear_box: Option<SavedShearBox>,
    /// The external forces (N) and torques (N m) held on the particles, one pair per particle
    /// in the order of `particles` (empty: none; always before version 7).
    pub external: Vec<(DVec3, DVec3)>,
}

/// A box sheared by Lees–Edwards images as a checkpoint holds it: what the images' offset
/// and the gradient length are a function of, and where they stood at the last build.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SavedShearBox {
    /// The gradient length at `motion.since` (m).
    pub length: f64,
    /// The images' travel and the length's rate of change since then.
    pub motion: crate::boundary::BoxMotion,
    /// The travel and the length at the last neighbour build ([`crate::boundary::Periodic::mark`]).
    pub mark: [f64; 2],
    /// The servo holding the normal stress, when there is one: its displacement (m), speed
    /// (m/s), the time its speed was set (s) and the load it measured (N).
    pub servo: Option<[f64; 4]>,
}

/// One clump's persistent state (its members are particles, saved with them).
#[derive(Debug, Clone, PartialEq)]
pub struct SavedBody {
    /// Index of its template.
    pub template: u32,
    /// The template's lengths times this.
    pub scale: f64,
    /// Centre of mass (m).
    pub x: DVec3,
    /// Velocity (m/s).
    pub v: DVec3,
    /// Orientation (body to space).
    pub q: DQuat,
    /// Angular momentum in the body frame (kg m²/s).
    pub momentum: DVec3,
    /// Principal moments of inertia (kg m²).
    pub inertia: DVec3,
    /// Mass (kg).
    pub mass: f64,
    /// Force of the last evaluation (N).
    pub force: DVec3,
    /// Torque about the centre of mass of the last evaluation (N m).
    pub torque: DVec3,
    /// Its members' ids, in the template's order.
    pub members: Vec<u64>,
    /// Per member, its periodic image in box lengths (see `ClumpBody::images`).
    pub images: Vec<[i32; 3]>,
}

/// One particle's persistent state (checkpoints, and the exchange with a device backend).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SavedParticle {
    /// Stable id.
    pub id: u64,
    /// Position (m).
    pub x: DVec3,
    /// Velocity (m/s).
    pub v: DVec3,
    /// Angular velocity (rad/s).
    pub w: DVec3,
    /// Orientation.
    pub q: DQuat,
    /// Force of the last evaluation (N).
    pub f: DVec3,
    /// Torque of the last evaluation (N m).
    pub t: DVec3,
    /// Radius (m).
    pub r: f64,
    /// Material index.
    pub material: u32,
    /// Frozen (not integrated).
    pub fixed: bool,
}

/// The checkpoint bytes of `s`, written for the inputs `provenance`.
pub fn encode(s: &Saved, provenance: &Provenance) -> Vec<u8> {
    let mut w = Writer::default();
    w.f64(s.time);
    w.u64(s.step);
    w.u64(s.next_id);
    for l in s.lost {
        w.u64(l);
    }
    w.u64(s.rebuilds);
    w.f64(s.dt);
    w.vec3(s.gravity);
    w.u64(s.n_materials as u64);
    w.u64(s.n_walls as u64);
    w.u64(s.particles.len() as u64);
    for p in &s.particles {
        w.particle(p);
    }
    w.f64(s.skin);
    w.f64(s.t_build);
    w.u64(s.x_ref.len() as u64);
    for x in &s.x_ref {
        w.vec3(*x);
    }
    w.u64(s.pair_hist.len() as u64);
    for (key, h) in &s.pair_hist {
        w.pair(*key, h);
    }
    w.u64(s.wall_hist.len() as u64);
    for (key, slots) in &s.wall_hist {
        w.wall(*key, slots);
    }
    w.u64(s.pours.len() as u64);
    for (inserted, deferred, next, batches) in &s.pours {
        w.u64(*inserted);
        w.u64(*deferred);
        w.f64(*next);
        w.u64(*batches);
    }
    w.u64(s.outlets.len() as u64);
    for (n, kg) in &s.outlets {
        w.u64(*n);
        w.f64(*kg);
    }
    w.u64(s.n_templates as u64);
    w.u64(s.bodies.len() as u64);
    for b in &s.bodies {
        w.body(b);
    }
    w.u64(s.templates.len() as u64);
    for t in &s.templates {
        w.template(t);
    }
    w.u64(s.material_names.len() as u64);
    for name in &s.material_names {
        w.text(name);
    }
    w.u64(s.wall_prints.len() as u64);
    for print in &s.wall_prints {
        w.u64(*print);
    }
    w.u64(s.wall_servos.len() as u64);
    for (wall, state) in &s.wall_servos {
        w.u32(*wall);
        state.iter().for_each(|x| w.f64(*x));
    }
    w.u8(s.shear_box.is_some() as u8);
    if let Some(b) = &s.shear_box {
        let m = b.motion;
        [b.length, m.travel, m.since, m.growth, b.mark[0], b.mark[1]].iter().for_each(|x| w.f64(*x));
        w.u8(b.servo.is_some() as u8);
        b.servo.iter().flatten().for_each(|x| w.f64(*x));
    }
    w.u64(s.external.len() as u64);
    for (f, t) in &s.external {
        w.vec3(*f);
        w.vec3(*t);
    }
    w.u64(provenance.inputs.len() as u64);
    for (what, h) in &provenance.inputs {
        w.text(what);
        w.u64(*h);
    }
    let payload = w.0;
    let mut out = Vec::with_capacity(payload.len() + 36);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&provenance.hash().to_le_bytes());
    out.extend_from_slice(&payload);
    let sum = fnv1a(&out);
    out.extend_from_slice(&sum.to_le_bytes());
    out
}

/// Reads checkpoint bytes, checking magic, version, length, checksum, what it was written for
/// (against `provenance`) and that its state is a possible one.
pub fn decode(bytes: &[u8], provenance: &Provenance) -> Result<Saved, CheckpointError> {
    let (saved, found, written_for) = parse(bytes)?;
    let expected = provenance.hash();
    if found != expected {
        return Err(CheckpointError::OtherScenario { found, expected, changed: written_for.changes(provenance) });
    }
    validate(&saved)?;
    Ok(saved)
}

/// Reads checkpoint bytes written for any inputs, checking them as [`decode`] does otherwise:
/// a saved state to start another scenario from.
pub fn read_state(bytes: &[u8]) -> Result<Saved, CheckpointError> {
    let (saved, _, _) = parse(bytes)?;
    validate(&saved)?;
    Ok(saved)
}

/// Reads one process's share of a distributed run's state, as `Simulation::state` wrote it
/// with [`encode`] (checked for damage only: a share's histories name the particles of other
/// shares).
pub fn decode_share(bytes: &[u8]) -> Result<Saved, CheckpointError> {
    parse(bytes).map(|(saved, _, _)| saved)
}

/// The state, the header's hash and the inputs list of checkpoint bytes, checking magic,
/// version, length and checksum.
fn parse(bytes: &[u8]) -> Result<(Saved, u64, Provenance), CheckpointError> {
    if bytes.len() < 8 || &bytes[..8] != MAGIC {
        return Err(CheckpointError::NotACheckpoint);
    }
    let mut r = Reader { b: bytes, at: 8 };
    let version = r.u32()?;
    if !(OLDEST_READ..=VERSION).contains(&version) {
        return Err(CheckpointError::Version { found: version, expected: VERSION });
    }
    let len = r.u64()? as usize;
    let need = 28usize.saturating_add(len).saturating_add(8);
    if bytes.len() < need {
        return Err(CheckpointError::Truncated { have: bytes.len(), need });
    }
    if bytes.len() > need
        || fnv1a(&bytes[..need - 8]) != u64::from_le_bytes(bytes[need - 8..need].try_into().expect("8 bytes"))
    {
        return Err(CheckpointError::Corrupted);
    }
    let found = r.u64()?;
    let mut r = Reader { b: &bytes[..need - 8], at: 28 };
    let time = r.f64()?;
    let step = r.u64()?;
    let next_id = r.u64()?;
    let mut lost = [0; 6];
    for l in &mut lost {
        *l = r.u64()?;
    }
    let rebuilds = r.u64()?;
    let dt = r.f64()?;
    let gravity = r.vec3()?;
    let n_materials = r.u64()? as usize;
    let n_walls = r.u64()? as usize;
    let n = r.count(PARTICLE_BYTES)?;
    let particles = (0..n).map(|_| r.particle()).collect::<Result<Vec<_>, _>>()?;
    let skin = r.f64()?;
    let t_build = r.f64()?;
    let nx = r.count(24)?;
    let x_ref = (0..nx).map(|_| r.vec3()).collect::<Result<_, _>>()?;
    let np = r.count(16 + 57)?;
    let pair_hist = (0..np).map(|_| r.pair()).collect::<Result<Vec<_>, _>>()?;
    let nw = r.count(13)?;
    let wall_hist = (0..nw).map(|_| r.wall()).collect::<Result<Vec<_>, _>>()?;
    let npour = r.count(32)?;
    let mut pours = Vec::with_capacity(npour);
    for _ in 0..npour {
        pours.push((r.u64()?, r.u64()?, r.f64()?, r.u64()?));
    }
    let nout = r.count(16)?;
    let mut outlets = Vec::with_capacity(nout);
    for _ in 0..nout {
        outlets.push((r.u64()?, r.f64()?));
    }
    let n_templates = r.u64()? as usize;
    let nb = r.count(BODY_BYTES)?;
    let bodies = (0..nb).map(|_| r.body()).collect::<Result<Vec<_>, _>>()?;
    let (mut templates, mut material_names, mut wall_prints, mut wall_servos, mut shear_box) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), None);
    if version >= 5 {
        let n = r.count(8)?;
        templates = (0..n).map(|_| r.template()).collect::<Result<_, _>>()?;
        let n = r.count(8)?;
        material_names = (0..n).map(|_| r.text()).collect::<Result<_, _>>()?;
        let n = r.count(8)?;
        wall_prints = (0..n).map(|_| r.u64()).collect::<Result<_, _>>()?;
        let n = r.count(4 + 32)?;
        for _ in 0..n {
            wall_servos.push((r.u32()?, [r.f64()?, r.f64()?, r.f64()?, r.f64()?]));
        }
    }
    if version >= 6 && r.u8()? == 1 {
        let length = r.f64()?;
        let motion = crate::boundary::BoxMotion { travel: r.f64()?, since: r.f64()?, growth: r.f64()? };
        let mark = [r.f64()?, r.f64()?];
        let servo = if r.u8()? == 1 { Some([r.f64()?, r.f64()?, r.f64()?, r.f64()?]) } else { None };
        shear_box = Some(SavedShearBox { length, motion, mark, servo });
    }
    let mut external = Vec::new();
    if version >= 7 {
        let n = r.count(48)?;
        external = (0..n).map(|_| Ok((r.vec3()?, r.vec3()?))).collect::<Result<_, CheckpointError>>()?;
    }
    let written_for = r.provenance()?;
    if r.at != r.b.len() {
        return Err(CheckpointError::Malformed(format!("{} bytes after the end of the state", r.b.len() - r.at)));
    }
    let saved = Saved {
        time,
        step,
        next_id,
        lost,
        rebuilds,
        dt,
        gravity,
        particles,
        skin,
        t_build,
        x_ref,
        pair_hist,
        wall_hist,
        pours,
        outlets,
        n_walls,
        n_materials,
        n_templates,
        bodies,
        templates,
        material_names,
        wall_prints,
        wall_servos,
        shear_box,
        external,
    };
    Ok((saved, found, written_for))
}

/// Refuses a decoded state no simulation can have.
fn validate(s: &Saved) -> Result<(), CheckpointError> {
    let bad = |what: String| Err(CheckpointError::Invalid(what));
    if !(s.time.is_finite() && s.time >= 0.0) {
        return bad(format!("time {} s", s.time));
    }
    if !(s.dt.is_finite() && s.dt > 0.0) {
        return bad(format!("time step {} s", s.dt));
    }
    // A run of 10¹² steps is the most a scenario may ask for (the CLI refuses more).
    if s.step > 1_000_000_000_000 {
        return bad(format!("step {}, beyond any run's 10^12", s.step));
    }
    if !(s.gravity.is_finite() && s.skin.is_finite() && s.skin >= 0.0 && s.t_build.is_finite()) {
        return bad("a non-finite gravity, skin or build time".into());
    }
    if !s.x_ref.is_empty() && s.x_ref.len() != s.particles.len() {
        return bad(format!("{} reference positions for {} particles", s.x_ref.len(), s.particles.len()));
    }
    if !s.external.is_empty() && s.external.len() != s.particles.len() {
        return bad(format!("{} external forces for {} particles", s.external.len(), s.particles.len()));
    }
    if s.external.iter().any(|(f, t)| !(f.is_finite() && t.is_finite())) {
        return bad("an external force or torque is not finite".into());
    }
    let mut ids = std::collections::HashSet::with_capacity(s.particles.len());
    for p in &s.particles {
        if !ids.insert(p.id) {
            return bad(format!("two particles have id {}", p.id));
        }
        if p.id >= s.next_id {
            return bad(format!("particle id {} is not below the next id {}", p.id, s.next_id));
        }
        let finite = [p.x, p.v, p.w, p.f, p.t].iter().all(|v| v.is_finite()) && p.q.is_finite();
        if !(finite && p.r.is_finite() && p.r > 0.0) {
            return bad(format!("particle {} has a non-finite value or a radius that is not > 0", p.id));
        }
        if (p.q.length() - 1.0).abs() > 1e-6 {
            return bad(format!("particle {}'s orientation is not a unit quaternion (length {})", p.id, p.q.length()));
        }
        if p.material as usize >= s.n_materials {
            return bad(format!("particle {} has material {} of {}", p.id, p.material, s.n_materials));
        }
    }
    if !s.x_ref.iter().all(|x| x.is_finite()) {
        return bad("a non-finite reference position".into());
    }
    for ((a, b), h) in &s.pair_hist {
        if a >= b || !ids.contains(a) || !ids.contains(b) || !h.tangential.is_finite() {
            return bad(format!("a pair history ({a}, {b}) of no such pair"));
        }
    }
    for ((id, w), _) in &s.wall_hist {
        if !ids.contains(id) || *w as usize >= s.n_walls {
            return bad(format!("a wall history of particle {id} and wall {w}, which do not exist"));
        }
    }
    let names = s.material_names.len();
    let listed = |n: usize, of: usize| n == 0 || n == of;
    if !(listed(names, s.n_materials)
        && listed(s.wall_prints.len(), s.n_walls)
        && listed(s.templates.len(), s.n_templates))
    {
        return bad("its lists of material names, wall fingerprints or clump templates are not one per item".into());
    }
    for (w, state) in &s.wall_servos {
        if *w as usize >= s.n_walls || !state.iter().all(|x| x.is_finite()) {
            return bad(format!("a servo state of wall {w}, which does not exist or is not finite"));
        }
    }
    if let Some(b) = &s.shear_box {
        let m = b.motion;
        let numbers = [b.length, m.travel, m.since, m.growth, b.mark[0], b.mark[1]];
        if !(numbers.iter().chain(b.servo.iter().flatten()).all(|x| x.is_finite()) && b.length > 0.0) {
            return bad("its sheared box has a length that is not positive or a state that is not finite".into());
        }
    }
    validate_bodies(s, &ids)
}

/// Refuses clumps no simulation can have: an unknown template, no members or members that
/// do not exist or belong to two clumps, a non-finite state, a mass or moment that is not
/// positive, an orientation that is not a unit quaternion, periodic images beyond the next box.
fn validate_bodies(s: &Saved, ids: &std::collections::HashSet<u64>) -> Result<(), CheckpointError> {
    let bad = |what: String| Err(CheckpointError::Invalid(what));
    let mut members = std::collections::HashSet::new();
    for (k, b) in s.bodies.iter().enumerate() {
        if b.template as usize >= s.n_templates {
            return bad(format!("clump {k} has template {} of {}", b.template, s.n_templates));
        }
        if b.members.is_empty() || !b.members.iter().all(|id| ids.contains(id) && members.insert(*id)) {
            return bad(format!("clump {k}'s members are none, missing or another clump's"));
        }
        let finite = [b.x, b.v, b.momentum, b.force, b.torque].iter().all(|v| v.is_finite()) && b.q.is_finite();
        let positive = b.mass > 0.0 && b.mass.is_finite() && b.inertia.min_element() > 0.0 && b.inertia.is_finite();
        let sized = b.scale > 0.0 && b.scale.is_finite();
        if !(finite && positive && sized) {
            return bad(format!("clump {k} has a non-finite state, or a mass, moment or scale that is not > 0"));
        }
        if (b.q.length() - 1.0).abs() > 1e-6 {
            return bad(format!("clump {k}'s orientation is not a unit quaternion (length {})", b.q.length()));
        }
        // A member is kept at most one box length from its body's centre, which is in the box.
        if b.images.len() != b.members.len() || b.images.iter().flatten().any(|k| k.abs() > 1) {
            return bad(format!("clump {k}'s members stand at periodic images no clump can have"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_round_trip_exactly() {
        let p = SavedParticle {
            id: 7,
            x: DVec3::new(0.1, -2.0, 3e-9),
            v: DVec3::new(1.0, 2.0, 3.0),
            w: DVec3::new(-1.0, 0.5, f64::MIN_POSITIVE),
            q: DQuat::from_xyzw(0.1, 0.2, 0.3, 0.9),
            f: DVec3::new(4.0, 5.0, 6.0),
            t: DVec3::new(7.0, 8.0, 9.0),
            r: 0.5,
            material: 3,
            fixed: true,
        };
        let h = History { tangential: DVec3::new(1e-6, 0.0, -1e-7), rolling: DVec3::X, twist: 0.25, bonded: true };
        let mut s = WallSlots::default();
        s.push(DVec3::Z, h);
        let mut w = Writer::default();
        w.particle(&p);
        w.pair((1, 2), &h);
        w.wall((7, 1), &s);
        assert_eq!(w.0.len(), PARTICLE_BYTES + 16 + 57 + 13 + 24 + 57);
        let mut r = Reader::new(&w.0);
        assert_eq!(r.particle().unwrap(), p);
        assert_eq!(r.pair().unwrap(), ((1, 2), h));
        assert_eq!(r.wall().unwrap(), ((7, 1), s));
        assert!(r.done());
        // Cut anywhere, it is an error.
        assert!(Reader::new(&w.0[..PARTICLE_BYTES - 1]).particle().is_err());
    }

    #[test]
    fn fnv_reference_values() {
        // FNV-1a 64 test vectors (Fowler, Noll & Vo).
        assert_eq!(fnv1a(b""), 0xcbf29ce484222325);
        assert_eq!(fnv1a(b"a"), 0xaf63dc4c8601ec8c);
    }
}
