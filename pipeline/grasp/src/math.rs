//! Math aliases and the small typed values the metric passes around.
//!
//! Geometry uses parry's f64 math types (glam underneath); the QP's small dense matrices use
//! nalgebra. Lengths are metres unless a name says otherwise (`_mm`).

pub use parry3d_f64::math::{Vec2, Vector};

/// A unit quaternion (glam's `DQuat`).
pub type Quat = parry3d_f64::glamx::DQuat;

use serde::{Deserialize, Serialize};

/// A rigid placement of a mesh in the gripper frame: a posed vertex is `rotation · v +
/// translation`, with `v` the vertex as stored in [`suction_mesh::Mesh`] (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Unit quaternion as `[w, x, y, z]`.
    pub quat_wxyz: [f64; 4],
    /// Translation in metres.
    pub translation: [f64; 3],
}

impl Pose {
    /// The identity placement.
    pub const IDENTITY: Self = Self { quat_wxyz: [1.0, 0.0, 0.0, 0.0], translation: [0.0; 3] };

    /// A pose from a rotation and a translation.
    pub fn new(rotation: Quat, translation: Vector) -> Self {
        let q = rotation.normalize();
        Self { quat_wxyz: [q.w, q.x, q.y, q.z], translation: translation.to_array() }
    }

    /// The rotation.
    pub fn rotation(&self) -> Quat {
        let [w, x, y, z] = self.quat_wxyz;
        Quat::from_xyzw(x, y, z, w).normalize()
    }

    /// The translation (metres).
    pub fn translation(&self) -> Vector {
        Vector::from_array(self.translation)
    }

    /// Applies the pose to a mesh-frame point.
    pub fn apply(&self, v: Vector) -> Vector {
        self.rotation() * v + self.translation()
    }

    /// The same pose as parry's type.
    pub fn to_parry(&self) -> parry3d_f64::math::Pose {
        parry3d_f64::math::Pose::from_parts(self.translation(), self.rotation())
    }
}

/// A suction-cup radius in metres (the circumradius of the octagon).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Radius(pub f64);

impl Radius {
    /// A radius from millimetres.
    pub fn from_mm(mm: f64) -> Self {
        Self(mm / 1000.0)
    }
    /// Metres.
    pub fn m(self) -> f64 {
        self.0
    }
    /// Millimetres.
    pub fn mm(self) -> f64 {
        self.0 * 1000.0
    }
}

/// The grasp centre `c = (c_x, c_y, h(c_x, c_y))` in the gripper frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct GraspCenter(pub [f64; 3]);

impl GraspCenter {
    /// As a vector.
    pub fn v(self) -> Vector {
        Vector::from_array(self.0)
    }
    /// The horizontal position.
    pub fn xy(self) -> Vec2 {
        Vec2::new(self.0[0], self.0[1])
    }
}
