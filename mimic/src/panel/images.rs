//! The camera images window: preview settings, thumbnails, one enlarged
//! with its blobs (live mode).

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};
use mimikry_protocol::ImageMode;

use super::{PanelState, send};
use crate::PreviewRequest;
use crate::commands::SendCommand;
use crate::view::{Preview, SystemView};

/// What the images window reads and changes.
#[derive(bevy::ecs::system::SystemParam)]
pub(super) struct Images<'w> {
    view: Res<'w, SystemView>,
    state: ResMut<'w, PanelState>,
    preview: ResMut<'w, PreviewRequest>,
    send: MessageWriter<'w, SendCommand>,
}

/// Camera previews: settings, thumbnails, one enlarged with its blobs.
pub(super) fn images_window(mut contexts: EguiContexts, mut u: Images) -> Result {
    let ctx = contexts.ctx_mut()?.clone();
    let ctx = &ctx;
    let u = &mut u;
    egui::Window::new("Camera images")
        .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-6.0, 6.0))
        .default_width(220.0)
        .resizable(false)
        .show(ctx, |ui| {
            let mut changed = false;
            ui.horizontal(|ui| {
                for (m, name) in [
                    (ImageMode::Off, "off"),
                    (ImageMode::Grey, "grey"),
                    (ImageMode::Binarised, "binarised"),
                ] {
                    changed |= ui.selectable_value(&mut u.preview.mode, m, name).changed();
                }
            });
            changed |= ui
                .add(egui::Slider::new(&mut u.preview.jpeg_quality, 1..=100).text("quality"))
                .drag_stopped();
            changed |= ui
                .add(egui::Slider::new(&mut u.preview.downscale, 1..=8).text("downscale"))
                .drag_stopped();
            if changed {
                u.preview.spotter_id = u.state.target;
                let action = u.preview.command();
                send(&mut u.send, u.state.target, action);
            }
            let ids: Vec<u16> = u.view.spotters.keys().copied().collect();
            egui::ScrollArea::vertical()
                .max_height(ctx.content_rect().height() - 160.0)
                .show(ui, |ui| {
                    egui::Grid::new("thumbnails").show(ui, |ui| {
                        for (n, id) in ids.iter().enumerate() {
                            let Some(tex) = texture(ctx, u, *id) else {
                                continue;
                            };
                            let size = tex.size_vec2();
                            let w = 104.0;
                            let shown = egui::vec2(w, w * size.y / size.x.max(1.0));
                            ui.vertical(|ui| {
                                let r = ui.add(
                                    egui::Image::new((tex.id(), shown)).sense(egui::Sense::click()),
                                );
                                overlay_blobs(ui, &r.rect, u, *id);
                                let name = u.view.spotters.get(id).and_then(|s| s.name.clone());
                                ui.small(name.unwrap_or_else(|| format!("spotter {id}")));
                                if r.on_hover_text("click to enlarge").clicked() {
                                    u.state.enlarged = Some(*id);
                                }
                            });
                            if n % 2 == 1 {
                                ui.end_row();
                            }
                        }
                    });
                });
        });
    if let Some(id) = u.state.enlarged {
        let mut open = true;
        egui::Window::new(format!("spotter {id}"))
            .open(&mut open)
            .show(ctx, |ui| {
                if let Some(tex) = texture(ctx, u, id) {
                    let size = tex.size_vec2();
                    let w = 640.0_f32.min(ctx.content_rect().width() * 0.6);
                    let r = ui.add(egui::Image::new((
                        tex.id(),
                        egui::vec2(w, w * size.y / size.x.max(1.0)),
                    )));
                    overlay_blobs(ui, &r.rect, u, id);
                }
            });
        if !open {
            u.state.enlarged = None;
        }
    }
    Ok(())
}

/// The preview of spotter `id` as a texture, uploaded again only when a new
/// one arrived.
fn texture(ctx: &egui::Context, u: &mut Images, id: u16) -> Option<egui::TextureHandle> {
    let s = u.view.spotters.get(&id)?;
    let p: &Preview = s.preview.as_ref()?;
    let generation = s.preview_generation;
    if let Some((g, tex)) = u.state.textures.get(&id)
        && *g == generation
    {
        return Some(tex.clone());
    }
    let image = egui::ColorImage::from_gray([p.width_px as usize, p.height_px as usize], &p.grey);
    let tex = match u.state.textures.remove(&id) {
        Some((_, mut tex)) => {
            tex.set(image, egui::TextureOptions::LINEAR);
            tex
        }
        None => ctx.load_texture(format!("spotter-{id}"), image, egui::TextureOptions::LINEAR),
    };
    u.state.textures.insert(id, (generation, tex.clone()));
    Some(tex)
}

/// Circles where the spotter found blobs (their pixels are of the full
/// camera image; the preview may be scaled down).
fn overlay_blobs(ui: &egui::Ui, rect: &egui::Rect, u: &Images, id: u16) {
    let Some(s) = u.view.spotters.get(&id) else {
        return;
    };
    let Some(p) = &s.preview else { return };
    let full_w = u
        .view
        .cameras
        .get(&id)
        .map_or(p.width_px as f32 * f32::from(u.preview.downscale), |c| {
            c.size_px[0] as f32
        });
    let scale = rect.width() / full_w.max(1.0);
    let painter = ui.painter_at(*rect);
    for b in &p.blobs_px {
        let at = rect.min + egui::vec2((b[0] + 0.5) * scale, (b[1] + 0.5) * scale);
        painter.circle_stroke(
            at,
            4.0,
            egui::Stroke::new(1.5, egui::Color32::from_rgb(255, 60, 60)),
        );
    }
}
