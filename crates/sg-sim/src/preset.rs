//! Sequence presets mirroring TUM RGB-D fr3 dynamic sequences, plus `static`.

use std::fmt;
use std::str::FromStr;

use crate::error::SimError;
use crate::trajectory::MotionStyle;

/// A synthetic sequence preset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Preset {
    /// fr3/walking_xyz: camera translating along x, y, z; two people walking.
    WalkingXyz,
    /// fr3/walking_static: camera nearly still; two people walking.
    WalkingStatic,
    /// fr3/walking_rpy: camera rotating (roll, pitch, yaw); two people walking.
    WalkingRpy,
    /// fr3/walking_halfsphere: camera on a half sphere; two people walking.
    WalkingHalfsphere,
    /// fr3/sitting_static: camera nearly still; two people sitting at the desk, gesturing.
    SittingStatic,
    /// The walking_xyz camera motion in the empty furnished room (no people): a baseline.
    Static,
}

impl Preset {
    /// All presets.
    pub const ALL: [Preset; 6] = [
        Preset::WalkingXyz,
        Preset::WalkingStatic,
        Preset::WalkingRpy,
        Preset::WalkingHalfsphere,
        Preset::SittingStatic,
        Preset::Static,
    ];

    /// The preset's name (`walking_xyz`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Preset::WalkingXyz => "walking_xyz",
            Preset::WalkingStatic => "walking_static",
            Preset::WalkingRpy => "walking_rpy",
            Preset::WalkingHalfsphere => "walking_halfsphere",
            Preset::SittingStatic => "sitting_static",
            Preset::Static => "static",
        }
    }

    /// Duration of the real sequence (s); the default frame count is this times 30.
    pub fn duration(self) -> f64 {
        match self {
            Preset::WalkingXyz | Preset::Static => 28.8,
            Preset::WalkingStatic => 24.8,
            Preset::WalkingRpy => 30.6,
            Preset::WalkingHalfsphere => 35.8,
            Preset::SittingStatic => 23.6,
        }
    }

    /// File name of the real ground truth under `data/trajectories/groundtruth/`.
    pub fn groundtruth_file(self) -> &'static str {
        match self {
            Preset::WalkingXyz | Preset::Static => "fr3_walking_xyz.txt",
            Preset::WalkingStatic => "fr3_walking_static.txt",
            Preset::WalkingRpy => "fr3_walking_rpy.txt",
            Preset::WalkingHalfsphere => "fr3_walking_halfsphere.txt",
            Preset::SittingStatic => "fr3_sitting_static.txt",
        }
    }

    /// Motion of the built-in analytic camera path.
    pub fn motion(self) -> MotionStyle {
        match self {
            Preset::WalkingXyz | Preset::Static => MotionStyle::Xyz,
            Preset::WalkingStatic | Preset::SittingStatic => MotionStyle::Static,
            Preset::WalkingRpy => MotionStyle::Rpy,
            Preset::WalkingHalfsphere => MotionStyle::Halfsphere,
        }
    }

    /// True when people walk (false: they sit, or there are none).
    pub fn has_walkers(self) -> bool {
        matches!(
            self,
            Preset::WalkingXyz
                | Preset::WalkingStatic
                | Preset::WalkingRpy
                | Preset::WalkingHalfsphere
        )
    }

    fn known() -> String {
        Preset::ALL
            .iter()
            .map(|p| p.name())
            .collect::<Vec<_>>()
            .join(", ")
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Preset {
    type Err = SimError;

    /// Parses a preset name; `fr3_` / `fr3/` prefixes are accepted.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let name = s
            .trim()
            .trim_start_matches("fr3_")
            .trim_start_matches("fr3/");
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .ok_or_else(|| SimError::UnknownPreset {
                name: s.to_string(),
                known: Preset::known(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_is_a_clear_error() {
        for p in Preset::ALL {
            assert_eq!(p.name().parse::<Preset>().expect("known"), p);
        }
        assert_eq!(
            "fr3_walking_rpy".parse::<Preset>().expect("prefixed"),
            Preset::WalkingRpy
        );
        let err = "running_xyz"
            .parse::<Preset>()
            .expect_err("unknown")
            .to_string();
        assert!(
            err.contains("running_xyz") && err.contains("walking_halfsphere"),
            "{err}"
        );
    }
}
