//! The live demo's bookkeeping, kept free of processes and sockets so it
//! is tested on its own: the accuracy of tracked joints against the
//! virtual studio's truth, latency percentiles, and the status line.

#![forbid(unsafe_code)]

use mimikry_protocol::{JOINT_COUNT, Joints, TrackingState};
use mimikry_sim::Motion;
use nalgebra::Point3;

/// The `p` quantile (0..1) of sorted values (nearest rank); 0 when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize]
}

/// Accuracy of the tracked joints against the truth of a looped take.
#[derive(Debug)]
pub struct Score {
    motion: Motion,
    /// Frames right after the take loops are not scored: the virtual actor
    /// jumps back to its first place, which no real actor does.
    skip_after_loop: u64,
    errors_mm: Vec<f64>,
    tracked: u64,
    untracked: u64,
    mislabelled: u64,
    mislabelled_joints: [u64; JOINT_COUNT],
    /// Only frames with the whole actor inside this upright cylinder:
    /// centre (world metres, x y), radius and height (metres).
    cylinder: Option<([f64; 2], f64, f64)>,
}

/// What a [`Score`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Tracked frames scored.
    pub tracked_frames: u64,
    /// Frames that would have been scored but were not tracked (a gap in
    /// the labels).
    pub untracked_frames: u64,
    /// Measured joints scored.
    pub samples: usize,
    /// Root mean square error, millimetres.
    pub rms_mm: f64,
    /// 99th percentile error, millimetres.
    pub p99_mm: f64,
    /// Largest error, millimetres.
    pub max_mm: f64,
    /// Share of tracked frames with every measured joint labelled right, 0..1.
    pub labels_right: f64,
    /// Per joint (docs/design.md's order), the tracked frames it was mislabelled in.
    pub mislabelled_joints: [u64; JOINT_COUNT],
}

impl Score {
    /// Scores frames of `motion`, played in a loop from frame 0.
    pub fn new(motion: Motion, skip_after_loop: u64) -> Score {
        Score {
            motion,
            skip_after_loop,
            errors_mm: Vec::new(),
            tracked: 0,
            untracked: 0,
            mislabelled: 0,
            mislabelled_joints: [0; JOINT_COUNT],
            cylinder: None,
        }
    }

    /// Scores only the frames with every true joint inside the upright
    /// cylinder of `radius_m` about `centre_m` (world x, y) up to
    /// `height_m`: the capture volume the accuracy targets are set for.
    pub fn within_cylinder(mut self, centre_m: [f64; 2], radius_m: f64, height_m: f64) -> Score {
        self.cylinder = Some((centre_m, radius_m, height_m));
        self
    }

    /// Takes in the joints of beholder frame `frame`; returns whether it
    /// was scored. The truth is at the instant the joints describe: the
    /// frame's (its number over the motion's rate), less how far the
    /// beholder's aligned instant is behind its trigger.
    pub fn add(&mut self, frame: u64, joints: &Joints) -> bool {
        let k = frame % self.motion.natural_frames().max(1);
        if k < self.skip_after_loop {
            return false;
        }
        let behind_s = if joints.instant_unix_ns > 0 && joints.trigger_unix_ns > 0 {
            (i128::from(joints.trigger_unix_ns) - i128::from(joints.instant_unix_ns)) as f64 * 1e-9
        } else {
            0.0
        };
        let truth = self
            .motion
            .markers_at_time(self.motion.time_of(k) - behind_s);
        if let Some((c, r, h)) = self.cylinder
            && truth
                .iter()
                .any(|t| (t.x - c[0]).hypot(t.y - c[1]) > r || t.z > h)
        {
            return false;
        }
        if joints.state != TrackingState::Tracking {
            self.untracked += 1;
            return false;
        }
        self.tracked += 1;
        let mut wrong = false;
        for (n, s) in joints.joints.iter().enumerate().take(JOINT_COUNT) {
            if !s.measured {
                continue;
            }
            let p = Point3::from(s.position_m);
            self.errors_mm.push((p - truth[n]).norm() * 1000.0);
            // A joint nearer another joint's truth than its own is mislabelled.
            let nearest = (0..JOINT_COUNT)
                .min_by(|a, b| (p - truth[*a]).norm().total_cmp(&(p - truth[*b]).norm()));
            if nearest != Some(n) {
                wrong = true;
                self.mislabelled_joints[n] += 1;
            }
        }
        self.mislabelled += u64::from(wrong);
        true
    }

    /// The numbers so far.
    pub fn summary(&self) -> Summary {
        let mut e = self.errors_mm.clone();
        e.sort_by(f64::total_cmp);
        let rms = if e.is_empty() {
            0.0
        } else {
            (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt()
        };
        Summary {
            tracked_frames: self.tracked,
            untracked_frames: self.untracked,
            samples: e.len(),
            rms_mm: rms,
            p99_mm: percentile(&e, 0.99),
            max_mm: e.last().copied().unwrap_or(0.0),
            labels_right: if self.tracked == 0 {
                0.0
            } else {
                1.0 - self.mislabelled as f64 / self.tracked as f64
            },
            mislabelled_joints: self.mislabelled_joints,
        }
    }
}

/// One second of the live stream, for the status line.
#[derive(Debug, Clone, Default)]
pub struct Second {
    /// Joints messages received.
    pub frames: u64,
    /// The instant described (the trigger's, or the aligned one) -> joints
    /// received, milliseconds.
    pub latencies_ms: Vec<f64>,
    /// Measured joints, summed over the frames.
    pub measured: u64,
    /// The last frame's state.
    pub state: Option<TrackingState>,
}

impl Second {
    /// Takes in one Joints message received at `received_unix_ns`.
    pub fn add(&mut self, joints: &Joints, received_unix_ns: u64) {
        self.frames += 1;
        // From the instant the joints describe (the trigger's unless the
        // beholder aligned free-running cameras to another).
        let described = if joints.instant_unix_ns > 0 {
            joints.instant_unix_ns
        } else {
            joints.trigger_unix_ns
        };
        if described > 0 {
            self.latencies_ms
                .push(received_unix_ns.saturating_sub(described) as f64 * 1e-6);
        }
        self.measured += joints.joints.iter().filter(|j| j.measured).count() as u64;
        self.state = Some(joints.state);
    }

    /// `t=12 s  60.0 frames/s  latency p50 0.81 p99 1.52 max 2.10 ms  deadline 3.1 ms  markers 12.9/13  tracking  spotters 6/6`
    /// (`deadline_us`: the beholder's frame deadline in its last Status).
    pub fn line(
        &mut self,
        t_s: u64,
        elapsed_s: f64,
        deadline_us: u64,
        spotters: (u64, u64),
    ) -> String {
        self.latencies_ms.sort_by(f64::total_cmp);
        let l = &self.latencies_ms;
        let markers = if self.frames == 0 {
            0.0
        } else {
            self.measured as f64 / self.frames as f64
        };
        format!(
            "t={t_s:>4} s  {:>6.1} frames/s  latency p50 {:.2} p99 {:.2} max {:.2} ms  deadline {:.1} ms  markers {markers:>4.1}/13  {:<8}  spotters {}/{}",
            self.frames as f64 / elapsed_s.max(1e-3),
            percentile(l, 0.5),
            percentile(l, 0.99),
            l.last().copied().unwrap_or(0.0),
            deadline_us as f64 / 1000.0,
            self.state.map_or("-", TrackingState::name),
            spotters.0,
            spotters.1,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mimikry_protocol::JointSample;
    use mimikry_sim::MotionOptions;

    fn joints_at(motion: &Motion, k: u64, offset_m: f64, swap: bool) -> Joints {
        let truth = motion.markers_at_frame(k);
        let mut joints: [JointSample; JOINT_COUNT] = std::array::from_fn(|i| JointSample {
            position_m: [truth[i].x + offset_m, truth[i].y, truth[i].z],
            measured: true,
            known: true,
        });
        if swap {
            joints.swap(
                mimikry_sim::Joint::LeftHand.index(),
                mimikry_sim::Joint::RightHand.index(),
            );
        }
        Joints {
            trigger_unix_ns: 1,
            state: TrackingState::Tracking,
            joints,
            instant_unix_ns: 1,
        }
    }

    #[test]
    fn the_score_measures_errors_and_catches_swapped_labels() {
        let motion = Motion::load("builtin:walk", None, MotionOptions::default()).unwrap();
        let period = motion.natural_frames();
        let mut s = Score::new(motion.clone(), 30);
        assert!(
            !s.add(period + 3, &joints_at(&motion, 3, 0.0, false)),
            "just after a loop"
        );
        for k in 100..200 {
            assert!(s.add(period * 2 + k, &joints_at(&motion, k, 0.002, k == 150)));
        }
        let sum = s.summary();
        assert_eq!(sum.tracked_frames, 100);
        // 2 mm everywhere but the two swapped hands of one frame.
        assert_eq!(sum.samples, 1300);
        assert!((sum.p99_mm - 2.0).abs() < 1e-6, "{sum:?}");
        assert!(sum.max_mm > 500.0, "{sum:?}");
        assert!((sum.labels_right - 0.99).abs() < 1e-9, "{sum:?}");
        let mut hands = [0; JOINT_COUNT];
        hands[mimikry_sim::Joint::LeftHand.index()] = 1;
        hands[mimikry_sim::Joint::RightHand.index()] = 1;
        assert_eq!(sum.mislabelled_joints, hands);
        let mut lost = joints_at(&motion, 120, 0.0, false);
        lost.state = TrackingState::Lost;
        assert!(!s.add(period * 3 + 120, &lost));
        assert_eq!(s.summary().untracked_frames, 1);
    }

    #[test]
    fn a_cylinder_keeps_frames_with_the_actor_outside_unscored() {
        let motion = Motion::load("builtin:walk", None, MotionOptions::default()).unwrap();
        let (mut inside, mut outside) = (0, 0);
        let centre = [0.605, 0.4235];
        let mut s = Score::new(motion.clone(), 0).within_cylinder(centre, 1.0, 2.0);
        for k in 0..motion.natural_frames() {
            let truth = motion.markers_at_frame(k);
            let all_in = truth
                .iter()
                .all(|t| (t.x - centre[0]).hypot(t.y - centre[1]) <= 1.0 && t.z <= 2.0);
            assert_eq!(
                s.add(k, &joints_at(&motion, k, 0.0, false)),
                all_in,
                "frame {k}"
            );
            if all_in {
                inside += 1;
            } else {
                outside += 1;
            }
        }
        // The walk's circle leaves the cylinder from the default placement.
        assert!(
            inside > 100 && outside > 100,
            "{inside} inside, {outside} outside"
        );
        assert_eq!(s.summary().tracked_frames, inside);
    }

    #[test]
    fn the_status_line_gives_rate_percentiles_and_state() {
        let mut sec = Second::default();
        for i in 0..100u64 {
            let j = Joints {
                trigger_unix_ns: 1_000_000_000,
                instant_unix_ns: 1_000_000_000,
                state: TrackingState::Tracking,
                joints: [JointSample {
                    position_m: [0.0; 3],
                    measured: true,
                    known: true,
                }; JOINT_COUNT],
            };
            sec.add(&j, 1_000_000_000 + (i + 1) * 10_000);
        }
        let line = sec.line(5, 1.0, 14_250, (6, 6));
        assert!(line.contains("100.0 frames/s"), "{line}");
        assert!(
            line.contains("p50 0.51 p99 0.99 max 1.00 ms  deadline 14.2 ms"),
            "{line}"
        );
        assert!(line.contains("markers 13.0/13  tracking"), "{line}");
        assert!(line.ends_with("spotters 6/6"), "{line}");
    }
}
