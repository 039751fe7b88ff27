//! [`SemanticObject`]: one object of the semantic map.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::extract::ObjectObservation;

/// An object of the map: class, axis-aligned box in the world frame and its history.
///
/// Centre, size and confidence are running means over the observations, each observation with
/// weight 1 (so an object seen `n` times moves by `1 / (n + 1)` of the difference when a new
/// observation is fused).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SemanticObject {
    /// Identifier, unique in its database, never reused.
    pub id: u64,
    /// Class name (system vocabulary, e.g. `chair`).
    pub class: String,
    /// Centre of the axis-aligned box, world frame (metres).
    pub centre: [f64; 3],
    /// Edge lengths along world x, y, z (metres).
    pub size: [f64; 3],
    /// Number of keyframes in which the object was observed.
    pub observations: u32,
    /// Mean detection score of the observations.
    pub confidence: f64,
    /// Keyframe of the first observation.
    pub first_keyframe: u64,
    /// Keyframe of the last observation.
    pub last_keyframe: u64,
}

impl SemanticObject {
    /// A new object from its first observation.
    pub fn from_observation(id: u64, observation: &ObjectObservation, keyframe: u64) -> Self {
        Self {
            id,
            class: observation.class.clone(),
            centre: observation.centre.coords.into(),
            size: observation.size.into(),
            observations: 1,
            confidence: f64::from(observation.score),
            first_keyframe: keyframe,
            last_keyframe: keyframe,
        }
    }

    /// The centre as a point.
    pub fn centre_point(&self) -> Point3<f64> {
        Point3::from(self.centre)
    }

    /// The size as a vector.
    pub fn size_vector(&self) -> Vector3<f64> {
        Vector3::from(self.size)
    }

    /// Volume of the box (cubic metres).
    pub fn volume(&self) -> f64 {
        self.size[0] * self.size[1] * self.size[2]
    }

    /// Fuses one more observation by the observation-weighted running mean:
    /// `x <- (n x + x_new) / (n + 1)` for centre, size and confidence.
    pub fn fuse(&mut self, observation: &ObjectObservation, keyframe: u64) {
        let n = f64::from(self.observations);
        let w = 1.0 / (n + 1.0);
        for k in 0..3 {
            self.centre[k] += (observation.centre[k] - self.centre[k]) * w;
            self.size[k] += (observation.size[k] - self.size[k]) * w;
        }
        self.confidence += (f64::from(observation.score) - self.confidence) * w;
        self.observations = self.observations.saturating_add(1);
        self.first_keyframe = self.first_keyframe.min(keyframe);
        self.last_keyframe = self.last_keyframe.max(keyframe);
    }
}
