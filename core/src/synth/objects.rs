//! The library of tabletop objects: primitive shapes with names, colours and sizes.
//!
//! World frame of the synthetic scenes: z up, the table top at z = 0, metres. Every object has an
//! `world_from_object` pose whose origin sits on the table at the object's footprint centre.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::rng::Rng;

/// A primitive shape in its own part frame (z up, centred at the origin unless stated).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Axis-aligned box with half extents.
    Cuboid {
        half_m: [f64; 3],
    },
    /// Capped cylinder along z.
    Cylinder {
        radius_m: f64,
        half_height_m: f64,
    },
    Sphere {
        radius_m: f64,
    },
    /// A hollow half-ellipsoid open at the top: rim at z = 0, bottom at z = -depth.
    Bowl {
        radius_m: f64,
        depth_m: f64,
    },
    /// A cylinder open at the top (no lid), so its inside is visible from above.
    Cup {
        radius_m: f64,
        half_height_m: f64,
    },
}

impl Shape {
    /// Radius of a sphere around the part origin that contains the shape.
    pub fn bounding_radius_m(&self) -> f64 {
        match *self {
            Shape::Cuboid { half_m } => {
                (half_m[0] * half_m[0] + half_m[1] * half_m[1] + half_m[2] * half_m[2]).sqrt()
            }
            Shape::Cylinder {
                radius_m,
                half_height_m,
            }
            | Shape::Cup {
                radius_m,
                half_height_m,
            } => (radius_m * radius_m + half_height_m * half_height_m).sqrt(),
            Shape::Sphere { radius_m } => radius_m,
            Shape::Bowl { radius_m, depth_m } => radius_m.max(depth_m),
        }
    }
}

/// One rigid piece of an object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Part {
    pub object_from_part: Isometry3<f64>,
    pub shape: Shape,
    /// Linear RGB albedo, 0..1.
    pub albedo: [f64; 3],
}

/// What an object is; decides which tasks make sense for it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObjectKind {
    Block,
    Can,
    Bottle,
    Ball,
    Bowl,
    Cup,
    /// The static cabinet body holding drawers.
    Cabinet,
    /// A drawer of a cabinet; moves along the cabinet's outward normal.
    Drawer,
}

impl ObjectKind {
    /// Whether another object can be put on top of it.
    pub fn has_flat_top(self) -> bool {
        matches!(self, ObjectKind::Block)
    }

    /// Whether it can be picked up and carried.
    pub fn is_graspable(self) -> bool {
        !matches!(
            self,
            ObjectKind::Cabinet | ObjectKind::Drawer | ObjectKind::Bowl
        )
    }
}

/// A named colour.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Colour {
    pub name: &'static str,
    /// sRGB 0..255.
    pub srgb: [u8; 3],
}

/// The colours objects are drawn in.
pub const COLOURS: [Colour; 10] = [
    Colour {
        name: "red",
        srgb: [205, 35, 35],
    },
    Colour {
        name: "green",
        srgb: [40, 160, 60],
    },
    Colour {
        name: "blue",
        srgb: [35, 80, 200],
    },
    Colour {
        name: "yellow",
        srgb: [235, 200, 40],
    },
    Colour {
        name: "orange",
        srgb: [240, 130, 30],
    },
    Colour {
        name: "purple",
        srgb: [130, 60, 170],
    },
    Colour {
        name: "white",
        srgb: [235, 235, 230],
    },
    Colour {
        name: "black",
        srgb: [35, 35, 38],
    },
    Colour {
        name: "pink",
        srgb: [240, 130, 180],
    },
    Colour {
        name: "brown",
        srgb: [130, 80, 45],
    },
];

/// sRGB byte to linear 0..1.
pub fn srgb_to_linear(c: u8) -> f64 {
    let v = c as f64 / 255.0;
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

fn linear(c: Colour) -> [f64; 3] {
    [
        srgb_to_linear(c.srgb[0]),
        srgb_to_linear(c.srgb[1]),
        srgb_to_linear(c.srgb[2]),
    ]
}

/// An object placed in a scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    pub kind: ObjectKind,
    /// Canonical name used in tags and instructions, e.g. "red block", "top drawer".
    pub name: String,
    /// Other ways to call it in free-form instructions ("coke", "coke can").
    pub aliases: Vec<String>,
    pub colour: Colour,
    pub parts: Vec<Part>,
    pub world_from_object: Isometry3<f64>,
    /// Radius of the footprint on the table (for placement without overlap).
    pub footprint_m: f64,
    /// Height of the top above the object origin.
    pub height_m: f64,
}

fn part(shape: Shape, z_m: f64, albedo: [f64; 3]) -> Part {
    Part {
        object_from_part: Isometry3::translation(0.0, 0.0, z_m),
        shape,
        albedo,
    }
}

/// Samples a graspable or container object of `kind` in `colour`, at the object origin (pose set later).
pub fn make_object(kind: ObjectKind, colour: Colour, rng: &mut Rng) -> SceneObject {
    let albedo = linear(colour);
    let c = colour.name;
    let (parts, footprint_m, height_m, noun, aliases): (Vec<Part>, f64, f64, &str, Vec<String>) =
        match kind {
            ObjectKind::Block => {
                let h = [
                    rng.range(0.02, 0.035),
                    rng.range(0.02, 0.035),
                    rng.range(0.02, 0.035),
                ];
                let foot = (h[0] * h[0] + h[1] * h[1]).sqrt();
                let noun = if rng.chance(0.5) { "block" } else { "cube" };
                let alias = if noun == "block" { "cube" } else { "block" };
                (
                    vec![part(Shape::Cuboid { half_m: h }, h[2], albedo)],
                    foot,
                    2.0 * h[2],
                    noun,
                    vec![format!("{c} {alias}")],
                )
            }
            ObjectKind::Can => {
                let r = rng.range(0.028, 0.036);
                let hh = rng.range(0.05, 0.062);
                let brand = match c {
                    "red" => vec!["coke".to_string(), "coke can".to_string()],
                    "green" => vec!["7up can".to_string(), "sprite".to_string()],
                    "blue" => vec!["pepsi".to_string(), "pepsi can".to_string()],
                    _ => vec![format!("{c} soda can")],
                };
                (
                    vec![part(
                        Shape::Cylinder {
                            radius_m: r,
                            half_height_m: hh,
                        },
                        hh,
                        albedo,
                    )],
                    r,
                    2.0 * hh,
                    "can",
                    brand,
                )
            }
            ObjectKind::Bottle => {
                let r = rng.range(0.026, 0.034);
                let hh = rng.range(0.08, 0.1);
                let neck_r = r * 0.4;
                let neck_hh = 0.02;
                let parts = vec![
                    part(
                        Shape::Cylinder {
                            radius_m: r,
                            half_height_m: hh,
                        },
                        hh,
                        albedo,
                    ),
                    part(
                        Shape::Cylinder {
                            radius_m: neck_r,
                            half_height_m: neck_hh,
                        },
                        2.0 * hh + neck_hh,
                        albedo,
                    ),
                ];
                (
                    parts,
                    r,
                    2.0 * (hh + neck_hh),
                    "bottle",
                    vec![format!("{c} water bottle")],
                )
            }
            ObjectKind::Ball => {
                let r = rng.range(0.025, 0.04);
                let aliases = match c {
                    "red" | "green" => vec![format!("{c} apple"), "apple".to_string()],
                    "orange" => vec!["orange".to_string()],
                    _ => vec![format!("{c} sphere")],
                };
                (
                    vec![part(Shape::Sphere { radius_m: r }, r, albedo)],
                    r,
                    2.0 * r,
                    "ball",
                    aliases,
                )
            }
            ObjectKind::Bowl => {
                let r = rng.range(0.06, 0.085);
                let d = r * rng.range(0.5, 0.65);
                (
                    vec![part(
                        Shape::Bowl {
                            radius_m: r,
                            depth_m: d,
                        },
                        d,
                        albedo,
                    )],
                    r,
                    d,
                    "bowl",
                    vec![format!("{c} dish")],
                )
            }
            ObjectKind::Cup => {
                let r = rng.range(0.032, 0.045);
                let hh = rng.range(0.04, 0.055);
                let handle = Part {
                    object_from_part: Isometry3::translation(r + 0.008, 0.0, hh),
                    shape: Shape::Cuboid {
                        half_m: [0.01, 0.004, hh * 0.6],
                    },
                    albedo,
                };
                (
                    vec![
                        part(
                            Shape::Cup {
                                radius_m: r,
                                half_height_m: hh,
                            },
                            hh,
                            albedo,
                        ),
                        handle,
                    ],
                    r + 0.018,
                    2.0 * hh,
                    "cup",
                    vec![format!("{c} mug"), "mug".to_string()],
                )
            }
            ObjectKind::Cabinet | ObjectKind::Drawer => {
                // Cabinets are built by `make_cabinet`; this arm keeps the match total.
                (
                    vec![part(Shape::Cuboid { half_m: [0.05; 3] }, 0.05, albedo)],
                    0.07,
                    0.1,
                    "box",
                    vec![],
                )
            }
        };
    SceneObject {
        kind,
        name: format!("{c} {noun}"),
        aliases,
        colour,
        parts,
        world_from_object: Isometry3::identity(),
        footprint_m,
        height_m,
    }
}

/// A cabinet and its two drawers (top, bottom). The cabinet's front faces the object's local −y;
/// the drawers are returned closed, placed in world by `world_from_cabinet`.
pub fn make_cabinet(
    world_from_cabinet: Isometry3<f64>,
    body: Colour,
    front: Colour,
    rng: &mut Rng,
) -> Vec<SceneObject> {
    let half_w = rng.range(0.12, 0.16);
    let half_d = rng.range(0.1, 0.13);
    let half_h = rng.range(0.1, 0.13);
    let body_albedo = linear(body);
    let front_albedo = linear(front);
    let cabinet = SceneObject {
        kind: ObjectKind::Cabinet,
        name: format!("{} cabinet", body.name),
        aliases: vec!["cabinet".into(), "drawer unit".into()],
        colour: body,
        parts: vec![part(
            Shape::Cuboid {
                half_m: [half_w, half_d, half_h],
            },
            half_h,
            body_albedo,
        )],
        world_from_object: world_from_cabinet,
        footprint_m: (half_w * half_w + half_d * half_d).sqrt(),
        height_m: 2.0 * half_h,
    };
    let mut out = vec![cabinet];
    // Two drawers stacked; each drawer's origin sits on its front face centre.
    let drawer_half_h = half_h * 0.42;
    let drawer_half_w = half_w * 0.85;
    let drawer_half_d = half_d * 0.9;
    for (label, z_centre) in [
        ("top", 2.0 * half_h * 0.73),
        ("bottom", 2.0 * half_h * 0.27),
    ] {
        let box_part = Part {
            // The drawer box extends behind its front face (local +y), 6 mm proud of the cabinet.
            object_from_part: Isometry3::translation(0.0, drawer_half_d, 0.0),
            shape: Shape::Cuboid {
                half_m: [drawer_half_w, drawer_half_d, drawer_half_h],
            },
            albedo: front_albedo,
        };
        let handle = Part {
            object_from_part: Isometry3::translation(0.0, -0.012, 0.0),
            shape: Shape::Cuboid {
                half_m: [drawer_half_w * 0.35, 0.008, 0.008],
            },
            albedo: [0.6, 0.6, 0.62],
        };
        let cabinet_from_drawer = Isometry3::from_parts(
            Translation3::new(0.0, -half_d - 0.006, z_centre),
            UnitQuaternion::identity(),
        );
        out.push(SceneObject {
            kind: ObjectKind::Drawer,
            name: format!("{label} drawer"),
            aliases: vec![
                if label == "top" {
                    "upper drawer".to_string()
                } else {
                    "lower drawer".to_string()
                },
                format!("{label} drawer of the cabinet"),
            ],
            colour: front,
            parts: vec![box_part, handle],
            world_from_object: world_from_cabinet * cabinet_from_drawer,
            footprint_m: 0.0,
            height_m: drawer_half_h,
        });
    }
    out
}

/// The grasp handle of a drawer, in the drawer frame.
pub fn drawer_handle_in_drawer() -> Vector3<f64> {
    Vector3::new(0.0, -0.012, 0.0)
}

/// Movable object kinds sampled for tabletop scenes.
pub const TABLETOP_KINDS: [ObjectKind; 6] = [
    ObjectKind::Block,
    ObjectKind::Can,
    ObjectKind::Bottle,
    ObjectKind::Ball,
    ObjectKind::Bowl,
    ObjectKind::Cup,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_have_names_and_sizes() {
        let mut rng = Rng::new(3);
        for kind in TABLETOP_KINDS {
            let o = make_object(kind, COLOURS[0], &mut rng);
            assert!(o.name.starts_with("red "), "{}", o.name);
            assert!(
                o.height_m > 0.01 && o.height_m < 0.3,
                "{} {}",
                o.name,
                o.height_m
            );
            assert!(o.footprint_m > 0.01, "{}", o.name);
        }
        let cab = make_cabinet(Isometry3::identity(), COLOURS[6], COLOURS[9], &mut rng);
        assert_eq!(cab.len(), 3);
        assert_eq!(cab[1].name, "top drawer");
        assert!(cab[1].world_from_object.translation.z > cab[2].world_from_object.translation.z);
    }
}
