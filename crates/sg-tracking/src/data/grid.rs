//! A uniform grid over the undistorted image for radius queries on keypoints.

use crate::feature::KeyPoint;

/// Columns of the grid (ORB-SLAM2 uses 64 x 48 cells on 640 x 480).
pub const GRID_COLS: usize = 64;
/// Rows of the grid.
pub const GRID_ROWS: usize = 48;

/// Keypoint indices bucketed by cell.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureGrid {
    min_x: f64,
    min_y: f64,
    inv_cell_w: f64,
    inv_cell_h: f64,
    cells: Vec<Vec<u32>>,
}

impl FeatureGrid {
    /// Buckets `keypoints` (undistorted coordinates) over `bounds = (min_x, max_x, min_y, max_y)`;
    /// keypoints outside are left out of the grid.
    pub fn new(keypoints: &[KeyPoint], bounds: (f64, f64, f64, f64)) -> Self {
        let (min_x, max_x, min_y, max_y) = bounds;
        let mut grid = Self {
            min_x,
            min_y,
            inv_cell_w: GRID_COLS as f64 / (max_x - min_x).max(1e-9),
            inv_cell_h: GRID_ROWS as f64 / (max_y - min_y).max(1e-9),
            cells: vec![Vec::new(); GRID_COLS * GRID_ROWS],
        };
        for (i, kp) in keypoints.iter().enumerate() {
            if let Some((cx, cy)) = grid.cell_of(kp.x, kp.y) {
                grid.cells[cy * GRID_COLS + cx].push(i as u32);
            }
        }
        grid
    }

    fn cell_of(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let cx = ((x - self.min_x) * self.inv_cell_w).floor();
        let cy = ((y - self.min_y) * self.inv_cell_h).floor();
        if cx < 0.0 || cy < 0.0 || cx >= GRID_COLS as f64 || cy >= GRID_ROWS as f64 {
            return None;
        }
        Some((cx as usize, cy as usize))
    }

    /// Indices of the keypoints within the square window `|x - kx| < r, |y - ky| < r` whose
    /// octave is in `levels` (inclusive), in grid order.
    pub fn features_in_area(
        &self,
        keypoints: &[KeyPoint],
        x: f64,
        y: f64,
        r: f64,
        levels: (usize, usize),
    ) -> Vec<usize> {
        let mut out = Vec::new();
        if !(x.is_finite() && y.is_finite() && r.is_finite()) {
            return out;
        }
        let c0 = ((x - r - self.min_x) * self.inv_cell_w).floor().max(0.0);
        let c1 = ((x + r - self.min_x) * self.inv_cell_w)
            .floor()
            .min(GRID_COLS as f64 - 1.0);
        let r0 = ((y - r - self.min_y) * self.inv_cell_h).floor().max(0.0);
        let r1 = ((y + r - self.min_y) * self.inv_cell_h)
            .floor()
            .min(GRID_ROWS as f64 - 1.0);
        if c1 < c0 || r1 < r0 {
            return out;
        }
        for cy in r0 as usize..=r1 as usize {
            for cx in c0 as usize..=c1 as usize {
                for &i in &self.cells[cy * GRID_COLS + cx] {
                    let kp = &keypoints[i as usize];
                    if kp.octave < levels.0 || kp.octave > levels.1 {
                        continue;
                    }
                    if (kp.x - x).abs() < r && (kp.y - y).abs() < r {
                        out.push(i as usize);
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_query_matches_brute_force() {
        let kps: Vec<KeyPoint> = (0..500)
            .map(|i| KeyPoint {
                x: ((i * 7919) % 640) as f64 + 0.25,
                y: ((i * 104729) % 480) as f64 + 0.5,
                angle: 0.0,
                octave: i % 8,
                response: 0.0,
            })
            .collect();
        let grid = FeatureGrid::new(&kps, (0.0, 640.0, 0.0, 480.0));
        for &(x, y, r, lv) in &[
            (100.0, 100.0, 30.0, (0, 7)),
            (600.0, 20.0, 50.0, (2, 3)),
            (-10.0, 5.0, 15.0, (0, 7)),
        ] {
            let mut got = grid.features_in_area(&kps, x, y, r, lv);
            got.sort_unstable();
            let want: Vec<usize> = (0..kps.len())
                .filter(|&i| {
                    (kps[i].x - x).abs() < r
                        && (kps[i].y - y).abs() < r
                        && kps[i].octave >= lv.0
                        && kps[i].octave <= lv.1
                })
                .collect();
            assert_eq!(got, want);
        }
    }
}
