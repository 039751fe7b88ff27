//! Place recognition: a bag-of-binary-words [`Vocabulary`] trained by the project, an
//! inverted-index [`KeyFrameDatabase`] of the map's keyframes, and [`relocalise`] for frames
//! tracking has lost.

pub mod database;
pub mod relocalisation;
pub mod vocabulary;

pub use database::{KeyFrameDatabase, PlaceCandidate, PlaceEntry};
pub use relocalisation::{
    relocalise, relocalise_against, search_by_bow, PnpSolver, Relocalisation,
    RelocalisationSettings,
};
pub use vocabulary::{BowVector, FeatureVector, NodeId, Vocabulary, VocabularyParams, WordId};
