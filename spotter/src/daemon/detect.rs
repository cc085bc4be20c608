//! One trigger's detection: the frame captured (or the virtual studio's
//! blobs taken), its blobs found and sent as rays, and the frame handed to
//! the preview and the recording when they are on.

use std::time::Instant;

use mimikry_detection::{DetectConfig, GreyView};
use mimikry_protocol::{Envelope, Image, Message};

use super::{Daemon, unix_ns};
use crate::leds::Lighting;
use crate::preview::encode_preview;
use crate::source::CaptureRequest;

impl Daemon {
    pub(super) fn detect(&mut self, frame: u64, trigger_unix_ns: u64) {
        let _span = tracing::trace_span!("detect", frame).entered();
        let request = CaptureRequest {
            frame,
            trigger_unix_ns,
            lighting: self.machine.state().lighting(),
        };
        let captured_unix_ns = unix_ns();
        // The ray-level virtual studio knows its blobs without a frame.
        if let Some(found) = self.source.detections(&request) {
            match found {
                Ok(blobs) => {
                    self.counters.frames += 1;
                    self.counters.frames_since_status += 1;
                    self.send_rays(frame, captured_unix_ns, &blobs);
                }
                Err(e) => {
                    self.counters.capture_errors += 1;
                    tracing::error!(error = %e, "capture failed");
                    self.machine.set_message(e.to_string());
                }
            }
            return;
        }
        let captured = match self.source.capture(&request) {
            Ok(c) => c,
            Err(e) => {
                self.counters.capture_errors += 1;
                tracing::error!(error = %e, "capture failed");
                self.machine.set_message(e.to_string());
                if self.capture_failures.0 == 0 {
                    self.capture_failures.1 = e.to_string();
                }
                self.capture_failures.0 += 1;
                if !std::mem::replace(&mut self.capture_failing, true) {
                    // No markers to light while the camera is away.
                    self.set_lights(Lighting::Off);
                }
                return;
            }
        };
        if std::mem::take(&mut self.capture_failing) {
            // Said until the next message: a camera back within a second
            // would otherwise never show in a Status.
            let (n, first) = std::mem::take(&mut self.capture_failures);
            self.machine.set_message(format!(
                "the camera delivers again after {n} failed capture{}; the first: {first}",
                if n == 1 { "" } else { "s" }
            ));
            // The frame still borrows the source: the LEDs by their field.
            if let Err(err) = self.leds.set(request.lighting) {
                tracing::error!(error = %err, "LEDs");
                self.machine.set_message(err.to_string());
            }
        }
        let (width, height, data) = (captured.width, captured.height, captured.data);
        self.counters.frames += 1;
        self.counters.frames_since_status += 1;
        let cfg = DetectConfig {
            threshold: self.machine.threshold(),
            ..self.cfg.detect
        };
        let blobs = match self.detector.detect(
            &GreyView {
                width,
                height,
                data,
            },
            &cfg,
        ) {
            // A copy (a dozen blobs) frees the detector's buffers for the send.
            Ok(b) => b.to_vec(),
            Err(e) => {
                self.counters.capture_errors += 1;
                tracing::error!(error = %e, "frame unusable");
                return;
            }
        };
        // The preview and the recording need the frame after the source is
        // free again: copy it only when one of them is on.
        let preview = self.machine.preview();
        let due = self.last_preview.is_none_or(|t| {
            t.elapsed().as_secs_f64() >= 1.0 / f64::from(preview.max_rate_hz.max(0.1))
        });
        let want_preview = preview.mode != mimikry_protocol::ImageMode::Off && due;
        let data = (want_preview || self.recording.is_some()).then(|| data.to_vec());
        let Some(blob_px) = self.send_rays(frame, captured_unix_ns, &blobs) else {
            return;
        };
        let Some(data) = data else {
            return;
        };
        if let Some(r) = &mut self.recording {
            r.push(frame, &data);
        }
        if want_preview {
            self.last_preview = Some(Instant::now());
            match encode_preview(&data, width, height, self.machine.threshold(), &preview) {
                Ok(Some(p)) => {
                    let env = Envelope {
                        spotter_id: self.cfg.id,
                        frame,
                        sender_epoch: self.epoch,
                        sent_unix_ns: unix_ns(),
                        message: Message::Image(Image {
                            width_px: p.width_px,
                            height_px: p.height_px,
                            mode: preview.mode,
                            jpeg: p.jpeg,
                            blobs_px: blob_px,
                        }),
                    };
                    if self.send(&env) {
                        self.counters.previews += 1;
                    }
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(error = %e, "preview failed"),
            }
        }
    }
}
