//! A contact history slot's eight words as the kernels store them (`SlotH` of
//! `shaders/common.wgsl`), and the unit normal a wall contact's slot carries so that its
//! history follows the same surface patch from step to step (the CPU's `WallSlots::matching`).
//!
//! The eighth word holds `bonded + 2 × code`, an integer below 2²⁴ and so exact in f32: the
//! bond of a contact that holds across a gap (0 or 1), and `code`, the normal in octahedral
//! form (Cigolle, Donow, Evangelakos, Mara, McGuire & Meyer, "A Survey of Efficient
//! Representations for Independent Unit Vectors", JCGT 3(2) 2014, §3.1) at 11 bits per
//! coordinate, plus one; 0 for a grain pair's slot, which needs no normal. The normal comes
//! back within 2×10⁻³ rad (half a step of 2/2047 where the octahedral map stretches most),
//! ample for matching within 45°.

use glam::{DVec2, DVec3};
use talus::contact::History;

/// Steps of each octahedral coordinate over [−1, 1].
const STEPS: f64 = 2047.0;

/// The octahedral code of unit vector `n`, plus one (so that 0 means none). `octahedral_code`
/// of `common.wgsl` computes the same in f32.
pub(crate) fn normal_code(n: DVec3) -> u32 {
    let l1 = n.x.abs() + n.y.abs() + n.z.abs();
    if l1.is_nan() || l1 == 0.0 {
        return 0;
    }
    let mut p = DVec2::new(n.x, n.y) / l1;
    if n.z < 0.0 {
        let sign = DVec2::new(if p.x >= 0.0 { 1.0 } else { -1.0 }, if p.y >= 0.0 { 1.0 } else { -1.0 });
        p = (DVec2::ONE - DVec2::new(p.y.abs(), p.x.abs())) * sign;
    }
    let q = ((p.clamp(DVec2::NEG_ONE, DVec2::ONE) * 0.5 + 0.5) * STEPS).round();
    1 + q.x as u32 * 2048 + q.y as u32
}

/// The unit vector of a code of [`normal_code`] (zero for 0).
pub(crate) fn code_normal(code: u32) -> DVec3 {
    if code == 0 {
        return DVec3::ZERO;
    }
    let c = code - 1;
    let p = DVec2::new((c / 2048) as f64, (c % 2048) as f64) * (2.0 / STEPS) - 1.0;
    let z = 1.0 - p.x.abs() - p.y.abs();
    let xy = if z < 0.0 {
        let sign = DVec2::new(if p.x >= 0.0 { 1.0 } else { -1.0 }, if p.y >= 0.0 { 1.0 } else { -1.0 });
        (DVec2::ONE - DVec2::new(p.y.abs(), p.x.abs())) * sign
    } else {
        p
    };
    DVec3::new(xy.x, xy.y, z).normalize()
}

/// The eight words of a slot holding `h`, with the contact's normal for a wall's.
pub(crate) fn words(h: &History, normal: Option<DVec3>) -> [f32; 8] {
    let (t, r) = (h.tangential, h.rolling);
    let code = normal.map_or(0, normal_code);
    let last = (h.bonded as u32 + 2 * code) as f32;
    [t.x as f32, t.y as f32, t.z as f32, r.x as f32, r.y as f32, r.z as f32, h.twist as f32, last]
}

/// The history in a slot's words and the normal it carries (zero for none).
pub(crate) fn history(a: [f32; 8]) -> (History, DVec3) {
    let last = a[7] as u32;
    let h = History {
        tangential: DVec3::new(a[0] as f64, a[1] as f64, a[2] as f64),
        rolling: DVec3::new(a[3] as f64, a[4] as f64, a[5] as f64),
        twist: a[6] as f64,
        bonded: last & 1 == 1,
    };
    (h, code_normal(last >> 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_come_back_within_two_milliradians_in_every_octant() {
        let mut worst: f64 = 0.0;
        for k in 0..2000 {
            // Points spread over the sphere (a Fibonacci lattice), the axes among them.
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / 2000.0;
            let phi = k as f64 * 2.399963229728653;
            let rho = (1.0 - z * z).sqrt();
            for n in [DVec3::new(rho * phi.cos(), rho * phi.sin(), z), DVec3::X, -DVec3::Y, -DVec3::Z] {
                let back = code_normal(normal_code(n));
                worst = worst.max(back.angle_between(n));
            }
        }
        assert!(worst < 2e-3, "worst angle {worst}");
    }

    #[test]
    fn the_last_word_keeps_the_bond_and_the_normal_exactly() {
        let n = DVec3::new(0.3, -0.5, -0.8).normalize();
        let h = History { tangential: DVec3::new(1e-6, 0.0, -2e-6), bonded: true, ..Default::default() };
        let (back, normal) = history(words(&h, Some(n)));
        assert!(back.bonded && back.tangential.z == -2e-6f32 as f64);
        assert_eq!(normal, code_normal(normal_code(n)));
        // Every code with a bond stays below 2²⁴, exact in f32: the largest is that of the
        // octahedral square's corner (1, 1), where −z lands.
        let corner = normal_code(-DVec3::Z);
        assert_eq!(corner, 1 + 2047 * 2048 + 2047);
        assert!(1 + 2 * corner < 1 << 24);
        let (pair, none) = history(words(&History::default(), None));
        assert!(!pair.bonded && none == DVec3::ZERO);
    }
}
