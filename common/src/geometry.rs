//! Rig-frame geometry shared by the simulator, the triangulator and the
//! solver: the beacon's orientation from its three sphere centres, and the
//! quaternion / Z-Y-X Euler conventions of DESIGN §11.
//!
//! The beacon frame: origin at the green sphere; x from green toward red; z
//! normal to the plane of the three spheres (x × (blue − green)); y = z × x.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::msg::{EulerZyxDeg, QuatWxyz, Spheres, Vec3};

/// `x, y, z` with one decimal: a position in mm or Euler angles in degrees,
/// as messages and reports show them.
pub fn show3(v: Vec3) -> String {
    format!("{:.1}, {:.1}, {:.1}", v[0], v[1], v[2])
}

/// The beacon's orientation from its sphere centres, or `None` when the three
/// are (nearly) collinear.
pub fn beacon_orientation(spheres: &Spheres) -> Option<UnitQuaternion<f64>> {
    let g = Vector3::from(spheres.green);
    let x = Vector3::from(spheres.red) - g;
    let b = Vector3::from(spheres.blue) - g;
    let x = x.try_normalize(1e-9)?;
    let z = x.cross(&b).try_normalize(1e-9)?;
    let y = z.cross(&x);
    let m = Matrix3::from_columns(&[x, y, z]);
    Some(UnitQuaternion::from_rotation_matrix(
        &Rotation3::from_matrix_unchecked(m),
    ))
}

/// `[w, x, y, z]` of a unit quaternion.
pub fn quat_wxyz(q: &UnitQuaternion<f64>) -> QuatWxyz {
    [q.w, q.i, q.j, q.k]
}

/// The unit quaternion of `[w, x, y, z]` (normalised).
pub fn quat_from_wxyz(q: QuatWxyz) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

/// Intrinsic Z-Y-X Euler angles `[yaw, pitch, roll]` in degrees.
pub fn euler_zyx_deg(q: &UnitQuaternion<f64>) -> EulerZyxDeg {
    // nalgebra's euler_angles() gives (roll, pitch, yaw) of R = Rz(yaw) Ry(pitch) Rx(roll),
    // which is exactly the intrinsic Z-Y-X sequence.
    let (roll, pitch, yaw) = q.euler_angles();
    [yaw.to_degrees(), pitch.to_degrees(), roll.to_degrees()]
}

/// The rotation of intrinsic Z-Y-X Euler angles `[yaw, pitch, roll]`, degrees.
pub fn quat_from_euler_zyx_deg(e: EulerZyxDeg) -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(e[2].to_radians(), e[1].to_radians(), e[0].to_radians())
}

/// Angle between two orientations, degrees.
pub fn angle_between_deg(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b).to_degrees()
}

/// Euclidean distance between two points, mm.
pub fn distance_mm(a: Vec3, b: Vec3) -> f64 {
    (Vector3::from(a) - Vector3::from(b)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_beacon_is_identity() {
        let s = Spheres {
            green: [0.0, 0.0, -390.0],
            red: [15.0, 0.0, -390.0],
            blue: [0.0, 15.0, -390.0],
        };
        let q = beacon_orientation(&s).unwrap();
        assert!(q.angle() < 1e-9);
        assert_eq!(euler_zyx_deg(&q), [0.0, 0.0, 0.0]);
    }

    #[test]
    fn yawed_beacon_gives_yaw() {
        let s = Spheres {
            green: [0.0, 0.0, 0.0],
            red: [0.0, 10.0, 0.0],
            blue: [-10.0, 0.0, 0.0],
        };
        let e = euler_zyx_deg(&beacon_orientation(&s).unwrap());
        assert!((e[0] - 90.0).abs() < 1e-9, "{e:?}");
        assert!(e[1].abs() < 1e-9 && e[2].abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn collinear_spheres_have_no_orientation() {
        let s = Spheres {
            green: [0.0, 0.0, 0.0],
            red: [1.0, 0.0, 0.0],
            blue: [2.0, 0.0, 0.0],
        };
        assert!(beacon_orientation(&s).is_none());
    }

    #[test]
    fn euler_round_trip() {
        let e = [30.0, -20.0, 10.0];
        let q = quat_from_euler_zyx_deg(e);
        let back = euler_zyx_deg(&q);
        for i in 0..3 {
            assert!((back[i] - e[i]).abs() < 1e-9, "{back:?}");
        }
        let q2 = quat_from_wxyz(quat_wxyz(&q));
        assert!(angle_between_deg(&q, &q2) < 1e-9);
    }
}
