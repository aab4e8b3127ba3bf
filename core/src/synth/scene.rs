//! A synthetic tabletop scene: a textured table, an optional wall, objects placed without overlap,
//! a light and a camera looking at the table from a random viewpoint with plausible intrinsics.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::objects::{
    make_cabinet, make_object, Colour, ObjectKind, SceneObject, COLOURS, TABLETOP_KINDS,
};
use crate::camera::PinholeCamera;
use crate::rng::Rng;

/// Procedural table-top texture.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TableTexture {
    /// Wood grain: stripes along x between two tones.
    Wood {
        light: [f64; 3],
        dark: [f64; 3],
        stripes_per_m: f64,
    },
    /// Tiles of two colours.
    Checker {
        a: [f64; 3],
        b: [f64; 3],
        cell_m: f64,
    },
    /// One colour with fine speckles (laminate).
    Speckled { base: [f64; 3] },
}

/// The table: a rectangle at z = 0 centred on the world origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    pub half_x_m: f64,
    pub half_y_m: f64,
    pub texture: TableTexture,
}

/// A vertical wall at `y = y_m`, facing −y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wall {
    pub y_m: f64,
    pub albedo: [f64; 3],
}

/// A directional light plus ambient term.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Unit vector from surfaces towards the light (world frame).
    pub to_light: Vector3<f64>,
    pub intensity: f64,
    pub ambient: f64,
    /// Per-channel colour of the light.
    pub tint: [f64; 3],
}

/// Height of the floor below the table top.
pub const FLOOR_Z_M: f64 = -0.74;

/// Everything needed to render and animate one episode's scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthScene {
    pub objects: Vec<SceneObject>,
    pub table: Table,
    pub wall: Option<Wall>,
    pub floor_albedo: [f64; 3],
    pub lighting: Lighting,
    pub camera: PinholeCamera,
    pub world_from_camera: Isometry3<f64>,
}

/// The pose of an OpenCV camera (x right, y down, z forward) at `eye` looking at `target`, z up in world.
pub fn look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let forward = (target - eye).normalize();
    let mut right = forward.cross(&Vector3::z());
    if right.norm() < 1e-9 {
        right = Vector3::x();
    }
    let right = right.normalize();
    let down = forward.cross(&right);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

fn jitter(rng: &mut Rng, c: [f64; 3], amount: f64) -> [f64; 3] {
    let s = 1.0 + rng.range(-amount, amount);
    [
        (c[0] * s).clamp(0.0, 1.0),
        (c[1] * s).clamp(0.0, 1.0),
        (c[2] * s).clamp(0.0, 1.0),
    ]
}

fn sample_table(rng: &mut Rng) -> Table {
    let texture = match rng.below(3) {
        0 => {
            let light = jitter(rng, [0.55, 0.36, 0.2], 0.25);
            TableTexture::Wood {
                light,
                dark: [light[0] * 0.6, light[1] * 0.55, light[2] * 0.5],
                stripes_per_m: rng.range(25.0, 60.0),
            }
        }
        1 => {
            let a = jitter(rng, [0.75, 0.75, 0.72], 0.2);
            let b = jitter(rng, [0.35, 0.38, 0.42], 0.3);
            TableTexture::Checker {
                a,
                b,
                cell_m: rng.range(0.04, 0.1),
            }
        }
        _ => {
            let base = [
                rng.range(0.2, 0.8),
                rng.range(0.2, 0.8),
                rng.range(0.2, 0.8),
            ];
            TableTexture::Speckled { base }
        }
    };
    Table {
        half_x_m: 0.6,
        half_y_m: 0.45,
        texture,
    }
}

fn sample_lighting(rng: &mut Rng) -> Lighting {
    let az = rng.range(0.0, std::f64::consts::TAU);
    let el = rng.range(0.6, 1.35);
    let to_light = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()).normalize();
    let warm = rng.range(-0.08, 0.08);
    Lighting {
        to_light,
        intensity: rng.range(0.75, 1.25),
        ambient: rng.range(0.2, 0.42),
        tint: [1.0 + warm, 1.0, 1.0 - warm],
    }
}

/// Samples a camera around the table: azimuth within ±35° of the table front, elevation 35–70°,
/// 0.6–1.0 m away, horizontal field of view 45–65°, principal point within ±1 % of the centre.
pub fn sample_camera(rng: &mut Rng, size_px: u32) -> (PinholeCamera, Isometry3<f64>) {
    let az = -std::f64::consts::FRAC_PI_2 + rng.range(-0.6, 0.6);
    let el = rng.range(35f64.to_radians(), 70f64.to_radians());
    let dist = rng.range(0.6, 1.0);
    let target = Point3::new(
        rng.range(-0.05, 0.05),
        rng.range(-0.03, 0.08),
        rng.range(0.0, 0.06),
    );
    let eye = target + Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()) * dist;
    let fov = rng.range(45f64.to_radians(), 65f64.to_radians());
    let w = size_px as f64;
    let focal = 0.5 * w / (0.5 * fov).tan();
    let mut cam = PinholeCamera::centred(size_px, size_px, focal);
    cam.cx += rng.range(-0.01, 0.01) * w;
    cam.cy += rng.range(-0.01, 0.01) * w;
    (cam, look_at(eye, target))
}

/// Projects a world point into the camera; `None` behind it.
pub fn project_world(scene: &SynthScene, p_world: &Point3<f64>) -> Option<[f64; 2]> {
    let p = scene.world_from_camera.inverse_transform_point(p_world);
    scene.camera.project([p.x, p.y, p.z])
}

/// Whether the object's origin and top project inside the image with `margin_px`.
pub fn object_in_view(scene: &SynthScene, obj: &SceneObject, margin_px: f64) -> bool {
    let base = obj.world_from_object * Point3::origin();
    let top = obj.world_from_object * Point3::new(0.0, 0.0, obj.height_m);
    let (w, h) = (scene.camera.width as f64, scene.camera.height as f64);
    [base, top].iter().all(|p| {
        project_world(scene, p).is_some_and(|[x, y]| {
            x >= margin_px && y >= margin_px && x <= w - 1.0 - margin_px && y <= h - 1.0 - margin_px
        })
    })
}

/// Scene requirements chosen by the task.
#[derive(Clone, Debug, Default)]
pub struct SceneNeeds {
    /// Object kinds that must be present (placed first, in this order).
    pub kinds: Vec<ObjectKind>,
    /// Add a cabinet with two drawers at the back of the table.
    pub cabinet: bool,
    /// Total number of tabletop objects (including `kinds`).
    pub num_objects: usize,
}

/// Samples a scene meeting `needs`; `None` when placement failed (the caller retries).
pub fn sample_scene(rng: &mut Rng, size_px: u32, needs: &SceneNeeds) -> Option<SynthScene> {
    let table = sample_table(rng);
    let wall = rng.chance(0.6).then(|| Wall {
        y_m: table.half_y_m,
        albedo: jitter(rng, [0.8, 0.78, 0.72], 0.2),
    });
    let floor_albedo = jitter(rng, [0.3, 0.28, 0.26], 0.3);
    let lighting = sample_lighting(rng);
    let (camera, world_from_camera) = sample_camera(rng, size_px);
    let mut scene = SynthScene {
        objects: Vec::new(),
        table,
        wall,
        floor_albedo,
        lighting,
        camera,
        world_from_camera,
    };

    // Placed footprints: (x, y, radius).
    let mut placed: Vec<(f64, f64, f64)> = Vec::new();
    if needs.cabinet {
        let body = COLOURS[6 + rng.below(4)];
        let front = *rng.pick(&COLOURS)?;
        let x = rng.range(-0.15, 0.15);
        let y = rng.range(0.12, 0.2);
        let yaw = rng.range(-0.3, 0.3);
        let pose = Isometry3::from_parts(
            Translation3::new(x, y, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        );
        let cab = make_cabinet(pose, body, front, rng);
        placed.push((x, y, cab[0].footprint_m + 0.02));
        // Room in front of the cabinet for the drawers to open.
        let front_dir = pose.rotation * Vector3::new(0.0, -1.0, 0.0);
        placed.push((x + 0.2 * front_dir.x, y + 0.2 * front_dir.y, 0.12));
        scene.objects.extend(cab);
        if !scene
            .objects
            .iter()
            .skip(1)
            .all(|o| object_in_view(&scene, o, 2.0))
        {
            return None;
        }
    }

    let mut kinds = needs.kinds.clone();
    while kinds.len() < needs.num_objects {
        kinds.push(*rng.pick(&TABLETOP_KINDS)?);
    }
    for kind in kinds {
        let mut ok = false;
        for _attempt in 0..30 {
            let colour: Colour = *rng.pick(&COLOURS)?;
            let mut obj = make_object(kind, colour, rng);
            // One object per kind and colour, and no name that is another's alias, so instructions are unambiguous.
            if scene.objects.iter().any(|o| {
                (o.kind == obj.kind && o.colour.name == obj.colour.name)
                    || o.name == obj.name
                    || o.aliases.contains(&obj.name)
                    || obj.aliases.contains(&o.name)
            }) {
                continue;
            }
            let x = rng.range(-0.28, 0.28);
            let y = rng.range(-0.2, 0.18);
            let r = obj.footprint_m;
            if placed
                .iter()
                .any(|&(px, py, pr)| ((px - x).powi(2) + (py - y).powi(2)).sqrt() < pr + r + 0.025)
            {
                continue;
            }
            let yaw = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
            obj.world_from_object = Isometry3::from_parts(
                Translation3::new(x, y, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            );
            if !object_in_view(&scene, &obj, 3.0) {
                continue;
            }
            placed.push((x, y, r));
            scene.objects.push(obj);
            ok = true;
            break;
        }
        if !ok {
            return None;
        }
    }
    Some(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_points_the_optical_axis_at_the_target() {
        let eye = Point3::new(0.0, -1.0, 1.0);
        let pose = look_at(eye, Point3::origin());
        let target_in_cam = pose.inverse_transform_point(&Point3::origin());
        assert!(
            target_in_cam.x.abs() < 1e-9 && target_in_cam.y.abs() < 1e-9 && target_in_cam.z > 0.0
        );
        // World up appears upwards in the image (negative y).
        let up_in_cam = pose.inverse_transform_point(&Point3::new(0.0, 0.0, 0.1));
        assert!(up_in_cam.y < 0.0);
    }

    #[test]
    fn scenes_place_the_requested_objects_in_view() {
        let mut rng = Rng::new(11);
        let needs = SceneNeeds {
            kinds: vec![ObjectKind::Block, ObjectKind::Bowl],
            cabinet: false,
            num_objects: 4,
        };
        let scene = (0..50)
            .find_map(|_| sample_scene(&mut rng, 128, &needs))
            .expect("a scene");
        assert_eq!(scene.objects.len(), 4);
        assert_eq!(scene.objects[0].kind, ObjectKind::Block);
        for o in &scene.objects {
            assert!(object_in_view(&scene, o, 0.0), "{}", o.name);
        }
    }
}
