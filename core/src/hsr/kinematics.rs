//! Forward kinematics of the Toyota HSR-B, from the joint table of `docs/specs/hsr-b.md`.
//!
//! Every link pose is available as `base_footprint_from_link` and `odom_from_link`. The planar base is
//! the three virtual joints `odom_x`, `odom_y`, `odom_t`; `torso_lift` mimics `0.5 × arm_lift`.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// How a joint moves its child.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    Fixed,
    Revolute,
    Prismatic,
}

/// One row of the spec's joint table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointSpec {
    pub name: &'static str,
    pub kind: JointKind,
    pub parent: &'static str,
    pub child: &'static str,
    pub origin_xyz: [f64; 3],
    /// URDF roll, pitch, yaw: `R = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub origin_rpy: [f64; 3],
    pub axis: [f64; 3],
    pub lower: f64,
    pub upper: f64,
    /// Velocity limit, rad/s or m/s.
    pub velocity: f64,
}

use std::f64::consts::{FRAC_PI_2, PI};

const fn fixed(
    name: &'static str,
    parent: &'static str,
    child: &'static str,
    xyz: [f64; 3],
    rpy: [f64; 3],
) -> JointSpec {
    JointSpec {
        name,
        kind: JointKind::Fixed,
        parent,
        child,
        origin_xyz: xyz,
        origin_rpy: rpy,
        axis: [0.0, 0.0, 1.0],
        lower: 0.0,
        upper: 0.0,
        velocity: 0.0,
    }
}

#[allow(clippy::too_many_arguments)]
const fn moving(
    name: &'static str,
    kind: JointKind,
    parent: &'static str,
    child: &'static str,
    xyz: [f64; 3],
    axis: [f64; 3],
    lower: f64,
    upper: f64,
    velocity: f64,
) -> JointSpec {
    JointSpec {
        name,
        kind,
        parent,
        child,
        origin_xyz: xyz,
        origin_rpy: [0.0; 3],
        axis,
        lower,
        upper,
        velocity,
    }
}

/// The joint table below `base_footprint`, parents before children (URDF `hsrb4s`).
pub const JOINTS: [JointSpec; 13] = [
    fixed(
        "base_footprint_joint",
        "base_footprint",
        "base_link",
        [0.0; 3],
        [0.0; 3],
    ),
    moving(
        "arm_lift_joint",
        JointKind::Prismatic,
        "base_link",
        "arm_lift_link",
        [0.0, 0.0, 0.340],
        [0.0, 0.0, 1.0],
        0.0,
        0.69,
        0.2,
    ),
    moving(
        "arm_flex_joint",
        JointKind::Revolute,
        "arm_lift_link",
        "arm_flex_link",
        [0.141, 0.078, 0.0],
        [0.0, -1.0, 0.0],
        -2.62,
        0.0,
        1.2,
    ),
    moving(
        "arm_roll_joint",
        JointKind::Revolute,
        "arm_flex_link",
        "arm_roll_link",
        [0.005, 0.0, 0.345],
        [0.0, 0.0, 1.0],
        -2.09,
        3.84,
        2.0,
    ),
    moving(
        "wrist_flex_joint",
        JointKind::Revolute,
        "arm_roll_link",
        "wrist_flex_link",
        [0.0; 3],
        [0.0, -1.0, 0.0],
        -1.92,
        1.22,
        1.5,
    ),
    moving(
        "wrist_roll_joint",
        JointKind::Revolute,
        "wrist_flex_link",
        "wrist_ft_sensor_mount_link",
        [0.0; 3],
        [0.0, 0.0, 1.0],
        -1.92,
        3.67,
        1.5,
    ),
    // The two force-sensor joints (±0.0735 along z, rpy ±π about x) cancel exactly.
    fixed(
        "wrist_ft_sensor_joint",
        "wrist_ft_sensor_mount_link",
        "wrist_roll_link",
        [0.0; 3],
        [0.0; 3],
    ),
    fixed(
        "hand_palm_joint",
        "wrist_roll_link",
        "hand_palm_link",
        [0.012, 0.0, 0.1405],
        [0.0, 0.0, PI],
    ),
    moving(
        "hand_motor_joint",
        JointKind::Revolute,
        "hand_palm_link",
        "hand_motor_dummy_link",
        [0.0; 3],
        [1.0, 0.0, 0.0],
        -0.798,
        1.24,
        1.0,
    ),
    moving(
        "torso_lift_joint",
        JointKind::Prismatic,
        "base_link",
        "torso_lift_link",
        [0.0, 0.0, 0.752],
        [0.0, 0.0, 1.0],
        0.0,
        0.345,
        0.1,
    ),
    moving(
        "head_pan_joint",
        JointKind::Revolute,
        "torso_lift_link",
        "head_pan_link",
        [0.0; 3],
        [0.0, 0.0, 1.0],
        -3.84,
        1.75,
        1.0,
    ),
    moving(
        "head_tilt_joint",
        JointKind::Revolute,
        "head_pan_link",
        "head_tilt_link",
        [0.02, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        -1.57,
        0.52,
        1.0,
    ),
    fixed(
        "head_rgbd_sensor_joint",
        "head_tilt_link",
        "head_rgbd_sensor_link",
        [-0.079796, 0.022, 0.215172],
        [-FRAC_PI_2, 0.0, -FRAC_PI_2],
    ),
];

/// Base limits: 0.2 m/s in x and y, 0.05 m/s² acceleration, 1.0 rad/s in yaw.
pub const BASE_LINEAR_VELOCITY_M_S: f64 = 0.2;
pub const BASE_LINEAR_ACCELERATION_M_S2: f64 = 0.05;
pub const BASE_ANGULAR_VELOCITY_RAD_S: f64 = 1.0;

/// Toyota's whole-body IK uses tighter arm_roll limits than the description.
pub const IK_ARM_ROLL_LIMITS: (f64, f64) = (-1.92, 3.67);

/// The spec's joint row called `name`.
pub fn joint(name: &str) -> Option<&'static JointSpec> {
    JOINTS.iter().find(|j| j.name == name)
}

/// All link names, `base_footprint` first.
pub fn link_names() -> Vec<&'static str> {
    std::iter::once("base_footprint")
        .chain(JOINTS.iter().map(|j| j.child))
        .collect()
}

/// A full robot configuration: base pose in `odom` and every actuated joint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HsrConfiguration {
    pub odom_x: f64,
    pub odom_y: f64,
    pub odom_t: f64,
    pub arm_lift: f64,
    pub arm_flex: f64,
    pub arm_roll: f64,
    pub wrist_flex: f64,
    pub wrist_roll: f64,
    pub head_pan: f64,
    pub head_tilt: f64,
    pub hand_motor: f64,
}

/// The eight whole-body IK joints, in this order.
pub const WHOLE_BODY_JOINTS: [&str; 8] = [
    "odom_x",
    "odom_y",
    "odom_t",
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
];

impl HsrConfiguration {
    /// The robot's usual "go" pose: arm folded down, head level.
    pub fn neutral() -> Self {
        Self {
            arm_flex: 0.0,
            ..Default::default()
        }
    }

    /// The eight whole-body joints `[x, y, yaw, lift, flex, roll, wrist_flex, wrist_roll]`.
    pub fn whole_body(&self) -> [f64; 8] {
        [
            self.odom_x,
            self.odom_y,
            self.odom_t,
            self.arm_lift,
            self.arm_flex,
            self.arm_roll,
            self.wrist_flex,
            self.wrist_roll,
        ]
    }

    /// This configuration with the eight whole-body joints replaced.
    pub fn with_whole_body(&self, q: &[f64; 8]) -> Self {
        Self {
            odom_x: q[0],
            odom_y: q[1],
            odom_t: q[2],
            arm_lift: q[3],
            arm_flex: q[4],
            arm_roll: q[5],
            wrist_flex: q[6],
            wrist_roll: q[7],
            ..*self
        }
    }

    /// Position of the joint called `name` (`torso_lift_joint` follows the mimic rule; fixed joints 0).
    pub fn joint_position(&self, name: &str) -> f64 {
        match name {
            "odom_x" => self.odom_x,
            "odom_y" => self.odom_y,
            "odom_t" => self.odom_t,
            "arm_lift_joint" => self.arm_lift,
            "arm_flex_joint" => self.arm_flex,
            "arm_roll_joint" => self.arm_roll,
            "wrist_flex_joint" => self.wrist_flex,
            "wrist_roll_joint" => self.wrist_roll,
            "hand_motor_joint" => self.hand_motor,
            "torso_lift_joint" => 0.5 * self.arm_lift,
            "head_pan_joint" => self.head_pan,
            "head_tilt_joint" => self.head_tilt,
            _ => 0.0,
        }
    }

    /// `odom_from_base_footprint`: the planar base pose.
    pub fn odom_from_base_footprint(&self) -> Isometry3<f64> {
        planar(self.odom_x, self.odom_y, self.odom_t)
    }
}

/// The planar pose `(x, y, yaw)` as an isometry.
pub fn planar(x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// `parent_from_child` of a joint at position `q`.
pub fn joint_transform(j: &JointSpec, q: f64) -> Isometry3<f64> {
    let [x, y, z] = j.origin_xyz;
    let [r, p, yw] = j.origin_rpy;
    let origin = Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, p, yw),
    );
    let axis = Vector3::new(j.axis[0], j.axis[1], j.axis[2]);
    match j.kind {
        JointKind::Fixed => origin,
        JointKind::Revolute => {
            origin
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_scaled_axis(axis * q),
                )
        }
        JointKind::Prismatic => {
            origin * Isometry3::from_parts(Translation3::from(axis * q), UnitQuaternion::identity())
        }
    }
}

/// Every link pose of one configuration.
#[derive(Clone, Debug)]
pub struct HsrFk {
    odom_from_base_footprint: Isometry3<f64>,
    /// `(link name, base_footprint_from_link)`, `base_footprint` first.
    links: Vec<(&'static str, Isometry3<f64>)>,
}

impl HsrFk {
    /// Forward kinematics of every link in the table.
    pub fn new(cfg: &HsrConfiguration) -> Self {
        let mut links: Vec<(&'static str, Isometry3<f64>)> = Vec::with_capacity(JOINTS.len() + 1);
        links.push(("base_footprint", Isometry3::identity()));
        for j in &JOINTS {
            let parent = links
                .iter()
                .find(|(n, _)| *n == j.parent)
                .map(|(_, t)| *t)
                .unwrap_or_else(Isometry3::identity);
            links.push((
                j.child,
                parent * joint_transform(j, cfg.joint_position(j.name)),
            ));
        }
        Self {
            odom_from_base_footprint: cfg.odom_from_base_footprint(),
            links,
        }
    }

    /// `base_footprint_from_link` for the link called `name`.
    pub fn base_footprint_from_link(&self, name: &str) -> Option<Isometry3<f64>> {
        self.links.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
    }

    /// `odom_from_link` for the link called `name`.
    pub fn odom_from_link(&self, name: &str) -> Option<Isometry3<f64>> {
        self.base_footprint_from_link(name)
            .map(|t| self.odom_from_base_footprint * t)
    }

    /// All links with their `base_footprint_from_link`.
    pub fn links(&self) -> &[(&'static str, Isometry3<f64>)] {
        &self.links
    }

    /// `base_footprint_from_camera` for the head RGB-D sensor (an optical frame: z forward, x right, y down).
    pub fn base_footprint_from_camera(&self) -> Isometry3<f64> {
        self.base_footprint_from_link("head_rgbd_sensor_link")
            .unwrap_or_else(Isometry3::identity)
    }

    /// `odom_from_camera` for the head RGB-D sensor.
    pub fn odom_from_camera(&self) -> Isometry3<f64> {
        self.odom_from_base_footprint * self.base_footprint_from_camera()
    }
}

/// Frames along the hand chain used by IK: `odom_from_link` of each whole-body joint's child, and the palm.
#[derive(Clone, Copy, Debug)]
pub struct HandChain {
    /// `odom_from_base_footprint`.
    pub base: Isometry3<f64>,
    /// `odom_from_parent` of each arm joint (lift, flex, roll, wrist_flex, wrist_roll), i.e. the frame the
    /// joint's axis is expressed in, after the joint's origin offset.
    pub joint_frames: [Isometry3<f64>; 5],
    /// Local axis of each arm joint.
    pub joint_axes: [Vector3<f64>; 5],
    /// `odom_from_hand_palm`.
    pub odom_from_hand: Isometry3<f64>,
}

/// The hand chain of `q = [x, y, yaw, lift, flex, roll, wrist_flex, wrist_roll]` (fast path for IK).
pub fn hand_chain(q: &[f64; 8]) -> HandChain {
    // Indices into JOINTS for the arm chain.
    const ARM: [usize; 5] = [1, 2, 3, 4, 5];
    let base = planar(q[0], q[1], q[2]);
    let mut t = base; // base_link == base_footprint
    let mut joint_frames = [Isometry3::identity(); 5];
    let mut joint_axes = [Vector3::zeros(); 5];
    for (k, &ji) in ARM.iter().enumerate() {
        let j = &JOINTS[ji];
        let [x, y, z] = j.origin_xyz;
        let origin = Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity());
        t *= origin;
        joint_frames[k] = t;
        let axis = Vector3::new(j.axis[0], j.axis[1], j.axis[2]);
        joint_axes[k] = axis;
        let qk = q[3 + k];
        t *= match j.kind {
            JointKind::Prismatic => {
                Isometry3::from_parts(Translation3::from(axis * qk), UnitQuaternion::identity())
            }
            _ => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_scaled_axis(axis * qk),
            ),
        };
    }
    // wrist_ft_sensor (identity) and hand_palm_joint.
    let odom_from_hand = t * joint_transform(&JOINTS[7], 0.0);
    HandChain {
        base,
        joint_frames,
        joint_axes,
        odom_from_hand,
    }
}

/// Limits `(lower, upper)` of the eight whole-body joints as the IK uses them (Toyota's arm_roll limits;
/// the base is unlimited).
pub fn whole_body_limits() -> [(f64, f64); 8] {
    let inf = f64::INFINITY;
    let lim = |i: usize| (JOINTS[i].lower, JOINTS[i].upper);
    [
        (-inf, inf),
        (-inf, inf),
        (-inf, inf),
        lim(1),
        lim(2),
        IK_ARM_ROLL_LIMITS,
        lim(4),
        lim(5),
    ]
}

/// Velocity limits of the eight whole-body joints (m/s or rad/s).
pub fn whole_body_velocity_limits() -> [f64; 8] {
    [
        BASE_LINEAR_VELOCITY_M_S,
        BASE_LINEAR_VELOCITY_M_S,
        BASE_ANGULAR_VELOCITY_RAD_S,
        JOINTS[1].velocity,
        JOINTS[2].velocity,
        JOINTS[3].velocity,
        JOINTS[4].velocity,
        JOINTS[5].velocity,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &Vector3<f64>, b: [f64; 3], tol: f64) -> bool {
        (a - Vector3::new(b[0], b[1], b[2])).norm() < tol
    }

    #[test]
    fn zero_pose_hand_palm_matches_spec() {
        let fk = HsrFk::new(&HsrConfiguration::default());
        let hand = fk.base_footprint_from_link("hand_palm_link").unwrap();
        assert!(
            close(&hand.translation.vector, [0.158, 0.078, 0.8255], 1e-9),
            "{}",
            hand.translation.vector
        );
        // Turned 180° about z: x → −x, y → −y, z → z.
        let r = hand.rotation;
        assert!(close(&(r * Vector3::x()), [-1.0, 0.0, 0.0], 1e-9));
        assert!(close(&(r * Vector3::y()), [0.0, -1.0, 0.0], 1e-9));
        assert!(close(&(r * Vector3::z()), [0.0, 0.0, 1.0], 1e-9));
    }

    #[test]
    fn zero_pose_head_camera_is_an_optical_frame_looking_forward() {
        let fk = HsrFk::new(&HsrConfiguration::default());
        let cam = fk.base_footprint_from_camera();
        assert!(
            close(&cam.translation.vector, [-0.0598, 0.022, 0.9672], 1e-4),
            "{}",
            cam.translation.vector
        );
        let r = cam.rotation;
        assert!(
            close(&(r * Vector3::z()), [1.0, 0.0, 0.0], 1e-9),
            "z forward"
        );
        assert!(
            close(&(r * Vector3::x()), [0.0, -1.0, 0.0], 1e-9),
            "x right"
        );
        assert!(close(&(r * Vector3::y()), [0.0, 0.0, -1.0], 1e-9), "y down");
    }

    #[test]
    fn arm_flex_minus_half_pi_points_the_arm_forward_and_tilt_up_looks_up() {
        let cfg = HsrConfiguration {
            arm_flex: -FRAC_PI_2,
            ..Default::default()
        };
        let fk = HsrFk::new(&cfg);
        let flex = fk.base_footprint_from_link("arm_flex_link").unwrap();
        let hand = fk.base_footprint_from_link("hand_palm_link").unwrap();
        let d = hand.translation.vector - flex.translation.vector;
        assert!(d.x > 0.45 && d.z.abs() < 0.02, "{d}");
        // The palm approaches forward.
        assert!(close(
            &(hand.rotation * Vector3::z()),
            [1.0, 0.0, 0.0],
            1e-9
        ));

        let up = HsrFk::new(&HsrConfiguration {
            head_tilt: 0.3,
            ..Default::default()
        })
        .base_footprint_from_camera();
        assert!((up.rotation * Vector3::z()).z > 0.25);
    }

    #[test]
    fn torso_mimics_half_the_lift_and_odom_moves_everything() {
        let cfg = HsrConfiguration {
            arm_lift: 0.4,
            odom_x: 1.0,
            odom_t: FRAC_PI_2,
            ..Default::default()
        };
        let fk = HsrFk::new(&cfg);
        let torso = fk.base_footprint_from_link("torso_lift_link").unwrap();
        assert!((torso.translation.z - (0.752 + 0.2)).abs() < 1e-12);
        let hand_odom = fk.odom_from_link("hand_palm_link").unwrap();
        // Yaw 90°: the base's +x (0.158) becomes odom +y.
        assert!(close(
            &hand_odom.translation.vector,
            [1.0 - 0.078, 0.158, 0.8255 + 0.4],
            1e-9
        ));
        assert_eq!(link_names().len(), JOINTS.len() + 1);
    }

    #[test]
    fn hand_chain_agrees_with_table_fk() {
        let cfg = HsrConfiguration {
            odom_x: 0.3,
            odom_y: -0.2,
            odom_t: 0.7,
            arm_lift: 0.25,
            arm_flex: -1.1,
            arm_roll: 0.4,
            wrist_flex: -0.6,
            wrist_roll: 1.3,
            ..Default::default()
        };
        let a = HsrFk::new(&cfg).odom_from_link("hand_palm_link").unwrap();
        let b = hand_chain(&cfg.whole_body()).odom_from_hand;
        assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
        assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
    }
}
