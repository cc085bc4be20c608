//! Continuous calibration: while the actor is tracked, each camera's rays
//! are held against the markers the tracking puts in the world. A camera
//! that was knocked or drifts sends rays that pass its markers by more
//! than noise. Past [`WatchOptions::refine_residual_mm`] (the median
//! distance over the last window) the watch collects its rays matched to
//! the tracked markers and solves the rigid correction that brings them
//! back ([`resolve`]), which the caller then applies to every ray that
//! camera sends, without the capture stopping; past
//! [`WatchOptions::moved_residual_mm`] the camera counts as moved (a
//! knock) and the caller leaves its rays out until it is re-solved. A
//! camera knocked by degrees sends rays that pass every marker by more
//! than a knock's reach: over [`WatchOptions::lost_window_s`], if in
//! under a tenth of its frames with rays two of them met a marker within
//! three times the moved residual while the other cameras' do in most,
//! and the markers cannot re-solve it (too few of its rays within the
//! gate, or a re-solve failed), it is lost (a [`WatchEvent::Lost`], held
//! for moved): its pose must be estimated again; it is found when its
//! rays meet the markers again.
//!
//! Pure: the time and the frame's rays and markers are arguments; events
//! come back.

mod camera;
mod resolve;

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use camera::{Camera, nearest_marker};
use resolve::{View, solve_correction};

/// How the watch decides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WatchOptions {
    /// Watch at all.
    pub enabled: bool,
    /// The window a camera's residual is the median over, seconds.
    pub window_s: f64,
    /// A camera whose median residual (marker to ray, perpendicular) over
    /// the window passes this is refined (its rays still used),
    /// millimetres.
    pub refine_residual_mm: f64,
    /// ... and past this it has moved (its rays left out until it is
    /// re-solved), millimetres.
    pub moved_residual_mm: f64,
    /// Rays farther than this from every tracked marker are not matched
    /// to one (a ghost, an untracked marker), millimetres.
    pub match_gate_mm: f64,
    /// Matched rays a moved camera's correction is solved from.
    pub resolve_rays: usize,
    /// Fewest matched rays in the window for a verdict.
    pub min_rays: usize,
    /// The window over which a camera whose rays meet no tracked marker
    /// counts as lost, seconds.
    pub lost_window_s: f64,
}

impl Default for WatchOptions {
    /// On; a quarter of a second; refined past 1 mm, moved past 3 mm
    /// (a settled camera's median is 0.4 to 0.6 mm in the studio at
    /// 0.2 px noise); a 100 mm gate; 600 rays (1 s of a camera seeing
    /// ten markers at 60 Hz); 30 rays.
    fn default() -> Self {
        WatchOptions {
            enabled: true,
            window_s: 0.25,
            refine_residual_mm: 1.0,
            moved_residual_mm: 3.0,
            match_gate_mm: 100.0,
            resolve_rays: 600,
            min_rays: 30,
            lost_window_s: 1.0,
        }
    }
}

/// One ray as a spotter sent it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentRay {
    /// The spotter.
    pub spotter_id: u16,
    /// Camera centre of the spotter's pose, world metres.
    pub origin_m: Point3<f64>,
    /// Unit direction, world frame.
    pub direction: Vector3<f64>,
}

/// What the watch found.
#[derive(Debug, Clone, PartialEq)]
pub enum WatchEvent {
    /// A camera's rays no longer meet the tracked markers.
    Moved {
        /// The spotter.
        spotter_id: u16,
        /// Its median residual over the window, millimetres.
        residual_mm: f64,
    },
    /// A camera's rays pass the tracked markers by more than noise, not
    /// yet by a move's: it is refined from them while they are used.
    Drifting {
        /// The spotter.
        spotter_id: u16,
        /// Its median residual over the window, millimetres.
        residual_mm: f64,
    },
    /// A moved camera's correction was solved and is applied from now on.
    Resolved {
        /// The spotter.
        spotter_id: u16,
        /// The correction's rotation, degrees.
        rotation_deg: f64,
        /// How far the correction moves the camera's centre, millimetres.
        shift_mm: f64,
        /// The RMS residual of the matched rays under it, millimetres.
        residual_mm: f64,
        /// Matched rays it was solved from (after outliers went).
        rays: usize,
    },
    /// A moved camera's correction could not be solved; its rays are
    /// collected anew.
    ResolveFailed {
        /// The spotter.
        spotter_id: u16,
        /// Why.
        reason: String,
    },
    /// A camera's rays meet none of the tracked markers (knocked by
    /// degrees, beyond the matching gate): held for moved until its pose is
    /// estimated again or its rays meet the markers again.
    Lost {
        /// The spotter.
        spotter_id: u16,
        /// Of its frames with rays in the window, the share in which two
        /// of its rays passed a marker within three times the moved residual.
        matched_share: f64,
    },
    /// A lost camera's rays meet the tracked markers again.
    Found {
        /// The spotter.
        spotter_id: u16,
    },
    /// The spotter sends from another pose (estimated again): its
    /// correction is dropped and it is watched afresh.
    PoseChanged {
        /// The spotter.
        spotter_id: u16,
    },
}

/// One camera's state, for the Status.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraWatch {
    /// Median residual over the window, millimetres (`None`: too few
    /// matched rays).
    pub residual_mm: Option<f64>,
    /// Moved and not yet re-solved.
    pub moved: bool,
    /// The correction applied: rotation, degrees.
    pub rotation_deg: f64,
    /// The correction applied: shift of the camera's centre, millimetres.
    pub shift_mm: f64,
    /// Corrections solved since the spotter's pose was set.
    pub resolved: u32,
}

/// Every camera's watch.
#[derive(Debug, Clone)]
pub struct Watch {
    options: WatchOptions,
    cameras: BTreeMap<u16, Camera>,
}

impl Watch {
    /// A watch that knows no camera yet.
    pub fn new(options: WatchOptions) -> Watch {
        Watch {
            options,
            cameras: BTreeMap::new(),
        }
    }

    /// Its options.
    pub fn options(&self) -> &WatchOptions {
        &self.options
    }

    /// The correction applied to `spotter_id`'s rays, if it was re-solved.
    pub fn correction(&self, spotter_id: u16) -> Option<&Isometry3<f64>> {
        self.cameras
            .get(&spotter_id)
            .filter(|c| c.resolved > 0)
            .map(|c| &c.correction)
    }

    /// Whether `spotter_id`'s camera is held for moved (not yet re-solved).
    pub fn moved(&self, spotter_id: u16) -> bool {
        self.cameras.get(&spotter_id).is_some_and(|c| c.moved)
    }

    /// `ray` with its camera's correction applied: (origin, unit direction).
    pub fn corrected(&self, ray: &SentRay) -> (Point3<f64>, Vector3<f64>) {
        match self.correction(ray.spotter_id) {
            Some(c) => (c * ray.origin_m, c.rotation * ray.direction),
            None => (ray.origin_m, ray.direction),
        }
    }

    /// Each camera's state.
    pub fn cameras(&self) -> impl Iterator<Item = (u16, CameraWatch)> + '_ {
        let min_rays = self.options.min_rays;
        self.cameras
            .iter()
            .map(move |(&id, c)| (id, c.summary(min_rays)))
    }

    /// Forgets a spotter (gone offline): it is watched afresh when back.
    pub fn forget(&mut self, spotter_id: u16) {
        self.cameras.remove(&spotter_id);
    }

    /// One tracked frame at `at_s` (seconds, any origin): the rays as the
    /// spotters sent them and the markers the tracking measured.
    pub fn observe(
        &mut self,
        at_s: f64,
        rays: &[SentRay],
        markers: &[Point3<f64>],
    ) -> Vec<WatchEvent> {
        let mut events = Vec::new();
        if !self.options.enabled {
            return events;
        }
        let gate_m = self.options.match_gate_mm * 1e-3;
        // Per camera this frame: its rays that met a marker within noise
        // and a knock's reach (three times the moved residual).
        let mut this_frame: BTreeMap<u16, u32> = BTreeMap::new();
        let close_m = 3.0 * self.options.moved_residual_mm * 1e-3;
        for ray in rays {
            let camera = self
                .cameras
                .entry(ray.spotter_id)
                .or_insert_with(|| Camera::new(ray.origin_m));
            if (camera.sent_origin_m - ray.origin_m).norm() > 1e-3 {
                *camera = Camera::new(ray.origin_m);
                events.push(WatchEvent::PoseChanged {
                    spotter_id: ray.spotter_id,
                });
            }
            let met = this_frame.entry(ray.spotter_id).or_insert(0);
            let Some((i, e)) = nearest_marker(&camera.correction, ray, markers, gate_m) else {
                continue;
            };
            *met += u32::from(e <= close_m);
            camera.window.push_back((at_s, e));
            if camera.collecting {
                camera.collected.push(View {
                    marker_m: markers[i],
                    origin_m: ray.origin_m,
                    direction: ray.direction,
                });
            }
        }
        let options = self.options;
        // Too few markers tracked to tell a lost camera from an actor
        // half out of its view.
        let judge_lost = markers.len() >= 6;
        for (&spotter_id, camera) in &mut self.cameras {
            // A frame meets the markers when two of its rays do.
            if let Some(met) = this_frame.get(&spotter_id) {
                camera.frames.push_back((at_s, *met >= 2));
            }
            while camera
                .frames
                .front()
                .is_some_and(|(t, _)| *t < at_s - options.lost_window_s)
            {
                camera.frames.pop_front();
            }
        }
        // The others must meet their markers: else the tracking, not the
        // camera, is off.
        let shares: Vec<(u16, usize, f64)> = self
            .cameras
            .iter()
            .map(|(&id, c)| {
                let (n, share) = c.met_share();
                (id, n, share)
            })
            .collect();
        let enough = |n: usize| n as f64 >= options.lost_window_s * 20.0;
        for (&spotter_id, camera) in &mut self.cameras {
            let (n, share) = camera.met_share();
            let others_fine = shares
                .iter()
                .filter(|(id, n, _)| *id != spotter_id && enough(*n))
                .all(|(_, _, s)| *s >= 0.8)
                && shares
                    .iter()
                    .any(|(id, n, _)| *id != spotter_id && enough(*n));
            // Lost only where the markers cannot re-solve it: too few of its
            // rays within the gate, or a re-solve from them failed.
            let unsolvable = camera.window.len() < options.min_rays || camera.failed > 0;
            if judge_lost && !camera.lost && enough(n) && share < 0.1 && others_fine && unsolvable {
                camera.lost = true;
                camera.moved = true;
                camera.collecting = false;
                camera.collected.clear();
                events.push(WatchEvent::Lost {
                    spotter_id,
                    matched_share: share,
                });
            } else if camera.lost && enough(n) && share >= 0.5 {
                camera.lost = false;
                camera.moved = false;
                camera.failed = 0;
                camera.window.clear();
                events.push(WatchEvent::Found { spotter_id });
            }
            if camera.lost {
                continue;
            }
            while camera
                .window
                .front()
                .is_some_and(|(t, _)| *t < at_s - options.window_s)
            {
                camera.window.pop_front();
            }
            let median_m = camera.median_m(options.min_rays);
            let past = |mm: f64| median_m.is_some_and(|m| m > mm * 1e-3);
            if !camera.moved && past(options.moved_residual_mm) {
                camera.moved = true;
                camera.collecting = true;
                events.push(WatchEvent::Moved {
                    spotter_id,
                    residual_mm: median_m.unwrap_or_default() * 1e3,
                });
            } else if !camera.collecting && past(options.refine_residual_mm) {
                camera.collecting = true;
                events.push(WatchEvent::Drifting {
                    spotter_id,
                    residual_mm: median_m.unwrap_or_default() * 1e3,
                });
            }
            if camera.collecting && camera.collected.len() >= options.resolve_rays {
                events.push(resolve_camera(spotter_id, camera, &options));
            }
        }
        events
    }
}

/// Solves a moved camera's correction from its collected rays: once from
/// its present correction with every matched ray, then again without the
/// rays left farther than the threshold (matched to the wrong marker).
fn resolve_camera(spotter_id: u16, camera: &mut Camera, options: &WatchOptions) -> WatchEvent {
    let views = std::mem::take(&mut camera.collected);
    let threshold_m = options.moved_residual_mm * 1e-3;
    let solved =
        solve_correction(&views, &camera.correction, threshold_m / 2.0).and_then(|first| {
            let kept: Vec<View> = views
                .iter()
                .zip(&first.residuals_m)
                .filter(|(_, r)| **r <= threshold_m)
                .map(|(v, _)| *v)
                .collect();
            let again = solve_correction(&kept, &first.correction, threshold_m / 2.0)?;
            Ok((again, kept.len()))
        });
    let (solved, kept) = match solved {
        Ok(s) => s,
        Err(e) => {
            camera.failed += 1;
            return WatchEvent::ResolveFailed {
                spotter_id,
                reason: e.to_string(),
            };
        }
    };
    let rms_m = (solved.residuals_m.iter().map(|r| r * r).sum::<f64>()
        / solved.residuals_m.len().max(1) as f64)
        .sqrt();
    if kept * 2 < views.len() || rms_m > threshold_m / 2.0 {
        camera.failed += 1;
        return WatchEvent::ResolveFailed {
            spotter_id,
            reason: format!(
                "{kept} of {} matched rays agree, RMS {:.2} mm after the solve (the camera may still be moving)",
                views.len(),
                rms_m * 1e3
            ),
        };
    }
    camera.correction = solved.correction;
    camera.collecting = false;
    camera.moved = false;
    camera.window.clear();
    camera.frames.clear();
    camera.failed = 0;
    camera.resolved += 1;
    let summary = camera.summary(options.min_rays);
    WatchEvent::Resolved {
        spotter_id,
        rotation_deg: summary.rotation_deg,
        shift_mm: summary.shift_mm,
        residual_mm: rms_m * 1e3,
        rays: kept,
    }
}

#[cfg(test)]
mod tests;
