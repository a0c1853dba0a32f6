//! Servo walls on the device (`Servo` of `shaders/common.wgsl`; the CPU's `wall::Servo`): each
//! servo's settings and state as the kernel `servo_steer` reads and writes them, set for the
//! device clock's start, and read back.

use bytemuck::{Pod, Zeroable};
use talus::backend::DeviceServo;

/// One servo wall as the kernel holds it. Times are relative to the device clock's start but
/// `start`, the host's time then (for the goal's ramp).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default, PartialEq)]
pub(crate) struct ServoG {
    wall: u32,
    /// 1: the goal is `pressure` times the face between the walls `pairs`.
    face: u32,
    /// Speed flips between the limits since the clock's start.
    flips: u32,
    /// 1: a drive takes over at `drive_at`.
    drive: u32,
    pairs: [u32; 4],
    /// The load to hold (N).
    goal: f32,
    ramp: f32,
    /// 0: the speed limit over the goal.
    gain: f32,
    max_speed: f32,
    pressure: f32,
    start: f32,
    drive_at: f32,
    drive_speed: f32,
    speed: f32,
    load: f32,
    pad: [f32; 2],
}

/// The servos of `walls` at the host's time `t`, in wall order (none: an empty list).
pub(crate) fn servos_of(walls: &[talus::Wall], t: f64) -> Vec<ServoG> {
    let mut out = Vec::new();
    for (k, w) in walls.iter().enumerate() {
        let Some(s) = &w.servo else { continue };
        let (face, pressure, pairs) = match s.face {
            Some((p, [[a, b], [c, d]])) => (1, p, [a as u32, b as u32, c as u32, d as u32]),
            None => (0, 0.0, [0; 4]),
        };
        let (drive, drive_at, drive_speed) = match s.drive {
            Some((from, speed)) => (1, from - t, speed),
            None => (0, 0.0, 0.0),
        };
        out.push(ServoG {
            wall: k as u32,
            face,
            flips: 0,
            drive,
            pairs,
            goal: s.target as f32,
            ramp: s.ramp as f32,
            gain: s.gain.unwrap_or(0.0) as f32,
            max_speed: s.max_speed as f32,
            pressure: pressure as f32,
            start: t as f32,
            drive_at: drive_at as f32,
            drive_speed: drive_speed as f32,
            speed: s.speed as f32,
            load: s.load as f32,
            pad: [0.0; 2],
        });
    }
    out
}

/// The servos' states from the device: each servo's `ServoG` and its wall's displacement
/// along its normal now (m), with the flips counted before the clock's start, `flips_before`.
pub(crate) fn states(servos: &[ServoG], offsets: &[f64], flips_before: &[u64]) -> Vec<DeviceServo> {
    servos
        .iter()
        .zip(offsets)
        .zip(flips_before)
        .map(|((s, &offset), &before)| DeviceServo {
            wall: s.wall,
            offset,
            speed: s.speed as f64,
            load: s.load as f64,
            flips: before + s.flips as u64,
        })
        .collect()
}

impl ServoG {
    /// The wall it steers.
    pub(crate) fn wall(&self) -> usize {
        self.wall as usize
    }
}
