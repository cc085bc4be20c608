//! What a camera's detector finds of the markers it sees: each visible
//! marker's blob (with pixel noise and dropouts), false detections, and
//! the deterministic random generator each (seed, frame, camera) draws
//! them from. Shared by the triggered cameras ([`crate::rays`]) and the
//! free-running ones ([`crate::timing`]).

use mimikry_geometry::{Camera, DistortedPx, RayInWorld};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::occlusion::Body;
use crate::{MARKER_RADIUS_M, Markers, SimError};

/// How the simulated detections deviate from the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RayOptions {
    /// Gaussian pixel noise per axis, pixels (standard deviation).
    pub noise_px: f64,
    /// Probability that a visible marker is not detected.
    pub dropout: f64,
    /// False detections per camera per frame.
    pub ghosts: u32,
    /// Random seed.
    pub seed: u64,
}

impl Default for RayOptions {
    /// Noise-free, no dropouts, no ghosts, seed 1.
    fn default() -> Self {
        RayOptions {
            noise_px: 0.0,
            dropout: 0.0,
            ghosts: 0,
            seed: 1,
        }
    }
}

/// One simulated detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Detected blob centre (with noise), distorted pixels.
    pub distorted_px: DistortedPx,
    /// The ray through it.
    pub ray: RayInWorld,
    /// The marker it came from; `None` for a ghost.
    pub marker: Option<usize>,
    /// Apparent radius of the marker, pixels.
    pub radius_px: f64,
}

/// Apparent radius in pixels of a marker at `depth_m` in front of `camera`.
pub fn apparent_radius_px(camera: &Camera, depth_m: f64) -> f64 {
    camera.intrinsics.fx * MARKER_RADIUS_M / depth_m.max(1e-6)
}

/// A deterministic random generator for one (seed, frame, camera).
pub fn rng_for(seed: u64, frame: u64, camera: usize) -> ChaCha8Rng {
    let mut x = seed ^ 0x9e37_79b9_7f4a_7c15;
    for v in [frame, camera as u64] {
        x = (x ^ v).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        x ^= x >> 31;
    }
    ChaCha8Rng::seed_from_u64(x)
}

/// The markers `camera` sees: in front of it, inside the image, not hidden
/// by the body. Returns (marker index, true distorted pixel, depth in metres).
pub fn visible_markers(
    camera: &Camera,
    markers: &Markers,
    body: &Body,
) -> Vec<(usize, DistortedPx, f64)> {
    let eye = camera.centre_m();
    let projected = camera.project_world_to_distorted_px(markers);
    projected
        .into_iter()
        .enumerate()
        .filter_map(|(i, px)| {
            let px = px?;
            let depth = camera.camera_from_world_point(&markers[i]).z;
            (depth > 0.1 && camera.intrinsics.contains(px) && !body.hides(&markers[i], &eye))
                .then_some((i, px, depth))
        })
        .collect()
}

/// Where a detector finds a marker that is truly at `px`: `None` when it
/// drops out (`options.dropout`) or its noisy centre leaves the image.
pub(crate) fn observed_px(
    camera: &Camera,
    px: DistortedPx,
    options: &RayOptions,
    noise: &Normal<f64>,
    rng: &mut ChaCha8Rng,
) -> Option<DistortedPx> {
    if options.dropout > 0.0 && rng.random::<f64>() < options.dropout {
        return None;
    }
    let noisy = DistortedPx {
        x: px.x + noise.sample(rng),
        y: px.y + noise.sample(rng),
    };
    camera.intrinsics.contains(noisy).then_some(noisy)
}

/// Simulates one camera's detections of one frame (in random order, as a
/// real detector gives no label).
pub fn detect(
    camera: &Camera,
    markers: &Markers,
    body: &Body,
    options: &RayOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Detection>, SimError> {
    let noise = Normal::new(0.0, options.noise_px.max(0.0)).map_err(|e| SimError::Input {
        what: "--noise-px".into(),
        reason: e.to_string(),
    })?;
    let mut out = Vec::new();
    for (i, px, depth) in visible_markers(camera, markers, body) {
        let Some(noisy) = observed_px(camera, px, options, &noise, rng) else {
            continue;
        };
        out.push(Detection {
            distorted_px: noisy,
            ray: camera.ray_in_world(noisy)?,
            marker: Some(i),
            radius_px: apparent_radius_px(camera, depth),
        });
    }
    for _ in 0..options.ghosts {
        out.push(ghost(camera, rng)?);
    }
    out.shuffle(rng);
    Ok(out)
}

/// A false detection (a reflection, a lamp) anywhere in `camera`'s image.
pub(crate) fn ghost(camera: &Camera, rng: &mut ChaCha8Rng) -> Result<Detection, SimError> {
    let (w, h) = (
        f64::from(camera.intrinsics.width_px),
        f64::from(camera.intrinsics.height_px),
    );
    let px = DistortedPx {
        x: rng.random_range(0.0..w - 1.0),
        y: rng.random_range(0.0..h - 1.0),
    };
    Ok(Detection {
        distorted_px: px,
        ray: camera.ray_in_world(px)?,
        marker: None,
        radius_px: rng.random_range(1.5..4.0),
    })
}
