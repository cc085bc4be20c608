//! Temporal alignment: free-running cameras see the actor at different
//! instants (each its own phase, and with a rolling shutter each row its
//! own instant); intersecting their rays as if simultaneous costs tens of
//! millimetres on fast motion. The [`Aligner`] keeps each camera's last
//! frames, follows every blob from frame to frame in the camera's own view
//! (2D tracks: its ray direction, the camera centre fixed) and brings each
//! ray to the requested instant: interpolated between the two frames that
//! bracket it, or extrapolated from the last two when the next frame is not
//! there yet. A ray's instant is its row's mid-exposure:
//! `start + row / height * readout + exposure / 2`.
//!
//! A parabola through the frame before as well (following the blob's
//! acceleration, the straight line's T^2 / 8 error) was measured on
//! `tests/time_alignment.rs`'s scenes and left out: accurate mode's max
//! went down on the walk (60 Hz 7.2 -> 5.2 mm, 40 Hz 14.6 -> 10.8) but up
//! on the CMU take (6.1 -> 7.8, 10.8 -> 12.8), its RMS up on the slow
//! motions (0.43 -> 0.48 mm: a parabola carries more of the pixel noise),
//! p99 unchanged (1.68 to 1.71 mm on the walk and the CMU take, whose
//! triggered floor is 1.37 to 1.48). Used only where it bends the line by
//! more than the noise (6e-4 rad), the slow motions were unchanged and the
//! maxima the same (walk 5.8 and 10.8 mm, CMU 7.8 and 12.8).
//!
//! Accurate mode asks for an instant every camera has a frame after
//! (waiting up to one camera frame); low-latency mode asks for the newest
//! instant and extrapolates. A blob seen in one frame only, or whose
//! successor is ambiguous, is left out: an unaligned ray is worse than
//! none. Pure: frames and instants are arguments; times are seconds on one
//! clock (the beholder's, after the spotters' clock offsets are applied).

use std::collections::{BTreeMap, VecDeque};

use nalgebra::{Point3, Unit, Vector3};

use crate::RayObs;

/// One camera frame's rays, with what times them.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedRays {
    /// The spotter.
    pub spotter_id: u16,
    /// When its first row started exposing, seconds.
    pub start_s: f64,
    /// Exposure of a row, seconds.
    pub exposure_s: f64,
    /// Rolling-shutter readout (last row's start after the first's),
    /// seconds; 0 for a global shutter.
    pub readout_s: f64,
    /// Rows of the image.
    pub height_px: u32,
    /// The camera centre, world metres.
    pub origin_m: Point3<f64>,
    /// Each ray: its unit direction and the row it was seen on (distorted
    /// pixels).
    pub rays: Vec<(Unit<Vector3<f64>>, f64)>,
}

impl TimedRays {
    fn time_of(&self, row: f64) -> f64 {
        let h = f64::from(self.height_px.max(1));
        self.start_s + row.clamp(0.0, h) / h * self.readout_s + self.exposure_s / 2.0
    }
}

/// How the aligner follows blobs and how far it reaches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignConfig {
    /// A blob's largest angular speed in a camera's view, radians per
    /// second (8 rad/s: a hand at 10 m/s, 1.25 m from the camera).
    pub max_angular_speed_rad_s: f64,
    /// A successor must be this many times nearer than the next
    /// candidate to count (else the blob is ambiguous and left out).
    pub ambiguity_ratio: f64,
    /// Furthest extrapolation, in frame intervals beyond a blob's instant
    /// in the newest frame. Low latency needs about 2: the newest complete
    /// frame's first rows were seen up to a frame interval plus the
    /// readout before it is complete.
    pub max_extrapolation: f64,
    /// Frames a blob's straight line is fitted through to extrapolate (2:
    /// through the last two). A least-squares line through three carries
    /// less noise but more of the blob's acceleration: on the built-in
    /// motions at 60 Hz it gave RMS 1.0 to 2.9 mm and p99 2.0 to 9.3 mm
    /// against 1.3 to 2.3 and 2.7 to 5.8 mm through two.
    pub extrapolation_frames: usize,
    /// A ray seen within this long of the instant asked for is taken as it
    /// is, even without a frame before it, seconds (a triggered camera's
    /// rays at the trigger's instant; a new blob close to the instant).
    pub exact_within_s: f64,
}

impl Default for AlignConfig {
    /// 8 rad/s, twice as near, 2.5 frame intervals, through the last two
    /// frames, 0.2 ms taken as exact (2 mm at 10 m/s).
    fn default() -> Self {
        AlignConfig {
            max_angular_speed_rad_s: 8.0,
            ambiguity_ratio: 2.0,
            max_extrapolation: 2.5,
            extrapolation_frames: 2,
            exact_within_s: 0.0002,
        }
    }
}

/// Frames kept per camera.
const KEPT: usize = 4;

#[derive(Debug, Clone)]
struct Camera {
    frames: VecDeque<TimedRays>,
    /// `links[i][j]`: the successor in frame i + 1 of ray j of frame i.
    links: VecDeque<Vec<Option<usize>>>,
}

/// Brings every camera's rays to one instant.
#[derive(Debug, Clone, Default)]
pub struct Aligner {
    config: AlignConfig,
    cameras: BTreeMap<u16, Camera>,
}

impl Aligner {
    /// An aligner with no frames.
    pub fn new(config: AlignConfig) -> Aligner {
        Aligner {
            config,
            cameras: BTreeMap::new(),
        }
    }

    /// A new frame of one camera (frames of a camera come in order; an
    /// older or repeated one is ignored and `false` returned).
    pub fn push(&mut self, frame: TimedRays) -> bool {
        let cam = self.cameras.entry(frame.spotter_id).or_insert(Camera {
            frames: VecDeque::new(),
            links: VecDeque::new(),
        });
        if cam
            .frames
            .back()
            .is_some_and(|l| l.start_s >= frame.start_s)
        {
            return false;
        }
        if let Some(last) = cam.frames.back() {
            let before = cam
                .links
                .back()
                .map(|l| (&cam.frames[cam.frames.len() - 2], l));
            let links = link(&self.config, before, last, &frame);
            cam.links.push_back(links);
        }
        cam.frames.push_back(frame);
        while cam.frames.len() > KEPT {
            cam.frames.pop_front();
            cam.links.pop_front();
        }
        true
    }

    /// Forgets a camera (offline).
    pub fn forget(&mut self, spotter_id: u16) {
        self.cameras.remove(&spotter_id);
    }

    /// Each camera's newest frame: when its first row was seen
    /// (mid-exposure), seconds.
    pub fn newest_first_rows(&self) -> impl Iterator<Item = (u16, f64)> + '_ {
        self.cameras
            .iter()
            .filter_map(|(id, c)| c.frames.back().map(|f| (*id, f.time_of(0.0))))
    }

    /// Every camera's rays brought to instant `t_s`.
    pub fn rays_at(&self, t_s: f64) -> Vec<RayObs> {
        let mut out = Vec::new();
        for (id, cam) in &self.cameras {
            let n = cam.frames.len();
            let Some(newest) = cam.frames.back() else {
                continue;
            };
            let interval = if n >= 2 {
                newest.start_s - cam.frames[n - 2].start_s
            } else {
                f64::INFINITY
            };
            // Follow each blob of the newest frame back through its
            // earlier frames: (instant, direction), newest first.
            for (j, (dir, row)) in newest.rays.iter().enumerate() {
                let mut chain = vec![(newest.time_of(*row), *dir)];
                let (mut fi, mut ji) = (n - 1, j);
                while fi > 0 {
                    let Some(prev) = predecessor(&cam.links[fi - 1], ji) else {
                        break;
                    };
                    let f = &cam.frames[fi - 1];
                    let (d, r) = f.rays[prev];
                    chain.push((f.time_of(r), d));
                    (fi, ji) = (fi - 1, prev);
                }
                let aligned = if (t_s - chain[0].0).abs() <= self.config.exact_within_s {
                    Some(chain[0].1)
                } else if chain.len() < 2 {
                    None
                } else if t_s >= chain[0].0 {
                    let beyond = (t_s - chain[0].0) / interval.max(1e-9);
                    let k = self.config.extrapolation_frames.clamp(2, chain.len());
                    (beyond <= self.config.max_extrapolation).then(|| fit_line(&chain[..k], t_s))
                } else {
                    chain.windows(2).find(|w| w[1].0 <= t_s).map(|w| {
                        let (later, earlier) = (w[0], w[1]);
                        let f = (t_s - earlier.0) / (later.0 - earlier.0).max(1e-9);
                        along(&earlier.1, &later.1, f)
                    })
                };
                if let Some(direction) = aligned {
                    out.push(RayObs {
                        spotter_id: *id,
                        origin_m: newest.origin_m,
                        direction,
                    });
                }
            }
        }
        out
    }
}

/// The direction at `t_s` of the least-squares straight line (in the image
/// plane facing the newest direction, against time) through `points`,
/// newest first: beyond the newest point, a line through several frames
/// carries less of their noise than one through the last two.
fn fit_line(points: &[(f64, Unit<Vector3<f64>>)], t_s: f64) -> Unit<Vector3<f64>> {
    let facing = points[0].1;
    let n = points.len() as f64;
    let mean_t = points.iter().map(|p| p.0).sum::<f64>() / n;
    let plane: Vec<Vector3<f64>> = points
        .iter()
        .map(|(_, d)| d.into_inner() / d.dot(&facing).max(1e-6))
        .collect();
    let mean_p = plane.iter().sum::<Vector3<f64>>() / n;
    let (mut stt, mut stp) = (0.0, Vector3::zeros());
    for ((t, _), p) in points.iter().zip(&plane) {
        stt += (t - mean_t) * (t - mean_t);
        stp += (p - mean_p) * (t - mean_t);
    }
    let slope = if stt > 0.0 {
        stp / stt
    } else {
        Vector3::zeros()
    };
    Unit::new_normalize(mean_p + slope * (t_s - mean_t))
}

/// The direction a fraction `w` of the way from `a` to `b` (beyond `b`
/// for `w > 1`), straight in the image plane facing `b` (gnomonic
/// projection), as a blob moving steadily across a camera's view goes.
fn along(a: &Unit<Vector3<f64>>, b: &Unit<Vector3<f64>>, w: f64) -> Unit<Vector3<f64>> {
    let pa = a.into_inner() / a.dot(b).max(1e-6);
    let pb = b.into_inner();
    Unit::new_normalize(pa + (pb - pa) * w)
}

fn predecessor(links: &[Option<usize>], j: usize) -> Option<usize> {
    links.iter().position(|l| *l == Some(j))
}

/// The successor in `next` of each ray of `last`: the nearest ray to where
/// it is predicted (moving on as it came from `before`, if it did), within
/// the angular speed limit, unambiguous, and mutual.
fn link(
    config: &AlignConfig,
    before: Option<(&TimedRays, &Vec<Option<usize>>)>,
    last: &TimedRays,
    next: &TimedRays,
) -> Vec<Option<usize>> {
    let dt = (next.start_s - last.start_s).max(1e-6);
    let gate = config.max_angular_speed_rad_s * dt;
    let predicted: Vec<Vector3<f64>> = last
        .rays
        .iter()
        .enumerate()
        .map(|(j, (d, _))| {
            let from = before
                .and_then(|(f, links)| predecessor(links, j).map(|p| f.rays[p].0.into_inner()));
            match from {
                // Constant angular velocity over equal intervals.
                Some(p) => (d.into_inner() * 2.0 - p).normalize(),
                None => d.into_inner(),
            }
        })
        .collect();
    let angle = |a: &Vector3<f64>, b: &Vector3<f64>| a.dot(b).clamp(-1.0, 1.0).acos();
    let nearest = |from: &Vector3<f64>, among: &mut dyn Iterator<Item = Vector3<f64>>| {
        let mut best = (f64::INFINITY, usize::MAX);
        let mut second = f64::INFINITY;
        for (i, v) in among.enumerate() {
            let a = angle(from, &v);
            if a < best.0 {
                second = best.0;
                best = (a, i);
            } else if a < second {
                second = a;
            }
        }
        (best.1, best.0, second)
    };
    let forward: Vec<Option<usize>> = predicted
        .iter()
        .map(|p| {
            let (i, a, second) = nearest(p, &mut next.rays.iter().map(|(d, _)| d.into_inner()));
            (i != usize::MAX && a <= gate && second >= a * config.ambiguity_ratio).then_some(i)
        })
        .collect();
    // Mutual: the successor's nearest predicted ray is this one.
    forward
        .iter()
        .enumerate()
        .map(|(j, s)| {
            let i = (*s)?;
            let target = next.rays[i].0.into_inner();
            let (back, _, _) = nearest(&target, &mut predicted.iter().copied());
            (back == j).then_some(i)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A camera at the origin looking along +z, seeing blobs `(x at 0 s,
    /// speed in x per second, row)` moving steadily in its image plane z = 1.
    fn frame(start_s: f64, readout_s: f64, blobs: &[(f64, f64, f64)]) -> TimedRays {
        TimedRays {
            spotter_id: 1,
            start_s,
            exposure_s: 0.0,
            readout_s,
            height_px: 1000,
            origin_m: Point3::origin(),
            rays: blobs
                .iter()
                .map(|&(x0, speed, row)| {
                    let t = start_s + row / 1000.0 * readout_s;
                    (
                        Unit::new_normalize(Vector3::new(x0 + speed * t, 0.0, 1.0)),
                        row,
                    )
                })
                .collect(),
        }
    }

    fn x_of(r: &RayObs) -> f64 {
        r.direction.x / r.direction.z
    }

    #[test]
    fn interpolates_and_extrapolates_each_blob_at_its_row_time() {
        let mut a = Aligner::new(AlignConfig::default());
        let blobs = [(0.0, 0.5, 100.0), (0.3, -0.4, 900.0)];
        for k in 0..3 {
            assert!(a.push(frame(f64::from(k) * 0.02, 0.016, &blobs)));
        }
        // Between frames 1 and 2, and beyond frame 2.
        for t in [0.031, 0.047, 0.055] {
            let mut rays = a.rays_at(t);
            rays.sort_by(|p, q| x_of(p).total_cmp(&x_of(q)));
            assert_eq!(rays.len(), 2, "{t}");
            let mut want = [0.0 + 0.5 * t, 0.3 - 0.4 * t];
            want.sort_by(f64::total_cmp);
            for (r, w) in rays.iter().zip(want) {
                assert!((x_of(r) - w).abs() < 1e-5, "{t}: {} {w}", x_of(r));
            }
        }
        // Too far ahead: nothing.
        assert!(a.rays_at(0.2).is_empty());
        // An old frame is refused.
        assert!(!a.push(frame(0.02, 0.016, &blobs)));
    }

    #[test]
    fn a_blob_without_a_clear_successor_is_left_out() {
        let mut a = Aligner::new(AlignConfig::default());
        a.push(frame(0.0, 0.0, &[(0.0, 0.0, 500.0)]));
        // Two candidates equally near: ambiguous.
        a.push(frame(0.02, 0.0, &[(0.01, 0.0, 500.0), (-0.01, 0.0, 500.0)]));
        assert!(a.rays_at(0.01).is_empty());
        // One far beyond what a blob can move in 20 ms: no successor.
        let mut b = Aligner::new(AlignConfig::default());
        b.push(frame(0.0, 0.0, &[(0.0, 0.0, 500.0)]));
        b.push(frame(0.02, 0.0, &[(0.5, 0.0, 500.0)]));
        assert!(b.rays_at(0.01).is_empty());
    }

    #[test]
    fn crossing_blobs_keep_their_identity_by_their_motion() {
        let mut a = Aligner::new(AlignConfig::default());
        // Two blobs crossing: nearest neighbour alone would swap them at
        // the crossing; the constant-velocity prediction does not.
        // They cross at 25 ms, between the frames at 20 and 30 ms.
        let blobs = [(-0.025, 1.0, 500.0), (0.025, -1.0, 500.0)];
        for k in 0..4 {
            a.push(frame(f64::from(k) * 0.01, 0.0, &blobs));
        }
        // Swapped, each would stay at +-5 mrad; followed, they are at
        // +-3 mrad at 28 ms.
        let mut rays = a.rays_at(0.028);
        rays.sort_by(|p, q| x_of(p).total_cmp(&x_of(q)));
        assert_eq!(rays.len(), 2);
        assert!((x_of(&rays[0]) + 0.003).abs() < 1e-6, "{}", x_of(&rays[0]));
        assert!((x_of(&rays[1]) - 0.003).abs() < 1e-6, "{}", x_of(&rays[1]));
    }
}
