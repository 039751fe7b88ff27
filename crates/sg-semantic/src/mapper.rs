//! [`ObjectMapper`]: keyframes in, the object database updated.

use nalgebra::Isometry3;
use sg_detect::{ClassTable, Detection};
use sg_geometry::{BoundingBox, PinholeCamera};
use sg_pointcloud::{DepthImage, RgbImage};

use crate::database::{DatabaseConfig, IntegrationReport, ObjectDatabase};
use crate::error::{Result, SemanticError};
use crate::extract::{
    Extraction, ExtractorConfig, MeasuredObservation, ObjectExtractor, Rejection,
};

/// One keyframe as the semantic-mapping thread receives it.
#[derive(Debug, Clone, Copy)]
pub struct Keyframe<'a> {
    /// Keyframe id (increasing).
    pub id: u64,
    /// Colour image registered to the depth (unused by the object map; kept so one message
    /// feeds the dense cloud and the objects).
    pub rgb: Option<RgbImage<'a>>,
    /// Depth image of the mapper's camera size.
    pub depth: DepthImage<'a>,
    /// The keyframe's pose.
    pub world_from_camera: Isometry3<f64>,
    /// The detections of this frame (boxes in pixels, class ids of the mapper's class table).
    pub detections: &'a [Detection],
}

/// Settings of an [`ObjectMapper`].
#[derive(Debug)]
pub struct MapperConfig {
    /// Object extraction.
    pub extractor: ExtractorConfig,
    /// Association, fusion, confirmation.
    pub database: DatabaseConfig,
    /// Static detections with a lower score are ignored (default 0; the reference used
    /// 0.9-0.95 with its CNN).
    pub min_score: f32,
    /// A static detection whose box lies inside one dynamic detection's box by more than this
    /// fraction of its area is ignored (counted in [`MapperStats::ignored_detections`]; 0.7,
    /// `None`: never): a part of a person that the detector labels as an object (a "chair"
    /// on a seated person's lap), whose depth is the person's, never becomes an object.
    pub max_inside_dynamic: Option<f64>,
}

impl Default for MapperConfig {
    fn default() -> Self {
        Self {
            extractor: ExtractorConfig::default(),
            database: DatabaseConfig::default(),
            min_score: 0.0,
            max_inside_dynamic: Some(0.7),
        }
    }
}

/// The fraction of `inner`'s area inside `outer`.
fn fraction_inside(inner: &BoundingBox, outer: &BoundingBox) -> f64 {
    let area = inner.area();
    if area <= 0.0 {
        return 0.0;
    }
    inner.intersection(outer).map_or(0.0, |i| i.area() / area)
}

/// Counters of what the mapper did, over all keyframes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MapperStats {
    /// Keyframes processed.
    pub keyframes: u64,
    /// Detections of dynamic classes (never objects; their boxes are masked).
    pub dynamic_detections: u64,
    /// Detections below `min_score`, with a class unknown to the table, or inside a dynamic
    /// detection's box (see [`MapperConfig::max_inside_dynamic`]).
    pub ignored_detections: u64,
    /// Static detections that gave an object observation.
    pub observations: u64,
    /// Of those, partial views (boxes at the image border).
    pub partial_observations: u64,
    /// Rejected: box outside the image, degenerate or non-finite.
    pub rejected_box: u64,
    /// Rejected: the box reaches the image border (a partial view, when partial views are
    /// not measured).
    pub rejected_border: u64,
    /// Rejected: too few valid depth samples in the crop.
    pub rejected_depth: u64,
    /// Rejected: no cluster.
    pub rejected_no_cluster: u64,
    /// Rejected: the ratio test failed.
    pub rejected_ambiguous: u64,
}

/// What one keyframe did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct KeyframeReport {
    /// The observations of the keyframe's static detections, with the index of their
    /// detection.
    pub observations: Vec<(usize, MeasuredObservation)>,
    /// `(detection index, rejection)` of the static detections that gave no object.
    pub rejections: Vec<(usize, Rejection)>,
    /// The association (indices into `observations`).
    pub integration: IntegrationReport,
}

/// Builds the semantic object map from keyframes.
#[derive(Debug)]
pub struct ObjectMapper {
    extractor: ObjectExtractor,
    database: ObjectDatabase,
    classes: ClassTable,
    min_score: f32,
    max_inside_dynamic: Option<f64>,
    stats: MapperStats,
}

impl ObjectMapper {
    /// A mapper for one RGB-D camera (`depth_factor` raw units per metre) and the detector's
    /// class table (its dynamic flags decide which detections are masked instead of mapped).
    pub fn new(
        camera: PinholeCamera,
        depth_factor: f64,
        classes: ClassTable,
        config: MapperConfig,
    ) -> Result<Self> {
        if !config.min_score.is_finite() {
            return Err(SemanticError::InvalidParameter {
                name: "min_score",
                reason: format!("must be finite, got {}", config.min_score),
            });
        }
        Ok(Self {
            extractor: ObjectExtractor::new(camera, depth_factor, config.extractor)?,
            database: ObjectDatabase::new(config.database),
            classes,
            min_score: config.min_score,
            max_inside_dynamic: config.max_inside_dynamic,
            stats: MapperStats::default(),
        })
    }

    /// Continues an existing database (e.g. loaded from `objects.json`).
    pub fn with_database(mut self, database: ObjectDatabase) -> Self {
        self.database = database;
        self
    }

    /// The database.
    pub fn database(&self) -> &ObjectDatabase {
        &self.database
    }

    /// Moves the objects after a map correction (see [`ObjectDatabase::correct_objects`]).
    pub fn correct_objects(
        &mut self,
        correction: impl Fn(&crate::SemanticObject) -> Option<Isometry3<f64>>,
    ) -> usize {
        self.database.correct_objects(correction)
    }

    /// Takes the database out.
    pub fn into_database(self) -> ObjectDatabase {
        self.database
    }

    /// The extractor.
    pub fn extractor(&self) -> &ObjectExtractor {
        &self.extractor
    }

    /// The counters.
    pub fn stats(&self) -> MapperStats {
        self.stats
    }

    /// Whether a detection is of a dynamic class (by class id, else by label).
    fn is_dynamic(&self, detection: &Detection) -> Option<bool> {
        match self.classes.get(detection.class_id) {
            Some(info) if info.name == detection.label || info.model_name == detection.label => {
                Some(info.dynamic)
            }
            _ => self
                .classes
                .id_of(&detection.label)
                .map(|id| self.classes.is_dynamic(id)),
        }
    }

    /// Extracts the objects of a keyframe's static detections and integrates them.
    ///
    /// # Errors
    /// When the depth image does not fit the camera.
    pub fn process_keyframe(&mut self, keyframe: &Keyframe<'_>) -> Result<KeyframeReport> {
        self.stats.keyframes += 1;
        let mut dynamic_boxes = Vec::new();
        let mut static_detections = Vec::new();
        for (k, d) in keyframe.detections.iter().enumerate() {
            let bbox = BoundingBox::new(d.bbox.x, d.bbox.y, d.bbox.right(), d.bbox.bottom());
            match self.is_dynamic(d) {
                Some(true) => {
                    self.stats.dynamic_detections += 1;
                    dynamic_boxes.push(bbox);
                }
                Some(false) if d.score >= self.min_score => static_detections.push((k, bbox)),
                _ => self.stats.ignored_detections += 1,
            }
        }
        if let Some(limit) = self.max_inside_dynamic {
            let before = static_detections.len();
            static_detections
                .retain(|(_, b)| dynamic_boxes.iter().all(|d| fraction_inside(b, d) <= limit));
            self.stats.ignored_detections += (before - static_detections.len()) as u64;
        }
        let mut report = KeyframeReport::default();
        let static_boxes: Vec<BoundingBox> = static_detections.iter().map(|d| d.1).collect();
        for (index, &(k, bbox)) in static_detections.iter().enumerate() {
            let others: Vec<BoundingBox> = static_boxes
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != index)
                .map(|(_, b)| *b)
                .collect();
            let d = &keyframe.detections[k];
            let class = self
                .classes
                .get(d.class_id)
                .filter(|c| c.name == d.label || c.model_name == d.label)
                .map_or(d.label.as_str(), |c| c.name.as_str());
            match self.extractor.extract_among(
                keyframe.depth,
                &keyframe.world_from_camera,
                class,
                d.score,
                &bbox,
                &dynamic_boxes,
                &others,
            )? {
                Extraction::Object(o) => {
                    self.stats.observations += 1;
                    self.stats.partial_observations += u64::from(o.partial);
                    report.observations.push((k, *o));
                }
                Extraction::Rejected(r) => {
                    match r {
                        Rejection::AtImageBorder => self.stats.rejected_border += 1,
                        Rejection::NonFiniteBox | Rejection::DegenerateBox => {
                            self.stats.rejected_box += 1
                        }
                        Rejection::TooFewPoints { .. } => self.stats.rejected_depth += 1,
                        Rejection::NoCluster => self.stats.rejected_no_cluster += 1,
                        Rejection::Ambiguous { .. } => self.stats.rejected_ambiguous += 1,
                    }
                    report.rejections.push((k, r));
                }
            }
        }
        let observations: Vec<MeasuredObservation> =
            report.observations.iter().map(|(_, o)| o.clone()).collect();
        report.integration = self.database.integrate_measured(keyframe.id, &observations);
        Ok(report)
    }
}
