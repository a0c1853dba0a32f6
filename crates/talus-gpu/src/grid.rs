//! The cell grid of the device: positions as an integer cell and an f32 offset inside it, and
//! the grid a setup gets (its box, its cells).

use glam::DVec3;
use talus::backend::DeviceSetup;
use talus::checkpoint::SavedParticle;

/// The cell grid: cell (i, j, k) covers origin + (i, j, k) ⊙ h … + h.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Lower corner (m).
    pub origin: DVec3,
    /// Cell edge along each axis (m).
    pub h: DVec3,
    /// Cells along each axis.
    pub dims: [i32; 3],
}

impl Grid {
    pub(crate) fn cells(&self) -> u64 {
        self.dims.iter().map(|d| *d as u64).product()
    }

    /// Cell and offset of a position.
    pub(crate) fn split(&self, x: DVec3) -> ([i32; 3], [f32; 3]) {
        let r = x - self.origin;
        let mut c = [0i32; 3];
        let mut o = [0f32; 3];
        for k in 0..3 {
            let ck = (r[k] / self.h[k]).floor();
            c[k] = ck.clamp(-1e9, 1e9) as i32;
            o[k] = (r[k] - c[k] as f64 * self.h[k]) as f32;
        }
        (c, o)
    }

    pub(crate) fn join(&self, c: [i32; 3], o: [f32; 3]) -> DVec3 {
        let mut x = self.origin;
        for k in 0..3 {
            x[k] += c[k] as f64 * self.h[k] + o[k] as f64;
        }
        x
    }
}

/// The grid for a setup: the bounding box of the particles and pour regions, widened by a
/// tenth and two cells, within the domain; periodic axes span the domain exactly. Cells are
/// at least the largest interaction cut-off. (A domain much larger than the material, such as
/// an open top, would otherwise give huge cells.) Bodies that later leave the grid share its
/// border cells: still correct, slower if many; every upload fits the grid again.
pub(crate) fn grid_for(setup: &DeviceSetup, particles: &[SavedParticle]) -> Grid {
    let cut = 2.0 * setup.max_radius + setup.skin + setup.range;
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in particles {
        lo = lo.min(p.x);
        hi = hi.max(p.x);
    }
    for r in &setup.pour_regions {
        lo = lo.min(r.min);
        hi = hi.max(r.max);
    }
    if !lo.is_finite() {
        lo = DVec3::ZERO;
        hi = DVec3::splat(cut);
    }
    let pad = 0.1 * (hi - lo) + DVec3::splat(2.0 * cut);
    lo -= pad;
    hi += pad;
    if let Some(d) = setup.domain {
        for k in 0..3 {
            if setup.periodic[k] {
                lo[k] = d.min[k];
                hi[k] = d.max[k];
            } else {
                lo[k] = lo[k].max(d.min[k]);
                hi[k] = hi[k].min(d.max[k]).max(lo[k] + cut);
            }
        }
    }
    let len = (hi - lo).max(DVec3::splat(cut));
    // Not more cells than about four per particle (or 10⁵): an empty grid costs memory and
    // a prefix sum at every build.
    let n = particles.len().max(1) as f64;
    let mut c = cut;
    let cap = (4.0 * n).max(1e5);
    while (len.x / c).floor().max(1.0) * (len.y / c).floor().max(1.0) * (len.z / c).floor().max(1.0) > cap {
        c *= 1.25;
    }
    let mut dims = [1i32; 3];
    let mut h = DVec3::ZERO;
    for k in 0..3 {
        dims[k] = ((len[k] / c).floor() as i32).max(1);
        h[k] = len[k] / dims[k] as f64;
    }
    Grid { origin: lo, h, dims }
}
