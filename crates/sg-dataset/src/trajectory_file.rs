//! TUM trajectory files: one pose per line, `timestamp tx ty tz qx qy qz qw`.
//!
//! Reading skips blank lines and lines starting with `#`, and accepts any run of spaces, tabs
//! or commas between fields (as TUM's own scripts do). Every other line must hold exactly eight
//! finite numbers with a non-zero quaternion, or the read fails naming the file and line.
//!
//! Writing prints every number with Rust's shortest round-trip formatting, so
//! [`write_tum_trajectory`] followed by [`read_tum_trajectory`] gives back bit-identical
//! timestamps, translations and quaternions.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use sg_geometry::trajectory::{StampedPose, Trajectory};

use crate::error::{DatasetError, Result};

/// Splits a data line into fields on spaces, tabs and commas.
pub(crate) fn fields(line: &str) -> impl Iterator<Item = &str> {
    line.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|f| !f.is_empty())
}

/// True for lines a TUM reader skips: blank, or a `#` comment.
pub(crate) fn is_skipped(line: &str) -> bool {
    let trimmed = line.trim();
    trimmed.is_empty() || trimmed.starts_with('#')
}

/// Builds a pose from a TUM translation and quaternion `(qx, qy, qz, qw)`. A quaternion whose
/// squared norm is 1 to within 4 ulp is kept as written (so round trips are exact); any other
/// non-zero quaternion is normalised. `None` for a zero or non-finite quaternion.
pub fn pose_from_tum(t: [f64; 3], q_xyzw: [f64; 4]) -> Option<Isometry3<f64>> {
    if !t.iter().chain(q_xyzw.iter()).all(|v| v.is_finite()) {
        return None;
    }
    let q = Quaternion::new(q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]);
    let norm_squared = q.norm_squared();
    if norm_squared < 1e-24 {
        return None;
    }
    let rotation = if (norm_squared - 1.0).abs() <= 4.0 * f64::EPSILON {
        UnitQuaternion::new_unchecked(q)
    } else {
        UnitQuaternion::from_quaternion(q)
    };
    Some(Isometry3::from_parts(
        Translation3::new(t[0], t[1], t[2]),
        rotation,
    ))
}

/// Parses the text of a TUM trajectory file; `source` names it in errors.
pub fn parse_tum_trajectory(text: &str, source: &Path) -> Result<Trajectory> {
    let mut trajectory = Trajectory::default();
    for (index, line) in text.lines().enumerate() {
        let line_number = index + 1;
        if is_skipped(line) {
            continue;
        }
        let mut values = [0.0f64; 8];
        let mut count = 0;
        for field in fields(line) {
            if count == 8 {
                count += 1;
                break;
            }
            values[count] = field.parse::<f64>().map_err(|_| {
                DatasetError::parse(source, line_number, format!("`{field}` is not a number"))
            })?;
            if !values[count].is_finite() {
                return Err(DatasetError::parse(
                    source,
                    line_number,
                    format!("`{field}` is not a finite number"),
                ));
            }
            count += 1;
        }
        if count != 8 {
            let found = fields(line).count();
            return Err(DatasetError::parse(
                source,
                line_number,
                format!("expected 8 fields `timestamp tx ty tz qx qy qz qw`, found {found}"),
            ));
        }
        let pose = pose_from_tum(
            [values[1], values[2], values[3]],
            [values[4], values[5], values[6], values[7]],
        )
        .ok_or_else(|| DatasetError::parse(source, line_number, "quaternion is zero"))?;
        trajectory.poses.push(StampedPose::new(values[0], pose));
    }
    Ok(trajectory)
}

/// Reads a TUM trajectory file (e.g. `groundtruth.txt`, `CameraTrajectory.txt`).
pub fn read_tum_trajectory(path: impl AsRef<Path>) -> Result<Trajectory> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_tum_trajectory(&text, path)
}

/// Formats a trajectory as TUM text: an optional `# comment` header line, then one line per
/// pose with full (shortest round-trip) precision. The quaternion is written as stored
/// (`qx qy qz qw`), not sign-normalised, so a round trip is bit-exact.
pub fn format_tum_trajectory(trajectory: &Trajectory, comment: Option<&str>) -> String {
    let mut text = String::with_capacity(trajectory.len() * 160 + 64);
    if let Some(comment) = comment {
        for line in comment.lines() {
            let _ = writeln!(text, "# {line}");
        }
    }
    for stamped in &trajectory.poses {
        let t = stamped.pose.translation.vector;
        let q = stamped.pose.rotation.quaternion();
        let _ = writeln!(
            text,
            "{} {} {} {} {} {} {} {}",
            stamped.timestamp, t.x, t.y, t.z, q.i, q.j, q.k, q.w
        );
    }
    text
}

/// Writes a TUM trajectory file (see [`format_tum_trajectory`]). Fails on non-finite values
/// rather than writing a file no reader accepts.
pub fn write_tum_trajectory(
    path: impl AsRef<Path>,
    trajectory: &Trajectory,
    comment: Option<&str>,
) -> Result<()> {
    let path = path.as_ref();
    if let Some(index) = trajectory.poses.iter().position(|p| {
        let t = p.pose.translation.vector;
        let q = p.pose.rotation.quaternion().coords;
        !(p.timestamp.is_finite()
            && t.iter().all(|v| v.is_finite())
            && q.iter().all(|v| v.is_finite()))
    }) {
        return Err(DatasetError::InvalidArgument {
            name: "trajectory",
            reason: format!(
                "pose {index} has a non-finite value; not writing {}",
                path.display()
            ),
        });
    }
    std::fs::write(path, format_tum_trajectory(trajectory, comment))
        .map_err(|e| DatasetError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_comments_blank_lines_and_extra_whitespace() {
        let text = "# header\n\n  1.5\t 1 2 3   0 0 0 1  \n# mid\n2.5,4,5,6,0,0,1,0\n";
        let trajectory = parse_tum_trajectory(text, Path::new("t.txt")).unwrap();
        assert_eq!(trajectory.len(), 2);
        assert_eq!(trajectory.poses[0].timestamp, 1.5);
        assert_eq!(trajectory.poses[0].pose.translation.vector.z, 3.0);
        assert_eq!(trajectory.poses[1].pose.rotation.quaternion().k, 1.0);
    }

    #[test]
    fn bad_lines_name_file_and_line() {
        let cases = [
            ("1 2 3\n", 1, "found 3"),
            (
                "# c\n1 2 3 4 0 0 0 1\n1 2 3 4 x 0 0 1\n",
                3,
                "`x` is not a number",
            ),
            ("\n1 2 3 4 0 0 0 0\n", 2, "quaternion is zero"),
            ("1 2 3 4 0 0 0 1 9\n", 1, "found 9"),
            ("1 nan 3 4 0 0 0 1\n", 1, "finite"),
        ];
        for (text, line, needle) in cases {
            let err = parse_tum_trajectory(text, Path::new("traj.txt")).unwrap_err();
            let message = err.to_string();
            assert!(
                message.starts_with(&format!("traj.txt:{line}:")),
                "{message}"
            );
            assert!(message.contains(needle), "{message}");
        }
    }

    #[test]
    fn unnormalised_quaternions_are_normalised() {
        let pose = pose_from_tum([0.0; 3], [0.0, 0.0, 0.0, 2.0]).unwrap();
        assert_eq!(pose.rotation.quaternion().w, 1.0);
    }
}
