//! The labeller of today's trackers: the thesis's state machine (Idle ->
//! Matching -> Tracking -> Lost) around a point tracker, the predictive one
//! or the thesis's nearest neighbour ([`crate::tracking`]).

use mimikry_body::{Joint, JointMap, SegmentLengths};
use mimikry_protocol::TrackingState;
use nalgebra::Point3;

use super::{LabelConfig, LabelFrame, LabelledJoint, Labeller, Labels};
use crate::intersect::Intersections;
use crate::matching::{self, MatchFailure};
use crate::tracking::{self, Tracker};

/// A twoway point this far below the floor is no marker, metres.
const BELOW_FLOOR_M: f64 = 0.03;

/// Every joint of `pose`, if it has every one.
fn whole(pose: JointMap<Option<Point3<f64>>>) -> Option<JointMap<Point3<f64>>> {
    pose.complete()
}

/// How far the median of a pose's segment lengths over a saved
/// skeleton's may be from one for the pose to be of the skeleton's actor.
const SAME_ACTOR_SCALE: f64 = 0.04;
/// ... and the root mean square of its segments' differences from the
/// skeleton's, metres.
const SAME_ACTOR_RMS_M: f64 = 0.025;

/// Whether `pose` is of the actor `skeleton` was learned from: the median
/// of its segments' lengths over the skeleton's within [`SAME_ACTOR_SCALE`]
/// of one, and its segments within [`SAME_ACTOR_RMS_M`] of the skeleton's
/// (root mean square). The reacquisition's tolerance is per segment, and
/// alone it let another actor be tracked with the saved skeleton: a
/// shorter actor's points labelled as the skeleton has them (ring6, the
/// walk: RMS 28 to 29 mm at the right labels of a 1.61 m actor for a 1.75
/// m skeleton, median 0.92; 39.5 mm at wrong ones, median 0.98), where the
/// actor it was learned from gave 16 mm.
fn same_actor(skeleton: &SegmentLengths, pose: &JointMap<Point3<f64>>) -> bool {
    let lengths = SegmentLengths::from_pose(pose).lengths;
    let mut ratios: Vec<f64> = lengths
        .iter()
        .zip(skeleton.lengths)
        .map(|(l, saved)| l / saved)
        .collect();
    ratios.sort_by(f64::total_cmp);
    let mean_square_m2 = lengths
        .iter()
        .zip(skeleton.lengths)
        .map(|(l, saved)| (l - saved).powi(2))
        .sum::<f64>()
        / lengths.len() as f64;
    (ratios[ratios.len() / 2] - 1.0).abs() <= SAME_ACTOR_SCALE
        && mean_square_m2.sqrt() <= SAME_ACTOR_RMS_M
}

/// The threeway points and the twoway points above the floor: two rays of
/// mirrored markers (left and right foot, seen by two cameras) also meet in
/// the body's middle plane, some below the floor, where the lowest point
/// would pass for a foot.
fn with_twoway(three: &[Point3<f64>], intersections: &Intersections) -> Vec<Point3<f64>> {
    three
        .iter()
        .copied()
        .chain(
            intersections
                .twoway
                .iter()
                .map(|p| p.position_m)
                .filter(|p| p.z >= -BELOW_FLOOR_M),
        )
        .collect()
}

/// The labeller of the thesis's state machine (figure 5.13, plus Lost):
/// matching from the T-pose, then a point tracker ([`Tracker`]: the
/// predictive one or the thesis's nearest neighbour) with the learned
/// segment lengths, re-acquisition with them after a loss.
#[derive(Debug, Clone)]
pub struct TrackingLabeller {
    config: LabelConfig,
    state: TrackingState,
    tracker: Option<Tracker>,
    /// A skeleton learned before (another run's), not yet tracking: the
    /// labels are re-acquired with it from any pose.
    resumed: Option<SegmentLengths>,
    /// Skeletons learned from a T-pose so far.
    learned: u64,
    last: JointMap<Option<Point3<f64>>>,
    frame_period_s: f64,
}

impl TrackingLabeller {
    /// A labeller in the Idle state; frames come `frame_period_s` apart
    /// (the trackers' motion models work in seconds).
    pub fn new(config: LabelConfig, frame_period_s: f64) -> TrackingLabeller {
        TrackingLabeller {
            config,
            state: TrackingState::Idle,
            tracker: None,
            resumed: None,
            learned: 0,
            last: JointMap::splat(None),
            frame_period_s,
        }
    }

    /// Re-acquires the labels from `three` with the learned skeleton;
    /// returns which joints it measured.
    fn reacquire(&mut self, three: &[Point3<f64>]) -> Option<JointMap<bool>> {
        let tolerance = self.config.tracking.segment_tolerance_m;
        let t = self.tracker.as_mut()?;
        let pose = tracking::reacquire(three, t.skeleton(), tolerance)?;
        t.resume(pose);
        let mut measured = JointMap::splat(false);
        for j in Joint::ALL {
            if let Some(p) = pose[j] {
                self.last[j] = Some(p);
                measured[j] = true;
            }
        }
        Some(measured)
    }

    /// The T-pose in this frame's points: from threeway points, or, where
    /// those do not make a T-pose (a room of four cameras, where a marker
    /// is often seen by two), from threeway and twoway points together when
    /// the skeleton confirms the twoway ones: every twoway point used must
    /// sit on a segment as long as its twin's on the other side
    /// ([`matching::first_unconfirmed`]), which a chance meeting of two rays
    /// does not.
    fn match_tpose(
        &self,
        intersections: &Intersections,
        three: &[Point3<f64>],
    ) -> Result<JointMap<Point3<f64>>, MatchFailure> {
        let cfg = &self.config.matching;
        let failure = match matching::match_tpose(three, cfg) {
            Ok(ids) => return Ok(ids.map(|i| three[i])),
            // Say how many markers three cameras see, unless the stance
            // (what the actor can change at once) is the trouble.
            Err(f @ MatchFailure::Stance { .. }) => f,
            Err(_) if three.len() < 13 => MatchFailure::TooFewSeen {
                threeway: three.len() as u8,
            },
            Err(f) => f,
        };
        if intersections.twoway.is_empty() {
            return Err(failure);
        }
        let all = with_twoway(three, intersections);
        let Ok(ids) = matching::match_tpose(&all, cfg) else {
            return Err(failure);
        };
        let pose = ids.map(|i| all[i]);
        let twoway: JointMap<bool> = ids.map(|i| i >= three.len());
        match matching::first_unconfirmed(&pose, &twoway, self.config.tracking.segment_tolerance_m)
        {
            None => Ok(pose),
            Some(j) => Err(MatchFailure::Unconfirmed {
                joint: j.index() as u8,
            }),
        }
    }

    /// Tracking from `pose` with `skeleton`.
    fn start_tracking(&mut self, skeleton: SegmentLengths, pose: JointMap<Point3<f64>>) {
        self.tracker = Some(Tracker::new(
            self.config.tracking,
            skeleton,
            pose,
            self.frame_period_s,
        ));
        self.resumed = None;
        self.last = pose.map(Some);
        self.state = TrackingState::Tracking;
    }
}

impl Labeller for TrackingLabeller {
    fn label(&mut self, frame: &LabelFrame<'_>) -> Labels {
        let intersections = frame.intersections;
        let frame = frame.frame;
        let three: Vec<Point3<f64>> = intersections
            .threeway
            .iter()
            .map(|p| p.position_m)
            .collect();
        let mut measured = JointMap::splat(false);
        let mut match_failure = None;
        match self.state {
            TrackingState::Idle => {}
            TrackingState::Matching => match self.match_tpose(intersections, &three) {
                Ok(pose) => {
                    self.start_tracking(SegmentLengths::from_pose(&pose), pose);
                    self.learned += 1;
                    measured = JointMap::splat(true);
                }
                Err(f) => match_failure = Some(f),
            },
            TrackingState::Lost if self.tracker.is_none() => {
                if let Some(skeleton) = self.resumed {
                    let tolerance = self.config.tracking.segment_tolerance_m;
                    // Every joint as the saved skeleton has them (the
                    // tracker starts from a whole pose, as from a T-pose):
                    // from the threeway points, else with the twoway ones
                    // too (a walking actor's foot is often seen by two
                    // cameras only), and only of the actor it was learned
                    // from ([`same_actor`]); else a T-pose (another actor),
                    // matched and learned.
                    let reacquired = tracking::reacquire(&three, &skeleton, tolerance)
                        .and_then(whole)
                        .or_else(|| {
                            let all = with_twoway(&three, intersections);
                            tracking::reacquire(&all, &skeleton, tolerance).and_then(whole)
                        })
                        .filter(|pose| same_actor(&skeleton, pose));
                    if let Some(pose) = reacquired {
                        self.start_tracking(skeleton, pose);
                        measured = JointMap::splat(true);
                    } else if let Ok(pose) = self.match_tpose(intersections, &three) {
                        self.start_tracking(SegmentLengths::from_pose(&pose), pose);
                        self.learned += 1;
                        measured = JointMap::splat(true);
                    }
                }
            }
            TrackingState::Tracking => {
                if let Some(t) = &mut self.tracker {
                    let mut step = t.step(intersections);
                    // The nearest neighbour's second opinion twice a second
                    // (at 60 Hz): where every joint is seen and the skeleton
                    // fits another assignment, it wins (labels gone wrong
                    // while the actor was half out of view are put right).
                    // The predictive tracker corrects itself frame by frame
                    // and needs none (the studio's tests pass the same
                    // with and without it).
                    if matches!(t, Tracker::Nearest(_))
                        && frame.is_multiple_of(30)
                        && three.len() >= 13
                    {
                        let tolerance = self.config.tracking.segment_tolerance_m;
                        if let Some(pose) = tracking::reacquire(&three, t.skeleton(), tolerance)
                            && pose.values().all(Option::is_some)
                            && !t.agrees_with_pose(&pose)
                        {
                            t.resume(pose);
                            step.positions = *t.positions();
                            step.measured = JointMap::splat(true);
                        }
                    }
                    measured = step.measured;
                    for j in Joint::ALL {
                        if step.measured[j] || self.last[j].is_some() {
                            self.last[j] = Some(step.positions[j]);
                        }
                    }
                    if step.lost {
                        // Labels that went wrong are put right from this
                        // frame's points with the learned skeleton where it
                        // can be done at once, so tracking has no gap.
                        match self.reacquire(&three) {
                            Some(m) => measured = m,
                            None => self.state = TrackingState::Lost,
                        }
                    }
                }
            }
            TrackingState::Lost => {
                let tolerance = self.config.tracking.segment_tolerance_m;
                if let Some(m) = self.reacquire(&three) {
                    measured = m;
                    self.state = TrackingState::Tracking;
                } else if let (Ok(ids), Some(t)) = (
                    matching::match_tpose(&three, &self.config.matching),
                    &mut self.tracker,
                ) {
                    // A T-pose works as well, if it is the same actor.
                    let pose = ids.map(|i| three[i]);
                    if tracking::plausible(&pose.map(Some), t.skeleton(), tolerance) {
                        t.resume(pose.map(Some));
                        self.last = pose.map(Some);
                        measured = JointMap::splat(true);
                        self.state = TrackingState::Tracking;
                    }
                }
            }
        }
        Labels {
            joints: JointMap::from_fn(|j| LabelledJoint {
                position_m: self.last[j],
                measured: measured[j],
            }),
            state: self.state,
            match_failure,
        }
    }

    fn state(&self) -> TrackingState {
        self.state
    }

    fn start_matching(&mut self) {
        self.state = TrackingState::Matching;
        self.tracker = None;
        self.resumed = None;
    }

    /// Lost until one frame's threeway points, or its threeway and twoway
    /// points together, give all 13 joints as the skeleton has them
    /// ([`tracking::reacquire`]), then tracking without a T-pose. A T-pose
    /// meanwhile is matched and learned anew (another actor).
    fn resume_with_skeleton(&mut self, skeleton: SegmentLengths) {
        self.state = TrackingState::Lost;
        self.tracker = None;
        self.resumed = Some(skeleton);
        self.last = JointMap::splat(None);
    }

    fn set_idle(&mut self) {
        self.state = TrackingState::Idle;
    }

    /// The trackers follow the learned lengths' slow changes.
    fn skeleton(&self) -> Option<&SegmentLengths> {
        self.tracker.as_ref().map(Tracker::skeleton)
    }

    fn skeletons_learned(&self) -> u64 {
        self.learned
    }
}
