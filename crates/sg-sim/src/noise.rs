//! Optional Kinect-like depth noise: distance-dependent axial noise, disparity quantisation,
//! holes at depth discontinuities and the sensor's range limits. Seeded per frame.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Parameters of the depth noise model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// Seed; frame `i` uses a stream derived from `(seed, i)`.
    pub seed: u64,
    /// Axial noise standard deviation `a + b (z - 0.4)^2` (metres): `a`. Nguyen et al. 2012
    /// measured `a = 0.0012`, `b = 0.0019` for the Kinect v1.
    pub sigma_constant: f64,
    /// The quadratic coefficient `b` of the axial noise.
    pub sigma_quadratic: f64,
    /// Baseline times focal length of the IR projector/camera pair (metres x pixels); the Kinect
    /// v1 has about 0.075 m x 580 px.
    pub baseline_focal: f64,
    /// Disparity resolution (pixels); the Kinect v1 reports 1/8 pixel.
    pub disparity_step: f64,
    /// Probability that a pixel next to a depth discontinuity loses its measurement.
    pub edge_hole_probability: f64,
    /// Relative depth jump that counts as a discontinuity.
    pub edge_threshold: f64,
    /// Nearest measurable depth (metres).
    pub min_range: f64,
    /// Farthest measurable depth (metres).
    pub max_range: f64,
}

impl DepthNoise {
    /// Kinect v1 values with `seed`.
    pub fn kinect(seed: u64) -> Self {
        Self {
            seed,
            sigma_constant: 0.0012,
            sigma_quadratic: 0.0019,
            baseline_focal: 0.075 * 580.0,
            disparity_step: 0.125,
            edge_hole_probability: 0.6,
            edge_threshold: 0.04,
            min_range: 0.5,
            max_range: 8.0,
        }
    }

    /// Applies the noise to a depth image (metres, 0 = invalid) of frame `frame_index`.
    pub fn apply(&self, depth: &mut [f32], width: usize, height: usize, frame_index: u64) {
        let mut rng =
            ChaCha8Rng::seed_from_u64(self.seed ^ frame_index.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let clean = depth.to_vec();
        let unit = Normal::new(0.0, 1.0).ok();
        for y in 0..height {
            for x in 0..width {
                let i = y * width + x;
                let z = f64::from(clean[i]);
                if z <= 0.0 {
                    continue;
                }
                if z < self.min_range || z > self.max_range {
                    depth[i] = 0.0;
                    continue;
                }
                let mut edge = false;
                for (dx, dy) in [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                        continue;
                    }
                    let n = f64::from(clean[ny as usize * width + nx as usize]);
                    if n <= 0.0 || (n - z).abs() > self.edge_threshold * z {
                        edge = true;
                    }
                }
                if edge && rng.random::<f64>() < self.edge_hole_probability {
                    depth[i] = 0.0;
                    continue;
                }
                let sigma = self.sigma_constant + self.sigma_quadratic * (z - 0.4).powi(2);
                let noisy = z + sigma * unit.map_or(0.0, |n| n.sample(&mut rng));
                // Quantise in disparity.
                let disparity = self.baseline_focal / noisy.max(1e-3);
                let quantised = (disparity / self.disparity_step).round() * self.disparity_step;
                depth[i] = if quantised > 0.0 {
                    (self.baseline_focal / quantised) as f32
                } else {
                    0.0
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_grows_with_distance_and_is_seeded() {
        let noise = DepthNoise::kinect(5);
        let spread = |z: f32| {
            let mut d = vec![z; 64 * 64];
            noise.apply(&mut d, 64, 64, 0);
            let valid: Vec<f64> = d
                .iter()
                .filter(|v| **v > 0.0)
                .map(|v| f64::from(*v))
                .collect();
            let mean = valid.iter().sum::<f64>() / valid.len() as f64;
            (valid.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / valid.len() as f64).sqrt()
        };
        assert!(spread(4.0) > 3.0 * spread(1.0));
        let mut a = vec![2.0f32; 100];
        let mut b = vec![2.0f32; 100];
        noise.apply(&mut a, 10, 10, 3);
        noise.apply(&mut b, 10, 10, 3);
        assert_eq!(a, b);
    }

    #[test]
    fn holes_appear_at_discontinuities_only() {
        let noise = DepthNoise {
            edge_hole_probability: 1.0,
            ..DepthNoise::kinect(1)
        };
        let (w, h) = (20, 10);
        let mut d: Vec<f32> = (0..w * h)
            .map(|i| if i % w < 10 { 1.0 } else { 3.0 })
            .collect();
        noise.apply(&mut d, w, h, 0);
        for y in 0..h {
            for x in 0..w {
                let hole = d[y * w + x] == 0.0;
                assert_eq!(hole, x == 9 || x == 10, "pixel {x},{y}");
            }
        }
    }
}
