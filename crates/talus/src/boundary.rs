//! Periodic boundaries: the minimum-image convention (Allen & Tildesley 2017, §1.6.2) along
//! the periodic axes of the domain, and Lees–Edwards sliding images for simple shear (Lees &
//! Edwards, J. Phys. C 5 (1972) 1921; Allen & Tildesley 2017, §11.3.2).

use glam::DVec3;

/// Which axes of the box [min, min + len] are periodic, and whether the images slide.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Periodic {
    /// Lower corner of the box (m).
    pub min: DVec3,
    /// Edge lengths of the box (m); with shear, the gradient length at `motion.since`.
    pub len: DVec3,
    /// Periodic along x, y, z.
    pub axes: [bool; 3],
    /// Lees–Edwards shear: the images across the gradient faces slide along the flow axis.
    pub shear: Option<Shear>,
    /// How far a sheared box's images have slid, and how its gradient length changes.
    pub motion: BoxMotion,
}

/// Lees–Edwards simple shear at rate γ̇: the image of the box one length L_g above (along
/// `gradient`) slides along `flow` at u = γ̇ L_g, so that a grain leaving through the top
/// comes back at the bottom moving u slower, and the mean flow v_flow = γ̇ (x_gradient − c)
/// has no jump across the faces. Both axes are periodic.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shear {
    /// The axis the images slide along (0, 1, 2 for x, y, z).
    pub flow: usize,
    /// The axis across whose faces they slide.
    pub gradient: usize,
    /// Shear rate γ̇ = ∂v_flow/∂x_gradient (1/s).
    pub rate: f64,
}

/// A sheared box's state at time `since` (s): the image above stood `travel` ahead along the
/// flow (m, not brought back into the box), and the gradient length (`Periodic::len`)
/// changes at `growth` (m/s) from then on: zero, unless a servo holds the normal stress
/// (the top face then moves as a servo wall would, the grains untouched).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoxMotion {
    /// How far the image above had slid along the flow at `since` (m).
    pub travel: f64,
    /// When the gradient length last changed its rate (s).
    pub since: f64,
    /// The gradient length's rate of change since then (m/s).
    pub growth: f64,
}

impl Periodic {
    /// True when some axis is periodic.
    #[inline]
    pub fn any(&self) -> bool {
        self.axes[0] || self.axes[1] || self.axes[2]
    }

    /// The box at time `t`: its lengths and the images' offset along the flow then (rebased:
    /// `motion.since` = `t`, the same growth).
    pub fn as_of(&self, t: f64) -> Periodic {
        let Some(s) = self.shear else {
            return *self;
        };
        let mut p = *self;
        p.len[s.gradient] = self.gradient_length(t);
        p.motion = BoxMotion { travel: self.travel(t), since: t, growth: self.motion.growth };
        p
    }

    /// The same box from time `t` on with its gradient length changing at `growth` (m/s).
    pub fn rebased(&self, t: f64, growth: f64) -> Periodic {
        let mut p = self.as_of(t);
        p.motion.growth = growth;
        p
    }

    /// The gradient length at time `t` (m); the box's length along that axis without shear.
    fn gradient_length(&self, t: f64) -> f64 {
        match self.shear {
            Some(s) => self.len[s.gradient] + self.motion.growth * (t - self.motion.since),
            None => 0.0,
        }
    }

    /// How far the image above has slid along the flow by time `t` (m): the travel at
    /// `since` plus γ̇ ∫ L_g dt, exact for a length changing linearly.
    fn travel(&self, t: f64) -> f64 {
        match self.shear {
            Some(s) => {
                let tau = t - self.motion.since;
                self.motion.travel + s.rate * tau * (self.len[s.gradient] + 0.5 * self.motion.growth * tau)
            }
            None => 0.0,
        }
    }

    /// Where the sliding images stand at time `t`: their travel and the gradient length (m),
    /// for [`Periodic::slid`].
    pub fn mark(&self, t: f64) -> [f64; 2] {
        [self.travel(t), self.gradient_length(t)]
    }

    /// How far a pair across the sheared faces moved apart by time `t` since the images stood
    /// at `mark`, besides its grains' own motion (m; 0 without shear): the slide plus the
    /// change of the gradient length.
    pub fn slid(&self, mark: [f64; 2], t: f64) -> f64 {
        let [travel, length] = self.mark(t);
        (travel - mark[0]).abs() + (length - mark[1]).abs()
    }

    /// The minimum image at time `t`, for inner loops: [`Image::of`] shifts without testing
    /// which axes are periodic. Positions are wrapped at every neighbour build and move less
    /// than a skin between builds, so one shift by L suffices (no call to `round`).
    #[inline]
    pub fn at(&self, t: f64) -> Image {
        let now = self.as_of(t);
        let mut half = DVec3::INFINITY;
        for k in 0..3 {
            if self.axes[k] {
                half[k] = 0.5 * now.len[k];
            }
        }
        let slide = match self.shear {
            Some(s) => Sliding {
                flow: s.flow,
                gradient: s.gradient,
                offset: flow_offset(now.motion.travel, now.len[s.flow]),
                speed: s.rate * now.len[s.gradient],
                growth: self.motion.growth,
            },
            None => Sliding::default(),
        };
        Image { len: now.len, half, sheared: self.shear.is_some(), slide }
    }

    /// `x` moved into the box along the periodic axes.
    #[inline]
    pub fn wrap(&self, x: DVec3) -> DVec3 {
        let mut x = x;
        for k in 0..3 {
            if self.axes[k] {
                x[k] = self.min[k] + (x[k] - self.min[k]).rem_euclid(self.len[k]);
            }
        }
        x
    }

    /// A grain at `x` moving at `v` brought into the box at the time of `now` (this box's
    /// [`Periodic::at`] then, built once for all the grains): across sheared faces it becomes
    /// its sliding image (shifted along the flow by the images' offset, its velocity by their
    /// speed and the face's growth), then every periodic axis wraps as in [`Periodic::wrap`].
    #[inline]
    pub fn wrap_moving(&self, x: DVec3, v: DVec3, now: &Image) -> (DVec3, DVec3) {
        let Some(s) = self.shear else {
            return (self.wrap(x), v);
        };
        let (f, g) = (s.flow, s.gradient);
        let (mut x, mut v) = (x, v);
        // The number of lengths the wrap moves it by, from the wrap itself: a grain a rounding
        // error below the floor wraps to the top face exactly, and must slide.
        let wrapped = self.min[g] + (x[g] - self.min[g]).rem_euclid(now.len[g]);
        let n = ((x[g] - wrapped) / now.len[g]).round();
        if n != 0.0 {
            x[g] = wrapped;
            x[f] -= n * now.slide.offset;
            v[f] -= n * now.slide.speed;
            v[g] -= n * now.slide.growth;
        }
        // The other axes as `wrap` does (not the gradient again: a grain wrapped onto the top
        // face exactly would wrap once more, to the floor, without sliding back).
        for k in (0..3).filter(|&k| k != g && self.axes[k]) {
            x[k] = self.min[k] + (x[k] - self.min[k]).rem_euclid(self.len[k]);
        }
        (x, v)
    }
}

/// A travel along the flow brought into [−L_f/2, L_f/2) (an image shifted by a whole box
/// length along the flow is the same image), so that one more shift by L_f finds the
/// minimum image.
fn flow_offset(travel: f64, l: f64) -> f64 {
    let s = travel.rem_euclid(l);
    if s >= 0.5 * l {
        s - l
    } else {
        s
    }
}

/// The sliding images of a sheared box at one time: along `flow`, the image one length above
/// along `gradient` stands `offset` ahead and moves `speed` faster; along the gradient it
/// moves at `growth`.
#[derive(Debug, Clone, Copy, Default)]
struct Sliding {
    flow: usize,
    gradient: usize,
    offset: f64,
    speed: f64,
    growth: f64,
}

/// The minimum image of a separation (see [`Periodic::at`]): along each axis, a shift by
/// the box length when the separation exceeds half of it; a non-periodic axis has an infinite
/// half length, so it never shifts. With Lees–Edwards shear, a shift across the gradient
/// faces moves the separation along the flow by the images' offset first.
#[derive(Debug, Clone, Copy)]
pub struct Image {
    len: DVec3,
    half: DVec3,
    sheared: bool,
    slide: Sliding,
}

impl Image {
    /// Half the box along periodic axes, infinite along the others.
    pub fn half(&self) -> DVec3 {
        self.half
    }

    /// How far the image one length above stands ahead along the flow (m; 0 without shear).
    pub fn offset(&self) -> f64 {
        self.slide.offset
    }

    /// The shortest image of `d` = xᵢ − xⱼ, for |d| < 1.5 L along periodic axes.
    #[inline(always)]
    pub fn of(&self, d: DVec3) -> DVec3 {
        self.of_moving(d).0
    }

    /// The shortest image of `d` = xᵢ − xⱼ and what the image of j it reaches moves faster
    /// than j: zero but across sheared faces, where xⱼ's image one length above (below) is
    /// ahead (behind) by the offset and faster (slower) by the images' speed (and the face's
    /// growth along the gradient).
    #[inline(always)]
    pub fn of_moving(&self, d: DVec3) -> (DVec3, DVec3) {
        #[inline(always)]
        fn shift(d: f64, l: f64, h: f64) -> f64 {
            if d > h {
                d - l
            } else if d < -h {
                d + l
            } else {
                d
            }
        }
        let mut d = d;
        let mut w = DVec3::ZERO;
        if self.sheared {
            let Sliding { flow, gradient, offset, speed, growth } = self.slide;
            let across = if d[gradient] > self.half[gradient] {
                1.0
            } else if d[gradient] < -self.half[gradient] {
                -1.0
            } else {
                0.0
            };
            if across != 0.0 {
                d[gradient] -= across * self.len[gradient];
                d[flow] -= across * offset;
                w[flow] = across * speed;
                w[gradient] = across * growth;
            }
        }
        let d = DVec3::new(
            shift(d.x, self.len.x, self.half.x),
            shift(d.y, self.len.y, self.half.y),
            shift(d.z, self.len.z, self.half.z),
        );
        (d, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_and_wrap() {
        let p = Periodic { len: DVec3::new(10.0, 10.0, 10.0), axes: [true, false, true], ..Default::default() };
        assert_eq!(p.at(0.0).of(DVec3::new(9.0, 9.0, -6.0)), DVec3::new(-1.0, 9.0, 4.0));
        assert_eq!(p.at(0.0).of(DVec3::new(-12.0, 0.0, 14.0)), DVec3::new(-2.0, 0.0, 4.0));
        assert_eq!(p.wrap(DVec3::new(10.5, 12.0, -0.5)), DVec3::new(0.5, 12.0, 9.5));
        assert_eq!(p.at(0.0).of(DVec3::new(4.9, -99.0, -5.1)), DVec3::new(4.9, -99.0, 4.9));
    }

    /// A box 10 long along x and z, sheared at 0.3/s along x across z: at t = 2 s the image
    /// above has slid 6, which is −4 from the nearest whole box length.
    #[test]
    fn sliding_images_shift_and_move_the_separation_across_the_gradient_faces() {
        let shear = Shear { flow: 0, gradient: 2, rate: 0.3 };
        let p = Periodic { len: DVec3::splat(10.0), axes: [true; 3], shear: Some(shear), ..Default::default() };
        let im = p.at(2.0);
        assert!((im.offset() + 4.0).abs() < 1e-12, "{}", im.offset());
        // i at the top, j at the floor: j's image above stands at x_j − 4, moving 3 faster.
        let (d, w) = im.of_moving(DVec3::new(1.5, 0.0, 9.0));
        assert!((d - DVec3::new(-4.5, 0.0, -1.0)).length() < 1e-12, "{d}");
        assert!((w - DVec3::new(3.0, 0.0, 0.0)).length() < 1e-12, "{w}");
        let (d, w) = im.of_moving(DVec3::new(-1.5, 0.0, -9.0));
        assert!((d - DVec3::new(4.5, 0.0, 1.0)).length() < 1e-12, "{d}");
        assert!((w - DVec3::new(-3.0, 0.0, 0.0)).length() < 1e-12, "{w}");
        // A grain through the floor comes back at the top, slid and slower.
        let (x, v) = p.wrap_moving(DVec3::new(1.0, 2.0, -0.5), DVec3::new(0.1, 0.0, -1.0), &p.at(2.0));
        assert!((x - DVec3::new(7.0, 2.0, 9.5)).length() < 1e-12, "{x}");
        assert!((v - DVec3::new(3.1, 0.0, -1.0)).length() < 1e-12, "{v}");
        // A growing box: the length, the travel (γ̇ ∫ L dt) and what a pair across moved.
        let g = p.rebased(2.0, 0.5);
        let [travel, length] = g.mark(4.0);
        assert!((travel - (6.0 + 0.3 * 2.0 * 10.5)).abs() < 1e-12 && (length - 11.0).abs() < 1e-12);
        assert!((g.slid(g.mark(2.0), 4.0) - (0.3 * 2.0 * 10.5 + 1.0)).abs() < 1e-12);
        let w = g.at(4.0).of_moving(DVec3::new(0.0, 0.0, 10.0)).1;
        assert!((w - DVec3::new(0.3 * 11.0, 0.0, 0.5)).length() < 1e-12, "{w}");
    }
}
