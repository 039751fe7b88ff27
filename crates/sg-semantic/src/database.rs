//! [`ObjectDatabase`]: the semantic objects of the map, association of new observations,
//! fusion, confirmation and the `objects.json` file.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};

use crate::association::{assign, Assignment, CostModel, Gates};
use crate::error::{Result, SemanticError};
use crate::extent::{ExtentConfig, ObjectExtent, Surface, ViewClassifier};
use crate::extract::{MeasuredObservation, ObjectObservation, ObservationView};
use crate::object::SemanticObject;
use crate::priors::SizePriors;

/// Settings of an [`ObjectDatabase`].
#[derive(Debug)]
pub struct DatabaseConfig {
    /// The association cost (default: class + centre distance + 0.5 volume difference).
    pub costs: CostModel,
    /// The gates (default: same class; bottle 0.2 m, chair 1.0 m, tvmonitor 0.5 m, 0.6 m).
    pub gates: Gates,
    /// Keyframes an object must be seen in before it counts as mapped (3: a detector's
    /// occasional false box, or a shifted box that starts a second object next to the first,
    /// is seldom repeated three times before it merges or stops).
    pub confirmation_observations: u32,
    /// After each keyframe, two objects of one class are merged (observation-weighted mean,
    /// the older id kept) when the intersection of their boxes covers at least this fraction
    /// of the smaller box (0.5; `None` never merges): one object that an earlier keyframe's
    /// partial view had mapped a second time.
    pub merge_overlap: Option<f64>,
    /// Objects of *different* classes are merged too when their boxes' intersection over
    /// union reaches `merge_overlap` and one has at most this fraction of the other's
    /// observations (0.25; `None` never): a few misclassified detections of a well-observed
    /// object. The merged object keeps the class of the one with more observations.
    pub merge_other_class_ratio: Option<f64>,
    /// Multi-view extent fusion of measured observations ([`crate::extent`]; default on):
    /// an object's box is the robust bounds of the surfaces of all its observations. `None`
    /// fuses measured observations by the running mean of their boxes, like box-only ones.
    pub extent: Option<ExtentConfig>,
    /// Partial views (boxes cut by the image border) may create objects (true; false: they
    /// only extend objects they are associated with). The sofa of the simulator's room is
    /// never fully in view.
    pub partial_views_create: bool,
    /// An object is confirmed only when its box is plausible for its class
    /// ([`SizePriors::is_plausible`]; default [`SizePriors::default`]).
    pub size_priors: SizePriors,
}

impl Default for DatabaseConfig {
    fn default() -> Self {
        Self {
            costs: CostModel::default(),
            gates: Gates::default(),
            confirmation_observations: 3,
            merge_overlap: Some(0.5),
            merge_other_class_ratio: Some(0.25),
            extent: Some(ExtentConfig::default()),
            partial_views_create: true,
            size_priors: SizePriors::default(),
        }
    }
}

/// What [`ObjectDatabase::integrate`] did with the observations of one keyframe.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IntegrationReport {
    /// `(observation index, object id)` of the fused observations.
    pub fused: Vec<(usize, u64)>,
    /// `(observation index, new object id)` of the observations that became objects.
    pub created: Vec<(usize, u64)>,
    /// Unmatched partial views that did not create an object (`partial_views_create` false).
    pub dropped_partial: Vec<usize>,
    /// `(kept id, merged id)` of the objects merged after the keyframe.
    pub merged: Vec<(u64, u64)>,
    /// Total association cost of the fused pairs.
    pub total_cost: f64,
}

/// The semantic objects of a map.
#[derive(Debug, Default)]
pub struct ObjectDatabase {
    objects: Vec<SemanticObject>,
    /// The fused surfaces of the objects that have one, by object id (not in `objects.json`).
    extents: HashMap<u64, ObjectExtent>,
    /// The keyframes that saw each object, increasing, by object id.
    keyframes: HashMap<u64, Vec<u64>>,
    next_id: u64,
    config: DatabaseConfig,
}

/// One observation to integrate: box, optional surface points, partial view or not.
#[derive(Debug, Clone, Copy)]
struct Input<'a> {
    observation: &'a ObjectObservation,
    points: Option<&'a [Point3<f64>]>,
    view: Option<&'a ObservationView>,
    partial: bool,
}

/// The gap between two axis-aligned boxes (0 when they overlap).
fn box_gap(a_centre: &[f64; 3], a_size: &[f64; 3], b_centre: &[f64; 3], b_size: &[f64; 3]) -> f64 {
    (0..3)
        .map(|k| {
            let d = (a_centre[k] - b_centre[k]).abs() - 0.5 * (a_size[k].abs() + b_size[k].abs());
            d.max(0.0).powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

/// The `objects.json` file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ObjectsFile {
    format: String,
    version: u32,
    confirmation_observations: u32,
    objects: Vec<ObjectRecord>,
}

/// One object in `objects.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct ObjectRecord {
    #[serde(flatten)]
    object: SemanticObject,
    /// Derived (observations >= the confirmation threshold); ignored when reading.
    #[serde(default)]
    confirmed: bool,
    /// The keyframes that saw the object, increasing (absent in files without it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    keyframes: Vec<u64>,
}

/// `(intersection / smaller volume, intersection / union volume)` of two objects' boxes
/// (0 when a box is empty).
fn overlaps(a: &SemanticObject, b: &SemanticObject) -> (f64, f64) {
    let mut inter = 1.0;
    for k in 0..3 {
        let lo = (a.centre[k] - a.size[k] / 2.0).max(b.centre[k] - b.size[k] / 2.0);
        let hi = (a.centre[k] + a.size[k] / 2.0).min(b.centre[k] + b.size[k] / 2.0);
        inter *= (hi - lo).max(0.0);
    }
    let (va, vb) = (a.volume(), b.volume());
    let smaller = va.min(vb);
    let union = va + vb - inter;
    (
        if smaller > 0.0 { inter / smaller } else { 0.0 },
        if union > 0.0 { inter / union } else { 0.0 },
    )
}

/// Sets an object's centre and size to the bounds `(min, max)` of its extent (unchanged
/// for `None`: no cell qualifies).
fn set_box(object: &mut SemanticObject, bounds: Option<([f64; 3], [f64; 3])>) {
    if let Some((lo, hi)) = bounds {
        for k in 0..3 {
            object.centre[k] = 0.5 * (lo[k] + hi[k]);
            object.size[k] = hi[k] - lo[k];
        }
    }
}

const FORMAT_NAME: &str = "sg-slam semantic objects";
const FORMAT_VERSION: u32 = 1;

impl ObjectDatabase {
    /// An empty database.
    pub fn new(config: DatabaseConfig) -> Self {
        Self {
            objects: Vec::new(),
            extents: HashMap::new(),
            keyframes: HashMap::new(),
            next_id: 0,
            config,
        }
    }

    /// The settings.
    pub fn config(&self) -> &DatabaseConfig {
        &self.config
    }

    /// All objects, confirmed or not, by increasing id.
    pub fn objects(&self) -> &[SemanticObject] {
        &self.objects
    }

    /// The object with this id.
    pub fn get(&self, id: u64) -> Option<&SemanticObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// True when the object has been seen in enough keyframes to count as mapped.
    pub fn is_confirmed(&self, object: &SemanticObject) -> bool {
        object.observations >= self.config.confirmation_observations
            && self
                .config
                .size_priors
                .is_plausible(&object.class, &object.size)
    }

    /// The keyframes that saw object `id`, increasing (empty for an unknown id, or an object
    /// loaded from a file without them).
    pub fn keyframes(&self, id: u64) -> &[u64] {
        self.keyframes.get(&id).map_or(&[], Vec::as_slice)
    }

    /// The confirmed objects (the semantic map).
    pub fn confirmed(&self) -> impl Iterator<Item = &SemanticObject> {
        self.objects.iter().filter(|o| self.is_confirmed(o))
    }

    /// Number of objects, confirmed or not.
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// True without objects.
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// The cost matrix of the observations (rows) against the objects (columns, in
    /// [`objects`](Self::objects) order): `None` outside the gates.
    pub fn cost_matrix(&self, observations: &[ObjectObservation]) -> Vec<Vec<Option<f64>>> {
        let inputs: Vec<Input<'_>> = observations
            .iter()
            .map(|observation| Input {
                observation,
                points: None,
                view: None,
                partial: false,
            })
            .collect();
        self.cost_matrix_of(&inputs)
    }

    /// The cost matrix; a partial view's gate is the gap between its box and the object's
    /// (its centre is that of the part in view, not of the object), the cost the same.
    fn cost_matrix_of(&self, inputs: &[Input<'_>]) -> Vec<Vec<Option<f64>>> {
        let gates = &self.config.gates;
        inputs
            .iter()
            .map(|input| {
                let o = input.observation;
                self.objects
                    .iter()
                    .map(|obj| {
                        let admitted = if input.partial {
                            (!gates.same_class || o.class == obj.class)
                                && box_gap(
                                    &o.centre.coords.into(),
                                    &o.size.into(),
                                    &obj.centre,
                                    &obj.size,
                                ) < gates.distance_for(&o.class)
                        } else {
                            gates.admits(o, obj)
                        };
                        admitted.then(|| self.config.costs.cost(o, obj))
                    })
                    .collect()
            })
            .collect()
    }

    /// The fused surface of an object (`None` for objects fused from boxes only, or loaded
    /// from `objects.json`).
    pub fn extent(&self, id: u64) -> Option<&ObjectExtent> {
        self.extents.get(&id)
    }

    /// Associates the observations of one keyframe (at most one per object, by
    /// [`assign`]), fuses the matched ones by the running mean of their boxes (into the
    /// object's extent instead when it has one) and adds the others as new objects.
    pub fn integrate(
        &mut self,
        keyframe: u64,
        observations: &[ObjectObservation],
    ) -> IntegrationReport {
        let inputs: Vec<Input<'_>> = observations
            .iter()
            .map(|observation| Input {
                observation,
                points: None,
                view: None,
                partial: false,
            })
            .collect();
        self.integrate_inputs(keyframe, &inputs)
    }

    /// [`integrate`](Self::integrate) for observations with their surfaces (what the
    /// [`ObjectMapper`](crate::ObjectMapper) measures): with
    /// [`extent`](DatabaseConfig::extent) fusion, a matched object's box becomes the robust
    /// bounds of all its surfaces; partial views are gated by box overlap and create objects
    /// only with [`partial_views_create`](DatabaseConfig::partial_views_create).
    pub fn integrate_measured(
        &mut self,
        keyframe: u64,
        observations: &[MeasuredObservation],
    ) -> IntegrationReport {
        let inputs: Vec<Input<'_>> = observations
            .iter()
            .map(|m| Input {
                observation: &m.observation,
                points: Some(&m.points),
                view: Some(&m.view),
                partial: m.partial,
            })
            .collect();
        self.integrate_inputs(keyframe, &inputs)
    }

    fn integrate_inputs(&mut self, keyframe: u64, inputs: &[Input<'_>]) -> IntegrationReport {
        let costs = self.cost_matrix_of(inputs);
        let Assignment {
            matches,
            unmatched_rows,
            total_cost,
        } = assign(&costs);
        let mut report = IntegrationReport {
            total_cost,
            ..IntegrationReport::default()
        };
        for (row, column) in matches {
            let id = self.objects[column].id;
            self.fuse_into(column, &inputs[row], keyframe);
            let seen = self.keyframes.entry(id).or_default();
            if let Err(at) = seen.binary_search(&keyframe) {
                seen.insert(at, keyframe);
            }
            report.fused.push((row, id));
        }
        for row in unmatched_rows {
            let input = &inputs[row];
            if input.partial && !self.config.partial_views_create {
                report.dropped_partial.push(row);
                continue;
            }
            let id = self.next_id;
            self.next_id += 1;
            self.objects.push(SemanticObject::from_observation(
                id,
                input.observation,
                keyframe,
            ));
            self.keyframes.insert(id, vec![keyframe]);
            if let (Some(cfg), Some(points)) = (&self.config.extent, input.points) {
                let mut extent = ObjectExtent::new(cfg.voxel_size);
                extent.add(
                    &Surface::from_points(points.iter().copied(), cfg.voxel_size),
                    None,
                    1,
                    cfg.max_voxels,
                );
                let index = self.objects.len() - 1;
                set_box(&mut self.objects[index], extent.bounds(cfg));
                self.extents.insert(id, extent);
            }
            report.created.push((row, id));
        }
        if let Some(fraction) = self.config.merge_overlap {
            report.merged = self.merge_overlapping(fraction);
        }
        report
    }

    /// The extent of object `index`, created from its box (the 8 corners, supported by its
    /// observations) when it has none.
    fn extent_of(&mut self, index: usize, cfg: &ExtentConfig) -> &mut ObjectExtent {
        let o = &self.objects[index];
        self.extents.entry(o.id).or_insert_with(|| {
            let mut e = ObjectExtent::new(cfg.voxel_size);
            e.add(
                &Surface::from_box(&o.centre, &o.size, cfg.voxel_size),
                None,
                o.observations.max(1),
                cfg.max_voxels,
            );
            e
        })
    }

    /// Fuses one observation into object `index`.
    fn fuse_into(&mut self, index: usize, input: &Input<'_>, keyframe: u64) {
        let Some(cfg) = self.config.extent.clone() else {
            self.objects[index].fuse(input.observation, keyframe);
            return;
        };
        let id = self.objects[index].id;
        let surface = match input.points {
            Some(points) => Surface::from_points(points.iter().copied(), cfg.voxel_size),
            // A box-only observation: the running mean, unless the object has an extent.
            None if !self.extents.contains_key(&id) => {
                self.objects[index].fuse(input.observation, keyframe);
                return;
            }
            None => Surface::from_box(
                &input.observation.centre.coords.into(),
                &input.observation.size.into(),
                cfg.voxel_size,
            ),
        };
        let tolerance = cfg.view_tolerance;
        let classify = input
            .view
            .map(|v| move |p: &[f64; 3]| v.classify(p, tolerance));
        let extent = self.extent_of(index, &cfg);
        extent.add(
            &surface,
            classify.as_ref().map(|f| f as ViewClassifier<'_>),
            1,
            cfg.max_voxels,
        );
        let bounds = extent.bounds(&cfg);
        let object = &mut self.objects[index];
        object.fuse(input.observation, keyframe);
        set_box(object, bounds);
    }

    /// Moves objects rigidly after a map correction (a closed loop): `correction` gives each
    /// object's world-to-world motion (`None`: stays). The centre moves; an object with a
    /// fused extent moves its cells and takes its box from them again, one without keeps its
    /// size. Returns how many objects moved.
    pub fn correct_objects(
        &mut self,
        correction: impl Fn(&SemanticObject) -> Option<Isometry3<f64>>,
    ) -> usize {
        let mut moved = 0;
        for object in &mut self.objects {
            let Some(c) = correction(object) else {
                continue;
            };
            let centre = c * Point3::from(object.centre);
            object.centre = [centre.x, centre.y, centre.z];
            if let (Some(cfg), Some(extent)) =
                (&self.config.extent, self.extents.get_mut(&object.id))
            {
                extent.transform(&c);
                set_box(object, extent.bounds(cfg));
            }
            moved += 1;
        }
        moved
    }

    /// Merges objects whose boxes overlap by at least `fraction` of the smaller box: of one
    /// class, or of two classes when one has few observations (see
    /// [`DatabaseConfig::merge_overlap`], [`DatabaseConfig::merge_other_class_ratio`]); the
    /// older id is kept. Returns `(kept id, merged id)` pairs.
    pub fn merge_overlapping(&mut self, fraction: f64) -> Vec<(u64, u64)> {
        let mut merged = Vec::new();
        loop {
            let mut pair = None;
            'search: for i in 0..self.objects.len() {
                for j in i + 1..self.objects.len() {
                    let (a, b) = (&self.objects[i], &self.objects[j]);
                    let (na, nb) = (f64::from(a.observations), f64::from(b.observations));
                    let (of_smaller, iou) = overlaps(a, b);
                    // One class: one box mostly inside the other. Two classes: the same box
                    // (IoU), so that an object standing on another is never absorbed.
                    let merge = if a.class == b.class {
                        of_smaller >= fraction
                    } else {
                        iou >= fraction
                            && self
                                .config
                                .merge_other_class_ratio
                                .is_some_and(|r| na.min(nb) <= r * na.max(nb))
                    };
                    if merge {
                        pair = Some((i, j));
                        break 'search;
                    }
                }
            }
            let Some((i, j)) = pair else { break };
            let extents = self.config.extent.clone().filter(|_| {
                self.extents.contains_key(&self.objects[i].id)
                    || self.extents.contains_key(&self.objects[j].id)
            });
            let merged_extent = extents.map(|cfg| {
                let b = self.extent_of(j, &cfg).clone();
                let a = self.extent_of(i, &cfg);
                a.merge(&b, cfg.max_voxels);
                a.bounds(&cfg)
            });
            let b = self.objects.remove(j);
            self.extents.remove(&b.id);
            let b_keyframes = self.keyframes.remove(&b.id).unwrap_or_default();
            let seen = self.keyframes.entry(self.objects[i].id).or_default();
            seen.extend(b_keyframes);
            seen.sort_unstable();
            seen.dedup();
            let a = &mut self.objects[i];
            if b.observations > a.observations {
                // The better-observed object's class wins (equal for one class).
                a.class = b.class.clone();
            }
            let (na, nb) = (f64::from(a.observations), f64::from(b.observations));
            let w = nb / (na + nb).max(1.0);
            for k in 0..3 {
                a.centre[k] += (b.centre[k] - a.centre[k]) * w;
                a.size[k] += (b.size[k] - a.size[k]) * w;
            }
            a.confidence += (b.confidence - a.confidence) * w;
            a.observations = a.observations.saturating_add(b.observations);
            a.first_keyframe = a.first_keyframe.min(b.first_keyframe);
            a.last_keyframe = a.last_keyframe.max(b.last_keyframe);
            if let Some(bounds) = merged_extent {
                set_box(a, bounds);
            }
            merged.push((a.id, b.id));
        }
        merged
    }

    /// The database as `objects.json` text (every object, with its `confirmed` flag).
    pub fn to_json(&self) -> String {
        let file = ObjectsFile {
            format: FORMAT_NAME.to_string(),
            version: FORMAT_VERSION,
            confirmation_observations: self.config.confirmation_observations,
            objects: self
                .objects
                .iter()
                .map(|o| ObjectRecord {
                    object: o.clone(),
                    confirmed: self.is_confirmed(o),
                    keyframes: self.keyframes(o.id).to_vec(),
                })
                .collect(),
        };
        // Plain data of strings and finite-or-not floats: serialisation cannot fail except for
        // non-finite floats, which serde_json writes as null (and reading reports them).
        serde_json::to_string_pretty(&file).unwrap_or_default()
    }

    /// Writes `objects.json`.
    pub fn save(&self, path: &Path) -> Result<()> {
        std::fs::write(path, self.to_json()).map_err(|source| SemanticError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads a database from `objects.json` text; the confirmation threshold is taken from
    /// the file, costs and gates from `config`. `source` names the text in errors.
    pub fn from_json(text: &str, mut config: DatabaseConfig, source: &Path) -> Result<Self> {
        let format = |reason: String| SemanticError::Format {
            path: source.to_path_buf(),
            reason,
        };
        let file: ObjectsFile = serde_json::from_str(text).map_err(|e| format(e.to_string()))?;
        if file.format != FORMAT_NAME {
            return Err(format(format!(
                "format is {:?}, expected {FORMAT_NAME:?}",
                file.format
            )));
        }
        if file.version != FORMAT_VERSION {
            return Err(format(format!(
                "version {} is not supported (expected {FORMAT_VERSION})",
                file.version
            )));
        }
        let mut objects: Vec<SemanticObject> = Vec::with_capacity(file.objects.len());
        let mut keyframes = HashMap::new();
        for (k, record) in file.objects.into_iter().enumerate() {
            let o = record.object;
            let mut seen = record.keyframes;
            seen.sort_unstable();
            seen.dedup();
            if !seen.is_empty() {
                keyframes.insert(o.id, seen);
            }
            if !(o.centre.iter().chain(&o.size).all(|v| v.is_finite())
                && o.size.iter().all(|&s| s >= 0.0)
                && o.confidence.is_finite())
            {
                return Err(format(format!(
                    "object {k} (id {}) has a non-finite value or a negative size",
                    o.id
                )));
            }
            if objects.iter().any(|p| p.id == o.id) {
                return Err(format(format!("object {k}: id {} appears twice", o.id)));
            }
            objects.push(o);
        }
        objects.sort_by_key(|o| o.id);
        config.confirmation_observations = file.confirmation_observations;
        let next_id = objects.last().map_or(0, |o| o.id + 1);
        Ok(Self {
            objects,
            extents: HashMap::new(),
            keyframes,
            next_id,
            config,
        })
    }

    /// Reads `objects.json`.
    pub fn load(path: &Path, config: DatabaseConfig) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| SemanticError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_json(&text, config, path)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Point3, Vector3};

    use super::*;

    fn obs(class: &str, centre: [f64; 3], size: [f64; 3], score: f32) -> ObjectObservation {
        ObjectObservation {
            class: class.into(),
            score,
            centre: Point3::from(centre),
            size: Vector3::from(size),
            n_points: 100,
            similarity: 1.0,
            second_similarity: 0.0,
            stride: 1,
        }
    }

    #[test]
    fn fusion_is_the_running_mean_and_confirmation_counts_keyframes() {
        let mut db = ObjectDatabase::new(DatabaseConfig::default());
        let r = db.integrate(
            0,
            &[
                obs("chair", [1.0, 0.0, 2.0], [0.5, 0.9, 0.5], 0.8),
                obs("bottle", [0.0, 0.0, 1.0], [0.07, 0.25, 0.07], 1.0),
            ],
        );
        assert_eq!(r.created, vec![(0, 0), (1, 1)]);
        assert_eq!(db.confirmed().count(), 0);
        // Second keyframe: the chair moved 0.3 m (inside its 1 m gate), the bottle 0.3 m
        // (outside its 0.2 m gate: a new bottle), plus a sofa.
        let r = db.integrate(
            1,
            &[
                obs("bottle", [0.3, 0.0, 1.0], [0.07, 0.25, 0.07], 1.0),
                obs("chair", [1.3, 0.0, 2.0], [0.6, 0.9, 0.5], 0.6),
                obs("sofa", [3.0, 0.0, 3.0], [2.0, 0.8, 0.9], 0.9),
            ],
        );
        assert_eq!(r.fused, vec![(1, 0)]);
        assert_eq!(r.created, vec![(0, 2), (2, 3)]);
        let chair = db.get(0).expect("chair");
        assert_eq!(chair.observations, 2);
        assert!((chair.centre[0] - 1.15).abs() < 1e-12);
        assert!((chair.size[0] - 0.55).abs() < 1e-12);
        assert!((chair.confidence - 0.7).abs() < 1e-6);
        assert_eq!((chair.first_keyframe, chair.last_keyframe), (0, 1));
        // Third observation weighs 1/3.
        db.integrate(2, &[obs("chair", [1.45, 0.0, 2.0], [0.55, 0.9, 0.5], 0.7)]);
        let chair = db.get(0).expect("chair");
        assert!((chair.centre[0] - (1.0 + 1.3 + 1.45) / 3.0).abs() < 1e-12);
        assert_eq!(chair.observations, 3);
        let confirmed: Vec<u64> = db.confirmed().map(|o| o.id).collect();
        assert_eq!(confirmed, vec![0]);
        // Two chairs in one keyframe near one mapped chair: one fuses, one is new.
        let r = db.integrate(
            3,
            &[
                obs("chair", [1.2, 0.0, 2.0], [0.55, 0.9, 0.5], 0.7),
                obs("chair", [1.5, 0.0, 2.0], [0.55, 0.9, 0.5], 0.7),
            ],
        );
        assert_eq!(r.fused.len(), 1);
        assert_eq!(r.created.len(), 1);
    }

    #[test]
    fn overlapping_objects_of_one_class_merge() {
        let mut db = ObjectDatabase::new(DatabaseConfig::default());
        // Two boxes of one desk in one keyframe (a view split by an occluder): one fuses with
        // the desk, the other would become a second desk, but it lies mostly inside the first.
        db.integrate(
            0,
            &[obs("diningtable", [0.0, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0)],
        );
        let r = db.integrate(
            1,
            &[
                obs("diningtable", [0.0, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0),
                obs("diningtable", [0.3, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0),
            ],
        );
        assert_eq!((r.fused.len(), r.created.len()), (1, 1));
        assert_eq!(r.merged, vec![(0, 1)]);
        assert_eq!(db.len(), 1, "{:?}", db.objects());
        let desk = &db.objects()[0];
        assert_eq!((desk.id, desk.observations), (0, 3));
        assert!((desk.centre[0] - 0.1).abs() < 1e-12);
        // Far apart (no overlap): two desks.
        let r = db.integrate(
            2,
            &[obs("diningtable", [2.0, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0)],
        );
        assert!(r.merged.is_empty());
        assert_eq!(db.len(), 2);
        // Another class with the same box: a single observation of it is absorbed by the
        // desk seen 4 times (a misclassification: at most a quarter of the desk's), the desk
        // keeps its class.
        let r = db.integrate(
            3,
            &[
                obs("diningtable", [0.1, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0),
                obs("chair", [0.1, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0),
            ],
        );
        assert_eq!(r.created, vec![(1, 3)]);
        assert_eq!(r.merged, vec![(0, 3)]);
        assert_eq!(db.len(), 2);
        assert_eq!(db.objects()[0].class, "diningtable");
        assert_eq!(db.objects()[0].observations, 5);
        // A small object of another class inside the desk's box (a bottle on it) stays.
        let r = db.integrate(
            4,
            &[obs("bottle", [0.1, -0.2, 2.0], [0.08, 0.3, 0.08], 1.0)],
        );
        assert!(r.merged.is_empty());
        assert_eq!(db.len(), 3);
        // Without the cross-class rule it stays a separate chair.
        let mut strict = ObjectDatabase::new(DatabaseConfig {
            merge_other_class_ratio: None,
            ..DatabaseConfig::default()
        });
        strict.integrate(
            0,
            &[obs("diningtable", [0.0, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0)],
        );
        strict.integrate(1, &[obs("chair", [0.1, 0.0, 2.0], [0.8, 0.8, 0.8], 1.0)]);
        assert_eq!(strict.len(), 2);
        // Exact overlap measure: a 1 m cube and a 0.5 m cube half inside it.
        let a = SemanticObject::from_observation(0, &obs("x", [0.0; 3], [1.0; 3], 1.0), 0);
        let b = SemanticObject::from_observation(1, &obs("x", [0.5, 0.0, 0.0], [0.5; 3], 1.0), 0);
        let (of_smaller, iou) = overlaps(&a, &b);
        assert!((of_smaller - 0.5).abs() < 1e-12);
        assert!((iou - 0.0625 / 1.0625).abs() < 1e-12);
    }

    /// A measured observation of the given world points (a view without evidence).
    fn measured(class: &str, points: Vec<Point3<f64>>, partial: bool) -> MeasuredObservation {
        let aabb = parry3d_f64::bounding_volume::Aabb::from_points(points.iter().copied());
        let camera =
            sg_geometry::PinholeCamera::new(100.0, 100.0, 50.0, 50.0, 100, 100).expect("camera");
        MeasuredObservation {
            observation: ObjectObservation {
                centre: aabb.center(),
                size: aabb.extents(),
                n_points: points.len(),
                ..obs(class, [0.0; 3], [0.0; 3], 0.9)
            },
            points,
            view: ObservationView::blind(camera),
            partial,
        }
    }

    /// The points of faces of the 0.4 m cube centred at (0, 0, 2) (1 cm grid): 0 front
    /// (z = 1.8), 1 top (y = -0.2), 2 right (x = 0.2).
    fn cube_faces(faces: &[usize]) -> Vec<Point3<f64>> {
        let mut pts = Vec::new();
        for &f in faces {
            for i in 0..=40 {
                for j in 0..=40 {
                    let (a, b) = (-0.2 + f64::from(i) * 0.01, -0.2 + f64::from(j) * 0.01);
                    pts.push(match f {
                        0 => Point3::new(a, b, 1.8),
                        1 => Point3::new(a, -0.2, 2.0 + b),
                        _ => Point3::new(0.2, a, 2.0 + b),
                    });
                }
            }
        }
        pts
    }

    #[test]
    fn measured_views_of_different_faces_fuse_to_the_whole_object() {
        // Six views, each of one face (the box of a view is flat); every face is shown by
        // two views.
        let views = [[0], [0], [1], [1], [2], [2]];
        let mut db = ObjectDatabase::new(DatabaseConfig::default());
        for (k, faces) in views.iter().enumerate() {
            let r =
                db.integrate_measured(k as u64, &[measured("tvmonitor", cube_faces(faces), false)]);
            assert_eq!(r.created.len(), usize::from(k == 0), "{r:?}");
        }
        assert_eq!(db.len(), 1);
        let o = &db.objects()[0];
        assert_eq!(o.observations, 6);
        for k in 0..3 {
            assert!((o.centre[k] - [0.0, 0.0, 2.0][k]).abs() < 1e-9, "{o:?}");
            assert!((o.size[k] - 0.4).abs() < 1e-9, "{o:?}");
        }
        // The running mean of the views' boxes is short by a third in every direction.
        let mut mean = ObjectDatabase::new(DatabaseConfig {
            extent: None,
            ..DatabaseConfig::default()
        });
        for (k, faces) in views.iter().enumerate() {
            mean.integrate_measured(k as u64, &[measured("tvmonitor", cube_faces(faces), false)]);
        }
        let m = &mean.objects()[0];
        assert!(
            m.size.iter().all(|&s| (s - 0.4 * 2.0 / 3.0).abs() < 1e-9),
            "{m:?}"
        );
    }

    #[test]
    fn partial_views_are_gated_by_box_overlap_and_may_be_kept_from_creating() {
        let mut db = ObjectDatabase::new(DatabaseConfig::default());
        // A 2 m long sofa along x seen whole twice.
        let sofa: Vec<Point3<f64>> = (0..=200)
            .flat_map(|i| {
                (0..=40).map(move |j| {
                    Point3::new(-1.0 + f64::from(i) * 0.01, -0.2 + f64::from(j) * 0.01, 3.0)
                })
            })
            .collect();
        db.integrate_measured(0, &[measured("sofa", sofa.clone(), false)]);
        db.integrate_measured(1, &[measured("sofa", sofa.clone(), false)]);
        // Its right end cut by the image border, and beyond it a part never seen before: the
        // centre of that view is 0.8 m from the sofa's (beyond the 0.6 m gate), but the
        // boxes overlap.
        let end: Vec<Point3<f64>> = sofa
            .iter()
            .filter(|p| p.x > 0.6)
            .copied()
            .chain((0..=20).map(|i| Point3::new(1.0 + f64::from(i) * 0.01, 0.0, 3.0)))
            .collect();
        let r = db.integrate_measured(2, &[measured("sofa", end.clone(), true)]);
        assert_eq!((r.fused.len(), r.created.len()), (1, 0), "{r:?}");
        // Not partial, the same view is beyond the gate: a second sofa.
        let r = db.integrate_measured(3, &[measured("sofa", end, false)]);
        assert_eq!((r.fused.len(), r.created.len()), (0, 1), "{r:?}");
        // A partial view far from every object creates one, unless partial views may not.
        let far = vec![Point3::new(5.0, 0.0, 3.0), Point3::new(5.3, 0.2, 3.1)];
        let r = db.integrate_measured(4, &[measured("sofa", far.clone(), true)]);
        assert_eq!(r.created.len(), 1);
        let mut strict = ObjectDatabase::new(DatabaseConfig {
            partial_views_create: false,
            ..DatabaseConfig::default()
        });
        let r = strict.integrate_measured(0, &[measured("sofa", far, true)]);
        assert_eq!((r.created.len(), r.dropped_partial.clone()), (0, vec![0]));
        assert!(strict.is_empty());
    }

    #[test]
    fn a_loaded_box_only_object_enters_fusion_with_its_box() {
        let mut db = ObjectDatabase::new(DatabaseConfig::default());
        db.integrate(
            0,
            &[obs("tvmonitor", [0.0, 0.0, 2.0], [0.4, 0.4, 0.4], 0.9)],
        );
        db.integrate(
            1,
            &[obs("tvmonitor", [0.0, 0.0, 2.0], [0.4, 0.4, 0.4], 0.9)],
        );
        let back =
            ObjectDatabase::from_json(&db.to_json(), DatabaseConfig::default(), Path::new("m"))
                .expect("reads");
        let mut back = back;
        assert!(back.extent(0).is_none());
        // A view of the front face only: the box stays the loaded one (its corners carry the
        // two observations), it does not shrink to the face.
        back.integrate_measured(2, &[measured("tvmonitor", cube_faces(&[0]), false)]);
        let o = &back.objects()[0];
        assert_eq!(o.observations, 3);
        assert!(back.extent(0).is_some());
        for k in 0..3 {
            assert!((o.size[k] - 0.4).abs() < 1e-9, "{o:?}");
        }
    }

    #[test]
    fn json_round_trip_and_bad_files() {
        let mut db = ObjectDatabase::new(DatabaseConfig::default());
        db.integrate(
            0,
            &[obs("tvmonitor", [0.1, -0.2, 1.5], [0.5, 0.3, 0.05], 0.9)],
        );
        for keyframe in 1..3 {
            db.integrate(
                keyframe,
                &[obs("tvmonitor", [0.1, -0.2, 1.5], [0.5, 0.3, 0.05], 0.9)],
            );
        }
        db.integrate(
            2,
            &[obs("bottle", [1.0, 0.0, 1.0], [0.07, 0.25, 0.07], 0.5)],
        );
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("objects.json");
        db.save(&path).expect("writes");
        let text = std::fs::read_to_string(&path).expect("reads");
        let value: serde_json::Value = serde_json::from_str(&text).expect("valid JSON");
        let first = &value["objects"][0];
        for key in [
            "id",
            "class",
            "centre",
            "size",
            "observations",
            "confidence",
        ] {
            assert!(!first[key].is_null(), "{key} missing");
        }
        assert_eq!(first["confirmed"], serde_json::Value::Bool(true));
        assert_eq!(
            value["objects"][1]["confirmed"],
            serde_json::Value::Bool(false)
        );
        assert_eq!(first["keyframes"], serde_json::json!([0, 1, 2]));
        let back = ObjectDatabase::load(&path, DatabaseConfig::default()).expect("loads");
        assert_eq!(back.objects(), db.objects());
        assert_eq!(back.keyframes(0), &[0, 1, 2]);
        assert_eq!(back.keyframes(1), &[2]);
        // New ids continue after the loaded ones.
        let mut back = back;
        let r = back.integrate(5, &[obs("sofa", [3.0; 3], [1.0; 3], 1.0)]);
        assert_eq!(r.created, vec![(0, 2)]);
        // Bad files name the problem.
        let bad =
            |t: &str| ObjectDatabase::from_json(t, DatabaseConfig::default(), Path::new("x.json"));
        assert!(matches!(bad("{"), Err(SemanticError::Format { .. })));
        let wrong_version = text.replace("\"version\": 1", "\"version\": 9");
        assert!(bad(&wrong_version).is_err());
        let negative = text.replace("0.07", "-0.07");
        assert!(bad(&negative).is_err());
        let dup = text.replace("\"id\": 1", "\"id\": 0");
        assert!(bad(&dup).is_err());
        assert!(matches!(
            ObjectDatabase::load(&dir.path().join("missing.json"), DatabaseConfig::default()),
            Err(SemanticError::Io { .. })
        ));
    }
}
