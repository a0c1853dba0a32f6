//! Where a simulation stands in velocity Verlet's step (Allen & Tildesley, Computer
//! Simulation of Liquids, 2nd ed. 2017, §3.2): the forces belong to the state or not, and
//! between the steps of one run what of the step is left to do.

use crate::integrate::Opened;

/// The phase of a simulation between two calls into it, or between two steps of one run.
///
/// `Stale` → (setup) → `Ready` → (a step) → `Ready`; within one [`super::Simulation::run`], a
/// step may leave `KickPending` or `Opened` to the next step instead, which takes it up: the
/// last step of a run always closes (`Ready`, or `Stale` when its pours added particles), so
/// no caller ever sees the other two. Anything that
/// changes the state from outside (particles or walls added, a new time step, a restored
/// checkpoint) makes it `Stale`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) enum Phase {
    /// The forces do not belong to the state: the next step first sets up (pair table, time
    /// step check, neighbour list, forces without advancing the histories).
    #[default]
    Stale,
    /// The forces are the state's and the velocities full-step: a step may begin.
    Ready,
    /// The last step's closing half kick is left to the next step's opening pass (one pass
    /// over the particles instead of two, the same arithmetic).
    KickPending,
    /// The next step's opening pass (the closing kick, half kick and drift) already ran inside
    /// the last step's force stage, and found this; the clock has not advanced yet.
    Opened(Opened),
}

impl Phase {
    /// True when the forces belong to the state (any phase but `Stale`).
    pub fn is_set_up(self) -> bool {
        self != Phase::Stale
    }

    /// True when part of a step is left to the next one (`KickPending`, `Opened`): only
    /// between the steps of one run.
    pub fn is_mid_run(self) -> bool {
        matches!(self, Phase::KickPending | Phase::Opened(_))
    }
}
