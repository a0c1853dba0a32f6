//! Byte packing of what moves between ranks at a rebuild: particle states and contact
//! histories (little endian, fixed sizes, read back by the same build).

use glam::{DQuat, DVec3};
use talus::checkpoint::SavedParticle;
use talus::contact::History;
use talus::neighbor::{WallSlots, MAX_WALL_CONTACTS};

/// Bytes of one packed particle.
pub const PARTICLE_BYTES: usize = 8 + 9 * 8 + 4 * 8 + 6 * 8 + 8 + 4 + 1;
/// Bytes of one packed history.
pub const HISTORY_BYTES: usize = 7 * 8 + 1;

/// Appends little-endian values.
#[derive(Default)]
pub struct Writer(pub Vec<u8>);

impl Writer {
    fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn vec3(&mut self, v: DVec3) {
        self.f64(v.x);
        self.f64(v.y);
        self.f64(v.z);
    }
    /// A u64.
    pub fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    /// One particle state.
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
        self.0.push(p.fixed as u8);
    }
    /// One history.
    pub fn history(&mut self, h: &History) {
        self.vec3(h.tangential);
        self.vec3(h.rolling);
        self.f64(h.twist);
        self.0.push(h.bonded as u8);
    }
    /// A keyed pair history.
    pub fn pair(&mut self, key: (u64, u64), h: &History) {
        self.u64(key.0);
        self.u64(key.1);
        self.history(h);
    }
    /// A keyed wall history.
    pub fn wall(&mut self, key: (u64, u32), s: &WallSlots) {
        self.u64(key.0);
        self.u32(key.1);
        self.0.push(s.n);
        for k in 0..MAX_WALL_CONTACTS {
            self.vec3(s.normal[k]);
            self.history(&s.hist[k]);
        }
    }
}

/// Reads what [`Writer`] wrote. The buffers come from the same program on another rank, so a
/// short buffer is a bug: it panics.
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
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let s: [u8; N] = self.b[self.at..self.at + N].try_into().expect("N bytes");
        self.at += N;
        s
    }
    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    fn vec3(&mut self) -> DVec3 {
        DVec3::new(self.f64(), self.f64(), self.f64())
    }
    /// A u64.
    pub fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    /// One particle state.
    pub fn particle(&mut self) -> SavedParticle {
        let (id, x, v, w) = (self.u64(), self.vec3(), self.vec3(), self.vec3());
        let q = DQuat::from_array([self.f64(), self.f64(), self.f64(), self.f64()]);
        let (f, t, r, material) = (self.vec3(), self.vec3(), self.f64(), self.u32());
        let fixed = self.u8() != 0;
        SavedParticle { id, x, v, w, q, f, t, r, material, fixed }
    }
    /// One history.
    pub fn history(&mut self) -> History {
        History { tangential: self.vec3(), rolling: self.vec3(), twist: self.f64(), bonded: self.u8() != 0 }
    }
    /// A keyed pair history.
    pub fn pair(&mut self) -> ((u64, u64), History) {
        let key = (self.u64(), self.u64());
        (key, self.history())
    }
    /// A keyed wall history.
    pub fn wall(&mut self) -> ((u64, u32), WallSlots) {
        let key = (self.u64(), self.u32());
        let mut s = WallSlots { n: self.u8(), ..Default::default() };
        for k in 0..MAX_WALL_CONTACTS {
            s.normal[k] = self.vec3();
            s.hist[k] = self.history();
        }
        (key, s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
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
        assert_eq!(w.0.len(), PARTICLE_BYTES + 16 + HISTORY_BYTES + 13 + MAX_WALL_CONTACTS * (24 + HISTORY_BYTES));
        let mut r = Reader::new(&w.0);
        assert_eq!(r.particle(), p);
        assert_eq!(r.pair(), ((1, 2), h));
        assert_eq!(r.wall(), ((7, 1), s));
        assert!(r.done());
    }
}
