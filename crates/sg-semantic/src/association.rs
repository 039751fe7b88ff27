//! Data association: pluggable cost terms, class-dependent gates and the minimum-cost
//! assignment by Kuhn-Munkres (SG-SLAM.md §4, from the thesis; the reference code has none).
//!
//! For the observations of one keyframe (rows) and the objects of the database (columns) the
//! cost of explaining observation `i` by object `j` is
//!
//! ```text
//! cost(i, j) = sum_t  w_t * f_t(i, j)        (CostModel: class, centre distance, volume, ...)
//! ```
//!
//! and a pair is *admissible* only inside its gate ([`Gates`]: same class, centre distance
//! below the class's gate). [`assign`] returns the admissible one-to-one matching of minimum
//! total cost in which every observation is either matched or left unmatched (it then becomes
//! a new object).
//!
//! # The assignment as a square problem
//!
//! `pathfinding`'s Kuhn-Munkres maximises integer weights on an `n x m'` matrix with
//! `n <= m'`. The `n x m` problem with optional matches is solved on `n x (m + n)`: columns
//! `m..m+n` are "unmatched" slots of cost `D = n * max_admissible + 1` (more than any sum of
//! `n` admissible costs) and inadmissible pairs cost `B = 2 D`. Since an unmatched slot is
//! always free for every row, an inadmissible pair is never optimal, and the solver minimises
//! `sum cost(matched) + D * (#unmatched)`: it matches as many observations as the gates allow
//! and, among those matchings, takes the cheapest. Costs are scaled by 10^6 and rounded to `i64`
//! (micro-units: far below any meaningful difference of metres or volumes), and the solver
//! maximises the negated costs (`kuhn_munkres_min`).

use std::collections::BTreeMap;
use std::fmt::Debug;

use pathfinding::prelude::{kuhn_munkres_min, Matrix};
use serde::{Deserialize, Serialize};

use crate::extract::ObjectObservation;
use crate::object::SemanticObject;

/// One term of the association cost.
///
/// # For implementors
/// Return a finite cost `>= 0` (0 = perfect agreement), ideally of order 1 for a bad match so
/// that weights are comparable; a NaN makes the pair inadmissible.
pub trait CostTerm: Send + Sync + Debug {
    /// A short name for logs.
    fn name(&self) -> &'static str;
    /// The cost of explaining `observation` by `object`.
    fn cost(&self, observation: &ObjectObservation, object: &SemanticObject) -> f64;
}

/// 0 for the same class, 1 otherwise (the thesis's `f_class`).
#[derive(Debug, Clone, Copy, Default)]
pub struct ClassCost;

impl CostTerm for ClassCost {
    fn name(&self) -> &'static str {
        "class"
    }
    fn cost(&self, observation: &ObjectObservation, object: &SemanticObject) -> f64 {
        if observation.class == object.class {
            0.0
        } else {
            1.0
        }
    }
}

/// Euclidean distance between the centres, in metres (the thesis's `f_centre_distance`).
#[derive(Debug, Clone, Copy, Default)]
pub struct CentreDistanceCost;

impl CostTerm for CentreDistanceCost {
    fn name(&self) -> &'static str {
        "centre distance"
    }
    fn cost(&self, observation: &ObjectObservation, object: &SemanticObject) -> f64 {
        (observation.centre - object.centre_point()).norm()
    }
}

/// Relative volume difference `|V_obs - V_obj| / max(V_obs, V_obj)` in `[0, 1]` (0 when both
/// are empty; the thesis's `f_volume_difference`).
#[derive(Debug, Clone, Copy, Default)]
pub struct VolumeDifferenceCost;

impl CostTerm for VolumeDifferenceCost {
    fn name(&self) -> &'static str {
        "volume difference"
    }
    fn cost(&self, observation: &ObjectObservation, object: &SemanticObject) -> f64 {
        let (a, b) = (observation.volume().abs(), object.volume().abs());
        let m = a.max(b);
        if m > 0.0 {
            (a - b).abs() / m
        } else {
            0.0
        }
    }
}

/// A weighted sum of cost terms.
#[derive(Debug)]
pub struct CostModel {
    terms: Vec<(f64, Box<dyn CostTerm>)>,
}

impl Default for CostModel {
    /// `1.0 * class + 1.0 * centre distance (m) + 0.5 * volume difference`.
    fn default() -> Self {
        Self::empty()
            .with_term(1.0, ClassCost)
            .with_term(1.0, CentreDistanceCost)
            .with_term(0.5, VolumeDifferenceCost)
    }
}

impl CostModel {
    /// A model without terms (every admissible pair costs 0).
    pub fn empty() -> Self {
        Self { terms: Vec::new() }
    }

    /// Adds a term with its weight (negative or non-finite weights are clamped to 0).
    pub fn with_term(mut self, weight: f64, term: impl CostTerm + 'static) -> Self {
        let weight = if weight.is_finite() {
            weight.max(0.0)
        } else {
            0.0
        };
        self.terms.push((weight, Box::new(term)));
        self
    }

    /// The terms and their weights.
    pub fn terms(&self) -> impl Iterator<Item = (f64, &dyn CostTerm)> {
        self.terms.iter().map(|(w, t)| (*w, t.as_ref()))
    }

    /// The total cost of a pair (NaN when a term is NaN).
    pub fn cost(&self, observation: &ObjectObservation, object: &SemanticObject) -> f64 {
        self.terms
            .iter()
            .map(|(w, t)| w * t.cost(observation, object))
            .sum()
    }
}

/// Which pairs may be associated at all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gates {
    /// Only objects of the observation's class are candidates (default true).
    pub same_class: bool,
    /// Centre-distance gate (metres) of classes without their own.
    pub default_distance: f64,
    /// Per-class centre-distance gates (metres).
    pub class_distance: BTreeMap<String, f64>,
}

impl Default for Gates {
    /// Same class; bottle 0.2 m, chair 1.0 m, tvmonitor 0.5 m, others 0.6 m (SG-SLAM.md §4).
    fn default() -> Self {
        Self {
            same_class: true,
            default_distance: 0.6,
            class_distance: [("bottle", 0.2), ("chair", 1.0), ("tvmonitor", 0.5)]
                .into_iter()
                .map(|(c, d)| (c.to_string(), d))
                .collect(),
        }
    }
}

impl Gates {
    /// The centre-distance gate of a class.
    pub fn distance_for(&self, class: &str) -> f64 {
        self.class_distance
            .get(class)
            .copied()
            .unwrap_or(self.default_distance)
    }

    /// True when `observation` may be explained by `object`: same class (when required) and
    /// centre distance strictly below the gate of the observation's class.
    pub fn admits(&self, observation: &ObjectObservation, object: &SemanticObject) -> bool {
        if self.same_class && observation.class != object.class {
            return false;
        }
        (observation.centre - object.centre_point()).norm() < self.distance_for(&observation.class)
    }
}

/// The result of [`assign`].
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// `(row, column)` pairs, by increasing row.
    pub matches: Vec<(usize, usize)>,
    /// Rows left unmatched, increasing.
    pub unmatched_rows: Vec<usize>,
    /// Sum of the costs of the matches.
    pub total_cost: f64,
}

/// Scale of costs to the solver's integers (micro-units).
const COST_SCALE: f64 = 1e6;
/// Costs above 10^4 are clamped (the sums of the solver stay far from `i64` overflow).
const MAX_SCALED: f64 = 1e10;

/// Minimum-cost assignment of rows to columns where `costs[i][j]` is `Some(cost >= 0)` for an
/// admissible pair and `None` for a gated-out one (see the [module docs](self) for the
/// construction). Every row is matched to at most one column and every column to at most one
/// row; as many rows as possible are matched, then the total cost is minimal. Rows shorter than
/// the longest row are padded with `None`; NaN, infinite or negative costs count as `None`.
pub fn assign(costs: &[Vec<Option<f64>>]) -> Assignment {
    let n = costs.len();
    let m = costs.iter().map(Vec::len).max().unwrap_or(0);
    if n == 0 {
        return Assignment {
            matches: Vec::new(),
            unmatched_rows: Vec::new(),
            total_cost: 0.0,
        };
    }
    let admissible = |i: usize, j: usize| -> Option<f64> {
        costs[i]
            .get(j)
            .copied()
            .flatten()
            .filter(|c| c.is_finite() && *c >= 0.0)
    };
    let scaled = |c: f64| -> i64 { (c * COST_SCALE).round().min(MAX_SCALED) as i64 };
    let mut max_admissible = 0i64;
    for i in 0..n {
        for j in 0..m {
            if let Some(c) = admissible(i, j) {
                max_admissible = max_admissible.max(scaled(c));
            }
        }
    }
    // More than any sum of n admissible costs: one more match always beats a lower cost.
    let unmatched = max_admissible.saturating_mul(n as i64).saturating_add(1);
    let forbidden = unmatched.saturating_mul(2);
    let mut weights = Matrix::new(n, m + n, unmatched);
    for i in 0..n {
        for j in 0..m {
            weights[(i, j)] = admissible(i, j).map_or(forbidden, scaled);
        }
    }
    let (_, columns) = kuhn_munkres_min(&weights);
    let mut matches = Vec::new();
    let mut unmatched_rows = Vec::new();
    let mut total_cost = 0.0;
    for (i, &j) in columns.iter().enumerate() {
        match (j < m).then(|| admissible(i, j)).flatten() {
            Some(c) => {
                matches.push((i, j));
                total_cost += c;
            }
            None => unmatched_rows.push(i),
        }
    }
    Assignment {
        matches,
        unmatched_rows,
        total_cost,
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn matrix(rows: &[&[Option<f64>]]) -> Vec<Vec<Option<f64>>> {
        rows.iter().map(|r| r.to_vec()).collect()
    }

    /// Every partial one-to-one matching by enumeration: (matched count, cost) minimising
    /// (-count, cost).
    fn brute_force(costs: &[Vec<Option<f64>>], m: usize) -> (usize, f64) {
        fn rec(
            costs: &[Vec<Option<f64>>],
            row: usize,
            used: &mut Vec<bool>,
            count: usize,
            cost: f64,
            best: &mut (usize, f64),
        ) {
            if row == costs.len() {
                if count > best.0 || (count == best.0 && cost < best.1 - 1e-9) {
                    *best = (count, cost);
                }
                return;
            }
            rec(costs, row + 1, used, count, cost, best);
            for j in 0..used.len() {
                if let Some(c) = costs[row].get(j).copied().flatten() {
                    if !used[j] {
                        used[j] = true;
                        rec(costs, row + 1, used, count + 1, cost + c, best);
                        used[j] = false;
                    }
                }
            }
        }
        let mut best = (0, f64::INFINITY);
        rec(costs, 0, &mut vec![false; m], 0, 0.0, &mut best);
        if best.0 == 0 {
            best.1 = 0.0;
        }
        best
    }

    fn check_valid(a: &Assignment, n: usize) {
        let mut cols: Vec<usize> = a.matches.iter().map(|&(_, j)| j).collect();
        cols.sort_unstable();
        cols.dedup();
        assert_eq!(cols.len(), a.matches.len(), "a column used twice");
        assert_eq!(a.matches.len() + a.unmatched_rows.len(), n);
    }

    #[test]
    fn known_square_optimum() {
        // Classic 3x3: optimum 0->1 (1), 1->0 (2), 2->2 (2), total 5.
        let c = matrix(&[
            &[Some(4.0), Some(1.0), Some(3.0)],
            &[Some(2.0), Some(0.0), Some(5.0)],
            &[Some(3.0), Some(2.0), Some(2.0)],
        ]);
        let a = assign(&c);
        assert_eq!(a.matches, vec![(0, 1), (1, 0), (2, 2)]);
        assert!((a.total_cost - 5.0).abs() < 1e-12);
        assert!(a.unmatched_rows.is_empty());
    }

    #[test]
    fn rectangular_both_ways() {
        // More objects than observations: each row takes its cheapest distinct column.
        let wide = matrix(&[
            &[Some(0.9), Some(0.1), Some(0.5), Some(0.7)],
            &[Some(0.2), Some(0.15), Some(0.8), Some(0.05)],
        ]);
        let a = assign(&wide);
        assert_eq!(a.matches, vec![(0, 1), (1, 3)]);
        assert!((a.total_cost - 0.15).abs() < 1e-12);
        // More observations than objects: two rows stay unmatched (they become new objects).
        let tall = matrix(&[
            &[Some(0.3), Some(0.9)],
            &[Some(0.1), Some(0.2)],
            &[Some(0.5), Some(0.4)],
            &[Some(0.6), Some(0.05)],
        ]);
        let a = assign(&tall);
        assert_eq!(a.matches, vec![(1, 0), (3, 1)]);
        assert_eq!(a.unmatched_rows, vec![0, 2]);
        assert!((a.total_cost - 0.15).abs() < 1e-12);
        // No objects at all.
        let a = assign(&matrix(&[&[], &[]]));
        assert!(a.matches.is_empty());
        assert_eq!(a.unmatched_rows, vec![0, 1]);
        assert_eq!(assign(&[]).matches, vec![]);
    }

    #[test]
    fn gates_reject_and_force_the_other_pairing() {
        // Row 0 is gated out everywhere: unmatched even though column 0 is free.
        let c = matrix(&[&[None, None], &[Some(0.5), Some(0.1)]]);
        let a = assign(&c);
        assert_eq!(a.matches, vec![(1, 1)]);
        assert_eq!(a.unmatched_rows, vec![0]);
        // Without gates the cheapest is 0->0, 1->1 (0.2); with 1->1 gated the solver must use
        // 0->1, 1->0 although more expensive, because it matches both.
        let free = matrix(&[&[Some(0.1), Some(0.4)], &[Some(0.3), Some(0.1)]]);
        assert_eq!(assign(&free).matches, vec![(0, 0), (1, 1)]);
        let gated = matrix(&[&[Some(0.1), Some(0.4)], &[Some(0.3), None]]);
        let a = assign(&gated);
        assert_eq!(a.matches, vec![(0, 1), (1, 0)]);
        assert!((a.total_cost - 0.7).abs() < 1e-12);
        // NaN and negative costs are inadmissible.
        let bad = matrix(&[&[Some(f64::NAN), Some(-1.0)]]);
        assert_eq!(assign(&bad).unmatched_rows, vec![0]);
    }

    #[test]
    fn ties_give_a_valid_optimum() {
        let c = matrix(&[
            &[Some(1.0), Some(1.0), Some(1.0)],
            &[Some(1.0), Some(1.0), Some(1.0)],
        ]);
        let a = assign(&c);
        check_valid(&a, 2);
        assert_eq!(a.matches.len(), 2);
        assert!((a.total_cost - 2.0).abs() < 1e-12);
        // Same input, same answer.
        assert_eq!(assign(&c), a);
        // Two equally good rows for one column: exactly one gets it.
        let c = matrix(&[&[Some(0.2)], &[Some(0.2)]]);
        let a = assign(&c);
        assert_eq!(a.matches.len(), 1);
        assert_eq!(a.unmatched_rows.len(), 1);
    }

    #[test]
    fn random_gated_matrices_agree_with_enumeration() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..300 {
            let n = rng.random_range(1..=5);
            let m = rng.random_range(0..=5);
            let costs: Vec<Vec<Option<f64>>> = (0..n)
                .map(|_| {
                    (0..m)
                        .map(|_| {
                            (rng.random::<f64>() < 0.6)
                                .then(|| (rng.random_range(0..1000) as f64) / 1000.0)
                        })
                        .collect()
                })
                .collect();
            let a = assign(&costs);
            check_valid(&a, n);
            for &(i, j) in &a.matches {
                assert!(costs[i][j].is_some(), "gated pair used");
            }
            let (count, cost) = brute_force(&costs, m);
            assert_eq!(a.matches.len(), count, "{costs:?}");
            assert!(
                (a.total_cost - cost).abs() < 1e-6,
                "{costs:?}: {} vs {cost}",
                a.total_cost
            );
        }
    }

    fn observation(class: &str, centre: [f64; 3], size: [f64; 3]) -> ObjectObservation {
        ObjectObservation {
            class: class.into(),
            score: 1.0,
            centre: Point3::from(centre),
            size: Vector3::from(size),
            n_points: 100,
            similarity: 1.0,
            second_similarity: 0.0,
            stride: 1,
        }
    }

    #[test]
    fn class_dependent_gates_and_cost_terms() {
        let gates = Gates::default();
        let bottle = SemanticObject::from_observation(
            0,
            &observation("bottle", [0.0; 3], [0.1, 0.1, 0.3]),
            0,
        );
        assert!(gates.admits(&observation("bottle", [0.19, 0.0, 0.0], [0.1; 3]), &bottle));
        assert!(!gates.admits(&observation("bottle", [0.21, 0.0, 0.0], [0.1; 3]), &bottle));
        assert!(!gates.admits(&observation("cup", [0.0; 3], [0.1; 3]), &bottle));
        let chair =
            SemanticObject::from_observation(1, &observation("chair", [0.0; 3], [0.5; 3]), 0);
        assert!(gates.admits(&observation("chair", [0.0, 0.95, 0.0], [0.5; 3]), &chair));
        assert!(!gates.admits(&observation("chair", [0.0, 1.05, 0.0], [0.5; 3]), &chair));
        assert_eq!(gates.distance_for("tvmonitor"), 0.5);
        assert_eq!(gates.distance_for("sofa"), 0.6);
        // cost = 1 * class + 1 * distance + 0.5 * |V1 - V2| / max.
        let model = CostModel::default();
        let o = observation("chair", [0.3, 0.4, 0.0], [1.0, 1.0, 0.5]);
        let c = model.cost(&o, &chair); // distance 0.5, volumes 0.5 vs 0.125
        assert!((c - (0.5 + 0.5 * 0.375 / 0.5)).abs() < 1e-12);
        let other = observation("sofa", [0.3, 0.4, 0.0], [0.5; 3]);
        assert!((model.cost(&other, &chair) - 1.5).abs() < 1e-12);
    }
}
