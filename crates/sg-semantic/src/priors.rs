//! Class size priors: the extents an object of a class can plausibly have.
//!
//! A mapped box that is far thinner than any object of its class (a 4 cm "chair" along the
//! front edge of a desk: a few samples of the desk that a chair detection's box held) is not
//! that object. The priors are deliberately loose (about half the smallest real extent of
//! the class's common furniture), so that a partial view of a real object, which is at least
//! one face of it, passes.

use serde::{Deserialize, Serialize};

/// The smallest plausible extents of one class's objects (metres), of the box's extents sorted
/// from largest to smallest: `largest` for the largest, `second` for the middle one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SizePrior {
    /// Smallest plausible largest extent.
    pub largest: f64,
    /// Smallest plausible middle extent.
    pub second: f64,
}

/// Size priors by class name; classes without one are never rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SizePriors {
    /// `(class, prior)` pairs.
    pub classes: Vec<(String, SizePrior)>,
}

impl Default for SizePriors {
    /// Furniture of the VOC classes: a chair, a sofa, a dining table, a monitor, a potted
    /// plant and a bottle.
    fn default() -> Self {
        let prior = |class: &str, largest: f64, second: f64| {
            (class.to_string(), SizePrior { largest, second })
        };
        Self {
            classes: vec![
                prior("chair", 0.3, 0.15),
                prior("sofa", 0.5, 0.25),
                prior("diningtable", 0.4, 0.2),
                prior("tvmonitor", 0.15, 0.1),
                prior("pottedplant", 0.1, 0.05),
                prior("bottle", 0.08, 0.03),
            ],
        }
    }
}

impl SizePriors {
    /// No priors: every size is plausible.
    pub fn none() -> Self {
        Self {
            classes: Vec::new(),
        }
    }

    /// The prior of a class.
    pub fn get(&self, class: &str) -> Option<&SizePrior> {
        self.classes
            .iter()
            .find(|(c, _)| c == class)
            .map(|(_, p)| p)
    }

    /// Whether a box of `size` (any axis order) can be an object of `class`.
    pub fn is_plausible(&self, class: &str, size: &[f64; 3]) -> bool {
        let Some(prior) = self.get(class) else {
            return true;
        };
        let mut s = size.map(f64::abs);
        s.sort_by(|a, b| b.total_cmp(a));
        s[0] >= prior.largest && s[1] >= prior.second
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sliver_is_no_chair_but_a_chair_face_is() {
        let priors = SizePriors::default();
        assert!(!priors.is_plausible("chair", &[0.39, 0.04, 0.05]));
        // The back rest alone, seen from behind.
        assert!(priors.is_plausible("chair", &[0.45, 0.05, 0.4]));
        assert!(priors.is_plausible("chair", &[0.5, 1.0, 0.6]));
        // A bottle seen from the side; a class without a prior.
        assert!(priors.is_plausible("bottle", &[0.08, 0.3, 0.08]));
        assert!(priors.is_plausible("teddy", &[0.01, 0.01, 0.01]));
        assert!(SizePriors::none().is_plausible("chair", &[0.0, 0.0, 0.0]));
    }
}
