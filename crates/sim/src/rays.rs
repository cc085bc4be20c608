//! Ray-level simulation: what each spotter would send, as if it had detected
//! the markers it sees.

use std::path::Path;

use mimikry_geometry::{Camera, Rig};
use mimikry_protocol::{Envelope, Exposure, Hello, Message, Ray, Rays, Trigger, encode};
use mimikry_recording::{Content, FileHeader, Writer};
use rand::Rng;

use crate::joints_csv::TruthWriter;
use crate::occlusion::Body;
use crate::timing::{CameraTiming, detect_timed};
use crate::{Motion, SimError};

pub use crate::detect::{
    Detection, RayOptions, apparent_radius_px, detect, rng_for, visible_markers,
};

/// Synthetic wall clock of simulated recordings: 2026-01-01T00:00:00Z in
/// nanoseconds since the Unix epoch, so recordings are byte-for-byte
/// reproducible.
pub const SIM_EPOCH_UNIX_NS: u64 = 1_767_225_600_000_000_000;

/// The protocol ray of a detection.
pub fn to_wire(d: &Detection) -> Ray {
    let o = d.ray.origin_m;
    let v = d.ray.direction;
    Ray {
        origin_m: [o.x, o.y, o.z],
        direction: [v.x, v.y, v.z],
        distorted_px: [d.distorted_px.x as f32, d.distorted_px.y as f32],
        area_px: (std::f64::consts::PI * d.radius_px * d.radius_px)
            .round()
            .max(1.0) as u32,
        mean_intensity: 230.0,
    }
}

/// What a ray recording run produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RaysSummary {
    /// Frames written.
    pub frames: u64,
    /// Rays written (including ghosts).
    pub rays: u64,
    /// Records in the recording.
    pub records: u64,
}

/// A recording's metadata line of each camera's timing, in rig order
/// (seconds, ppm).
pub(crate) fn timing_metadata(timings: &[CameraTiming]) -> String {
    let rows: Vec<String> = timings
        .iter()
        .map(|t| {
            format!(
                "{{ rate_hz = {}, phase_s = {}, exposure_s = {}, readout_s = {}, \
                 clock_offset_s = {}, drift_ppm = {} }}",
                t.rate_hz, t.phase_s, t.exposure_s, t.readout_s, t.clock_offset_s, t.drift_ppm
            )
        })
        .collect();
    format!("camera_timing = [\n  {}\n]\n", rows.join(",\n  "))
}

/// The beholder's Trigger of frame `frame` at `trigger_ns`, sent then.
pub(crate) fn trigger_envelope(frame: u64, seed: u64, trigger_ns: u64) -> Envelope {
    Envelope {
        spotter_id: 0,
        frame,
        sender_epoch: sim_epoch(seed, 0),
        sent_unix_ns: trigger_ns,
        message: Message::Trigger(Trigger {
            trigger_unix_ns: trigger_ns,
        }),
    }
}

/// The Rays message of triggered spotter `id` for frame `frame`, triggered
/// at `trigger_ns`, with `detections`: captured 0.5 ms and sent 3 ms after
/// the trigger, no exposure.
pub(crate) fn triggered_rays(
    id: u16,
    frame: u64,
    seed: u64,
    trigger_ns: u64,
    detections: &[Detection],
) -> Envelope {
    Envelope {
        spotter_id: id,
        frame,
        sender_epoch: sim_epoch(seed, id),
        sent_unix_ns: trigger_ns + 3_000_000,
        message: Message::Rays(Rays {
            captured_unix_ns: trigger_ns + 500_000,
            exposure: None,
            rays: detections.iter().map(to_wire).collect(),
        }),
    }
}

/// The newest frame of a free-running camera complete (read out and its
/// blobs found) by true time `t_s`; `None` before its first.
pub(crate) fn newest_frame(timing: &CameraTiming, t_s: f64) -> Option<u64> {
    let done_s = timing.readout_s + timing.exposure_s + DETECTION_S;
    let k = ((t_s - done_s - timing.phase_s) * timing.rate_hz).floor();
    (k >= 0.0).then_some(k as u64)
}

/// The Rays message of free-running camera `cam` (spotter `id`) for the
/// trigger at true time `t_s` of beholder frame `frame`: its frame `k`,
/// stamped `stamp_s` on the spotter's clock, with `detections`.
#[expect(
    clippy::too_many_arguments,
    reason = "one message's every field; two call sites"
)]
pub(crate) fn exposed_rays(
    cam: &Camera,
    id: u16,
    timing: &CameraTiming,
    t_s: f64,
    frame: u64,
    seed: u64,
    k: u64,
    stamp_s: f64,
    detections: &[Detection],
) -> Envelope {
    let on_spotter = |true_s: f64| {
        let s = timing.on_camera_clock_s(true_s);
        (SIM_EPOCH_UNIX_NS as i128 + 1_000_000_000 + (s * 1e9).round() as i128).max(0) as u64
    };
    let stamp_ns =
        (SIM_EPOCH_UNIX_NS as i128 + 1_000_000_000 + (stamp_s * 1e9).round() as i128).max(0);
    Envelope {
        spotter_id: id,
        frame,
        sender_epoch: sim_epoch(seed, id),
        sent_unix_ns: on_spotter(t_s + 0.003),
        message: Message::Rays(Rays {
            captured_unix_ns: on_spotter(t_s + 0.0003),
            rays: detections.iter().map(to_wire).collect(),
            exposure: Some(Exposure {
                start_unix_ns: stamp_ns as u64,
                exposure_ns: (timing.exposure_s * 1e9).round() as u32,
                readout_ns: (timing.readout_s * 1e9).round() as u32,
                rows_px: cam.intrinsics.height_px,
                camera_frame: k,
            }),
        }),
    }
}

/// The Rays message of free-running camera `cam` (spotter `id`) for the
/// trigger at true time `t_s` of beholder frame `frame`: its newest frame
/// complete by then (`None` before its first). Its capture and send
/// times are 0.3 and 3 ms after the trigger, on the spotter's clock (a
/// test of a slower spotter sets its own).
pub fn newest_timed_rays(
    cam: &Camera,
    id: u16,
    timing: &CameraTiming,
    motion: &Motion,
    t_s: f64,
    frame: u64,
    options: &RayOptions,
) -> Result<Option<Envelope>, SimError> {
    let Some(k) = newest_frame(timing, t_s) else {
        return Ok(None);
    };
    // The same camera frame gives the same rays, whatever trigger takes it.
    let mut rng = rng_for(options.seed ^ 0x7173_6564, k + 1, usize::from(id));
    let f = detect_timed(cam, motion, timing, k, options, &mut rng)?;
    let detections: Vec<Detection> = f.detections.iter().map(|d| d.detection).collect();
    Ok(Some(exposed_rays(
        cam,
        id,
        timing,
        t_s,
        frame,
        options.seed,
        k,
        f.stamp_s,
        &detections,
    )))
}

/// Writes each rig camera's Hello (spotter id n is camera n, calibrated) at
/// the start of a simulated recording `out`.
pub(crate) fn write_hellos(
    writer: &mut Writer,
    rig: &Rig,
    seed: u64,
    out: &Path,
) -> Result<(), SimError> {
    for (i, cam) in rig.cameras().iter().enumerate() {
        let id = (i + 1) as u16;
        let hello = Envelope {
            spotter_id: id,
            frame: 0,
            sender_epoch: sim_epoch(seed, id),
            sent_unix_ns: SIM_EPOCH_UNIX_NS,
            message: Message::Hello(Hello {
                name: cam.name.clone(),
                width_px: cam.intrinsics.width_px,
                height_px: cam.intrinsics.height_px,
                software_version: env!("CARGO_PKG_VERSION").to_string(),
                calibrated: true,
            }),
        };
        let bytes = encode(&hello).map_err(|e| SimError::Output {
            path: out.display().to_string(),
            reason: e.to_string(),
        })?;
        writer.append(SIM_EPOCH_UNIX_NS, &bytes)?;
    }
    Ok(())
}

/// Epoch of simulated spotter `spotter_id` (0 = the beholder) for `seed`.
pub fn sim_epoch(seed: u64, spotter_id: u16) -> u64 {
    rng_for(seed, u64::MAX, usize::from(spotter_id)).random::<u64>() | 1
}

/// Writes a ray recording of `frames` frames (default: the whole motion)
/// and its truth CSV. Spotter ids are the camera's 1-based position in the rig.
/// Every camera is the ideal triggered one: it sees the trigger's instant.
pub fn write_ray_recording(
    rig: &Rig,
    motion: &Motion,
    frames: Option<u64>,
    options: &RayOptions,
    out: &Path,
    truth: &Path,
) -> Result<RaysSummary, SimError> {
    write_recording(rig, motion, frames, options, None, None, out, truth)
}

/// As [`write_ray_recording`], but each spotter forms its rays with the
/// camera it believes it has (`believed`, one per rig camera, in order:
/// the intrinsics it estimated and the pose it was calibrated with),
/// while the markers are seen through the rig's true cameras: the rays
/// carry the calibration's errors as a real spotter's do.
pub fn write_believed_ray_recording(
    rig: &Rig,
    believed: &[Camera],
    motion: &Motion,
    frames: Option<u64>,
    options: &RayOptions,
    out: &Path,
    truth: &Path,
) -> Result<RaysSummary, SimError> {
    one_per_camera("believed cameras", believed.len(), rig)?;
    write_recording(
        rig,
        motion,
        frames,
        options,
        None,
        Some(believed),
        out,
        truth,
    )
}

/// Whether `given` of `what` are one per camera of `rig`.
pub(crate) fn one_per_camera(what: &str, given: usize, rig: &Rig) -> Result<(), SimError> {
    if given == rig.cameras().len() {
        return Ok(());
    }
    Err(SimError::Input {
        what: what.into(),
        reason: format!("{given} for {} cameras", rig.cameras().len()),
    })
}

/// How long after its last row a free-running simulated spotter has its
/// rays ready (detection), seconds.
pub const DETECTION_S: f64 = 0.002;

/// As [`write_ray_recording`], with each camera running free on its own
/// [`CameraTiming`] (one per rig camera, in order): each trigger gets the
/// camera's newest frame complete [`DETECTION_S`] before it, its rays
/// where the markers were at their rows' instants, its exposure stamped on
/// the spotter's clock, and the spotter's capture and send times on that
/// clock too (the beholder's clock is the true one), so a replay finds the
/// clock offsets as the live beholder does. The truth is at the triggers.
pub fn write_timed_ray_recording(
    rig: &Rig,
    motion: &Motion,
    frames: Option<u64>,
    options: &RayOptions,
    timings: &[CameraTiming],
    out: &Path,
    truth: &Path,
) -> Result<RaysSummary, SimError> {
    one_per_camera("camera timings", timings.len(), rig)?;
    write_recording(
        rig,
        motion,
        frames,
        options,
        Some(timings),
        None,
        out,
        truth,
    )
}

#[expect(
    clippy::too_many_arguments,
    reason = "the three public writers' one body; each passes what it varies"
)]
fn write_recording(
    rig: &Rig,
    motion: &Motion,
    frames: Option<u64>,
    options: &RayOptions,
    timings: Option<&[CameraTiming]>,
    believed: Option<&[Camera]>,
    out: &Path,
    truth: &Path,
) -> Result<RaysSummary, SimError> {
    let frames = frames.unwrap_or_else(|| motion.natural_frames());
    let fps = motion.options().fps;
    let names: Vec<String> = rig
        .cameras()
        .iter()
        .map(|c| format!("{:?}", c.name))
        .collect();
    let metadata = format!(
        "producer = \"mimikry-sim rays {}\"\nfps = {fps}\nframes = {frames}\nnoise_px = {}\ndropout = {}\n\
         ghosts = {}\nseed = {}\n# spotter id n is camera n of the rig, in order\nspotters = [{}]\nrig = '''\n{}'''\n",
        env!("CARGO_PKG_VERSION"),
        options.noise_px,
        options.dropout,
        options.ghosts,
        options.seed,
        names.join(", "),
        rig.to_toml(),
    );
    let metadata = match timings {
        None => metadata,
        Some(ts) => format!("{metadata}{}", timing_metadata(ts)),
    };
    let mut writer = Writer::create(
        out,
        &FileHeader {
            content: Content::Rays,
            metadata,
        },
    )?;
    let mut truth_out = TruthWriter::create(truth)?;
    let encode_err = |e: mimikry_protocol::EncodeError| SimError::Output {
        path: out.display().to_string(),
        reason: e.to_string(),
    };
    write_hellos(&mut writer, rig, options.seed, out)?;
    let mut ray_count = 0;
    for k in 0..frames {
        let frame = k + 1;
        let t = motion.time_of(k);
        let trigger_ns = SIM_EPOCH_UNIX_NS + 1_000_000_000 + (t * 1e9).round() as u64;
        let markers = motion.markers_at_frame(k);
        truth_out.write(frame, t, &markers)?;
        let body = Body::from_markers(&markers);
        let trigger = trigger_envelope(frame, options.seed, trigger_ns);
        writer.append(trigger_ns, &encode(&trigger).map_err(encode_err)?)?;
        if let Some(timings) = timings {
            for (i, (cam, timing)) in rig.cameras().iter().zip(timings).enumerate() {
                let id = (i + 1) as u16;
                let Some(env) = newest_timed_rays(cam, id, timing, motion, t, frame, options)?
                else {
                    continue;
                };
                if let Message::Rays(r) = &env.message {
                    ray_count += r.rays.len() as u64;
                }
                // 0.3 ms on the way back as on the way out (the trigger
                // taken up 0.3 ms after it was sent).
                writer.append(trigger_ns + 3_300_000, &encode(&env).map_err(encode_err)?)?;
            }
            continue;
        }
        for (i, cam) in rig.cameras().iter().enumerate() {
            let id = (i + 1) as u16;
            let mut rng = rng_for(options.seed, frame, i);
            let mut detections = detect(cam, &markers, &body, options, &mut rng)?;
            if let Some(believed) = believed {
                for d in &mut detections {
                    d.ray = believed[i].ray_in_world(d.distorted_px)?;
                }
            }
            ray_count += detections.len() as u64;
            let env = triggered_rays(id, frame, options.seed, trigger_ns, &detections);
            writer.append(trigger_ns + 3_200_000, &encode(&env).map_err(encode_err)?)?;
        }
    }
    truth_out.finish()?;
    Ok(RaysSummary {
        frames,
        rays: ray_count,
        records: writer.records(),
    })
}
