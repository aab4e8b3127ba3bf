//! The image view: the episode's RGB image with zoom and pan, the target box (moved by dragging
//! its inside, resized by its corner and edge handles, shown when the pointer is near it), the
//! MLLM's arrow, the editable arrow with draggable handles (keyboard nudges too) and flow overlays.
//!
//! A primary click (no drag) picks the track whose polyline passes within a few points of it
//! ([`crate::pick::pick_polyline`]), or nothing when it hits empty space; the caller keeps the
//! selection and passes it back in [`ImageOverlay::selected_track`], drawn highlighted.
//!
//! What a primary drag holds, first match wins: in draw mode a new arrow; an arrow handle; a box
//! handle; the inside of the box (while there is an arrow: with none, a drag draws one); in touch
//! mode a pan.

use egui::{Color32, Pos2, Rect, Sense, Stroke, Vec2};
use lilac_core::visual_prompt::Arrow;
use serde::{Deserialize, Serialize};

use crate::editor::{ArrowEditor, BoxGrip, Edit, EditKind, Handle};
use crate::theme;

/// Zoom, pan and handle selection of the image view (persisted with the app state).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageViewState {
    /// Extra zoom on top of fit-to-view (1 = fit).
    pub zoom: f32,
    /// Pan in screen points.
    pub pan: [f32; 2],
    /// Handle moved by the arrow keys.
    pub selected: Option<Handle>,
    /// When on, a drag anywhere draws a new arrow.
    pub draw_mode: bool,
    /// For touch screens (kiosk mode): big handles, and a one-finger drag off the handles pans.
    #[serde(skip)]
    pub touch_mode: bool,
    /// Where the start and end handles were drawn last frame, in screen points (for the web
    /// build's test hooks).
    #[serde(skip)]
    pub handles_on_screen: Option<[[f32; 2]; 2]>,
    /// Where the target box was drawn last frame, `[x_min, y_min, x_max, y_max]` screen points
    /// (for tests and the web build's test hooks).
    #[serde(skip)]
    pub box_on_screen: Option<[f32; 4]>,
    /// How image pixels mapped to the screen last frame (for tests).
    #[serde(skip)]
    pub mapping: Option<PixelMapping>,
    #[serde(skip)]
    drag: Option<DragKind>,
}

impl Default for ImageViewState {
    fn default() -> Self {
        Self {
            zoom: 1.0,
            pan: [0.0, 0.0],
            selected: Some(Handle::End),
            draw_mode: false,
            touch_mode: false,
            handles_on_screen: None,
            box_on_screen: None,
            mapping: None,
            drag: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum DragKind {
    Handle(Handle),
    New {
        start: [f64; 2],
    },
    /// The target box, from the pixel where the button went down.
    Box {
        grip: BoxGrip,
        press_px: [f64; 2],
    },
    /// A one-finger pan (touch mode).
    Pan,
}

/// Flow drawn over the image: `tracks[t][n]`, coloured by step.
pub struct TrackOverlay<'a> {
    pub tracks: &'a [Vec<[f64; 2]>],
    /// Base hue of this overlay (ground truth, prediction, ...).
    pub color: Color32,
    /// Dashed style for ground truth.
    pub dashed: bool,
}

/// Everything the image view draws besides the image, the arrow and the box (those are the
/// editor's).
pub struct ImageOverlay<'a> {
    pub tracks: Vec<TrackOverlay<'a>>,
    /// The current step of the step slider.
    pub step: usize,
    /// The selected track (index of its query point), drawn highlighted in every overlay.
    pub selected_track: Option<usize>,
    /// A pixel to mark (the cloud point under the cursor in the 3D view).
    pub marker_px: Option<[f64; 2]>,
}

/// What happened in the image view this frame.
#[derive(Clone, Debug, Default)]
pub struct ImageViewOutput {
    /// A finished, undoable edit.
    pub edit: Option<Edit>,
    /// An arrow handle is being dragged (for live regeneration).
    pub dragging: bool,
    /// Pixel under the cursor.
    pub hover_px: Option<[f64; 2]>,
    /// A primary click: `Some(Some(n))` on track `n`, `Some(None)` on empty space.
    pub clicked_track: Option<Option<usize>>,
}

/// Maps image pixels (centre of top-left pixel at 0,0) to screen points and back.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelMapping {
    origin: Pos2,
    scale: f32,
}

impl PixelMapping {
    pub fn to_screen(&self, px: [f64; 2]) -> Pos2 {
        self.origin
            + Vec2::new(
                (px[0] as f32 + 0.5) * self.scale,
                (px[1] as f32 + 0.5) * self.scale,
            )
    }

    pub fn to_pixel(&self, p: Pos2) -> [f64; 2] {
        let d = (p - self.origin) / self.scale;
        [d.x as f64 - 0.5, d.y as f64 - 0.5]
    }
}

/// How near (screen points) a click must be to a track's polyline to pick it.
pub const TRACK_PICK_RADIUS: f32 = 6.0;

/// Colour for step `t` of `h`: from the base colour (early) to white-ish yellow (late).
pub fn step_color(base: Color32, t: usize, h: usize) -> Color32 {
    let f = if h <= 1 {
        1.0
    } else {
        t as f32 / (h - 1) as f32
    };
    base.lerp_to_gamma(theme::TRACK_LATE_STEP, f)
}

fn draw_arrow(painter: &egui::Painter, m: &PixelMapping, a: &Arrow, color: Color32, width: f32) {
    let s = m.to_screen(a.start);
    let e = m.to_screen(a.end);
    painter.line_segment([s, e], Stroke::new(width, color));
    let dir = e - s;
    let len = dir.length();
    if len > 1.0 {
        let d = dir / len;
        let n = Vec2::new(-d.y, d.x);
        let head = (len * 0.25).clamp(6.0, 18.0);
        let a1 = e - d * head + n * head * 0.5;
        let a2 = e - d * head - n * head * 0.5;
        painter.add(egui::Shape::convex_polygon(
            vec![e, a1, a2],
            color,
            Stroke::NONE,
        ));
    }
}

/// The box grip under screen point `p`: a handle within `radius`, else the inside when `inside`
/// is allowed.
fn box_grip_at(
    m: &PixelMapping,
    bbox: [f64; 4],
    p: Pos2,
    radius: f32,
    inside: bool,
) -> Option<BoxGrip> {
    let nearest = BoxGrip::HANDLES
        .iter()
        .map(|g| (*g, m.to_screen(g.position(bbox)).distance(p)))
        .filter(|(_, d)| *d <= radius)
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((g, _)) = nearest {
        return Some(g);
    }
    let r = Rect::from_min_max(
        m.to_screen([bbox[0], bbox[1]]),
        m.to_screen([bbox[2], bbox[3]]),
    );
    (inside && r.contains(p)).then_some(BoxGrip::Move)
}

fn grip_cursor(grip: BoxGrip) -> egui::CursorIcon {
    use egui::CursorIcon as C;
    match grip {
        BoxGrip::Move => C::Move,
        BoxGrip::Resize { x: None, .. } => C::ResizeVertical,
        BoxGrip::Resize { y: None, .. } => C::ResizeHorizontal,
        BoxGrip::Resize { x, y } if x == y => C::ResizeNwSe,
        BoxGrip::Resize { .. } => C::ResizeNeSw,
    }
}

fn draw_dashed(painter: &egui::Painter, a: Pos2, b: Pos2, stroke: Stroke) {
    painter.extend(egui::Shape::dashed_line(&[a, b], stroke, 4.0, 3.0));
}

/// Shows the image view. `texture` is the episode's image; `image_size` its size in pixels.
pub fn image_view_ui(
    ui: &mut egui::Ui,
    texture: &egui::TextureHandle,
    image_size: [u32; 2],
    state: &mut ImageViewState,
    editor: &mut ArrowEditor,
    overlay: &ImageOverlay<'_>,
) -> ImageViewOutput {
    let mut out = ImageViewOutput::default();
    let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 0.0, theme::IMAGE_BACKGROUND);

    let (w, h) = (image_size[0].max(1) as f32, image_size[1].max(1) as f32);
    let fit = (rect.width() / w).min(rect.height() / h);

    // Zoom about the cursor with the scroll wheel; pan with the secondary or middle button.
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y + i.zoom_delta().ln() * 200.0);
        if scroll.abs() > 0.0 {
            let old = state.zoom;
            state.zoom = (state.zoom * (scroll * 0.002).exp()).clamp(0.2, 40.0);
            if let Some(p) = response.hover_pos() {
                let centre = rect.center() + Vec2::from(state.pan);
                let k = state.zoom / old;
                let new_centre = p + (centre - p) * k;
                let pan = new_centre - rect.center();
                state.pan = [pan.x, pan.y];
            }
        }
    }
    if response.dragged_by(egui::PointerButton::Secondary)
        || response.dragged_by(egui::PointerButton::Middle)
    {
        let d = response.drag_delta();
        state.pan = [state.pan[0] + d.x, state.pan[1] + d.y];
    }
    if response.double_clicked() {
        state.zoom = 1.0;
        state.pan = [0.0, 0.0];
    }

    let scale = fit * state.zoom;
    let size = Vec2::new(w * scale, h * scale);
    let centre = rect.center() + Vec2::from(state.pan);
    let image_rect = Rect::from_center_size(centre, size);
    let m = PixelMapping {
        origin: image_rect.min,
        scale,
    };
    painter.image(
        texture.id(),
        image_rect,
        Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
        Color32::WHITE,
    );

    let handle_radius = if state.touch_mode { 22.0 } else { 7.0 };
    let box_radius = if state.touch_mode { 22.0 } else { 6.0 };

    // Target box (its handles are drawn over the tracks, below; while it is dragged, all of it,
    // after the drag has moved it).
    let box_dragged = matches!(state.drag, Some(DragKind::Box { .. }));
    if let Some(b) = editor.bbox.filter(|_| !box_dragged) {
        let r = Rect::from_min_max(m.to_screen([b[0], b[1]]), m.to_screen([b[2], b[3]]));
        painter.rect_stroke(
            r,
            0.0,
            Stroke::new(1.5, theme::TARGET_BOX),
            egui::StrokeKind::Middle,
        );
    }

    // Tracks, coloured by step; the current step's points are larger.
    for ov in &overlay.tracks {
        let horizon = ov.tracks.len();
        let n = ov.tracks.first().map_or(0, |s| s.len());
        for p in 0..n {
            for t in 1..horizon {
                let a = m.to_screen(ov.tracks[t - 1][p]);
                let b = m.to_screen(ov.tracks[t][p]);
                let stroke = Stroke::new(1.5, step_color(ov.color, t, horizon));
                if ov.dashed {
                    draw_dashed(&painter, a, b, stroke);
                } else {
                    painter.line_segment([a, b], stroke);
                }
            }
            if let Some(step) = ov.tracks.get(overlay.step.min(horizon.saturating_sub(1))) {
                painter.circle_filled(
                    m.to_screen(step[p]),
                    2.5,
                    step_color(ov.color, overlay.step, horizon),
                );
            }
        }
    }

    // The selected track over the others, in every overlay, with its current step ringed.
    if let Some(n) = overlay.selected_track {
        for ov in &overlay.tracks {
            let pts: Vec<Pos2> = ov
                .tracks
                .iter()
                .filter_map(|step| step.get(n).map(|p| m.to_screen(*p)))
                .collect();
            painter.add(egui::Shape::line(
                pts.clone(),
                Stroke::new(3.0, theme::SELECTED_TRACK),
            ));
            if let Some(c) = pts.get(overlay.step.min(pts.len().saturating_sub(1))) {
                painter.circle_stroke(*c, 5.0, Stroke::new(2.0, theme::SELECTED_TRACK));
            }
        }
    }
    if let Some(px) = overlay.marker_px {
        let c = m.to_screen(px);
        let stroke = Stroke::new(1.5, theme::HOVER_MARKER);
        painter.circle_stroke(c, 6.0, Stroke::new(3.5, theme::HOVER_MARKER_RIM));
        painter.circle_stroke(c, 6.0, stroke);
        painter.line_segment([c - Vec2::X * 10.0, c - Vec2::X * 3.0], stroke);
        painter.line_segment([c + Vec2::X * 3.0, c + Vec2::X * 10.0], stroke);
        painter.line_segment([c - Vec2::Y * 10.0, c - Vec2::Y * 3.0], stroke);
        painter.line_segment([c + Vec2::Y * 3.0, c + Vec2::Y * 10.0], stroke);
    }

    // The MLLM's arrow as loaded (thin, orange) and the edited arrow (thick, red, with handles).
    if let Some(a) = &editor.mllm {
        if editor.is_modified() {
            draw_arrow(&painter, &m, a, theme::MLLM_ARROW, 2.0);
        }
    }
    let pointer = response.interact_pointer_pos().or(response.hover_pos());
    out.hover_px = response.hover_pos().map(|p| m.to_pixel(p));
    state.mapping = Some(m);

    // A click picks a track (or clears the selection on empty space).
    if response.clicked_by(egui::PointerButton::Primary) && !state.draw_mode {
        if let Some(p) = response.interact_pointer_pos() {
            let n = overlay
                .tracks
                .iter()
                .map(|ov| ov.tracks.first().map_or(0, |s| s.len()))
                .max()
                .unwrap_or(0);
            // One screen polyline per track index, over all overlays (the nearest one counts).
            let mut best: Option<(usize, f32)> = None;
            for ov in &overlay.tracks {
                let lines: Vec<Vec<Pos2>> = (0..n)
                    .map(|i| {
                        ov.tracks
                            .iter()
                            .filter_map(|step| step.get(i).map(|q| m.to_screen(*q)))
                            .collect()
                    })
                    .collect();
                if let Some((i, d)) = crate::pick::nearest_polyline(&lines, p, TRACK_PICK_RADIUS) {
                    if best.is_none_or(|(_, bd)| d < bd) {
                        best = Some((i, d));
                    }
                }
            }
            out.clicked_track = Some(best.map(|(i, _)| i));
        }
    }

    // Start or continue a drag.
    if response.drag_started_by(egui::PointerButton::Primary) {
        // Hit-test where the button went down, not where the pointer is once the drag is recognised.
        let origin = ui.input(|i| i.pointer.press_origin()).or(pointer);
        if let Some(p) = origin {
            let hit = editor.edited.and_then(|a| {
                let ds = m.to_screen(a.start).distance(p);
                let de = m.to_screen(a.end).distance(p);
                if de <= handle_radius * 1.8 && de <= ds {
                    Some(Handle::End)
                } else if ds <= handle_radius * 1.8 {
                    Some(Handle::Start)
                } else {
                    None
                }
            });
            let box_hit = editor
                .bbox
                .and_then(|b| box_grip_at(&m, b, p, box_radius, editor.edited.is_some()));
            state.drag = match (hit, box_hit) {
                (Some(h), _) if !state.draw_mode => {
                    state.selected = Some(h);
                    Some(DragKind::Handle(h))
                }
                (_, Some(grip)) if !state.draw_mode => Some(DragKind::Box {
                    grip,
                    press_px: m.to_pixel(p),
                }),
                _ if state.draw_mode || editor.edited.is_none() => Some(DragKind::New {
                    start: m.to_pixel(p),
                }),
                _ if state.touch_mode => Some(DragKind::Pan),
                _ => None,
            };
        }
    }
    if response.dragged_by(egui::PointerButton::Primary) {
        if let (Some(drag), Some(p)) = (state.drag, pointer) {
            let px = m.to_pixel(p);
            match drag {
                DragKind::Handle(h) => editor.drag_handle(h, px),
                DragKind::New { start } => editor.drag_new(start, px),
                DragKind::Box { grip, press_px } => {
                    editor.drag_box(grip, [px[0] - press_px[0], px[1] - press_px[1]], image_size)
                }
                DragKind::Pan => {
                    let d = response.drag_delta();
                    state.pan = [state.pan[0] + d.x, state.pan[1] + d.y];
                }
            }
            out.dragging = matches!(drag, DragKind::Handle(_) | DragKind::New { .. });
        }
    }
    if response.drag_stopped() {
        if let Some(DragKind::Box { grip, .. }) = state.drag {
            state.drag = None;
            out.edit = editor.end_box_drag(match grip {
                BoxGrip::Move => EditKind::MoveBox,
                BoxGrip::Resize { .. } => EditKind::ResizeBox,
            });
        }
        if let Some(drag) = state.drag.take().filter(|d| *d != DragKind::Pan) {
            out.edit = editor.end_drag(match drag {
                DragKind::Handle(Handle::Start) => EditKind::MoveStart,
                DragKind::Handle(Handle::End) | DragKind::Pan | DragKind::Box { .. } => {
                    EditKind::MoveEnd
                }
                DragKind::New { .. } => EditKind::Draw,
            });
            if matches!(drag, DragKind::New { .. }) {
                state.draw_mode = false;
                state.selected = Some(Handle::End);
            }
        }
    }

    // The box's handles show while the pointer is near it or it is dragged.
    if let Some(b) = editor.bbox {
        let r = Rect::from_min_max(m.to_screen([b[0], b[1]]), m.to_screen([b[2], b[3]]));
        let box_drag = matches!(state.drag, Some(DragKind::Box { .. }));
        if box_dragged {
            painter.rect_stroke(
                r,
                0.0,
                Stroke::new(1.5, theme::TARGET_BOX),
                egui::StrokeKind::Middle,
            );
        }
        let hover = response.hover_pos().filter(|_| state.drag.is_none());
        let near = hover.is_some_and(|p| r.expand(box_radius * 2.0).contains(p));
        if near || box_drag {
            for g in BoxGrip::HANDLES {
                let c = m.to_screen(g.position(b));
                painter.rect(
                    Rect::from_center_size(c, Vec2::splat(box_radius * 1.2)),
                    0.0,
                    theme::TARGET_BOX,
                    Stroke::new(1.0, theme::HANDLE_OUTLINE),
                    egui::StrokeKind::Middle,
                );
            }
        }
        let over_arrow_handle = hover.is_some_and(|p| {
            editor.edited.is_some_and(|a| {
                [a.start, a.end]
                    .iter()
                    .any(|e| m.to_screen(*e).distance(p) <= handle_radius * 1.8)
            })
        });
        let grip = match state.drag {
            Some(DragKind::Box { grip, .. }) => Some(grip),
            _ if state.draw_mode || over_arrow_handle => None,
            _ => hover.and_then(|p| box_grip_at(&m, b, p, box_radius, editor.edited.is_some())),
        };
        if let Some(g) = grip {
            ui.ctx().set_cursor_icon(grip_cursor(g));
        }
    }

    state.box_on_screen = editor.bbox.map(|b| {
        let (min, max) = (m.to_screen([b[0], b[1]]), m.to_screen([b[2], b[3]]));
        [min.x, min.y, max.x, max.y]
    });
    state.handles_on_screen = editor.edited.map(|a| {
        let (s, e) = (m.to_screen(a.start), m.to_screen(a.end));
        [[s.x, s.y], [e.x, e.y]]
    });
    if let Some(a) = &editor.edited {
        draw_arrow(&painter, &m, a, theme::EDITED_ARROW, 3.5);
        for (h, pos, col) in [
            (Handle::Start, a.start, theme::ARROW_START_HANDLE),
            (Handle::End, a.end, theme::ARROW_END_HANDLE),
        ] {
            let c = m.to_screen(pos);
            let selected = state.selected == Some(h);
            painter.circle(
                c,
                handle_radius,
                col.gamma_multiply(0.6),
                Stroke::new(if selected { 2.5 } else { 1.0 }, theme::HANDLE_OUTLINE),
            );
        }
    } else {
        painter.text(
            rect.left_top() + Vec2::new(8.0, 8.0),
            egui::Align2::LEFT_TOP,
            "No arrow: drag on the image to draw one",
            egui::FontId::proportional(14.0),
            theme::NOTICE_ORANGE,
        );
    }

    // Keyboard nudges of the selected handle (1 px, 10 px with Shift) while the view is hovered.
    if response.hovered() || response.has_focus() {
        let (dx, dy, shift, tab) = ui.input(|i| {
            let mut d = (0.0, 0.0);
            if i.key_pressed(egui::Key::ArrowLeft) {
                d.0 -= 1.0;
            }
            if i.key_pressed(egui::Key::ArrowRight) {
                d.0 += 1.0;
            }
            if i.key_pressed(egui::Key::ArrowUp) {
                d.1 -= 1.0;
            }
            if i.key_pressed(egui::Key::ArrowDown) {
                d.1 += 1.0;
            }
            (d.0, d.1, i.modifiers.shift, i.key_pressed(egui::Key::Tab))
        });
        if tab {
            state.selected = Some(match state.selected {
                Some(Handle::Start) => Handle::End,
                _ => Handle::Start,
            });
        }
        if dx != 0.0 || dy != 0.0 {
            let k = if shift { 10.0 } else { 1.0 };
            if let Some(h) = state.selected {
                if let Some(e) = editor.nudge(h, [dx * k, dy * k]) {
                    out.edit = Some(e);
                }
            }
        }
    }
    out
}

/// The episode image as a texture no side of which exceeds `max_texture_side` (the GPU's limit:
/// 8192 on most adapters, 2048 on some WebGL2 devices; larger uploads panic in wgpu). Larger
/// images are shrunk by the smallest integer factor that fits, averaging each factor × factor
/// block; the returned factor is 1 when the image is shown at full resolution. Only the display
/// is shrunk: the model and the geometry keep the full-resolution image.
pub fn display_image(
    rgb: &lilac_core::scene::RgbImage,
    max_texture_side: usize,
) -> (egui::ColorImage, u32) {
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let max_side = max_texture_side.max(1);
    let factor = w.max(h).div_ceil(max_side).max(1);
    if factor == 1 {
        return (egui::ColorImage::from_rgb([w, h], rgb.as_raw()), 1);
    }
    let (dw, dh) = (w.div_ceil(factor), h.div_ceil(factor));
    let raw = rgb.as_raw();
    let mut out = Vec::with_capacity(dw * dh * 3);
    for dy in 0..dh {
        for dx in 0..dw {
            let mut sum = [0u32; 3];
            let mut n = 0u32;
            for y in dy * factor..((dy + 1) * factor).min(h) {
                for x in dx * factor..((dx + 1) * factor).min(w) {
                    let i = (y * w + x) * 3;
                    for (s, v) in sum.iter_mut().zip(&raw[i..i + 3]) {
                        *s += *v as u32;
                    }
                    n += 1;
                }
            }
            out.extend(sum.map(|s| (s / n.max(1)) as u8));
        }
    }
    (egui::ColorImage::from_rgb([dw, dh], &out), factor as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn large_images_are_shrunk_to_the_texture_limit_for_display() {
        let raw: Vec<u8> = (0..30 * 4100)
            .flat_map(|i| [if i % 2 == 0 { 0u8 } else { 200 }; 3])
            .collect();
        let rgb = lilac_core::scene::RgbImage::from_raw(4100, 30, raw).unwrap();
        let (img, factor) = display_image(&rgb, 2048);
        assert_eq!(factor, 3);
        assert_eq!(img.size, [1367, 10]);
        assert!(img.size[0] <= 2048 && img.size[1] <= 2048);
        // Blocks of 3 columns alternate 0/200/0 or 200/0/200: averages 66 and 133.
        assert_eq!(img.pixels[0].r(), 66);
        assert_eq!(img.pixels[1].r(), 133);
        let (img, factor) = display_image(&rgb, 8192);
        assert_eq!((factor, img.size), (1, [4100, 30]));
    }
}
