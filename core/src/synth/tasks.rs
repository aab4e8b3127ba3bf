//! Tasks of the synthetic benchmark: what scene each needs, the instruction (templates, paraphrases,
//! free-form variants) and a plausible 6-DoF motion of the target plus the grasp that carries it.

use crate::baselines::smoothstep;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::objects::{drawer_handle_in_drawer, ObjectKind, SceneObject};
use super::scene::{SceneNeeds, SynthScene};
use crate::rng::Rng;

/// The task families (the `task` tag).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum TaskKind {
    Pick,
    MoveNear,
    PlaceOn,
    PlaceIn,
    PushLeft,
    PushRight,
    Rotate,
    OpenDrawer,
    CloseDrawer,
}

impl TaskKind {
    pub const ALL: [TaskKind; 9] = [
        TaskKind::Pick,
        TaskKind::MoveNear,
        TaskKind::PlaceOn,
        TaskKind::PlaceIn,
        TaskKind::PushLeft,
        TaskKind::PushRight,
        TaskKind::Rotate,
        TaskKind::OpenDrawer,
        TaskKind::CloseDrawer,
    ];

    /// The tag written to `tags.task`.
    pub fn as_str(self) -> &'static str {
        match self {
            TaskKind::Pick => "pick",
            TaskKind::MoveNear => "move_near",
            TaskKind::PlaceOn => "place_on",
            TaskKind::PlaceIn => "place_in",
            TaskKind::PushLeft => "push_left",
            TaskKind::PushRight => "push_right",
            TaskKind::Rotate => "rotate",
            TaskKind::OpenDrawer => "open_drawer",
            TaskKind::CloseDrawer => "close_drawer",
        }
    }

    /// Relative frequency in generated sets.
    fn weight(self) -> f64 {
        match self {
            TaskKind::Pick => 2.0,
            TaskKind::MoveNear => 2.5,
            TaskKind::PlaceOn => 1.5,
            TaskKind::PlaceIn => 1.0,
            TaskKind::PushLeft | TaskKind::PushRight => 1.0,
            TaskKind::Rotate => 0.8,
            TaskKind::OpenDrawer | TaskKind::CloseDrawer => 0.8,
        }
    }

    /// Samples a task by weight.
    pub fn sample(rng: &mut Rng) -> TaskKind {
        let total: f64 = Self::ALL.iter().map(|t| t.weight()).sum();
        let mut u = rng.range(0.0, total);
        for t in Self::ALL {
            u -= t.weight();
            if u < 0.0 {
                return t;
            }
        }
        TaskKind::Pick
    }

    /// The scene this task needs. The target is always the first requested object (or a drawer).
    pub fn needs(self, rng: &mut Rng) -> SceneNeeds {
        let graspable = [
            ObjectKind::Block,
            ObjectKind::Can,
            ObjectKind::Bottle,
            ObjectKind::Ball,
            ObjectKind::Cup,
        ];
        let small = [ObjectKind::Block, ObjectKind::Ball, ObjectKind::Can];
        let pick = |rng: &mut Rng, from: &[ObjectKind]| {
            from.get(rng.below(from.len()))
                .copied()
                .unwrap_or(ObjectKind::Block)
        };
        let num_objects = 2 + rng.below(3);
        match self {
            TaskKind::Pick | TaskKind::PushLeft | TaskKind::PushRight => SceneNeeds {
                kinds: vec![pick(rng, &graspable)],
                cabinet: false,
                num_objects,
            },
            TaskKind::MoveNear => {
                let reference = pick(rng, &super::objects::TABLETOP_KINDS);
                SceneNeeds {
                    kinds: vec![pick(rng, &graspable), reference],
                    cabinet: false,
                    num_objects,
                }
            }
            TaskKind::PlaceOn => SceneNeeds {
                kinds: vec![pick(rng, &small), ObjectKind::Block],
                cabinet: false,
                num_objects,
            },
            TaskKind::PlaceIn => SceneNeeds {
                kinds: vec![pick(rng, &small), ObjectKind::Bowl],
                cabinet: false,
                num_objects,
            },
            TaskKind::Rotate => SceneNeeds {
                kinds: vec![ObjectKind::Block],
                cabinet: false,
                num_objects,
            },
            TaskKind::OpenDrawer | TaskKind::CloseDrawer => SceneNeeds {
                kinds: vec![],
                cabinet: true,
                num_objects: rng.below(3),
            },
        }
    }
}

/// A task instantiated in a scene.
#[derive(Clone, Debug)]
pub struct TaskPlan {
    pub kind: TaskKind,
    /// Index of the object that moves.
    pub target: usize,
    /// Index of the reference object (move near / place on / place in).
    pub reference: Option<usize>,
    pub instruction: String,
    /// `world_from_object` of the target at each step.
    pub target_poses: Vec<Isometry3<f64>>,
    /// Grasp pose in world at step 0 (position = grasp point, z axis = approach direction).
    pub world_from_grasp: Isometry3<f64>,
}

/// A right-handed frame with `z` as its third axis and `x` as close to `x_hint` as possible.
fn frame_from_z(z: Vector3<f64>, x_hint: Vector3<f64>) -> UnitQuaternion<f64> {
    let z = z.normalize();
    let mut x = x_hint - z * x_hint.dot(&z);
    if x.norm() < 1e-6 {
        x = z.cross(&Vector3::y());
        if x.norm() < 1e-6 {
            x = z.cross(&Vector3::x());
        }
    }
    let x = x.normalize();
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The table-plane direction that appears as image-left (−x of the camera), normalised.
fn image_left_on_table(scene: &SynthScene) -> Vector3<f64> {
    let right = scene.world_from_camera.rotation * Vector3::x();
    let flat = Vector3::new(right.x, right.y, 0.0);
    if flat.norm() < 1e-9 {
        -Vector3::x()
    } else {
        -flat.normalize()
    }
}

fn pick_template<'a>(rng: &mut Rng, templates: &[&'a str]) -> &'a str {
    templates
        .get(rng.below(templates.len()))
        .copied()
        .unwrap_or("")
}

/// How an object is called in one instruction: its name, an alias, or just the noun when unique.
fn refer(obj: &SceneObject, scene: &SynthScene, rng: &mut Rng) -> String {
    let u = rng.f64();
    // Aliases that no other object could also be called ("apple" for two balls, "red block" for a cube).
    let others = || scene.objects.iter().filter(|o| !std::ptr::eq(*o, obj));
    let unambiguous: Vec<&String> = obj
        .aliases
        .iter()
        .filter(|a| others().all(|o| &o.name != *a && !o.aliases.contains(a)))
        .collect();
    if u < 0.25 && !unambiguous.is_empty() {
        return unambiguous[rng.below(unambiguous.len())].clone();
    }
    if u < 0.4 {
        let noun = obj.name.split(' ').next_back().unwrap_or(&obj.name);
        let unique = scene
            .objects
            .iter()
            .filter(|o| o.kind == obj.kind || o.name.ends_with(noun))
            .count()
            == 1;
        if unique && obj.kind != ObjectKind::Drawer {
            return noun.to_string();
        }
    }
    obj.name.clone()
}

/// Fills `{x}` / `{y}` and applies a free-form variation (politeness, casing, punctuation).
fn realise(template: &str, x: &str, y: &str, rng: &mut Rng) -> String {
    let mut s = template.replace("{x}", x).replace("{y}", y);
    let question = s.ends_with('?');
    // Templates written as full sentences ("Take the ...", "I need ...") get no "please" in front.
    let sentence = template.starts_with(|c: char| c.is_ascii_uppercase());
    match rng.below(6) {
        0 if !question && !sentence => s = format!("please {s}"),
        1 if !question => s = format!("{s}, please"),
        _ => {}
    }
    if rng.chance(0.5) {
        let mut c = s.chars();
        if let Some(f) = c.next() {
            s = f.to_uppercase().collect::<String>() + c.as_str();
        }
    }
    if !question && rng.chance(0.4) {
        s.push('.');
    }
    s
}

/// The instruction for a task, in one of many phrasings.
pub fn instruction(
    kind: TaskKind,
    scene: &SynthScene,
    target: usize,
    reference: Option<usize>,
    extra: &str,
    rng: &mut Rng,
) -> String {
    let x = scene
        .objects
        .get(target)
        .map(|o| refer(o, scene, rng))
        .unwrap_or_default();
    let y = reference
        .and_then(|r| scene.objects.get(r))
        .map(|o| refer(o, scene, rng))
        .unwrap_or_default();
    let templates: &[&str] = match kind {
        TaskKind::Pick => &[
            "pick up the {x}",
            "pick the {x}",
            "pick {x}",
            "grab the {x}",
            "lift the {x}",
            "take the {x}",
            "Could you take the {x}?",
            "can you pick up the {x} for me?",
            "I need the {x}, pick it up",
            "lift the {x} off the table",
        ],
        TaskKind::MoveNear => &[
            "move the {x} near the {y}",
            "move {x} near {y}",
            "put the {x} next to the {y}",
            "bring the {x} close to the {y}",
            "place the {x} beside the {y}",
            "Could you move the {x} over to the {y}?",
            "take the {x} and set it down by the {y}",
        ],
        TaskKind::PlaceOn => &[
            "put the {x} on top of the {y}",
            "place the {x} on the {y}",
            "stack the {x} on the {y}",
            "Take the {x} to put it on top of the {y}",
            "can you put the {x} onto the {y}?",
        ],
        TaskKind::PlaceIn => &[
            "put the {x} in the {y}",
            "place the {x} into the {y}",
            "drop the {x} into the {y}",
            "put {x} into {y}",
            "Could you put the {x} inside the {y}?",
        ],
        TaskKind::PushLeft => &[
            "push the {x} to the left",
            "slide the {x} left",
            "nudge the {x} a bit to the left",
            "push {x} left",
            "move the {x} leftwards by pushing it",
        ],
        TaskKind::PushRight => &[
            "push the {x} to the right",
            "slide the {x} right",
            "nudge the {x} a bit to the right",
            "push {x} right",
            "move the {x} rightwards by pushing it",
        ],
        TaskKind::Rotate => {
            if extra == "clockwise" {
                &[
                    "rotate the {x} clockwise",
                    "turn the {x} clockwise",
                    "twist the {x} to the right",
                    "spin {x} clockwise",
                ]
            } else {
                &[
                    "rotate the {x} counterclockwise",
                    "turn the {x} anticlockwise",
                    "twist the {x} to the left",
                    "spin {x} counterclockwise",
                ]
            }
        }
        TaskKind::OpenDrawer => &[
            "open the {x}",
            "pull the {x} open",
            "open {x}",
            "Could you open the {x}?",
            "pull out the {x}",
        ],
        TaskKind::CloseDrawer => &[
            "close the {x}",
            "push the {x} shut",
            "close {x}",
            "Could you close the {x}?",
            "shut the {x}",
        ],
    };
    let t = pick_template(rng, templates);
    realise(t, &x, &y, rng)
}

/// Plans a task in a scene built from `kind.needs()`: picks target/reference and the motion.
/// For drawer tasks the scene's drawer is opened first when it must start open. `None` if infeasible.
pub fn plan(
    kind: TaskKind,
    scene: &mut SynthScene,
    horizon: usize,
    rng: &mut Rng,
) -> Option<TaskPlan> {
    let h = horizon.max(2);
    let steps: Vec<f64> = (0..h).map(|t| t as f64 / (h - 1) as f64).collect();
    let first_tabletop = scene
        .objects
        .iter()
        .position(|o| !matches!(o.kind, ObjectKind::Cabinet | ObjectKind::Drawer));
    let up = Vector3::z();
    match kind {
        TaskKind::OpenDrawer | TaskKind::CloseDrawer => {
            let drawers: Vec<usize> = scene
                .objects
                .iter()
                .enumerate()
                .filter(|(_, o)| o.kind == ObjectKind::Drawer)
                .map(|(i, _)| i)
                .collect();
            let target = *rng.pick(&drawers)?;
            let cabinet_depth = scene.objects.first().map_or(0.1, |c| c.footprint_m * 0.5);
            let travel = rng.range(0.08, cabinet_depth.clamp(0.09, 0.16));
            let closed = scene.objects[target].world_from_object;
            let outward = closed.rotation * -Vector3::y();
            let open = Isometry3::from_parts(
                Translation3::from(closed.translation.vector + outward * travel),
                closed.rotation,
            );
            let (from, to) = if kind == TaskKind::OpenDrawer {
                (closed, open)
            } else {
                (open, closed)
            };
            scene.objects[target].world_from_object = from;
            let target_poses = steps
                .iter()
                .map(|&s| {
                    let a = smoothstep(s);
                    Isometry3::from_parts(
                        Translation3::from(
                            from.translation.vector * (1.0 - a) + to.translation.vector * a,
                        ),
                        from.rotation,
                    )
                })
                .collect();
            let handle = from * Point3::from(drawer_handle_in_drawer());
            let world_from_grasp = Isometry3::from_parts(
                Translation3::from(handle.coords),
                frame_from_z(-outward, up),
            );
            let instruction = instruction(kind, scene, target, None, "", rng);
            Some(TaskPlan {
                kind,
                target,
                reference: None,
                instruction,
                target_poses,
                world_from_grasp,
            })
        }
        _ => {
            let target = first_tabletop?;
            let obj = scene.objects[target].clone();
            let start = obj.world_from_object;
            let p0 = start.translation.vector;
            let reference = match kind {
                TaskKind::MoveNear | TaskKind::PlaceOn | TaskKind::PlaceIn => Some(target + 1),
                _ => None,
            };
            let refobj = reference.and_then(|r| scene.objects.get(r)).cloned();
            // Top-down grasp at the top centre, closing along the object's x axis.
            let top_grasp = Isometry3::from_parts(
                Translation3::from(p0 + up * obj.height_m),
                frame_from_z(-up, start.rotation * Vector3::x()),
            );
            let mut extra = "";
            let (target_poses, world_from_grasp): (Vec<Isometry3<f64>>, Isometry3<f64>) = match kind
            {
                TaskKind::Pick => {
                    let lift = rng.range(0.08, 0.18);
                    let drift = Vector3::new(rng.range(-0.03, 0.03), rng.range(-0.03, 0.03), 0.0);
                    let tilt = rng.range(-0.15, 0.15);
                    let poses = steps
                        .iter()
                        .map(|&s| {
                            let a = smoothstep(s);
                            let rot = UnitQuaternion::from_euler_angles(tilt * a, 0.0, 0.0)
                                * start.rotation;
                            Isometry3::from_parts(
                                Translation3::from(p0 + up * (lift * a) + drift * a),
                                rot,
                            )
                        })
                        .collect();
                    (poses, top_grasp)
                }
                TaskKind::MoveNear | TaskKind::PlaceOn | TaskKind::PlaceIn => {
                    let r = refobj?;
                    let q = r.world_from_object.translation.vector;
                    let (goal, final_z) = match kind {
                        TaskKind::MoveNear => {
                            let mut dir = Vector3::new(p0.x - q.x, p0.y - q.y, 0.0);
                            // Come to rest on a random side, mostly the side facing the start.
                            let angle = rng.range(-1.0, 1.0);
                            dir = UnitQuaternion::from_euler_angles(0.0, 0.0, angle) * dir;
                            let dir = if dir.norm() < 1e-9 {
                                Vector3::x()
                            } else {
                                dir.normalize()
                            };
                            let gap = obj.footprint_m + r.footprint_m + rng.range(0.01, 0.04);
                            (Vector3::new(q.x, q.y, 0.0) + dir * gap, 0.0)
                        }
                        TaskKind::PlaceOn => (Vector3::new(q.x, q.y, 0.0), r.height_m),
                        _ => (Vector3::new(q.x, q.y, 0.0), 0.01),
                    };
                    let arc = rng.range(0.06, 0.14) + final_z;
                    let yaw = rng.range(-0.6, 0.6);
                    let poses = steps
                        .iter()
                        .map(|&s| {
                            let a = smoothstep(s);
                            let xy = p0 * (1.0 - a) + goal * a;
                            let z = final_z * a + arc * (std::f64::consts::PI * s).sin();
                            let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw * a)
                                * start.rotation;
                            Isometry3::from_parts(Translation3::new(xy.x, xy.y, z), rot)
                        })
                        .collect();
                    (poses, top_grasp)
                }
                TaskKind::PushLeft | TaskKind::PushRight => {
                    let left = image_left_on_table(scene);
                    let dir = if kind == TaskKind::PushLeft {
                        left
                    } else {
                        -left
                    };
                    let dist = rng.range(0.08, 0.18);
                    let spin = rng.range(-0.3, 0.3);
                    let poses = steps
                        .iter()
                        .map(|&s| {
                            let a = smoothstep(s);
                            let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, spin * a)
                                * start.rotation;
                            Isometry3::from_parts(Translation3::from(p0 + dir * (dist * a)), rot)
                        })
                        .collect();
                    // Push from behind at mid height, approaching along the push direction.
                    let contact = p0 + up * (obj.height_m * 0.5) - dir * obj.footprint_m;
                    (
                        poses,
                        Isometry3::from_parts(Translation3::from(contact), frame_from_z(dir, up)),
                    )
                }
                TaskKind::Rotate => {
                    let clockwise = rng.chance(0.5);
                    extra = if clockwise {
                        "clockwise"
                    } else {
                        "counterclockwise"
                    };
                    // Clockwise seen from above is a negative turn about world z.
                    let angle = rng.range(0.8, 1.8) * if clockwise { -1.0 } else { 1.0 };
                    let lift = rng.range(0.0, 0.03);
                    let poses = steps
                        .iter()
                        .map(|&s| {
                            let a = smoothstep(s);
                            let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, angle * a)
                                * start.rotation;
                            Isometry3::from_parts(
                                Translation3::from(
                                    p0 + up * (lift * (std::f64::consts::PI * s).sin()),
                                ),
                                rot,
                            )
                        })
                        .collect();
                    (poses, top_grasp)
                }
                TaskKind::OpenDrawer | TaskKind::CloseDrawer => return None,
            };
            let instruction = instruction(kind, scene, target, reference, extra, rng);
            Some(TaskPlan {
                kind,
                target,
                reference,
                instruction,
                target_poses,
                world_from_grasp,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_sampling_covers_every_kind() {
        let mut rng = Rng::new(5);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..500 {
            seen.insert(TaskKind::sample(&mut rng));
        }
        assert_eq!(seen.len(), TaskKind::ALL.len());
    }

    #[test]
    fn frames_are_right_handed_with_the_requested_z() {
        let q = frame_from_z(Vector3::new(0.0, 0.0, -1.0), Vector3::new(1.0, 1.0, 0.0));
        let z = q * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
        let (x, y) = (q * Vector3::x(), q * Vector3::y());
        assert!((x.cross(&y) - z).norm() < 1e-12);
    }

    #[test]
    fn realise_fills_slots() {
        let mut rng = Rng::new(1);
        for _ in 0..20 {
            let s = realise(
                "move the {x} near the {y}",
                "red block",
                "blue cup",
                &mut rng,
            );
            assert!(s.contains("red block") && s.contains("blue cup"), "{s}");
        }
    }
}
