//! The colour camera and depth sensor as a Kinect v1 sees: depth noise and holes (see
//! [`crate::noise`]), motion blur over the exposure, and mild exposure (gain) changes.
//!
//! Motion blur averages the rendered image along each pixel's motion during the exposure: the
//! surface seen at a pixel (its exact depth) is moved with the camera's motion from the start to
//! the end of the exposure, and people's surfaces also with their walking velocity; the pixel's
//! colour is the mean of the image sampled along that image-space segment (one tap per pixel of
//! motion, at most 16). Limb swing within the exposure is not modelled. Depth, labels, masks and
//! boxes stay those of the exposure's centre.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

/// How the simulated RGB-D sensor degrades the ideal rendering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Kinect-like depth noise and holes, seeded by the sequence's seed (an explicit
    /// `SimOptions::depth_noise` takes precedence).
    pub depth_noise: bool,
    /// Exposure time of the colour camera (s); 0 = no motion blur.
    pub exposure: f64,
    /// Amplitude of the slow, smooth gain changes of auto-exposure (0.05 = +-5%); 0 = none.
    pub gain_variation: f64,
}

impl Sensor {
    /// Exact depth, no blur, constant exposure.
    pub fn ideal() -> Self {
        Self {
            depth_noise: false,
            exposure: 0.0,
            gain_variation: 0.0,
        }
    }

    /// A Kinect v1 in a lit office: depth noise and holes, 1/60 s exposure, +-5% gain changes.
    pub fn kinect() -> Self {
        Self {
            exposure: 1.0 / 60.0,
            ..Self::kinect_long_exposure()
        }
    }

    /// [`kinect`](Self::kinect) with the longest exposure a 30 fps camera allows (1/30 s): the
    /// blur of a dim room.
    pub fn kinect_long_exposure() -> Self {
        Self {
            depth_noise: true,
            exposure: 1.0 / 30.0,
            gain_variation: 0.05,
        }
    }
}

/// The camera intrinsics the blur needs (pinhole, no distortion).
#[derive(Debug, Clone, Copy)]
pub struct Pinhole {
    /// Focal lengths and principal point.
    pub fx: f64,
    /// Vertical focal length.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

/// Blurs `rgb` (RGB8, `width x height`) along each pixel's motion between the camera poses
/// `start` and `end` (`scene_from_camera` at the exposure's start and end). `depth` is the
/// exact depth of the exposure's centre pose `centre` (0 = nothing, treated as 10 m), `label`
/// the per-pixel label, and `velocity(label)` the scene-frame velocity (m/s) of the labelled
/// surface, moved over `exposure` seconds.
#[allow(clippy::too_many_arguments)]
pub fn motion_blur(
    rgb: &mut [u8],
    width: usize,
    height: usize,
    depth: &[f32],
    label: &[u16],
    camera: &Pinhole,
    poses: [&Isometry3<f64>; 3],
    exposure: f64,
    velocity: &(dyn Fn(u16) -> Option<Vector3<f64>> + Sync),
) {
    let [start, centre, end] = poses;
    let start_from_centre = start.inverse() * centre;
    let end_from_centre = end.inverse() * centre;
    let scene_rotation = centre.rotation;
    let source = rgb.to_vec();
    let project = |p: &Point3<f64>| -> Option<[f64; 2]> {
        (p.z > 1e-3).then(|| {
            [
                camera.fx * p.x / p.z + camera.cx,
                camera.fy * p.y / p.z + camera.cy,
            ]
        })
    };
    let sample = |x: f64, y: f64| -> [f32; 3] {
        let x = x.clamp(0.0, (width - 1) as f64);
        let y = y.clamp(0.0, (height - 1) as f64);
        let (x0, y0) = (x as usize, y as usize);
        let (x1, y1) = ((x0 + 1).min(width - 1), (y0 + 1).min(height - 1));
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let at = |xx: usize, yy: usize, k: usize| f32::from(source[3 * (yy * width + xx) + k]);
        std::array::from_fn(|k| {
            (at(x0, y0, k) * (1.0 - fx) + at(x1, y0, k) * fx) * (1.0 - fy)
                + (at(x0, y1, k) * (1.0 - fx) + at(x1, y1, k) * fx) * fy
        })
    };
    rgb.par_chunks_mut(3 * width)
        .enumerate()
        .for_each(|(v, row)| {
            for u in 0..width {
                let i = v * width + u;
                let z = if depth[i] > 0.0 {
                    f64::from(depth[i])
                } else {
                    10.0
                };
                let p = Point3::new(
                    (u as f64 - camera.cx) / camera.fx * z,
                    (v as f64 - camera.cy) / camera.fy * z,
                    z,
                );
                // A moving surface's displacement over half the exposure, in the centre
                // camera's frame.
                let half_motion = velocity(label[i])
                    .map(|vel| scene_rotation.inverse() * vel * (0.5 * exposure))
                    .unwrap_or_else(Vector3::zeros);
                let (Some(a), Some(b)) = (
                    project(&(start_from_centre * (p - half_motion))),
                    project(&(end_from_centre * (p + half_motion))),
                ) else {
                    continue;
                };
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let length = (dx * dx + dy * dy).sqrt();
                if length < 0.5 {
                    continue;
                }
                let taps = (length.ceil() as usize).clamp(2, 16);
                let mut sum = [0.0f32; 3];
                for k in 0..taps {
                    let s = (k as f64 + 0.5) / taps as f64 - 0.5;
                    let c = sample(u as f64 + dx * s, v as f64 + dy * s);
                    for j in 0..3 {
                        sum[j] += c[j];
                    }
                }
                for j in 0..3 {
                    row[3 * u + j] = (sum[j] / taps as f32 + 0.5).clamp(0.0, 255.0) as u8;
                }
            }
        });
}

/// The auto-exposure gain at time `t` (s): two slow sinusoids with phases from `seed`, within
/// `1 +- amplitude`.
pub fn exposure_gain(t: f64, amplitude: f64, seed: u64) -> f64 {
    let phase = |k: u64| {
        let bits = seed
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .rotate_left(k as u32 * 13);
        (bits % 10_000) as f64 / 10_000.0 * std::f64::consts::TAU
    };
    let tau = std::f64::consts::TAU;
    1.0 + amplitude
        * (0.6 * (tau * t / 9.0 + phase(1)).sin() + 0.4 * (tau * t / 3.7 + phase(2)).sin())
}

/// Multiplies an RGB8 image by `gain`.
pub fn apply_gain(rgb: &mut [u8], gain: f64) {
    if (gain - 1.0).abs() < 1e-9 {
        return;
    }
    for c in rgb.iter_mut() {
        *c = (f64::from(*c) * gain + 0.5).clamp(0.0, 255.0) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Pinhole {
        Pinhole {
            fx: 500.0,
            fy: 500.0,
            cx: 15.5,
            cy: 1.5,
        }
    }

    /// A vertical edge blurred by a sideways camera motion becomes a ramp; without motion the
    /// image is unchanged.
    #[test]
    fn sideways_motion_smears_an_edge() {
        let (w, h) = (32usize, 4usize);
        let mut rgb = vec![0u8; w * h * 3];
        for v in 0..h {
            for u in 16..w {
                rgb[3 * (v * w + u)..3 * (v * w + u) + 3].copy_from_slice(&[200; 3]);
            }
        }
        let depth = vec![1.0f32; w * h];
        let label = vec![0u16; w * h];
        let centre = Isometry3::identity();
        let still = rgb.clone();
        let mut same = rgb.clone();
        motion_blur(
            &mut same,
            w,
            h,
            &depth,
            &label,
            &camera(),
            [&centre; 3],
            1.0 / 30.0,
            &|_| None,
        );
        assert_eq!(same, still);
        // 8 mm sideways at 1 m and f = 500: 4 px of motion.
        let start = Isometry3::translation(-0.004, 0.0, 0.0);
        let end = Isometry3::translation(0.004, 0.0, 0.0);
        motion_blur(
            &mut rgb,
            w,
            h,
            &depth,
            &label,
            &camera(),
            [&start, &centre, &end],
            1.0 / 30.0,
            &|_| None,
        );
        let row: Vec<u8> = (0..w).map(|u| rgb[3 * (w + u)]).collect();
        assert_eq!(row[5], 0);
        assert_eq!(row[28], 200);
        assert!(
            row[15] > 0 && row[15] < 200 && row[16] > 0 && row[16] < 200,
            "{row:?}"
        );
    }

    #[test]
    fn gain_stays_within_its_amplitude() {
        for k in 0..1000 {
            let g = exposure_gain(k as f64 * 0.05, 0.05, 9);
            assert!((0.95..=1.05).contains(&g), "{g}");
        }
        assert!((exposure_gain(3.0, 0.05, 1) - exposure_gain(3.0, 0.05, 2)).abs() > 1e-6);
    }
}
