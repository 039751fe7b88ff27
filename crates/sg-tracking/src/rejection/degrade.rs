//! [`DegradedDetector`]: wraps an exact detector (sg-sim's annotations) to behave like a
//! realistic one: a share of the boxes of chosen classes is missed and every box edge jitters.
//!
//! Every random choice is a function of the seed and the frame id only, so results do not
//! depend on thread timing or on which frames were asked for before.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_detect::{ClassTable, DetectError, Detection, DetectionInput, Detector};

/// How to degrade.
#[derive(Debug, Clone, PartialEq)]
pub struct DegradeSettings {
    /// Probability that a box of a degraded class is dropped (0.10).
    pub miss_probability: f64,
    /// Each box edge moves by a uniform amount in `[-jitter, jitter]` pixels (5.0).
    pub jitter: f64,
    /// Classes affected (`["person"]`).
    pub classes: Vec<String>,
    /// Seed.
    pub seed: u64,
}

impl Default for DegradeSettings {
    fn default() -> Self {
        Self {
            miss_probability: 0.10,
            jitter: 5.0,
            classes: vec!["person".to_string()],
            seed: 0,
        }
    }
}

/// A [`Detector`] that degrades another one's output (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct DegradedDetector<D> {
    inner: D,
    settings: DegradeSettings,
    missed: u64,
    seen: u64,
}

impl<D: Detector> DegradedDetector<D> {
    /// Wraps `inner`.
    pub fn new(inner: D, settings: DegradeSettings) -> Self {
        Self {
            inner,
            settings,
            missed: 0,
            seen: 0,
        }
    }

    /// Boxes of the degraded classes seen and dropped so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.seen, self.missed)
    }
}

impl<D: Detector> Detector for DegradedDetector<D> {
    fn detect(&mut self, input: &DetectionInput<'_>) -> Result<Vec<Detection>, DetectError> {
        let detections = self.inner.detect(input)?;
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.settings
                .seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(input.frame_id),
        );
        let jitter = self.settings.jitter.abs();
        let mut out = Vec::with_capacity(detections.len());
        for mut d in detections {
            if !self.settings.classes.contains(&d.label) {
                out.push(d);
                continue;
            }
            self.seen += 1;
            let draw: f64 = rng.random();
            let mut edge = || {
                if jitter > 0.0 {
                    rng.random_range(-jitter..=jitter)
                } else {
                    0.0
                }
            };
            let (left, top, right, bottom) = (edge(), edge(), edge(), edge());
            if draw < self.settings.miss_probability {
                self.missed += 1;
                continue;
            }
            let x0 = d.bbox.x + left;
            let y0 = d.bbox.y + top;
            let x1 = (d.bbox.right() + right).max(x0);
            let y1 = (d.bbox.bottom() + bottom).max(y0);
            d.bbox = sg_detect::BoundingBox::new(x0, y0, x1 - x0, y1 - y0);
            out.push(d);
        }
        Ok(out)
    }

    fn classes(&self) -> &ClassTable {
        self.inner.classes()
    }

    fn name(&self) -> String {
        format!(
            "{} (degraded: miss {:.0}%, jitter {} px)",
            self.inner.name(),
            100.0 * self.settings.miss_probability,
            self.settings.jitter
        )
    }
}
