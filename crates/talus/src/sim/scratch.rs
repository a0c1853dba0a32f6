//! The force stage's scratch: buffers kept from step to step so that no step allocates, and
//! holding nothing a checkpoint needs (a clone starts empty where a buffer would be shared
//! by threads).

use crate::parallel::Buffers;
use crate::util::heap_bytes as held;
use crate::wall::WallContact;

use super::pairs::{BlockDeps, BlockForces, BlockSched, CrossBuf, Worst};
use super::walls::WallOut;

/// The pair stage's scratch.
#[derive(Debug, Clone, Default)]
pub(crate) struct PairScratch {
    /// Contributions of pairs that cross force blocks, one buffer per block.
    pub cross: Buffers<CrossBuf>,
    /// One force block's forces and torques per thread, for blocks with the opening fused.
    pub block_forces: Buffers<BlockForces>,
    /// The threaded stage's flags and results per block.
    pub sched: BlockSched,
    /// Which blocks read which, for the list in use (threaded stage only).
    pub deps: BlockDeps,
}

/// The wall stage's scratch.
#[derive(Debug, Clone, Default)]
pub(crate) struct WallScratch {
    /// Per wall pair, its contacts' effects, applied in list order.
    pub out: Vec<WallOut>,
    /// The threaded stage's worst overlap per chunk of wall pairs.
    pub worst: Vec<Worst>,
    /// One contact buffer per thread (the serial stage uses the first).
    pub contacts: Buffers<Vec<WallContact>>,
}

/// All of it.
#[derive(Debug, Clone, Default)]
pub(crate) struct Scratch {
    pub pairs: PairScratch,
    pub walls: WallScratch,
}

impl PairScratch {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.cross.bytes(|c| held(&c.items))
            + self.block_forces.bytes(|b| held(&b.force) + held(&b.torque))
            + self.sched.bytes()
            + self.deps.bytes()
    }
}

impl WallScratch {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        held(&self.out)
            + self.out.iter().map(|o| held(&o.extra)).sum::<usize>()
            + held(&self.worst)
            + self.contacts.bytes(held)
    }
}
