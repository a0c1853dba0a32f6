//! Walls. A wall answers one question for a sphere centre: the distance to its surface and the
//! outward unit normal there (the MercuryDPM interface); the contact law does the rest, with the
//! wall as the second body of infinite mass and radius.

use glam::DVec3;

use crate::error::{Result, TalusError};
use crate::material::MaterialId;

/// The shape of a wall.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WallShape {
    /// An infinite plane through `point` with unit `normal` pointing into the region where the
    /// particles live. Particles behind it are pushed out (it is a half-space).
    Plane {
        /// A point on the plane (m).
        point: DVec3,
        /// Unit normal towards the particles.
        normal: DVec3,
    },
}

/// A wall: a shape, a material and whether it is rigid.
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    /// Geometry.
    pub shape: WallShape,
    /// Wall material.
    pub material: MaterialId,
    /// A rigid wall does not deform: E* and G* come from the particle's material alone.
    pub rigid: bool,
}

impl Wall {
    /// An infinite plane; `normal` need not be unit length but must not be zero.
    pub fn plane(point: DVec3, normal: DVec3, material: MaterialId) -> Result<Self> {
        let len = normal.length();
        if !(len.is_finite() && len > 0.0 && point.is_finite()) {
            return Err(TalusError::InvalidParameter {
                object: "plane wall".into(),
                field: "normal",
                value: len,
                problem: "normal must be finite and non-zero, point finite".into(),
            });
        }
        Ok(Wall { shape: WallShape::Plane { point, normal: normal / len }, material, rigid: false })
    }

    /// The same wall, declared rigid.
    pub fn rigid(mut self) -> Self {
        self.rigid = true;
        self
    }

    /// Signed distance from `x` to the surface and the unit normal pointing from the wall
    /// towards `x`.
    #[inline]
    pub fn distance(&self, x: DVec3) -> (f64, DVec3) {
        match self.shape {
            WallShape::Plane { point, normal } => ((x - point).dot(normal), normal),
        }
    }
}
