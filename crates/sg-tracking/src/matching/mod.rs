//! Descriptor matching between frames, keyframes and map points, guided by projection.
//!
//! All searches share ORB-SLAM2's checks: Hamming distance under a threshold, a ratio test
//! between the best and second-best candidate where ambiguity matters, and a rotation
//! histogram (the difference of keypoint angles of all matches must agree: only the three most
//! populated 12° bins survive, the second and third only with at least 10% of the first's count).

pub mod projection;

pub use projection::{
    project_in_frustum, search_by_projection, search_last_frame, FrustumPoint, FrustumProjection,
    MapPointView, ProjectionSearch,
};

/// Strict descriptor threshold (bits) for matches without a tight geometric prior.
pub const TH_LOW: u32 = 50;
/// Loose descriptor threshold (bits) for projection-guided matches.
pub const TH_HIGH: u32 = 100;
/// Bins of the rotation-consistency histogram (12° each).
pub const HISTO_LENGTH: usize = 30;

/// Histogram of keypoint-angle differences used to reject matches of inconsistent rotation.
#[derive(Debug, Clone)]
pub struct RotationHistogram {
    bins: Vec<Vec<usize>>,
}

impl Default for RotationHistogram {
    fn default() -> Self {
        Self {
            bins: vec![Vec::new(); HISTO_LENGTH],
        }
    }
}

impl RotationHistogram {
    /// Records match `index` whose keypoints have angles `from_deg` and `to_deg`.
    pub fn add(&mut self, index: usize, from_deg: f64, to_deg: f64) {
        let rot = (from_deg - to_deg).rem_euclid(360.0);
        let bin = ((rot / 360.0 * HISTO_LENGTH as f64) as usize).min(HISTO_LENGTH - 1);
        self.bins[bin].push(index);
    }

    /// Indices of matches outside the (up to) three dominant bins: the ones to drop.
    pub fn inconsistent(&self) -> Vec<usize> {
        let mut order: Vec<usize> = (0..HISTO_LENGTH).collect();
        order.sort_by(|&a, &b| self.bins[b].len().cmp(&self.bins[a].len()).then(a.cmp(&b)));
        let max = self.bins[order[0]].len();
        let mut keep = [false; HISTO_LENGTH];
        keep[order[0]] = max > 0;
        for &b in &order[1..3] {
            keep[b] = (self.bins[b].len() as f64) >= 0.1 * max as f64 && !self.bins[b].is_empty();
        }
        (0..HISTO_LENGTH)
            .filter(|&b| !keep[b])
            .flat_map(|b| self.bins[b].iter().copied())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_keeps_dominant_rotations() {
        let mut h = RotationHistogram::default();
        for i in 0..50 {
            h.add(i, 10.0, 8.0); // rot 2 deg, bin 0
        }
        for i in 50..60 {
            h.add(i, 5.0, 10.0); // rot 355 deg, bin 29
        }
        h.add(60, 100.0, 0.0); // rot 100 deg, isolated
        h.add(61, 200.0, 0.0);
        h.add(62, 200.0, 0.0);
        let mut bad = h.inconsistent();
        bad.sort_unstable();
        // Bins 0 (50) and 29 (10) pass; the third largest (2 at 200 deg) is under 10% of 50.
        assert_eq!(bad, vec![60, 61, 62]);
    }
}
