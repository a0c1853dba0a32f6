//! What leaves a simulation: particles past the domain's open faces, and those that fall into
//! outlets, counted by face and by outlet at each neighbour build.

use glam::DVec3;

use crate::error::Result;
use crate::insert::Region;
use crate::wall::WallShape;

use super::Simulation;

/// The faces of the domain, in the order of [`Simulation::lost_by_face`].
pub const DOMAIN_FACES: [&str; 6] = ["x min", "x max", "y min", "y max", "z min", "z max"];

/// The outlets, and what has left through them and through the domain's faces.
#[derive(Debug, Clone, Default)]
pub(super) struct Removal {
    pub outlets: Vec<Region>,
    /// Particles and mass (kg) removed by each outlet.
    pub by_outlet: Vec<(u64, f64)>,
    /// Particles removed for leaving the domain, by the face they crossed ([`DOMAIN_FACES`]).
    pub by_face: [u64; 6],
    /// The particles a driver asked to remove ([`Simulation::remove_particles`]), false by
    /// index, taken out at the next build.
    pub requested: Option<Vec<bool>>,
}

/// The particles both masks keep (`None`: all), over `n` particles; a mask shorter than
/// that keeps those it does not reach (particles added after it was made).
pub(super) fn kept_by_both(a: Option<Vec<bool>>, b: Option<Vec<bool>>, n: usize) -> Option<Vec<bool>> {
    match (a, b) {
        (None, None) => None,
        (a, b) => {
            let keeps = |m: &Option<Vec<bool>>, i: usize| m.as_ref().is_none_or(|m| m.get(i).copied().unwrap_or(true));
            Some((0..n).map(|i| keeps(&a, i) && keeps(&b, i)).collect())
        }
    }
}

/// Where a particle that leaves goes: out of the domain through a face, or into an outlet.
pub(super) enum Fate {
    /// Through this face of the domain ([`DOMAIN_FACES`]).
    Leaves(usize),
    /// Into this outlet.
    Outlet(usize),
}

impl Simulation {
    /// Particles removed so far for leaving the domain.
    pub fn lost_particles(&self) -> u64 {
        self.removal.by_face.iter().sum()
    }

    /// Particles removed so far for leaving the domain, by the face they crossed (in the
    /// order of [`DOMAIN_FACES`]; a particle past two faces at once counts at the first).
    pub fn lost_by_face(&self) -> [u64; 6] {
        self.removal.by_face
    }

    /// Adds an outlet: particles whose centre enters `region` are removed (at the next
    /// neighbour-list build) and their mass counted. Returns its index.
    pub fn add_outlet(&mut self, region: Region) -> Result<usize> {
        region.validate("outlet")?;
        self.removal.outlets.push(region);
        self.removal.by_outlet.push((0, 0.0));
        Ok(self.removal.outlets.len() - 1)
    }

    /// Particles and mass (kg) removed by each outlet so far.
    pub fn outlet_removed(&self) -> &[(u64, f64)] {
        &self.removal.by_outlet
    }

    /// The outlet regions.
    pub fn outlets(&self) -> &[Region] {
        &self.removal.outlets
    }

    /// The face of the domain ([`DOMAIN_FACES`]) that a centre at `x` is past, along the
    /// domain's non-periodic axes (the first, when past two): a particle there is removed at
    /// the next neighbour build. `None` inside, or without a domain.
    pub fn face_crossed(&self, x: DVec3) -> Option<usize> {
        let d = self.config.domain.as_ref()?;
        let per = self.neighbors.periodic().axes;
        let past = |k: usize| (!per[k]).then(|| [x[k] < d.min[k], x[k] > d.max[k]]);
        (0..3).find_map(|k| past(k)?.iter().position(|&p| p).map(|side| 2 * k + side))
    }

    /// Which particles stay: `None` when all do; otherwise those that left the domain (along
    /// its non-periodic axes) or entered an outlet are marked, and counted.
    ///
    /// A particle that left the domain by tunnelling through a wall (its centre behind a
    /// plane, or outside a closed cylinder or cone it belongs in) is not lost quietly: that
    /// is a blow-up, reported with its id.
    pub(super) fn escaped(&mut self) -> Result<Option<Vec<bool>>> {
        // Ghosts of a distributed run are their owners' to judge.
        let n = self.owned_count();
        let p = &self.particles;
        let outlets = &self.removal.outlets;
        // Where a centre x goes: `None` stays, `Some(Fate::Leaves(face))` leaves the domain
        // through that face, `Some(Fate::Outlet(o))` falls into outlet o.
        let fate = |x: &DVec3| -> Option<Fate> {
            if let Some(face) = self.face_crossed(*x) {
                return Some(Fate::Leaves(face));
            }
            outlets.iter().position(|r| x.cmpge(r.min).all() && x.cmple(r.max).all()).map(Fate::Outlet)
        };
        // A clump's members go where its centre of mass goes: a body leaves whole.
        let clumps = &self.clumps;
        let at = |i: usize| if clumps.is_empty() { p.position[i] } else { clumps.judged_position(p, i) };
        // Most builds remove nothing: find that out first (in parallel on a pool).
        let any_goes = match &self.pool {
            Some(_) => {
                use rayon::prelude::*;
                (0..n).into_par_iter().any(|i| fate(&at(i)).is_some())
            }
            None => (0..n).any(|i| fate(&at(i)).is_some()),
        };
        if !any_goes {
            return Ok(None);
        }
        let mut keep = vec![true; p.len()];
        let mut tunnelled = None;
        let (mut lost, mut removed) = ([0; 6], Vec::new());
        for (i, k) in keep.iter_mut().enumerate().take(n) {
            let x = at(i);
            match fate(&x) {
                None => continue,
                Some(Fate::Leaves(face)) => {
                    let behind = self.wall_behind(x);
                    if let (Some((w, depth)), None) = (behind, tunnelled) {
                        tunnelled = Some((i, w, depth));
                    }
                    lost[face] += 1;
                }
                // A member carries its body's mass: each counts its share.
                Some(Fate::Outlet(o)) => removed.push((o, self.clumps.own_mass(p, i))),
            }
            *k = false;
        }
        for (total, l) in self.removal.by_face.iter_mut().zip(lost) {
            *total += l;
        }
        for (o, m) in removed {
            self.removal.by_outlet[o].0 += 1;
            self.removal.by_outlet[o].1 += m;
        }
        if let Some((i, w, depth)) = tunnelled {
            let reason = format!("it passed through wall {w} (its centre is {depth:.3e} m behind it)");
            return self.fail(i, reason);
        }
        Ok(Some(keep))
    }

    /// The first wall present whose inside the centre `x` left (behind a plane, outside a
    /// closed cylinder or cone), and how far behind it the centre is; rectangles and meshes
    /// have no inside.
    fn wall_behind(&self, x: DVec3) -> Option<(usize, f64)> {
        self.walls.iter().enumerate().find_map(|(w, wall)| {
            if !wall.present(self.time) {
                return None;
            }
            let signed = !matches!(wall.shape, WallShape::Rect { .. } | WallShape::Mesh(_));
            let dist = if signed { wall.distance(x, self.time, &[]) } else { f64::INFINITY };
            (dist < 0.0).then_some((w, -dist))
        })
    }
}
