#![doc = include_str!("../README.md")]

pub mod association;
pub mod database;
pub mod error;
pub mod extent;
pub mod extract;
pub mod mapper;
pub mod object;
pub mod priors;
mod segment;

pub use association::{
    assign, Assignment, CentreDistanceCost, ClassCost, CostModel, CostTerm, Gates,
    VolumeDifferenceCost,
};
pub use database::{DatabaseConfig, IntegrationReport, ObjectDatabase};
pub use error::{Result, SemanticError};
pub use extent::{CellBounds, ExtentConfig, ObjectExtent, Surface, ViewClassifier};
pub use extract::{
    best_and_second, passes_ratio_test, score_cluster, ClusterScore, ExtentSource, Extraction,
    ExtractorConfig, MeasuredObservation, ObjectExtractor, ObjectObservation, ObservationView,
    Rejection, Stride,
};
pub use mapper::{Keyframe, KeyframeReport, MapperConfig, MapperStats, ObjectMapper};
pub use object::SemanticObject;
pub use priors::{SizePrior, SizePriors};
