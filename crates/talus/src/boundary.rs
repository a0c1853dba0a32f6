//! Periodic boundaries: the minimum-image convention (Allen & Tildesley 2017, §1.6.2) along
//! the periodic axes of the domain.

use glam::DVec3;

/// Which axes of the box [min, min + len] are periodic.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Periodic {
    /// Lower corner of the box (m).
    pub min: DVec3,
    /// Edge lengths of the box (m).
    pub len: DVec3,
    /// Periodic along x, y, z.
    pub axes: [bool; 3],
}

impl Periodic {
    /// True when some axis is periodic.
    #[inline]
    pub fn any(&self) -> bool {
        self.axes[0] || self.axes[1] || self.axes[2]
    }

    /// The shortest image of the separation `d`, for |d| < 1.5 L along periodic axes.
    /// Positions are wrapped at every neighbour build and move less than a skin between
    /// builds, so one shift by L suffices (no call to `round`).
    #[inline]
    pub fn image(&self, d: DVec3) -> DVec3 {
        self.imager().of(d)
    }

    /// The minimum image in a form for inner loops ([`Periodic::image`] builds one per call):
    /// [`Image::of`] shifts without testing which axes are periodic.
    #[inline]
    pub fn imager(&self) -> Image {
        let mut half = DVec3::INFINITY;
        for k in 0..3 {
            if self.axes[k] {
                half[k] = 0.5 * self.len[k];
            }
        }
        Image { len: self.len, half }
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
}

/// The minimum image of a separation (see [`Periodic::imager`]): along each axis, a shift by
/// the box length when the separation exceeds half of it; a non-periodic axis has an infinite
/// half length, so it never shifts.
#[derive(Debug, Clone, Copy)]
pub struct Image {
    len: DVec3,
    half: DVec3,
}

impl Image {
    /// Half the box along periodic axes, infinite along the others.
    pub fn half(&self) -> DVec3 {
        self.half
    }

    /// The shortest image of `d`, for |d| < 1.5 L along periodic axes.
    #[inline(always)]
    pub fn of(&self, d: DVec3) -> DVec3 {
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
        DVec3::new(
            shift(d.x, self.len.x, self.half.x),
            shift(d.y, self.len.y, self.half.y),
            shift(d.z, self.len.z, self.half.z),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn image_and_wrap() {
        let p = Periodic { min: DVec3::ZERO, len: DVec3::new(10.0, 10.0, 10.0), axes: [true, false, true] };
        assert_eq!(p.image(DVec3::new(9.0, 9.0, -6.0)), DVec3::new(-1.0, 9.0, 4.0));
        assert_eq!(p.image(DVec3::new(-12.0, 0.0, 14.0)), DVec3::new(-2.0, 0.0, 4.0));
        assert_eq!(p.wrap(DVec3::new(10.5, 12.0, -0.5)), DVec3::new(0.5, 12.0, 9.5));
        assert_eq!(p.image(DVec3::new(4.9, -99.0, -5.1)), DVec3::new(4.9, -99.0, 4.9));
    }
}
