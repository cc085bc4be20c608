//! Frames coming in: the triggers remembered, the assembly of each frame's
//! rays, the adaptive deadline that closes a frame a spotter is late for,
//! the spotters' clocks and the alignment of free-running cameras' rays.

use std::collections::BTreeMap;
use std::time::Duration;

use mimikry_reconstruction::alignment::Alignment;
use mimikry_reconstruction::assembly::Assembler;
use mimikry_reconstruction::clock::Clocks;
use mimikry_reconstruction::temporal::AlignConfig;

use super::Deadline;
use crate::config::TimingConfig;

/// Triggers remembered (16 s at 60 Hz), so rays arriving after their
/// frame closed still tell how long their spotter needed.
const MAX_TRIGGERS: usize = 1000;

/// When a trigger went out.
#[derive(Debug, Clone, Copy)]
pub(super) struct Trigger {
    /// Monotonic, since start.
    pub(super) at: Duration,
    /// Wall clock, Unix nanoseconds.
    pub(super) unix_ns: u64,
}

/// What the core keeps of the frames coming in.
#[derive(Debug)]
pub(super) struct Frames {
    pub(super) assembler: Assembler,
    pub(super) triggers: BTreeMap<u64, Trigger>,
    pub(super) deadline: Deadline,
    pub(super) clocks: Clocks,
    pub(super) alignment: Alignment,
    /// Rays that came after their frame closed, or twice.
    pub(super) late_or_duplicate: u64,
}

impl Frames {
    pub(super) fn new(timing: &TimingConfig) -> Frames {
        Frames {
            assembler: Assembler::new(),
            triggers: BTreeMap::new(),
            deadline: Deadline::new(timing),
            clocks: Clocks::default(),
            alignment: Alignment::new(timing.alignment, AlignConfig::default()),
            late_or_duplicate: 0,
        }
    }

    /// The trigger for `frame` went out at `at` (wall clock `unix_ns`): the
    /// frame opens and the trigger is remembered.
    pub(super) fn triggered(&mut self, frame: u64, at: Duration, unix_ns: u64) {
        self.assembler.open(frame, at);
        self.triggers.insert(frame, Trigger { at, unix_ns });
        while self.triggers.len() > MAX_TRIGGERS {
            self.triggers.pop_first();
        }
    }

    /// A spotter is gone: forget what was learned of it.
    pub(super) fn forget(&mut self, spotter_id: u16) {
        self.assembler.unregister(spotter_id);
        self.deadline.forget(spotter_id);
        self.clocks.forget(spotter_id);
        self.alignment.forget(spotter_id);
    }
}
