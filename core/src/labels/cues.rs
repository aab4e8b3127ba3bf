//! Scene cues for the suspicion ranking: what the instruction and the RGB-D observation say about the
//! motion an arrow should draw, without any flow model.
//!
//! **The task class** comes from the instruction's words ([`task_class`]): a drawer to open or close,
//! a rotation, a push to the left or right, placing the object near / on / in another one, picking it
//! up, or none of these.
//!
//! **The expected direction** is the image direction of a 10 cm motion of the target in 3-D, where the
//! class names one ([`expected_motion_camera`]): up (world +z, from the episode's `world_from_camera`)
//! for a pick, left or right on the support plane (the camera's x axis flattened onto it) for a push,
//! towards or away from the camera on the support plane for opening or closing a drawer. The target's
//! 3-D point is its box centre lifted with the median depth of the inner half of the box. An arrow is
//! compared with that 10 cm motion `e` (pixels) by its component along `e` and across it, both in units
//! of `|e|`: a correct arrow lies along it at a plausible multiple, a reversed one has a negative
//! component, an overly short one a small one, a wrong end point a large cross component.
//!
//! **Other objects** (for placing tasks, whose motion ends near, on or in another object): pixels whose
//! depth puts them 1–30 cm above the support plane, within 70 cm of the target and outside the target's
//! box. The support plane's height is the median height (along up) of the pixels in a ring around the
//! target box. The arrow's end, and its mirror image about the start, are measured by their distance to
//! the nearest such pixel, in metres at the target's depth: a placing arrow should end on or beside an
//! object, a reversed one usually ends on bare table while its mirror image does not.
//!
//! Every cue is `None` when what it needs (depth, `world_from_camera`, a box, a class with a
//! direction) is missing.

use nalgebra::Vector3;
use serde::Serialize;

use crate::camera::PinholeCamera;
use crate::scene::DepthMap;
use crate::visual_prompt::Arrow;

/// What the instruction asks for, as far as the arrow's expected motion is concerned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskClass {
    /// Lift the object: up in 3-D.
    Pick,
    /// Move it near / on / into another object.
    Place,
    PushLeft,
    PushRight,
    /// Rotate in place: the object's centre hardly moves.
    Rotate,
    OpenDrawer,
    CloseDrawer,
    /// None of the above.
    Other,
}

impl TaskClass {
    pub const ALL: [TaskClass; 8] = [
        TaskClass::Pick,
        TaskClass::Place,
        TaskClass::PushLeft,
        TaskClass::PushRight,
        TaskClass::Rotate,
        TaskClass::OpenDrawer,
        TaskClass::CloseDrawer,
        TaskClass::Other,
    ];

    /// Index into [`TaskClass::ALL`].
    pub fn index(self) -> usize {
        TaskClass::ALL
            .iter()
            .position(|c| *c == self)
            .unwrap_or(TaskClass::ALL.len() - 1)
    }

    /// How the class is named in reasons.
    pub fn phrase(self) -> &'static str {
        match self {
            TaskClass::Pick => "a pick-up",
            TaskClass::Place => "placing near/on/in another object",
            TaskClass::PushLeft => "a push to the left",
            TaskClass::PushRight => "a push to the right",
            TaskClass::Rotate => "a rotation in place",
            TaskClass::OpenDrawer => "opening a drawer",
            TaskClass::CloseDrawer => "closing a drawer",
            TaskClass::Other => "the instruction",
        }
    }
}

fn words(instruction: &str) -> Vec<String> {
    instruction
        .to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_string)
        .collect()
}

/// The task class of an instruction, from its words (first match in this order: drawer, rotation,
/// push left/right, placing, picking).
pub fn task_class(instruction: &str) -> TaskClass {
    let w = words(instruction);
    let has = |s: &str| w.iter().any(|x| x == s);
    let any = |list: &[&str]| list.iter().any(|s| has(s));
    if has("drawer") {
        if any(&["close", "shut"]) {
            return TaskClass::CloseDrawer;
        }
        if any(&["open", "pull"]) {
            return TaskClass::OpenDrawer;
        }
        return TaskClass::Other;
    }
    if any(&[
        "rotate",
        "turn",
        "twist",
        "spin",
        "clockwise",
        "counterclockwise",
        "anticlockwise",
    ]) {
        return TaskClass::Rotate;
    }
    let left = any(&["left", "leftwards"]);
    let right = any(&["right", "rightwards"]);
    if left != right && any(&["push", "slide", "nudge", "move", "shift"]) {
        return if left {
            TaskClass::PushLeft
        } else {
            TaskClass::PushRight
        };
    }
    if any(&[
        "near", "next", "beside", "by", "close", "onto", "on", "top", "stack", "in", "into",
        "inside", "over",
    ]) && !any(&["off"])
    {
        return TaskClass::Place;
    }
    if any(&["pick", "lift", "grab", "take", "raise"]) {
        return TaskClass::Pick;
    }
    TaskClass::Other
}

/// What [`scene_cues`] looks at besides the arrow.
#[derive(Clone, Copy, Debug)]
pub struct CueInput<'a> {
    pub class: TaskClass,
    /// The target's box `[x_min, y_min, x_max, y_max]`.
    pub bbox: [f64; 4],
    pub camera: &'a PinholeCamera,
    pub depth: &'a DepthMap,
    /// `world_from_camera` (world z up), if recorded.
    pub world_from_camera: Option<&'a [[f64; 4]; 4]>,
}

/// The measurements of [`scene_cues`] (`None` where not measurable).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct SceneCues {
    /// The target's depth, m.
    pub target_depth_m: Option<f64>,
    /// The arrow's length in metres at the target's depth (pixels × depth / focal length).
    pub length_m: Option<f64>,
    /// Length in pixels of a 10 cm motion of the target in the expected direction.
    pub expected_10cm_px: Option<f64>,
    /// The arrow's component along the expected 10 cm motion, in units of it (negative: against).
    pub along: Option<f64>,
    /// The arrow's component across the expected motion, in units of it (≥ 0).
    pub across: Option<f64>,
    /// Distance from the arrow's end to the nearest other object, m (placing tasks).
    pub end_to_object_m: Option<f64>,
    /// The same for the arrow's mirror image about its start.
    pub mirror_end_to_object_m: Option<f64>,
}

/// The target's 3-D point (camera frame): the box centre lifted with the median depth of the inner
/// half of the box.
fn target_point(bbox: [f64; 4], camera: &PinholeCamera, depth: &DepthMap) -> Option<Vector3<f64>> {
    let (cx, cy) = (0.5 * (bbox[0] + bbox[2]), 0.5 * (bbox[1] + bbox[3]));
    let (hw, hh) = (0.25 * (bbox[2] - bbox[0]), 0.25 * (bbox[3] - bbox[1]));
    let mut ds: Vec<f32> = Vec::new();
    let (x0, x1) = ((cx - hw).floor() as i64, (cx + hw).ceil() as i64);
    let (y0, y1) = ((cy - hh).floor() as i64, (cy + hh).ceil() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if let Some(d) = depth.get(x, y) {
                ds.push(d);
            }
        }
    }
    if ds.is_empty() {
        return None;
    }
    ds.sort_by(|a, b| a.total_cmp(b));
    let d = ds[ds.len() / 2] as f64;
    let p = camera.unproject([cx, cy], d);
    Some(Vector3::new(p[0], p[1], p[2]))
}

/// World up in the camera frame (the third row of `world_from_camera`'s rotation), normalised.
fn up_in_camera(m: &[[f64; 4]; 4]) -> Option<Vector3<f64>> {
    let up = Vector3::new(m[2][0], m[2][1], m[2][2]);
    let n = up.norm();
    (n > 1e-9 && n.is_finite()).then(|| up / n)
}

/// `v` flattened onto the plane orthogonal to `up`, normalised.
fn flatten(v: Vector3<f64>, up: Vector3<f64>) -> Option<Vector3<f64>> {
    let f = v - up * v.dot(&up);
    let n = f.norm();
    (n > 1e-9).then(|| f / n)
}

/// The unit 3-D direction (camera frame) of the motion the class expects at target point `p`.
pub fn expected_motion_camera(
    class: TaskClass,
    p: Vector3<f64>,
    up: Vector3<f64>,
) -> Option<Vector3<f64>> {
    let left = || flatten(-Vector3::x(), up);
    let toward_camera = || flatten(-p, up);
    match class {
        TaskClass::Pick => Some(up),
        TaskClass::PushLeft => left(),
        TaskClass::PushRight => left().map(|v| -v),
        TaskClass::OpenDrawer => toward_camera(),
        TaskClass::CloseDrawer => toward_camera().map(|v| -v),
        TaskClass::Place | TaskClass::Rotate | TaskClass::Other => None,
    }
}

fn project(camera: &PinholeCamera, p: Vector3<f64>) -> Option<[f64; 2]> {
    camera.project([p.x, p.y, p.z])
}

/// Pixels of other objects: 1–30 cm above the support plane, within 70 cm of the target, outside the
/// target box (grown by 1 px).
fn other_object_pixels(
    input: &CueInput<'_>,
    p: Vector3<f64>,
    up: Vector3<f64>,
) -> Option<Vec<[f64; 2]>> {
    let (w, h) = (input.depth.width as i64, input.depth.height as i64);
    let b = input.bbox;
    let (bw, bh) = (b[2] - b[0], b[3] - b[1]);
    let grow = bw.max(bh).max(4.0);
    let in_box =
        |x: f64, y: f64, g: f64| x >= b[0] - g && x <= b[2] + g && y >= b[1] - g && y <= b[3] + g;
    let point = |x: i64, y: i64| {
        input.depth.get(x, y).map(|d| {
            let q = input.camera.unproject([x as f64, y as f64], d as f64);
            Vector3::new(q[0], q[1], q[2])
        })
    };
    // The support plane's height: median over a ring around the box.
    let mut ring: Vec<f64> = Vec::new();
    for y in ((b[1] - grow).floor() as i64).max(0)..=((b[3] + grow).ceil() as i64).min(h - 1) {
        for x in ((b[0] - grow).floor() as i64).max(0)..=((b[2] + grow).ceil() as i64).min(w - 1) {
            if in_box(x as f64, y as f64, 1.0) {
                continue;
            }
            if let Some(q) = point(x, y) {
                ring.push(q.dot(&up));
            }
        }
    }
    if ring.is_empty() {
        return None;
    }
    ring.sort_by(|a, b| a.total_cmp(b));
    let table = ring[ring.len() / 2];
    let mut out = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if in_box(x as f64, y as f64, 1.0) {
                continue;
            }
            let Some(q) = point(x, y) else { continue };
            let height = q.dot(&up) - table;
            let horizontal = (q - p) - up * (q - p).dot(&up);
            if (0.01..=0.3).contains(&height) && horizontal.norm() <= 0.7 {
                out.push([x as f64, y as f64]);
            }
        }
    }
    Some(out)
}

fn nearest_px(points: &[[f64; 2]], q: [f64; 2]) -> Option<f64> {
    points
        .iter()
        .map(|p| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
        .min_by(|a, b| a.total_cmp(b))
}

/// Largest distance reported by [`SceneCues::end_to_object_m`] (also when no object is found).
pub const MAX_OBJECT_DISTANCE_M: f64 = 0.3;

/// Measures `arrow` against the scene (see the module docs).
pub fn scene_cues(arrow: &Arrow, input: &CueInput<'_>) -> SceneCues {
    let mut c = SceneCues::default();
    let Some(p) = target_point(input.bbox, input.camera, input.depth) else {
        return c;
    };
    let z = p.z;
    let focal = 0.5 * (input.camera.fx + input.camera.fy);
    if !(z > 0.0 && focal > 0.0) {
        return c;
    }
    let m_per_px = z / focal;
    c.target_depth_m = Some(z);
    let a = [arrow.end[0] - arrow.start[0], arrow.end[1] - arrow.start[1]];
    let len_px = (a[0] * a[0] + a[1] * a[1]).sqrt();
    c.length_m = Some(len_px * m_per_px);
    let Some(up) = input.world_from_camera.and_then(up_in_camera) else {
        return c;
    };
    if let Some(dir) = expected_motion_camera(input.class, p, up) {
        if let (Some(s), Some(e)) = (
            project(input.camera, p),
            project(input.camera, p + dir * 0.1),
        ) {
            let ev = [e[0] - s[0], e[1] - s[1]];
            let el = (ev[0] * ev[0] + ev[1] * ev[1]).sqrt();
            if el > 0.5 {
                let u = [ev[0] / el, ev[1] / el];
                c.expected_10cm_px = Some(el);
                c.along = Some((a[0] * u[0] + a[1] * u[1]) / el);
                c.across = Some((a[0] * u[1] - a[1] * u[0]).abs() / el);
            }
        }
    }
    if input.class == TaskClass::Place {
        if let Some(pixels) = other_object_pixels(input, p, up) {
            let dist = |q: [f64; 2]| {
                nearest_px(&pixels, q).map_or(MAX_OBJECT_DISTANCE_M, |d| {
                    (d * m_per_px).min(MAX_OBJECT_DISTANCE_M)
                })
            };
            c.end_to_object_m = Some(dist(arrow.end));
            c.mirror_end_to_object_m = Some(dist([arrow.start[0] - a[0], arrow.start[1] - a[1]]));
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classes_from_words() {
        assert_eq!(task_class("pick up the red block"), TaskClass::Pick);
        assert_eq!(task_class("lift the cup off the table"), TaskClass::Pick);
        assert_eq!(task_class("I need the can, pick it up"), TaskClass::Pick);
        assert_eq!(
            task_class("put the ball in the blue bowl"),
            TaskClass::Place
        );
        assert_eq!(
            task_class("bring the can close to the cup"),
            TaskClass::Place
        );
        assert_eq!(
            task_class("Could you move the can over to the yellow block?"),
            TaskClass::Place
        );
        assert_eq!(
            task_class("move the cup leftwards by pushing it"),
            TaskClass::PushLeft
        );
        assert_eq!(
            task_class("slide the box right, please"),
            TaskClass::PushRight
        );
        assert_eq!(task_class("twist the block to the left"), TaskClass::Rotate);
        assert_eq!(task_class("pull out the top drawer"), TaskClass::OpenDrawer);
        assert_eq!(
            task_class("push the bottom drawer shut"),
            TaskClass::CloseDrawer
        );
        assert_eq!(task_class("wave"), TaskClass::Other);
    }

    /// A camera 1 m above a table looking straight down at it would see no "up" in the image; this
    /// one looks down at 45°: world up appears as image up.
    #[test]
    fn pick_expects_image_up_and_measures_along_and_across() {
        let camera = PinholeCamera::centred(64, 64, 64.0);
        let depth = DepthMap {
            width: 64,
            height: 64,
            depth_m: vec![1.0; 64 * 64],
        };
        let s = std::f64::consts::FRAC_1_SQRT_2;
        // Camera axes in world: x = world x, y (down) = (0, s, -s)... rows of world_from_camera.
        let world_from_camera = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, -s, s, 0.0],
            [0.0, -s, -s, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let input = CueInput {
            class: TaskClass::Pick,
            bbox: [28.0, 28.0, 36.0, 36.0],
            camera: &camera,
            depth: &depth,
            world_from_camera: Some(&world_from_camera),
        };
        let up_arrow = Arrow::new([32.0, 32.0], [32.0, 22.0]);
        let c = scene_cues(&up_arrow, &input);
        let e = c.expected_10cm_px.expect("a direction for a pick");
        assert!(e > 3.0 && e < 8.0, "{c:?}");
        assert!(c.along.expect("along") > 1.0, "{c:?}");
        assert!(c.across.expect("across") < 0.2, "{c:?}");
        let down = scene_cues(&Arrow::new([32.0, 32.0], [32.0, 42.0]), &input);
        assert!(down.along.expect("along") < -1.0, "{down:?}");
        let sideways = scene_cues(&Arrow::new([32.0, 32.0], [42.0, 32.0]), &input);
        assert!(sideways.across.expect("across") > 1.0, "{sideways:?}");
        assert!((c.length_m.expect("length") - 10.0 / 64.0).abs() < 1e-9);
    }

    /// A camera looking straight down at a table 1 m away, with another object 5 cm tall to the
    /// right of the target: a placing arrow ending on it is 0 m from an object, one ending on bare
    /// table is far, and the mirror image is measured too.
    #[test]
    fn placing_end_against_other_objects() {
        let camera = PinholeCamera::centred(64, 64, 64.0);
        let mut depth_m = vec![1.0f32; 64 * 64];
        for y in 28..=36 {
            for x in 48..=56 {
                depth_m[y * 64 + x] = 0.95;
            }
        }
        let depth = DepthMap {
            width: 64,
            height: 64,
            depth_m,
        };
        let world_from_camera = [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, -1.0, 0.0, 0.0],
            [0.0, 0.0, -1.0, 1.0],
            [0.0, 0.0, 0.0, 1.0],
        ];
        let input = CueInput {
            class: TaskClass::Place,
            bbox: [28.0, 28.0, 36.0, 36.0],
            camera: &camera,
            depth: &depth,
            world_from_camera: Some(&world_from_camera),
        };
        let onto = scene_cues(&Arrow::new([32.0, 32.0], [50.0, 32.0]), &input);
        assert_eq!(onto.end_to_object_m, Some(0.0), "{onto:?}");
        assert!(
            onto.mirror_end_to_object_m.expect("mirror") > 0.25,
            "{onto:?}"
        );
        let reversed = scene_cues(&Arrow::new([32.0, 32.0], [14.0, 32.0]), &input);
        assert!(
            reversed.end_to_object_m.expect("end") > 0.25,
            "{reversed:?}"
        );
        assert_eq!(reversed.mirror_end_to_object_m, Some(0.0), "{reversed:?}");
        // Straight down there is no image direction for "up": no along/across for a pick.
        let pick = scene_cues(
            &Arrow::new([32.0, 32.0], [50.0, 32.0]),
            &CueInput {
                class: TaskClass::Pick,
                ..input
            },
        );
        assert_eq!(pick.along, None, "{pick:?}");
        assert_eq!(pick.end_to_object_m, None, "{pick:?}");
    }
}
