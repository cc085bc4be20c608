//! Continuous calibration in the core: each frame's rays corrected for
//! the cameras the watch re-solved, the tracked frame handed to the watch
//! ([`mimikry_calibration::continuous`]), its findings logged, told in
//! the Status's notice at once and counted per spotter.

use std::time::Duration;

use mimikry_calibration::continuous::{SentRay, WatchEvent};
use mimikry_protocol::{Counter, CounterName, TrackingState};
use mimikry_reconstruction::FrameOutput;
use mimikry_reconstruction::intersect::RayObs;
use nalgebra::{Point3, Unit};

use super::{Core, Notice};

impl Core {
    /// Applies each re-solved camera's correction to its rays and leaves
    /// out the rays of cameras held for moved (until re-solved: their
    /// rays, tens of millimetres off, would meet others' in the wrong
    /// places); returns every ray as the spotters sent them.
    pub(super) fn corrected_rays(&self, rays: &mut Vec<RayObs>) -> Vec<SentRay> {
        let as_sent = |ray: &RayObs| SentRay {
            spotter_id: ray.spotter_id,
            origin_m: ray.origin_m,
            direction: ray.direction.into_inner(),
        };
        let sent: Vec<SentRay> = rays.iter().map(as_sent).collect();
        rays.retain(|ray| !self.watch.moved(ray.spotter_id));
        for ray in rays.iter_mut() {
            if self.watch.correction(ray.spotter_id).is_some() {
                let (origin, direction) = self.watch.corrected(&as_sent(ray));
                ray.origin_m = origin;
                ray.direction = Unit::new_normalize(direction);
            }
        }
        sent
    }

    /// A processed frame for the watch: while tracking, its measured
    /// joints are the markers the rays are held against.
    pub(super) fn watch_cameras(&mut self, at: Duration, sent: &[SentRay], output: &FrameOutput) {
        if output.state != TrackingState::Tracking {
            return;
        }
        let markers: Vec<Point3<f64>> = output
            .joints
            .iter()
            .filter(|j| j.measured)
            .map(|j| Point3::from(j.position_m))
            .collect();
        for event in self.watch.observe(at.as_secs_f64(), sent, &markers) {
            let text = self.watch_text(&event);
            match event {
                WatchEvent::ResolveFailed { .. }
                | WatchEvent::PoseChanged { .. }
                | WatchEvent::Drifting { .. }
                | WatchEvent::Found { .. } => {
                    tracing::info!("{text}");
                }
                WatchEvent::Moved { .. }
                | WatchEvent::Resolved { .. }
                | WatchEvent::Lost { .. } => {
                    tracing::warn!("{text}");
                }
            }
            if !matches!(
                event,
                WatchEvent::PoseChanged { .. } | WatchEvent::Drifting { .. }
            ) {
                self.notice = Some(Notice::Camera(text));
                self.pace.status_now = true;
            }
        }
    }

    fn spotter_name(&self, id: u16) -> String {
        self.spotters
            .get(id)
            .map_or_else(|| format!("spotter {id}"), |s| s.name.clone())
    }

    /// What the user reads of `event`.
    fn watch_text(&self, event: &WatchEvent) -> String {
        match event {
            WatchEvent::Moved {
                spotter_id,
                residual_mm,
            } => format!(
                "camera {} moved: its rays pass the tracked markers by {residual_mm:.1} mm; \
                 re-solving its pose from them",
                self.spotter_name(*spotter_id)
            ),
            WatchEvent::Resolved {
                spotter_id,
                rotation_deg,
                shift_mm,
                residual_mm,
                rays,
            } => format!(
                "camera {} re-solved from {rays} rays ({residual_mm:.2} mm RMS): corrected by \
                 {rotation_deg:.2} deg and {shift_mm:.1} mm since its pose was taken; estimate \
                 its pose again or run a wand calibration when convenient",
                self.spotter_name(*spotter_id)
            ),
            WatchEvent::Drifting {
                spotter_id,
                residual_mm,
            } => format!(
                "camera {} drifts: its rays pass the tracked markers by {residual_mm:.1} mm; \
                 refining its pose from them",
                self.spotter_name(*spotter_id)
            ),
            WatchEvent::ResolveFailed { spotter_id, reason } => format!(
                "camera {} moved and could not be re-solved yet: {reason}",
                self.spotter_name(*spotter_id)
            ),
            WatchEvent::PoseChanged { spotter_id } => format!(
                "camera {} has a new pose: its correction is dropped",
                self.spotter_name(*spotter_id)
            ),
            WatchEvent::Lost {
                spotter_id,
                matched_share,
            } => format!(
                "camera {} lost: its rays meet the tracked markers in {:.0} % of its frames \
                 (knocked by degrees?); its rays are left out: estimate its pose again or run \
                 a wand calibration",
                self.spotter_name(*spotter_id),
                100.0 * matched_share
            ),
            WatchEvent::Found { spotter_id } => format!(
                "camera {}: its rays meet the tracked markers again and are used again",
                self.spotter_name(*spotter_id)
            ),
        }
    }

    /// The watch's counters for the Status.
    pub(super) fn watch_counters(&self, counters: &mut Vec<Counter>) {
        for (id, c) in self.watch.cameras() {
            if let Some(residual_mm) = c.residual_mm {
                counters.push(Counter::new(
                    CounterName::SpotterResidualUm(id),
                    (residual_mm * 1e3).round() as u64,
                ));
            }
            counters.push(Counter::new(
                CounterName::SpotterMoved(id),
                u64::from(c.moved),
            ));
            counters.push(Counter::new(
                CounterName::SpotterCorrectionMdeg(id),
                (c.rotation_deg * 1e3).round() as u64,
            ));
            counters.push(Counter::new(
                CounterName::SpotterCorrectionUm(id),
                (c.shift_mm * 1e3).round() as u64,
            ));
        }
    }
}
