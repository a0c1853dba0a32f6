//! The numbers the plain law's arithmetic is written over, so that one definition serves a
//! single contact (`f64`) and the pair stage's lanes (several contacts at once, every branch a
//! select: `sim/lanes.rs`). Each operation rounds as IEEE arithmetic does in a scalar register,
//! and vectors keep glam's operation order, so both give the same bits.

use std::ops::{Add, Div, Mul, Neg, Sub};

use glam::DVec3;

/// A number, or a bundle of numbers operated on lane by lane.
pub(crate) trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// The result of a comparison: `bool`, or one per lane.
    type Mask: Copy;
    /// `x` (in every lane).
    fn splat(x: f64) -> Self;
    /// √self.
    fn sqrt(self) -> Self;
    /// self > o.
    fn gt(self, o: Self) -> Self::Mask;
    /// self == o.
    fn eq(self, o: Self) -> Self::Mask;
    /// `a` where `m` holds, `b` elsewhere.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Real for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(x: f64) -> f64 {
        x
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn gt(self, o: f64) -> bool {
        self > o
    }
    #[inline(always)]
    fn eq(self, o: f64) -> bool {
        self == o
    }
    #[inline(always)]
    fn select(m: bool, a: f64, b: f64) -> f64 {
        if m {
            a
        } else {
            b
        }
    }
}

/// A vector of [`Real`]s, in glam's operation order (`dot`, `cross`, `f64 * DVec3`), so that
/// `Vec3<f64>` rounds as [`DVec3`] does.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Vec3<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

impl<T: Real> Vec3<T> {
    /// The zero vector.
    #[inline(always)]
    pub fn zero() -> Self {
        Vec3 { x: T::splat(0.0), y: T::splat(0.0), z: T::splat(0.0) }
    }
    #[inline(always)]
    pub fn dot(self, o: Self) -> T {
        (self.x * o.x) + (self.y * o.y) + (self.z * o.z)
    }
    #[inline(always)]
    pub fn cross(self, o: Self) -> Self {
        Vec3 { x: self.y * o.z - o.y * self.z, y: self.z * o.x - o.z * self.x, z: self.x * o.y - o.x * self.y }
    }
    /// `s * self`.
    #[inline(always)]
    pub fn scale(self, s: T) -> Self {
        Vec3 { x: s * self.x, y: s * self.y, z: s * self.z }
    }
    /// `a` where `m` holds, `b` elsewhere.
    #[inline(always)]
    pub fn select(m: T::Mask, a: Self, b: Self) -> Self {
        Vec3 { x: T::select(m, a.x, b.x), y: T::select(m, a.y, b.y), z: T::select(m, a.z, b.z) }
    }
}

impl<T: Real> Add for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Vec3 { x: self.x + o.x, y: self.y + o.y, z: self.z + o.z }
    }
}

impl<T: Real> Sub for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Vec3 { x: self.x - o.x, y: self.y - o.y, z: self.z - o.z }
    }
}

impl<T: Real> Neg for Vec3<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Vec3 { x: -self.x, y: -self.y, z: -self.z }
    }
}

impl From<DVec3> for Vec3<f64> {
    #[inline(always)]
    fn from(v: DVec3) -> Self {
        Vec3 { x: v.x, y: v.y, z: v.z }
    }
}

impl From<Vec3<f64>> for DVec3 {
    #[inline(always)]
    fn from(v: Vec3<f64>) -> Self {
        DVec3::new(v.x, v.y, v.z)
    }
}
