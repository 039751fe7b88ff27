//! The sensor model and clamping of an occupancy octree (liboctomap's `setProbHit` & co.).

use crate::error::OctreeError;

/// `ln(p / (1 - p))` rounded to `f32`, as liboctomap's `logodds` computes it.
pub fn logodds(probability: f64) -> f32 {
    (probability / (1.0 - probability)).ln() as f32
}

/// `1 - 1 / (1 + exp(l))`, liboctomap's `probability`.
pub fn probability(log_odds: f64) -> f64 {
    1.0 - 1.0 / (1.0 + log_odds.exp())
}

/// Occupancy parameters as probabilities. The defaults are liboctomap's: hit 0.7, miss 0.4,
/// clamping 0.1192 / 0.971 (log-odds -2 / 3.5, usually quoted as 0.12 / 0.97), threshold 0.5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OccupancyParams {
    /// Probability that a cell holding a measured end point is occupied (> 0.5).
    pub prob_hit: f64,
    /// Probability that a cell a ray passes through is occupied (< 0.5).
    pub prob_miss: f64,
    /// Lower clamping bound of a cell's occupancy probability.
    pub clamping_min: f64,
    /// Upper clamping bound of a cell's occupancy probability.
    pub clamping_max: f64,
    /// Cells at or above this probability are occupied, below it free.
    pub occupancy_threshold: f64,
}

impl Default for OccupancyParams {
    fn default() -> Self {
        Self {
            prob_hit: 0.7,
            prob_miss: 0.4,
            clamping_min: 0.1192,
            clamping_max: 0.971,
            occupancy_threshold: 0.5,
        }
    }
}

impl OccupancyParams {
    /// Checks the parameters: probabilities in (0, 1), hit >= 0.5 >= miss, clamping min < max.
    pub fn validate(&self) -> Result<(), OctreeError> {
        let all = [
            self.prob_hit,
            self.prob_miss,
            self.clamping_min,
            self.clamping_max,
            self.occupancy_threshold,
        ];
        if all.iter().any(|p| !(p.is_finite() && *p > 0.0 && *p < 1.0)) {
            return Err(OctreeError::InvalidParameter(format!(
                "occupancy probabilities must lie in (0, 1): {self:?}"
            )));
        }
        if self.prob_hit < 0.5 || self.prob_miss > 0.5 {
            return Err(OctreeError::InvalidParameter(format!(
                "prob_hit must be >= 0.5 and prob_miss <= 0.5 (got {} / {})",
                self.prob_hit, self.prob_miss
            )));
        }
        if self.clamping_min >= self.clamping_max {
            return Err(OctreeError::InvalidParameter(format!(
                "clamping_min {} must be below clamping_max {}",
                self.clamping_min, self.clamping_max
            )));
        }
        Ok(())
    }

    /// The same parameters in log-odds, rounded to `f32` as liboctomap stores them.
    pub fn log_odds(&self) -> LogOddsParams {
        LogOddsParams {
            hit: logodds(self.prob_hit),
            miss: logodds(self.prob_miss),
            clamp_min: logodds(self.clamping_min),
            clamp_max: logodds(self.clamping_max),
            threshold: logodds(self.occupancy_threshold),
        }
    }
}

/// Occupancy parameters in log-odds (single precision, like liboctomap's node values).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogOddsParams {
    /// Added to a cell for each hit.
    pub hit: f32,
    /// Added to a cell for each miss (negative).
    pub miss: f32,
    /// Lower clamping bound.
    pub clamp_min: f32,
    /// Upper clamping bound.
    pub clamp_max: f32,
    /// Occupied iff `log_odds >= threshold`.
    pub threshold: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_log_odds_match_the_octomap_paper() {
        let l = OccupancyParams::default().log_odds();
        assert!((l.hit - 0.847_298).abs() < 1e-5); // ln(0.7/0.3)
        assert!((l.miss + 0.405_465).abs() < 1e-5); // ln(0.4/0.6)
        assert!((l.clamp_min + 2.000_1).abs() < 1e-3); // ln(0.1192/0.8808)
        assert!((l.clamp_max - 3.511_0).abs() < 1e-3); // ln(0.971/0.029)
        assert_eq!(l.threshold, 0.0);
        assert!((probability(f64::from(l.hit)) - 0.7).abs() < 1e-6);
    }

    #[test]
    fn bad_parameters_are_rejected() {
        let bad = OccupancyParams {
            prob_hit: 0.4,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let bad = OccupancyParams {
            clamping_min: 0.9,
            clamping_max: 0.8,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let bad = OccupancyParams {
            prob_miss: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        assert!(OccupancyParams::default().validate().is_ok());
    }
}
