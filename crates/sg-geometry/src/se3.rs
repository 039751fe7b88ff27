//! SE(3) helpers on `nalgebra::Isometry3<f64>`.
//!
//! Poses are named by what they map: `world_from_camera` (T_wc) takes camera coordinates to
//! world coordinates, `camera_from_world` (T_cw) the reverse.

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector6};

/// Builds a pose from a translation and a quaternion given as `(qx, qy, qz, qw)` (TUM order).
/// The quaternion is normalised; `None` when it is zero or not finite.
pub fn isometry_from_tum(t: [f64; 3], q_xyzw: [f64; 4]) -> Option<Isometry3<f64>> {
    if !t.iter().chain(q_xyzw.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let q = Quaternion::new(q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]);
    if q.norm() < 1e-12 {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

/// Splits a pose into translation and quaternion `(qx, qy, qz, qw)` (TUM order), with
/// `qw >= 0`.
pub fn isometry_to_tum(pose: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let t = pose.translation.vector;
    let mut q = *pose.rotation.quaternion();
    if q.w < 0.0 {
        q = -q;
    }
    ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
}

/// The skew-symmetric matrix `[v]×` with `[v]× w = v × w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The exponential map of se(3): `xi = (rho, phi)` (translation part first, then rotation
/// vector) to a pose, `exp([rho; phi]^)`, with the left Jacobian applied to `rho`.
pub fn exp_se3(xi: &Vector6<f64>) -> Isometry3<f64> {
    let rho = Vector3::new(xi[0], xi[1], xi[2]);
    let phi = Vector3::new(xi[3], xi[4], xi[5]);
    let rotation = UnitQuaternion::from_scaled_axis(phi);
    let theta = phi.norm();
    let phi_hat = skew(&phi);
    let v = if theta < 1e-9 {
        Matrix3::identity() + 0.5 * phi_hat
    } else {
        let t2 = theta * theta;
        Matrix3::identity()
            + (1.0 - theta.cos()) / t2 * phi_hat
            + (theta - theta.sin()) / (t2 * theta) * phi_hat * phi_hat
    };
    Isometry3::from_parts(Translation3::from(v * rho), rotation)
}

/// The logarithm of a pose, inverse of [`exp_se3`]: `(rho, phi)`.
pub fn log_se3(pose: &Isometry3<f64>) -> Vector6<f64> {
    let phi = pose.rotation.scaled_axis();
    let theta = phi.norm();
    let phi_hat = skew(&phi);
    let v_inv = if theta < 1e-9 {
        Matrix3::identity() - 0.5 * phi_hat
    } else {
        let half = 0.5 * theta;
        Matrix3::identity() - 0.5 * phi_hat
            + (1.0 - half * half.cos() / half.sin()) / (theta * theta) * phi_hat * phi_hat
    };
    let rho = v_inv * pose.translation.vector;
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// Rotation angle of a pose in radians, in `[0, π]`.
pub fn rotation_angle(pose: &Isometry3<f64>) -> f64 {
    pose.rotation.angle()
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn tum_round_trip() {
        let pose = isometry_from_tum([1.0, -2.0, 0.5], [0.1, 0.2, -0.3, 0.9]).unwrap();
        let (t, q) = isometry_to_tum(&pose);
        let again = isometry_from_tum(t, q).unwrap();
        assert_relative_eq!(
            pose.to_homogeneous(),
            again.to_homogeneous(),
            epsilon = 1e-14
        );
        assert!(isometry_from_tum([0.0; 3], [0.0; 4]).is_none());
        assert!(isometry_from_tum([f64::NAN, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn exp_log_round_trip() {
        for xi in [
            Vector6::new(0.1, -0.2, 0.3, 0.01, 0.02, -0.03),
            Vector6::new(1.0, 2.0, -1.0, 1.0, -0.5, 2.0),
            Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        ] {
            let pose = exp_se3(&xi);
            assert_relative_eq!(log_se3(&pose), xi, epsilon = 1e-10);
        }
    }

    #[test]
    fn skew_is_cross_product() {
        let a = Vector3::new(1.0, -2.0, 3.0);
        let b = Vector3::new(0.5, 4.0, -1.0);
        assert_relative_eq!(skew(&a) * b, a.cross(&b), epsilon = 1e-15);
    }
}
