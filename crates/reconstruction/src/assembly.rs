//! Frame assembly: the rays of all spotters for one frame number.
//!
//! A frame is complete when every registered, calibrated spotter has sent
//! its rays for it, or when its deadline passes (then it is processed with
//! what arrived, and rays arriving later are counted as late). Rays from
//! spotters that are not registered and calibrated are ignored and counted.
//! Time is an argument (any monotonic clock).

use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

use nalgebra::{Point3, Unit, Vector3};

use crate::RayObs;

/// One assembled frame.
#[derive(Debug, Clone, PartialEq)]
pub struct AssembledFrame {
    /// The frame number.
    pub frame: u64,
    /// All rays, spotter by spotter.
    pub rays: Vec<RayObs>,
    /// Spotters that reported.
    pub reported: BTreeSet<u16>,
    /// Whether every expected spotter reported (false: the deadline passed).
    pub complete: bool,
    /// When each spotter's frame was exposed, where its camera says.
    pub exposures: BTreeMap<u16, FrameExposure>,
}

/// When one spotter's frame was exposed, and the row of each of its rays.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameExposure {
    /// As the spotter sent it (its clock).
    pub exposure: mimikry_protocol::Exposure,
    /// The distorted row of each of this spotter's rays in
    /// [`AssembledFrame::rays`], in their order, pixels.
    pub rows_px: Vec<f64>,
}

/// What happened to a Rays message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Added {
    /// Taken into its frame.
    Accepted,
    /// The spotter is not registered or not calibrated: ignored.
    Unregistered,
    /// Its frame was already processed: ignored.
    Late,
    /// A second message from the same spotter for the same frame: ignored.
    Duplicate,
}

/// Counters kept by the assembler.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct AssemblyCounters {
    /// Rays ignored because their spotter was not registered and calibrated.
    pub unregistered_rays: u64,
    /// Rays that arrived after their frame was processed.
    pub late_rays: u64,
    /// Messages repeated for a frame.
    pub duplicate_messages: u64,
    /// Rays with a non-finite or zero direction.
    pub invalid_rays: u64,
    /// Frames emitted with every spotter.
    pub complete_frames: u64,
    /// Frames emitted at their deadline, with some spotter missing.
    pub partial_frames: u64,
}

#[derive(Debug, Clone)]
struct Pending {
    rays: Vec<RayObs>,
    reported: BTreeSet<u16>,
    opened_at: Duration,
    exposures: BTreeMap<u16, FrameExposure>,
}

/// Assembles frames by frame number.
#[derive(Debug, Clone, Default)]
pub struct Assembler {
    spotters: BTreeMap<u16, bool>,
    pending: BTreeMap<u64, Pending>,
    last_emitted: Option<u64>,
    counters: AssemblyCounters,
}

impl Assembler {
    /// An assembler with no spotters.
    pub fn new() -> Assembler {
        Assembler::default()
    }

    /// Registers a spotter (Hello) and whether it is calibrated.
    pub fn register(&mut self, spotter_id: u16, calibrated: bool) {
        self.spotters.insert(spotter_id, calibrated);
    }

    /// Forgets a spotter (offline).
    pub fn unregister(&mut self, spotter_id: u16) {
        self.spotters.remove(&spotter_id);
    }

    /// The spotters whose rays are used.
    pub fn expected(&self) -> BTreeSet<u16> {
        self.spotters
            .iter()
            .filter(|(_, c)| **c)
            .map(|(id, _)| *id)
            .collect()
    }

    /// Whether every registered spotter is calibrated (and there is one).
    pub fn all_calibrated(&self) -> bool {
        !self.spotters.is_empty() && self.spotters.values().all(|c| *c)
    }

    /// Counters so far.
    pub fn counters(&self) -> AssemblyCounters {
        self.counters
    }

    /// Opens frame `frame` at time `now` (when its trigger is sent).
    pub fn open(&mut self, frame: u64, now: Duration) {
        if self.last_emitted.is_some_and(|l| frame <= l) {
            return;
        }
        self.pending.entry(frame).or_insert_with(|| Pending {
            rays: Vec::new(),
            reported: BTreeSet::new(),
            opened_at: now,
            exposures: BTreeMap::new(),
        });
    }

    /// Adds one spotter's rays for `frame`, with no exposure (a camera
    /// that does not say when it exposed).
    pub fn add(
        &mut self,
        spotter_id: u16,
        frame: u64,
        rays: &[mimikry_protocol::Ray],
        now: Duration,
    ) -> Added {
        self.add_exposed(spotter_id, frame, rays, None, now)
    }

    /// Adds one spotter's rays for `frame`, and when it exposed them.
    pub fn add_exposed(
        &mut self,
        spotter_id: u16,
        frame: u64,
        rays: &[mimikry_protocol::Ray],
        exposure: Option<mimikry_protocol::Exposure>,
        now: Duration,
    ) -> Added {
        if self.spotters.get(&spotter_id) != Some(&true) {
            self.counters.unregistered_rays += rays.len() as u64;
            return Added::Unregistered;
        }
        if self.last_emitted.is_some_and(|l| frame <= l) {
            self.counters.late_rays += rays.len() as u64;
            return Added::Late;
        }
        self.open(frame, now);
        let Some(p) = self.pending.get_mut(&frame) else {
            return Added::Late;
        };
        if !p.reported.insert(spotter_id) {
            self.counters.duplicate_messages += 1;
            return Added::Duplicate;
        }
        let mut rows_px = Vec::new();
        for r in rays {
            let d = Vector3::from(r.direction);
            let o = Point3::from(r.origin_m);
            if !(d.iter().all(|v| v.is_finite())
                && o.iter().all(|v| v.is_finite())
                && d.norm() > 1e-9)
            {
                self.counters.invalid_rays += 1;
                continue;
            }
            p.rays.push(RayObs {
                spotter_id,
                origin_m: o,
                direction: Unit::new_normalize(d),
            });
            rows_px.push(f64::from(r.distorted_px[1]));
        }
        if let Some(exposure) = exposure {
            p.exposures
                .insert(spotter_id, FrameExposure { exposure, rows_px });
        }
        Added::Accepted
    }

    /// Emits, in frame order, every frame that is complete or whose
    /// `deadline` after opening has passed at `now`. A frame waits for the
    /// frames before it.
    pub fn poll(&mut self, now: Duration, deadline: Duration) -> Vec<AssembledFrame> {
        let expected = self.expected();
        let mut out = Vec::new();
        while let Some((&frame, p)) = self.pending.iter().next() {
            let complete = !expected.is_empty() && expected.is_subset(&p.reported);
            let overdue = now.saturating_sub(p.opened_at) >= deadline;
            if !(complete || overdue) {
                break;
            }
            out.push(self.emit(frame, complete));
        }
        out
    }

    /// When [`Assembler::poll`] with `deadline` next emits a frame unless
    /// more rays come: the oldest pending frame's deadline (at once when it
    /// is complete already), None with nothing pending.
    pub fn next_due(&self, deadline: Duration) -> Option<Duration> {
        let (_, p) = self.pending.iter().next()?;
        let expected = self.expected();
        if !expected.is_empty() && expected.is_subset(&p.reported) {
            return Some(p.opened_at);
        }
        Some(p.opened_at + deadline)
    }

    /// Emits every pending frame up to and including `frame` (e.g. at the end
    /// of a recording, or when a later trigger shows they are done).
    pub fn flush_through(&mut self, frame: u64) -> Vec<AssembledFrame> {
        let expected = self.expected();
        let mut out = Vec::new();
        while let Some((&f, p)) = self.pending.iter().next() {
            if f > frame {
                break;
            }
            let complete = !expected.is_empty() && expected.is_subset(&p.reported);
            out.push(self.emit(f, complete));
        }
        out
    }

    fn emit(&mut self, frame: u64, complete: bool) -> AssembledFrame {
        let p = self.pending.remove(&frame).unwrap_or_else(|| Pending {
            rays: Vec::new(),
            reported: BTreeSet::new(),
            opened_at: Duration::ZERO,
            exposures: BTreeMap::new(),
        });
        if complete {
            self.counters.complete_frames += 1;
        } else {
            self.counters.partial_frames += 1;
        }
        self.last_emitted = Some(frame);
        AssembledFrame {
            frame,
            rays: p.rays,
            reported: p.reported,
            complete,
            exposures: p.exposures,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray() -> mimikry_protocol::Ray {
        mimikry_protocol::Ray {
            origin_m: [0.0, 0.0, 2.0],
            direction: [0.0, 0.0, -1.0],
            distorted_px: [1.0, 1.0],
            area_px: 3,
            mean_intensity: 200.0,
        }
    }

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn complete_when_every_calibrated_spotter_reported() {
        let mut a = Assembler::new();
        a.register(1, true);
        a.register(2, true);
        a.register(3, false);
        a.open(5, Duration::ZERO);
        assert_eq!(a.add(1, 5, &[ray()], MS), Added::Accepted);
        assert_eq!(a.add(3, 5, &[ray(), ray()], MS), Added::Unregistered);
        assert!(a.poll(2 * MS, 10 * MS).is_empty());
        assert_eq!(a.add(2, 5, &[ray()], 2 * MS), Added::Accepted);
        let f = a.poll(3 * MS, 10 * MS);
        assert_eq!(f.len(), 1);
        assert!(f[0].complete);
        assert_eq!(f[0].rays.len(), 2);
        assert_eq!(a.counters().unregistered_rays, 2);
        assert_eq!(a.add(1, 5, &[ray()], 4 * MS), Added::Late);
        assert_eq!(a.counters().late_rays, 1);
    }

    #[test]
    fn deadline_emits_partial_frames_in_order() {
        let mut a = Assembler::new();
        a.register(1, true);
        a.register(2, true);
        a.open(1, Duration::ZERO);
        a.open(2, 5 * MS);
        a.add(1, 1, &[ray()], MS);
        a.add(1, 2, &[ray()], 6 * MS);
        a.add(2, 2, &[ray()], 6 * MS);
        // Frame 2 is complete but waits for frame 1's deadline.
        assert!(a.poll(7 * MS, 10 * MS).is_empty());
        let f = a.poll(10 * MS, 10 * MS);
        assert_eq!(
            f.iter().map(|f| (f.frame, f.complete)).collect::<Vec<_>>(),
            vec![(1, false), (2, true)]
        );
        assert_eq!(a.counters().partial_frames, 1);
    }

    #[test]
    fn the_next_due_frame_is_the_oldest_pending_ones_deadline() {
        let mut a = Assembler::new();
        a.register(1, true);
        a.register(2, true);
        let deadline = 8 * MS;
        assert_eq!(a.next_due(deadline), None);
        a.open(5, 100 * MS);
        a.open(6, 116 * MS);
        assert_eq!(a.next_due(deadline), Some(108 * MS));
        // Not due just before, emitted at the instant it names.
        assert!(
            a.poll(108 * MS - Duration::from_nanos(1), deadline)
                .is_empty()
        );
        let out = a.poll(108 * MS, deadline);
        assert_eq!(out.iter().map(|f| f.frame).collect::<Vec<_>>(), vec![5]);
        assert_eq!(a.next_due(deadline), Some(124 * MS));
        // A complete frame is due at once.
        a.add(1, 6, &[ray()], 117 * MS);
        a.add(2, 6, &[ray()], 118 * MS);
        assert_eq!(a.next_due(deadline), Some(116 * MS));
    }

    #[test]
    fn bad_rays_and_duplicates_are_counted() {
        let mut a = Assembler::new();
        a.register(1, true);
        let mut bad = ray();
        bad.direction = [f64::NAN, 0.0, 0.0];
        assert_eq!(a.add(1, 1, &[bad, ray()], MS), Added::Accepted);
        assert_eq!(a.add(1, 1, &[ray()], MS), Added::Duplicate);
        let f = a.flush_through(1);
        assert_eq!(f[0].rays.len(), 1);
        assert_eq!(a.counters().invalid_rays, 1);
        assert_eq!(a.counters().duplicate_messages, 1);
    }
}
