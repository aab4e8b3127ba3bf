//! Every colour the app draws with, named by what it marks: the 2D overlays and labels
//! (`egui::Color32`) and the 3D view's line and background colours (sRGB `[u8; 4]`, the
//! renderer's format). Change a colour here and it changes everywhere it is used.

use egui::Color32;

use crate::flow_worker::FlowSlot;

// Flow slots (2D tracks, checkbox labels, 3D tracks and trajectories).

/// The "no arrow" prediction.
pub const SLOT_NO_ARROW: Color32 = Color32::from_rgb(170, 170, 170);
/// The prediction for the MLLM's arrow.
pub const SLOT_MLLM: Color32 = Color32::from_rgb(255, 150, 0);
/// The prediction for the user's edited arrow.
pub const SLOT_EDITED: Color32 = Color32::from_rgb(230, 40, 200);

/// Colour of a flow slot's overlay.
pub fn slot_color(slot: FlowSlot) -> Color32 {
    match slot {
        FlowSlot::NoArrow => SLOT_NO_ARROW,
        FlowSlot::Mllm => SLOT_MLLM,
        FlowSlot::Edited => SLOT_EDITED,
    }
}

/// Ground truth: the episode's 2D tracks (dashed) and its 3D end-effector trajectory.
pub const GROUND_TRUTH: Color32 = Color32::from_rgb(60, 160, 255);

// Messages.

/// Errors: the error banner, a failed session save, a failed trajectory.
pub const ERROR_RED: Color32 = Color32::from_rgb(255, 110, 110);
/// A missing input the user can supply (no query points, no arrow).
pub const NOTICE_ORANGE: Color32 = Color32::from_rgb(255, 200, 120);
/// Unreachable waypoints of the robot's plan.
pub const UNREACHABLE_ORANGE: Color32 = Color32::from_rgb(255, 170, 60);
/// Joints at their limits in the robot's plan.
pub const JOINT_LIMIT_YELLOW: Color32 = Color32::from_rgb(255, 210, 90);

// Image view.

/// Behind the image (where it does not cover the view).
pub const IMAGE_BACKGROUND: Color32 = Color32::from_gray(24);
/// The episode's target bounding box.
pub const TARGET_BOX: Color32 = Color32::from_rgb(255, 210, 0);
/// Tracks fade from their slot's colour (step 0) to this colour (last step).
pub const TRACK_LATE_STEP: Color32 = Color32::from_rgb(255, 240, 80);
/// The MLLM's arrow as loaded, drawn once the arrow was edited (translucent orange).
pub const MLLM_ARROW: Color32 = Color32::from_rgba_unmultiplied_const(255, 150, 0, 200);
/// The edited arrow and its end handle.
pub const EDITED_ARROW: Color32 = Color32::from_rgb(235, 30, 30);
/// The edited arrow's start handle.
pub const ARROW_START_HANDLE: Color32 = Color32::from_rgb(40, 200, 90);
/// The edited arrow's end handle.
pub const ARROW_END_HANDLE: Color32 = EDITED_ARROW;
/// Outline of the arrow handles.
pub const HANDLE_OUTLINE: Color32 = Color32::WHITE;

// 3D view (sRGB, alpha ignored).

/// Background of the 3D view (the default of `render::ViewScene`).
pub const VIEW3D_BACKGROUND: [u8; 4] = [24, 24, 28, 255];
/// The selected track, in the image view and the 3D view (a linked selection).
pub const SELECTED_TRACK: Color32 = Color32::from_rgb(80, 255, 240);
/// The point under the cursor in the other view (the 3D view's hovered cloud point in the image).
pub const HOVER_MARKER: Color32 = Color32::WHITE;
/// The dark rim under [`HOVER_MARKER`], so the marker shows on light surfaces too.
pub const HOVER_MARKER_RIM: Color32 = Color32::from_gray(20);
/// The image camera's frustum.
pub const FRUSTUM_COLOR: [u8; 4] = [235, 200, 70, 255];
/// Axis colours: x red, y green, z blue.
pub const AXIS_COLORS: [[u8; 4]; 3] = [[230, 60, 60, 255], [60, 200, 80, 255], [70, 120, 245, 255]];
/// Points of a cloud that has fewer colours than points (sRGB).
pub const UNCOLOURED_POINT: [u8; 3] = [200, 200, 200];

/// An opaque colour as the renderer's sRGB `[u8; 4]`.
pub fn rgba(c: Color32) -> [u8; 4] {
    [c.r(), c.g(), c.b(), 255]
}

/// A joint far from its limits (joint panel bar).
pub const JOINT_FREE_GREEN: Color32 = Color32::from_rgb(80, 200, 100);
/// A joint at (or beyond) a limit (joint panel bar).
pub const JOINT_AT_LIMIT_RED: Color32 = Color32::from_rgb(235, 60, 60);

/// The joint panel's bar colour for a joint whose distance to its nearer limit is
/// `margin_fraction` of its range: green at ≥ 0.25, through [`JOINT_LIMIT_YELLOW`] at 0.125, to
/// red at 0 (and beyond).
pub fn joint_limit_colour(margin_fraction: f64) -> Color32 {
    let lerp = |a: Color32, b: Color32, t: f64| {
        let t = t.clamp(0.0, 1.0) as f32;
        let mix = |x: u8, y: u8| (x as f32 + (y as f32 - x as f32) * t).round() as u8;
        Color32::from_rgb(mix(a.r(), b.r()), mix(a.g(), b.g()), mix(a.b(), b.b()))
    };
    let m = if margin_fraction.is_finite() {
        margin_fraction
    } else {
        0.0
    };
    if m >= 0.125 {
        lerp(JOINT_LIMIT_YELLOW, JOINT_FREE_GREEN, (m - 0.125) / 0.125)
    } else {
        lerp(JOINT_AT_LIMIT_RED, JOINT_LIMIT_YELLOW, m / 0.125)
    }
}
