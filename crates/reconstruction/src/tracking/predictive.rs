//! The predictive tracker: every joint followed by a Kalman filter, each
//! frame's labels chosen as a whole.
//!
//! Per frame: every joint's filter predicts where it is and how sure it is
//! of that; a point (threeway or, less trusted, twoway) is a candidate for
//! a joint within `gate_sigmas` standard deviations of the prediction (at
//! least `min_gate_m`), scored by its squared Mahalanobis distance plus
//! the log-volume of a prediction wider than `REFERENCE_VAR_M2` (a joint
//! hidden for long explains any point, and must lose it to the sure joint
//! it belongs to); every
//! segment between two labelled joints is scored by its length against the
//! learned one (a hard limit at the segment tolerance); "not seen" costs as
//! much as a candidate at the gate. [`assign::solve`] picks the labels of
//! least total cost with each point used once, so a joint takes a point
//! only where no other joint explains it better and the skeleton agrees.
//! An assignment that gives a point without two rays of its own is solved
//! again without each suspect in turn ([`PredictiveTracker`]'s ghost
//! rule). An unseen joint's uncertainty grows frame by frame and it is
//! carried by its parent (a torso joint placed by the rest of the torso),
//! so a limb that reappears is found again from its segment to its parent.

mod hidden;

use nalgebra::{Point3, Vector3};

use super::assign::{self, JointOptions};
use super::bookkeeping::Bookkeeping;
use super::consistency::{self, SegmentTo};
use super::kalman::JointFilter;
use super::pose::{anatomical, segments_fit};
use super::torso::TorsoModel;
use super::{TrackConfig, TrackStep};
use crate::intersect::Point;
use mimikry_body::{Joint, JointMap, SEGMENTS, SegmentLengths};

/// Variance of a threeway point's position per axis, m^2 (about 1 mm).
const THREEWAY_VAR_M2: f64 = 1.0e-6;
/// Variance of a twoway point's position per axis, m^2 (about 3 mm).
const TWOWAY_VAR_M2: f64 = 9.0e-6;
/// Extra cost of a twoway point: two rays meet by chance more often than three.
const TWOWAY_COST: f64 = 4.0;
/// A prediction this sure (about 3 cm per axis, m^2: a fast hand's at
/// 100 Hz) or surer pays nothing for its spread.
const REFERENCE_VAR_M2: f64 = 1.0e-3;
/// Candidates kept per joint, the cheapest first.
const MAX_CANDIDATES: usize = 6;
/// An unseen joint's velocity is kept by this factor per frame.
const UNSEEN_VELOCITY_KEEP: f64 = 0.8;
/// Standard deviation of a bone's length about the learned one (markers on
/// skin), metres.
const RIGID_SEGMENT_SIGMA_M: f64 = 0.015;
/// A torso or thigh segment's standard deviation, as a fraction of its length.
const NON_RIGID_SIGMA_FRACTION: f64 = 0.15;
/// The spine's (chest to hip) hard limit, as a fraction of its length.
const SPINE_LIMIT_FRACTION: f64 = 0.5;

/// Variance per axis of a hidden torso joint's place from the rest of the
/// torso, m^2 (about 3 cm: the spine bends).
const TORSO_PLACE_VAR_M2: f64 = 9.0e-4;
/// Ghosts taken out of one frame's assignment at most.
const MAX_GHOSTS_REMOVED: usize = 3;
/// Suspected ghosts tried out per round (two points sharing a ray).
const MAX_SUSPECTS: usize = 2;

/// The assigned points that may be ghosts: a blob is one marker, so a ray
/// serves one point, and a point left with fewer than two rays of its own
/// once the other assigned points have theirs is either rays of other
/// markers meeting by chance or the real point a ghost took a ray from.
/// Those with the fewest rays of their own (at most `MAX_SUSPECTS`).
fn ghost_suspects(labels: &JointMap<Option<usize>>, points: &[&Point]) -> Vec<usize> {
    let assigned: Vec<usize> = labels.values().flatten().copied().collect();
    let own: Vec<(usize, usize)> = assigned
        .iter()
        .map(|&i| {
            let own = points[i]
                .rays
                .iter()
                .filter(|r| {
                    !assigned
                        .iter()
                        .any(|&other| other != i && points[other].rays.contains(r))
                })
                .count();
            (i, own)
        })
        .filter(|&(_, own)| own < 2)
        .collect();
    let fewest = own.iter().map(|o| o.1).min();
    own.iter()
        .filter(|o| Some(o.1) == fewest)
        .map(|o| o.0)
        .take(MAX_SUSPECTS)
        .collect()
}

fn is_end(j: Joint) -> bool {
    matches!(
        j,
        Joint::LeftHand | Joint::RightHand | Joint::LeftFoot | Joint::RightFoot
    )
}

/// Tracking state of the 13 joints.
#[derive(Debug, Clone)]
pub struct PredictiveTracker {
    config: TrackConfig,
    book: Bookkeeping,
    frame_period_s: f64,
    filters: JointMap<JointFilter>,
    torso: TorsoModel,
    /// Each joint's offset from its tree parent when both were last seen,
    /// metres.
    offset_from_parent_m: JointMap<Vector3<f64>>,
    /// The limbs' offsets in the torso's frame, for placing hidden joints.
    limbs: hidden::LimbOffsets,
}

impl PredictiveTracker {
    /// Starts tracking from a matched (or re-acquired) pose; frames come
    /// `frame_period_s` apart.
    pub fn new(
        config: TrackConfig,
        skeleton: SegmentLengths,
        pose: JointMap<Point3<f64>>,
        frame_period_s: f64,
    ) -> PredictiveTracker {
        PredictiveTracker {
            config,
            frame_period_s,
            filters: pose.map(JointFilter::new),
            torso: TorsoModel::new(&pose),
            offset_from_parent_m: JointMap::from_fn(|j| {
                j.parent()
                    .map_or(Vector3::zeros(), |parent| pose[j] - pose[parent])
            }),
            book: Bookkeeping::new(skeleton, pose),
            limbs: hidden::LimbOffsets::new(),
        }
    }

    /// Continues after re-acquisition, keeping the learned skeleton.
    pub fn resume(&mut self, pose: JointMap<Option<Point3<f64>>>) {
        self.book.resume(&pose);
        for (j, known) in pose.iter() {
            let at = known.unwrap_or(self.filters[j].position_m);
            self.filters[j].reset(at);
        }
        for j in Joint::ALL {
            if let (Some(p), Some(parent)) = (pose[j], j.parent())
                && let Some(at) = pose[parent]
            {
                self.offset_from_parent_m[j] = p - at;
            }
        }
    }

    /// The learned lengths.
    pub fn skeleton(&self) -> &SegmentLengths {
        &self.book.skeleton
    }

    /// Last measured positions.
    pub fn positions(&self) -> &JointMap<Point3<f64>> {
        &self.book.positions
    }

    fn accel_sigma(&self, j: Joint) -> f64 {
        if j.is_torso() {
            self.config.torso_accel_sigma_m_per_s2
        } else if is_end(j) {
            self.config.end_accel_sigma_m_per_s2
        } else {
            self.config.limb_accel_sigma_m_per_s2
        }
    }

    /// Joint `j`'s candidates among `points` (threeway first, then twoway
    /// from index `first_twoway`).
    fn options(
        &self,
        j: Joint,
        points: &[Point3<f64>],
        first_twoway: usize,
        excluded: &[bool],
    ) -> JointOptions {
        let gate2 = self.config.gate_sigmas.powi(2);
        let f = &self.filters[j];
        let mut candidates: Vec<(usize, f64)> = points
            .iter()
            .enumerate()
            .filter(|(i, _)| !excluded[*i])
            .filter_map(|(i, p)| {
                let twoway = i >= first_twoway;
                let var = if twoway {
                    TWOWAY_VAR_M2
                } else {
                    THREEWAY_VAR_M2
                };
                let m2 = f.mahalanobis2(p, var);
                let near = (p - f.position_m).norm() <= self.config.min_gate_m;
                if m2 > gate2 && !near {
                    return None;
                }
                if self.book.missing[j] > 0 && !anatomical(j, p, &self.book.positions) {
                    return None;
                }
                // A wide prediction explains any point as well as a narrow
                // one explains its own: the Gaussian's normalisation (its
                // log-volume above a 3 cm prediction's) makes the sure
                // joint win, bounded so a long-hidden joint can still
                // come back.
                let spread =
                    (1.5 * (f.innovation_var(var) / REFERENCE_VAR_M2).ln()).clamp(0.0, 0.5 * gate2);
                Some((
                    i,
                    m2.min(gate2) + spread + if twoway { TWOWAY_COST } else { 0.0 },
                ))
            })
            .collect();
        candidates.sort_by(|a, b| a.1.total_cmp(&b.1));
        candidates.truncate(MAX_CANDIDATES);
        JointOptions {
            candidates,
            miss_cost: gate2,
        }
    }

    /// How far segment `child`-parent of learned length `len_m` may stray:
    /// its standard deviation and its hard limit, metres. A bone's markers
    /// (upper arm, forearm, shank) keep their distance within the segment
    /// tolerance; the torso's and the thigh's change with the spine, the
    /// shoulder girdle and the hip (a shrug moves a shoulder 6 cm from the
    /// sternum, a crouch the knee 13 cm from the pelvis marker) and get
    /// three times it; the spine (chest to hip) bends most (a boxer's crouch
    /// brings the sternum 18 cm nearer the pelvis) and gets half its length.
    fn segment_spread(&self, child: Joint, len_m: f64, rigid: bool) -> (f64, f64) {
        let bone = rigid && !matches!(child, Joint::LeftShoulder | Joint::RightShoulder);
        if bone {
            (RIGID_SEGMENT_SIGMA_M, self.config.segment_tolerance_m)
        } else {
            let limit = 3.0 * self.config.segment_tolerance_m;
            (
                NON_RIGID_SIGMA_FRACTION * len_m,
                if child == Joint::Hip {
                    limit.max(SPINE_LIMIT_FRACTION * len_m)
                } else {
                    limit
                },
            )
        }
    }

    /// The cost of `child` at `child_point` under its tree parent at
    /// `parent_point`: the segment's length against the learned one.
    fn segment_cost(
        &self,
        points: &[Point3<f64>],
        child: Joint,
        child_point: Option<usize>,
        parent_point: Option<usize>,
    ) -> Option<f64> {
        let Some(c) = child_point else {
            return Some(0.0);
        };
        let parent = child.parent()?;
        let (len, rigid) = self.book.skeleton.length(child, parent)?;
        let (sigma, tol) = self.segment_spread(child, len, rigid);
        match parent_point {
            Some(p) => {
                let e = (points[c] - points[p]).norm() - len;
                (e.abs() <= tol).then(|| (e / sigma).powi(2))
            }
            None => {
                // The parent unseen: near its prediction, as loosely as the
                // prediction is unsure, but never so loosely that the
                // parent's own marker would fit (a foot does not take its
                // unseen knee's point).
                let f = &self.filters[parent];
                let slack = (self.config.gate_sigmas * f.innovation_var(0.0).sqrt())
                    .max(self.config.min_gate_m)
                    .min(0.5 * len);
                let e = (points[c] - f.position_m).norm() - len;
                (e.abs() <= tol + slack).then_some(0.0)
            }
        }
    }

    /// The least-cost labels of `points` with no ghost among them: while
    /// an assigned point lacks rays of its own, each suspect in turn is
    /// taken out and the frame solved again (up to `rounds` deep), and the
    /// cheapest answer wins, so of a real point and the ghost that shares
    /// its ray the one that fits the skeleton and the predictions keeps
    /// its label. Returns the labels and their cost.
    fn assign_without_ghosts(
        &self,
        all: &[&Point],
        points: &[Point3<f64>],
        first_twoway: usize,
        excluded: &mut Vec<bool>,
        rounds: usize,
    ) -> (JointMap<Option<usize>>, f64) {
        let options: JointMap<JointOptions> =
            JointMap::from_fn(|j| self.options(j, points, first_twoway, excluded));
        let solved = assign::solve(&options, |c, cp, pp| self.segment_cost(points, c, cp, pp));
        if rounds == 0 {
            return solved;
        }
        let mut best: Option<(JointMap<Option<usize>>, f64)> = None;
        for i in ghost_suspects(&solved.0, all) {
            excluded[i] = true;
            let answer =
                self.assign_without_ghosts(all, points, first_twoway, excluded, rounds - 1);
            excluded[i] = false;
            if best.as_ref().is_none_or(|b| answer.1 < b.1) {
                best = Some(answer);
            }
        }
        best.unwrap_or(solved)
    }

    /// Tracks one frame of intersections.
    pub fn step(&mut self, threeway: &[Point], twoway: &[Point]) -> TrackStep {
        let dt = self.frame_period_s;
        for j in Joint::ALL {
            let keep = if self.book.missing[j] == 0 {
                1.0
            } else {
                UNSEEN_VELOCITY_KEEP
            };
            let accel = self.accel_sigma(j);
            self.filters[j].predict(dt, accel, keep);
        }
        // A hidden limb joint moves with its parent (a knee with the hip, a
        // hand with its elbow), where it was last seen from it.
        for j in mimikry_body::POST_ORDER.iter().rev().copied() {
            if j.is_torso() || self.book.missing[j] == 0 {
                continue;
            }
            if let Some(parent) = j.parent() {
                let (at, v) = (
                    self.filters[parent].position_m,
                    self.filters[parent].velocity_m_per_s,
                );
                self.filters[j].follow(at + self.offset_from_parent_m[j], v);
            }
        }
        // A hidden torso joint goes where the rest of the torso puts it.
        let known: JointMap<Option<Point3<f64>>> = JointMap::from_fn(|j| {
            (self.book.missing[j] == 0).then_some(self.filters[j].position_m)
        });
        for j in Joint::ALL {
            if self.book.missing[j] > 0
                && let Some(at) = self.torso.place(j, &known)
            {
                self.filters[j].update(&at, TORSO_PLACE_VAR_M2);
            }
        }
        self.hold_hidden_to_segments();
        let all: Vec<&Point> = threeway.iter().chain(twoway).collect();
        let points: Vec<Point3<f64>> = all.iter().map(|p| p.position_m).collect();
        let first_twoway = threeway.len();
        let mut excluded = vec![false; points.len()];
        let (labels, _) = self.assign_without_ghosts(
            &all,
            &points,
            first_twoway,
            &mut excluded,
            MAX_GHOSTS_REMOVED,
        );
        let assigned: JointMap<Option<Point3<f64>>> = labels.map(|l| l.map(|i| points[i]));
        let mut measured = JointMap::splat(false);
        for j in Joint::ALL {
            match assigned[j] {
                Some(p) => {
                    let var = if labels[j].is_some_and(|i| i >= first_twoway) {
                        TWOWAY_VAR_M2
                    } else {
                        THREEWAY_VAR_M2
                    };
                    self.filters[j].update(&p, var);
                    self.book.seen(j, p);
                    measured[j] = true;
                    if let Some(parent) = j.parent()
                        && assigned[parent].is_some()
                    {
                        self.offset_from_parent_m[j] = p - self.filters[parent].position_m;
                    }
                }
                None => self.book.missing[j] += 1,
            }
        }
        let pose: JointMap<Option<Point3<f64>>> =
            JointMap::from_fn(|j| measured[j].then_some(self.book.positions[j]));
        let plausible = segments_fit(
            &pose,
            &self.book.skeleton,
            2.0 * self.config.segment_tolerance_m,
        );
        if plausible {
            self.torso.observe(&pose);
        }
        self.book.end_frame(&measured, plausible);
        TrackStep {
            positions: self.placed_by_body(&measured),
            measured,
            lost: self.book.lost(self.config.lost_after_frames),
        }
    }

    /// Moves each hidden joint's prediction to where its learned segments
    /// to the seen joints around it put it ([`consistency::refine`]), so a
    /// drifted estimate (a hip placed from a hunched torso) does not keep
    /// the joint's own marker out of its gate when it is seen again. Uses
    /// the seen joints' predictions; a joint with fewer than two seen
    /// neighbours keeps its prediction.
    fn hold_hidden_to_segments(&mut self) {
        for j in Joint::ALL {
            if self.book.missing[j] == 0 {
                continue;
            }
            let segments: Vec<SegmentTo> = SEGMENTS
                .iter()
                .zip(self.book.skeleton.lengths)
                .filter_map(|(s, len)| {
                    let (a, b, rigid) = (s.a, s.b, s.rigid);
                    let other = if a == j {
                        b
                    } else if b == j {
                        a
                    } else {
                        return None;
                    };
                    if self.book.missing[other] > 0 {
                        return None;
                    }
                    let child = if a.parent() == Some(b) { a } else { b };
                    let (sigma, _) = self.segment_spread(child, len, rigid);
                    Some(SegmentTo {
                        at_m: self.filters[other].position_m,
                        length_m: len,
                        sigma_m: sigma,
                    })
                })
                .collect();
            if segments.len() < 2 {
                continue;
            }
            // The prediction weighed by its own spread: a joint just hidden
            // stays where its motion puts it, a long-hidden one (whose
            // spread has grown) goes where the skeleton puts it. (Trusting
            // the prediction less, a spread of at least 2 to 8 cm, was
            // measured on the boxing clip: 79.6 to 92.5 % right at 100 Hz,
            // 95.1 to 98.8 % at 60 Hz, no steadier than this.)
            let prior_sigma = self.filters[j].innovation_var(0.0).sqrt();
            let at = consistency::refine(self.filters[j].position_m, prior_sigma, &segments);
            let v = self.filters[j].velocity_m_per_s;
            self.filters[j].follow(at, v);
        }
    }
}
