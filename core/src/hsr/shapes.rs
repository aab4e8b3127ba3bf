//! Drawing primitives of the HSR-B, each in its own link frame (the spec's shapes table, approximate).
//! [`placed_shapes`] places them with [`super::kinematics::HsrFk`] for every view of the robot (the
//! app's 3D view and its ghost trail, Rerun recordings); no mesh of the robot is shipped.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::kinematics::HsrFk;

/// Axis of a cylinder in its link frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
    Z,
}

/// One primitive, in its link frame, metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Primitive {
    /// Axis-aligned box between two corners.
    Box { min: [f64; 3], max: [f64; 3] },
    /// Cylinder of `radius` around `axis` through `center`, `length` long.
    Cylinder {
        center: [f64; 3],
        axis: Axis,
        radius: f64,
        length: f64,
    },
}

/// A primitive attached to a link, with a display colour (sRGB).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkShape {
    pub part: &'static str,
    pub link: &'static str,
    pub primitive: Primitive,
    pub color: [u8; 3],
}

const WHITE: [u8; 3] = [230, 230, 228];
const GREY: [u8; 3] = [70, 72, 78];
const DARK: [u8; 3] = [35, 35, 40];

const fn bx(
    part: &'static str,
    link: &'static str,
    min: [f64; 3],
    max: [f64; 3],
    color: [u8; 3],
) -> LinkShape {
    LinkShape {
        part,
        link,
        primitive: Primitive::Box { min, max },
        color,
    }
}

const fn cyl(
    part: &'static str,
    link: &'static str,
    center: [f64; 3],
    axis: Axis,
    radius: f64,
    length: f64,
    color: [u8; 3],
) -> LinkShape {
    LinkShape {
        part,
        link,
        primitive: Primitive::Cylinder {
            center,
            axis,
            radius,
            length,
        },
        color,
    }
}

/// The robot's primitives. Where the table gives only a cross-section (e.g. "0.076 × 0.115") the box is
/// centred on the link's z axis; the column's taper is drawn as a narrower second box.
pub const SHAPES: [LinkShape; 18] = [
    cyl(
        "base drum",
        "base_link",
        [0.0, 0.0, 0.077],
        Axis::Z,
        0.218,
        0.130,
        WHITE,
    ),
    cyl(
        "bumper",
        "base_link",
        [0.0, 0.0, 0.035],
        Axis::Z,
        0.228,
        0.040,
        GREY,
    ),
    bx(
        "body column",
        "base_link",
        [-0.187, -0.186, 0.142],
        [0.038, 0.186, 0.58],
        WHITE,
    ),
    bx(
        "body column top",
        "base_link",
        [-0.187, -0.12, 0.58],
        [0.0, 0.12, 0.705],
        WHITE,
    ),
    bx(
        "torso",
        "torso_lift_link",
        [-0.115, -0.069, -0.594],
        [0.038, 0.069, -0.039],
        WHITE,
    ),
    bx(
        "head",
        "head_tilt_link",
        [-0.150, -0.109, -0.026],
        [0.044, 0.109, 0.250],
        WHITE,
    ),
    bx(
        "rgbd sensor",
        "head_rgbd_sensor_link",
        [-0.0905, -0.021, -0.0185],
        [0.0905, 0.021, 0.0185],
        DARK,
    ),
    bx(
        "shoulder",
        "arm_lift_link",
        [0.047, -0.075, -0.140],
        [0.177, 0.143, 0.037],
        WHITE,
    ),
    bx(
        "upper arm",
        "arm_flex_link",
        [-0.038, -0.0575, -0.037],
        [0.038, 0.0575, 0.236],
        WHITE,
    ),
    bx(
        "forearm",
        "arm_roll_link",
        [-0.038, -0.0545, -0.108],
        [0.038, 0.0545, 0.028],
        WHITE,
    ),
    cyl(
        "wrist flex",
        "wrist_flex_link",
        [0.0, 0.0, 0.0],
        Axis::Y,
        0.017,
        0.04,
        GREY,
    ),
    bx(
        "wrist roll",
        "wrist_roll_link",
        [-0.0395, -0.0505, 0.048],
        [0.0395, 0.0505, 0.140],
        GREY,
    ),
    bx(
        "palm",
        "hand_palm_link",
        [-0.018, -0.030, -0.048],
        [0.018, 0.030, 0.0],
        GREY,
    ),
    // Fingers drawn nearly closed (hand_motor = 0: ≈ 4 mm gap), proximal then distal, along the palm's +z.
    bx(
        "left finger",
        "hand_palm_link",
        [-0.020, 0.002, 0.0],
        [0.020, 0.022, 0.085],
        DARK,
    ),
    bx(
        "right finger",
        "hand_palm_link",
        [-0.020, -0.022, 0.0],
        [0.020, -0.002, 0.085],
        DARK,
    ),
    cyl(
        "left drive wheel",
        "base_link",
        [-0.11, 0.133, 0.04],
        Axis::Y,
        0.04,
        0.03,
        DARK,
    ),
    cyl(
        "right drive wheel",
        "base_link",
        [-0.11, -0.133, 0.04],
        Axis::Y,
        0.04,
        0.03,
        DARK,
    ),
    cyl(
        "casters",
        "base_link",
        [0.1495, 0.0, 0.03],
        Axis::Y,
        0.03,
        0.14,
        DARK,
    ),
];

impl LinkShape {
    /// The eight corners of the primitive's bounding box, transformed by `frame_from_link`.
    pub fn corners(&self, frame_from_link: &Isometry3<f64>) -> [Point3<f64>; 8] {
        let (min, max) = match self.primitive {
            Primitive::Box { min, max } => (min, max),
            Primitive::Cylinder {
                center,
                axis,
                radius,
                length,
            } => {
                let h = length / 2.0;
                let e = match axis {
                    Axis::X => [h, radius, radius],
                    Axis::Y => [radius, h, radius],
                    Axis::Z => [radius, radius, h],
                };
                (
                    [center[0] - e[0], center[1] - e[1], center[2] - e[2]],
                    [center[0] + e[0], center[1] + e[1], center[2] + e[2]],
                )
            }
        };
        let mut out = [Point3::origin(); 8];
        for (k, c) in out.iter_mut().enumerate() {
            let p = Point3::new(
                if k & 1 == 0 { min[0] } else { max[0] },
                if k & 2 == 0 { min[1] } else { max[1] },
                if k & 4 == 0 { min[2] } else { max[2] },
            );
            *c = frame_from_link * p;
        }
        out
    }

    /// Unit axis of a cylinder (z for boxes).
    pub fn axis_vector(&self) -> Vector3<f64> {
        match self.primitive {
            Primitive::Cylinder { axis: Axis::X, .. } => Vector3::x(),
            Primitive::Cylinder { axis: Axis::Y, .. } => Vector3::y(),
            _ => Vector3::z(),
        }
    }

    /// The primitive's own frame in its link frame, centred on it, and its full size along that
    /// frame's axes (m): a box's sides; a cylinder's diameter, diameter and length, its axis turned
    /// onto the local z (the convention of the app's cylinder mesh and of Rerun's `Cylinders3D`).
    pub fn link_from_shape(&self) -> (Isometry3<f64>, [f64; 3]) {
        match self.primitive {
            Primitive::Box { min, max } => (
                Isometry3::from_parts(
                    Translation3::new(
                        (min[0] + max[0]) / 2.0,
                        (min[1] + max[1]) / 2.0,
                        (min[2] + max[2]) / 2.0,
                    ),
                    UnitQuaternion::identity(),
                ),
                [max[0] - min[0], max[1] - min[1], max[2] - min[2]],
            ),
            Primitive::Cylinder {
                center,
                axis,
                radius,
                length,
            } => {
                let link_from_axis = match axis {
                    // z → x: a quarter turn about y.
                    Axis::X => UnitQuaternion::from_axis_angle(
                        &Vector3::y_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                    // z → −y (a cylinder is the same either way round): a quarter turn about x.
                    Axis::Y => UnitQuaternion::from_axis_angle(
                        &Vector3::x_axis(),
                        std::f64::consts::FRAC_PI_2,
                    ),
                    Axis::Z => UnitQuaternion::identity(),
                };
                (
                    Isometry3::from_parts(
                        Translation3::new(center[0], center[1], center[2]),
                        link_from_axis,
                    ),
                    [2.0 * radius, 2.0 * radius, length],
                )
            }
        }
    }
}

/// One shape of the robot placed in a frame (the camera's, for the views).
#[derive(Clone, Copy, Debug)]
pub struct PlacedShape {
    pub shape: &'static LinkShape,
    /// The shape's own frame ([`LinkShape::link_from_shape`]) in the target frame.
    pub frame_from_shape: Isometry3<f64>,
    /// Full size along the shape's local axes (m), as [`LinkShape::link_from_shape`] gives it.
    pub size_m: [f64; 3],
}

/// Every shape of [`SHAPES`] for the configuration `fk` was made from, in the frame
/// `frame_from_odom` maps the odometry frame into. A shape whose link `fk` does not know is left out.
pub fn placed_shapes(fk: &HsrFk, frame_from_odom: &Isometry3<f64>) -> Vec<PlacedShape> {
    SHAPES
        .iter()
        .filter_map(|shape| {
            let odom_from_link = fk.odom_from_link(shape.link)?;
            let (link_from_shape, size_m) = shape.link_from_shape();
            Some(PlacedShape {
                shape,
                frame_from_shape: frame_from_odom * odom_from_link * link_from_shape,
                size_m,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::super::kinematics::{link_names, HsrConfiguration, HsrFk};
    use super::*;

    #[test]
    fn every_shape_hangs_on_a_known_link_and_the_robot_stands_upright() {
        let names = link_names();
        let fk = HsrFk::new(&HsrConfiguration::default());
        let mut top: f64 = 0.0;
        let mut bottom = f64::INFINITY;
        for s in &SHAPES {
            assert!(
                names.contains(&s.link),
                "{} on unknown link {}",
                s.part,
                s.link
            );
            let t = fk.base_footprint_from_link(s.link).unwrap();
            for c in s.corners(&t) {
                top = top.max(c.z);
                bottom = bottom.min(c.z);
            }
        }
        // Floor to the top of the head (≈ 1.0 m at zero pose), nothing below the floor.
        assert!((-1e-9..0.02).contains(&bottom), "{bottom}");
        assert!(top > 0.95 && top < 1.1, "{top}");
    }

    #[test]
    fn a_placed_shape_spans_the_same_box_as_its_primitive() {
        let fk = HsrFk::new(&HsrConfiguration::default());
        let placed = placed_shapes(&fk, &Isometry3::identity());
        assert_eq!(placed.len(), SHAPES.len());
        for p in &placed {
            let odom_from_link = fk.odom_from_link(p.shape.link).unwrap();
            // The placed shape's eight corners, from its centre frame and size, against the
            // primitive's own corners in the link frame: the same set of points.
            let h = p.size_m.map(|s| s / 2.0);
            let mut from_placed: Vec<Point3<f64>> = (0..8)
                .map(|k| {
                    p.frame_from_shape
                        * Point3::new(
                            if k & 1 == 0 { -h[0] } else { h[0] },
                            if k & 2 == 0 { -h[1] } else { h[1] },
                            if k & 4 == 0 { -h[2] } else { h[2] },
                        )
                })
                .collect();
            for c in p.shape.corners(&odom_from_link) {
                let nearest = from_placed
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (a.1 - c).norm().total_cmp(&(b.1 - c).norm()))
                    .map(|(i, q)| (i, (q - c).norm()))
                    .unwrap();
                assert!(
                    nearest.1 < 1e-9,
                    "{}: corner {c} off by {}",
                    p.shape.part,
                    nearest.1
                );
                from_placed.swap_remove(nearest.0);
            }
            // A cylinder's axis is the placed frame's z.
            if let Primitive::Cylinder { .. } = p.shape.primitive {
                let axis_in_odom = odom_from_link.rotation * p.shape.axis_vector();
                let z_in_odom = p.frame_from_shape.rotation * Vector3::z();
                assert!(
                    axis_in_odom.cross(&z_in_odom).norm() < 1e-9,
                    "{}",
                    p.shape.part
                );
            }
        }
    }
}
