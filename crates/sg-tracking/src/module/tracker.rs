//! The RGB-D frame tracker: ORB-SLAM2's tracking thread without relocalisation.
//!
//! Per frame: ORB extraction, then
//! 1. *motion model*: predict `T_cw = V · T_lw` with the constant velocity `V = T_cl`, match the
//!    last frame's points by projection (window 7 px · scale, 14 if fewer than 20 matches),
//!    optimise the pose (at least 10 inliers);
//! 2. *reference keyframe* when that fails (or there is no velocity): project the reference
//!    keyframe's points with the last pose and match them in a wide window with a strict
//!    descriptor threshold, ratio test and rotation check (no vocabulary needed), optimise;
//! 3. *local map*: local keyframes (those sharing points with the frame, their best covisibles,
//!    children and parents), their points projected into the frame and matched (window 3),
//!    optimise again; at least 30 inliers (50 after a re-initialisation) make the frame tracked;
//! 4. *keyframe decision* as ORB-SLAM2 for RGB-D, including the close-point criterion, and
//!    keyframe insertion with new map points from depth (the closest keypoints, all those
//!    closer than `ThDepth` baselines and at least 100).
//!
//! A frame that cannot be tracked is `Lost`. While lost, each frame is tried against the
//! reference keyframe from the last good pose with a wider window; after
//! [`TrackerSettings::reinit_after_lost`] lost frames with enough depth, a new map segment is
//! started at the last good pose (full relocalisation is future work).
//!
//! The map is shared ([`SharedMap`]); the tracker copies what it needs under short read locks
//! and writes under short write locks, so a local-mapping thread can share it.

use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point2};
use sg_geometry::RgbdCameraSettings;

use crate::data::{
    Frame, KeyFrame, KeyFrameId, Map, MapPointId, MatchedPoint, RgbdCalibration, SharedMap,
};
use crate::error::{Result, TrackingError};
use crate::feature::{FeatureExtractor, Features, OrbExtractor, OrbSettings};
use crate::image::{DepthImage, GrayImage};
use crate::loop_closing::global_ba::{apply_global_bundle, GlobalBundleJob};
use crate::loop_closing::{
    CorrectionCause, KeyFrameCorrection, LoopCloser, LoopClosingSettings, LoopClosure,
    MapCorrection,
};
use crate::mapping::{
    KeyFrameMappingReport, LocalMapper, LocalMapping, LocalMappingMode, LocalMappingSettings,
};
use crate::matching::{
    project_in_frustum, search_by_projection, search_last_frame, MapPointView, ProjectionSearch,
    TH_LOW,
};
use crate::module::flow_prior::{fit_flow_prior, FlowPrior, FlowPriorSettings};
use crate::optimize::pose::optimise_frame_pose;
use crate::optimize::{renormalized, PoseOptimizerSettings};
use crate::place::{
    relocalise, relocalise_against, KeyFrameDatabase, PlaceEntry, Relocalisation,
    RelocalisationSettings, Vocabulary,
};

/// Tracking state of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TrackingState {
    /// No map yet (waiting for a frame with enough features with depth).
    NotInitialized,
    /// The frame was tracked.
    Ok,
    /// Tracking failed for this frame.
    Lost,
}

/// Parameters of the [`Tracker`].
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerSettings {
    /// ORB extraction.
    pub orb: OrbSettings,
    /// Keypoints with depth a frame needs to initialise a map (ORB-SLAM2: 500).
    pub min_init_features: usize,
    /// Motion-model search window in pixels at level 0 (ORB-SLAM2 RGB-D: 7).
    pub motion_window: f64,
    /// Matches the motion-model search needs before optimisation (20).
    pub min_motion_matches: usize,
    /// Inliers a first-stage pose needs (10).
    pub min_pose_inliers: usize,
    /// Window multiplier of the reference-keyframe search (the radius is this times 2.5 or 4
    /// times the level scale).
    pub reference_window: f64,
    /// Matches the reference-keyframe search needs before optimisation (15).
    pub min_reference_matches: usize,
    /// Window multiplier of the local-map search (ORB-SLAM2 RGB-D: 3).
    pub local_map_window: f64,
    /// Maximum number of local keyframes (80).
    pub max_local_keyframes: usize,
    /// Inliers local-map tracking needs (30).
    pub min_local_inliers: usize,
    /// Inliers local-map tracking needs right after a re-initialisation (50).
    pub min_local_inliers_after_reinit: usize,
    /// Frames after which a keyframe is due regardless of mapping (ORB-SLAM2: fps).
    pub max_frames_between_keyframes: u64,
    /// Frames that must pass before a keyframe may be inserted (0).
    pub min_frames_between_keyframes: u64,
    /// With [`LocalMappingMode::Off`] only: treat local mapping as idle, i.e. insert keyframes
    /// whenever the tracked-points criterion holds (true). With a mapping thread the thread's
    /// own state is used; in synchronous mode mapping is always idle when a frame arrives.
    pub mapping_idle: bool,
    /// Close-point criterion: a keyframe is needed when fewer than this many close points are
    /// tracked ... (100)
    pub close_tracked_max: usize,
    /// ... and more than this many close points could be created (70).
    pub close_untracked_min: usize,
    /// Ratio of the reference keyframe's tracked points below which a keyframe is needed (0.75).
    pub reference_ratio: f64,
    /// Weak-tracking criterion (not in ORB-SLAM2; ORB-SLAM3 has one for monocular-inertial): a
    /// frame tracked with fewer inliers than this needs a keyframe whatever its reference
    /// keyframe holds and whether or not local mapping is idle. Without it a view of far
    /// points (beyond the close depth, so each keyframe creates only
    /// [`min_new_points`](Self::min_new_points) points) can be tracked for many frames on a few
    /// dozen points, because the reference keyframe made there tracks as few and the ratio test
    /// never fires. 0 turns it off (ORB-SLAM2's rule).
    pub weak_tracking_inliers: usize,
    /// Minimum number of map points created from depth per keyframe (100).
    pub min_new_points: usize,
    /// With [`LocalMappingMode::Off`] only: cull recently created map points that are rarely
    /// re-observed at each keyframe insertion (local mapping does it otherwise).
    pub cull_recent_points: bool,
    /// Where local mapping runs (default: its own thread).
    pub local_mapping: LocalMappingMode,
    /// Local-mapping parameters.
    pub mapping: LocalMappingSettings,
    /// With a mapping thread: a keyframe is only inserted while the mapper is busy if fewer
    /// than this many keyframes wait in its queue (ORB-SLAM2: 3).
    pub max_queued_keyframes: usize,
    /// Consecutive lost frames after which a new map segment is started (5).
    pub reinit_after_lost: u64,
    /// Pose optimiser.
    pub pose: PoseOptimizerSettings,
    /// Constant velocity in time rather than per frame: when the time since the last frame
    /// differs by more than a quarter from the interval the velocity was measured over (a
    /// dropped frame: TUM's fr1 sequences skip up to 0.16 s), the motion model predicts
    /// `V^r` (the velocity's twist scaled by the ratio `r`, at most
    /// [`MAX_VELOCITY_SCALE`]) instead of `V`. ORB-SLAM2 applies `V` once per frame.
    pub motion_model_in_time: bool,
    /// The optical-flow pose prior ([`crate::module::flow_prior`]) for the frames tracked with
    /// [`Tracker::track_features_with_flow`]: the motion-model search starts from it instead
    /// of the constant-velocity prediction when it fits. `None` turns it off.
    pub flow_prior: Option<FlowPriorSettings>,
}

/// Covisible keyframes of the reference keyframe tried by the nearby relocalisation
/// ([`FirstStage::NearbyKeyframes`]) after the reference keyframe itself.
const NEARBY_KEYFRAMES: usize = 5;

/// Largest ratio of the time since the last frame to the velocity's interval that the motion
/// model extrapolates over ([`TrackerSettings::motion_model_in_time`]); longer gaps use this.
pub const MAX_VELOCITY_SCALE: f64 = 8.0;

/// The motion model's prediction of the pose change over `elapsed` seconds from a velocity
/// measured over `interval` seconds ([`TrackerSettings::motion_model_in_time`]): `velocity`
/// itself when the two agree within a quarter or either is not positive and finite, else
/// `exp(r log(velocity))` with `r = elapsed / interval` capped at [`MAX_VELOCITY_SCALE`].
pub fn velocity_over(velocity: &Isometry3<f64>, interval: f64, elapsed: f64) -> Isometry3<f64> {
    if !(interval > 0.0 && elapsed > 0.0 && interval.is_finite() && elapsed.is_finite()) {
        return *velocity;
    }
    let ratio = (elapsed / interval).min(MAX_VELOCITY_SCALE);
    if (ratio - 1.0).abs() <= 0.25 {
        return *velocity;
    }
    sg_geometry::se3::exp_se3(&(sg_geometry::se3::log_se3(velocity) * ratio))
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            orb: OrbSettings::default(),
            min_init_features: 500,
            motion_window: 7.0,
            min_motion_matches: 20,
            min_pose_inliers: 10,
            reference_window: 8.0,
            min_reference_matches: 15,
            local_map_window: 3.0,
            max_local_keyframes: 80,
            min_local_inliers: 30,
            min_local_inliers_after_reinit: 50,
            max_frames_between_keyframes: 30,
            min_frames_between_keyframes: 0,
            mapping_idle: true,
            close_tracked_max: 100,
            close_untracked_min: 70,
            reference_ratio: 0.75,
            weak_tracking_inliers: 100,
            min_new_points: 100,
            cull_recent_points: true,
            local_mapping: LocalMappingMode::Thread,
            mapping: LocalMappingSettings::default(),
            max_queued_keyframes: 3,
            reinit_after_lost: 5,
            pose: PoseOptimizerSettings::default(),
            motion_model_in_time: true,
            flow_prior: Some(FlowPriorSettings::default()),
        }
    }
}

/// Wall-clock time of each tracking stage of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Feature extraction.
    pub orb: Duration,
    /// The optical-flow pose prior's fit ([`crate::module::flow_prior`]).
    pub flow_prior: Duration,
    /// Frame construction and first-stage matching (motion model / reference keyframe).
    pub matching: Duration,
    /// First-stage pose optimisation.
    pub pose: Duration,
    /// Local-map tracking (local map update, search, optimisation).
    pub local_map: Duration,
    /// Keyframe decision and insertion.
    pub keyframe: Duration,
    /// Everything from extraction to the end of tracking.
    pub total: Duration,
}

/// What happened to one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameReport {
    /// Frame number (0-based, in input order).
    pub frame_id: u64,
    /// Capture time.
    pub timestamp: f64,
    /// State after this frame.
    pub state: TrackingState,
    /// Keypoints extracted.
    pub keypoints: usize,
    /// Keypoints with a valid depth.
    pub keypoints_with_depth: usize,
    /// Inliers after the final pose optimisation (0 when lost).
    pub inliers: usize,
    /// True when a keyframe was made from this frame.
    pub keyframe: bool,
    /// The keyframe made from this frame: its pose after local BA is
    /// `map.read().camera_from_world_resolved(id)` (also after the keyframe was culled).
    pub keyframe_id: Option<KeyFrameId>,
    /// True when this frame started a new map segment (initialisation or re-initialisation).
    pub new_segment: bool,
    /// The relocalisation that recovered this lost frame, if any.
    pub relocalised: Option<Relocalisation>,
    /// Estimated `T_wc` when tracked.
    pub world_from_camera: Option<Isometry3<f64>>,
    /// How the pose was found: the first stage's prior and the matches of each stage.
    pub search: SearchReport,
    /// Stage timings.
    pub times: StageTimes,
}

/// The first tracking stage that gave a pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FirstStage {
    /// No stage gave a pose (lost), or the frame started a map segment.
    #[default]
    None,
    /// The motion model: the last frame's points searched around the predicted pose.
    MotionModel,
    /// The reference keyframe's points searched around the last pose.
    ReferenceKeyframe,
    /// Localisation in a loaded map without a prior.
    MapLocalisation,
    /// Bag-of-words matching and RANSAC against the reference keyframe and its best
    /// covisible keyframes (when the projection searches found too little).
    NearbyKeyframes,
    /// Relocalisation against the keyframe database.
    Relocalisation,
}

/// Per-frame figures of the search stages, for diagnosis (the tracker does not use them).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SearchReport {
    /// The stage whose pose went on to the local map.
    pub first_stage: FirstStage,
    /// `T_cw` the motion model predicted before optimisation (when it ran): the flow prior
    /// when it fitted, else the constant-velocity prediction.
    pub motion_prior: Option<Isometry3<f64>>,
    /// The optical-flow prior of this frame, when flow was given and the fit was accepted.
    pub flow_prior: Option<FlowPrior>,
    /// Matches of the motion-model search (the wider search's when it ran).
    pub motion_matches: usize,
    /// Inliers of the motion-model pose.
    pub motion_inliers: usize,
    /// Matches of the reference-keyframe search.
    pub reference_matches: usize,
    /// Matches after the local-map search (before the final optimisation).
    pub local_map_matches: usize,
    /// What the keyframe decision looked at (tracked frames outside localisation-only mode).
    pub keyframe_evidence: Option<KeyframeEvidence>,
}

/// A tracked frame's pose relative to its reference keyframe (so later keyframe corrections,
/// e.g. by bundle adjustment, carry over to the frame trajectory).
#[derive(Debug, Clone, Copy)]
struct FrameRecord {
    timestamp: f64,
    reference: KeyFrameId,
    camera_from_reference: Isometry3<f64>,
}

/// The local-mapping backend of a tracker.
enum MappingBackend {
    Off,
    Synchronous(LocalMapping, Vec<KeyFrameMappingReport>),
    Thread(LocalMapper),
}

/// The RGB-D tracker (see the module docs).
pub struct Tracker {
    mapping: MappingBackend,
    settings: TrackerSettings,
    calibration: Arc<RgbdCalibration>,
    extractor: Box<dyn FeatureExtractor>,
    map: SharedMap,
    state: TrackingState,
    next_frame_id: u64,
    last_frame: Option<Frame>,
    /// `T_cl`: last frame to current frame.
    velocity: Option<Isometry3<f64>>,
    /// Seconds between the two frames `velocity` was measured from.
    velocity_interval: f64,
    reference_keyframe: Option<KeyFrameId>,
    last_keyframe_frame: u64,
    last_reinit_frame: Option<u64>,
    last_good_pose: Option<Isometry3<f64>>,
    lost_frames: u64,
    records: Vec<FrameRecord>,
    /// Visibility statistics not yet written (the map was locked by local mapping).
    pending_visible: Vec<MapPointId>,
    pending_found: Vec<MapPointId>,
    /// Localisation-only mode: track against the map without changing it.
    localization_only: bool,
    /// Localisation in the map without a pose (see [`crate::persist::localize_frame`]).
    localizer: crate::persist::MapLocalizerSettings,
    /// Place recognition (keyframe database and relocalisation), when enabled.
    place: Option<PlaceRecognition>,
}

/// The tracker's place-recognition state.
struct PlaceRecognition {
    database: Arc<parking_lot::Mutex<KeyFrameDatabase>>,
    settings: RelocalisationSettings,
    /// Consecutive failed relocalisations of frames with enough depth to re-initialise.
    failed: u64,
    /// Loop closing, when enabled.
    loop_closer: Option<LoopCloser>,
    /// Keyframes waiting for loop detection (until local mapping has processed them).
    pending_loop: Vec<KeyFrameId>,
    /// Loops closed so far.
    closures: Vec<LoopClosure>,
    /// Every keyframe-pose change so far (loops and global BA write-backs), in order.
    corrections: Vec<MapCorrection>,
    /// Run a global BA after each loop.
    global_ba: bool,
    /// The global BA running in the background.
    global_ba_job: Option<GlobalBundleJob>,
    /// Global BAs written back so far.
    global_ba_done: usize,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("state", &self.state)
            .field("frames", &self.next_frame_id)
            .finish_non_exhaustive()
    }
}

impl Tracker {
    /// A tracker with the ORB-SLAM2-style ORB extractor of `settings.orb`.
    pub fn new(settings: TrackerSettings, camera: &RgbdCameraSettings) -> Result<Self> {
        let extractor = OrbExtractor::new(settings.orb)?;
        Self::with_extractor(settings, camera, Box::new(extractor))
    }

    /// A tracker with any feature extractor.
    pub fn with_extractor(
        settings: TrackerSettings,
        camera: &RgbdCameraSettings,
        extractor: Box<dyn FeatureExtractor>,
    ) -> Result<Self> {
        let calibration = Arc::new(RgbdCalibration::new(
            camera,
            extractor.scale_pyramid().clone(),
        )?);
        let map = Map::new().into_shared();
        let mapping = match settings.local_mapping {
            LocalMappingMode::Off => MappingBackend::Off,
            LocalMappingMode::Synchronous => MappingBackend::Synchronous(
                LocalMapping::new(map.clone(), settings.mapping),
                Vec::new(),
            ),
            LocalMappingMode::Thread => {
                match LocalMapper::spawn(map.clone(), settings.mapping) {
                    Ok(mapper) => MappingBackend::Thread(mapper),
                    Err(e) => {
                        // Documented fallback: same mapping, run inline.
                        tracing::warn!("cannot start the local-mapping thread ({e}); mapping runs synchronously");
                        MappingBackend::Synchronous(
                            LocalMapping::new(map.clone(), settings.mapping),
                            Vec::new(),
                        )
                    }
                }
            }
        };
        Ok(Self {
            mapping,
            settings,
            calibration,
            extractor,
            map,
            state: TrackingState::NotInitialized,
            next_frame_id: 0,
            last_frame: None,
            velocity: None,
            velocity_interval: 0.0,
            reference_keyframe: None,
            last_keyframe_frame: 0,
            last_reinit_frame: None,
            last_good_pose: None,
            lost_frames: 0,
            records: Vec::new(),
            pending_visible: Vec::new(),
            pending_found: Vec::new(),
            localization_only: false,
            localizer: crate::persist::MapLocalizerSettings::default(),
            place: None,
        })
    }

    /// Enables place recognition: every keyframe (those already in the map too) enters a
    /// [`KeyFrameDatabase`] over `vocabulary`, and a lost frame is relocalised against the map
    /// ([`relocalise`]) before a new map segment is considered; a new segment is then only
    /// started after [`TrackerSettings::reinit_after_lost`] consecutive failed relocalisations
    /// of frames with enough depth.
    pub fn enable_relocalisation(
        &mut self,
        vocabulary: Arc<Vocabulary>,
        settings: RelocalisationSettings,
    ) {
        let mut database = KeyFrameDatabase::new(vocabulary);
        for kf in self.map.read().keyframes() {
            database.add(kf.id, &kf.descriptors);
        }
        self.place = Some(PlaceRecognition {
            database: Arc::new(parking_lot::Mutex::new(database)),
            settings,
            failed: 0,
            loop_closer: None,
            pending_loop: Vec::new(),
            closures: Vec::new(),
            corrections: Vec::new(),
            global_ba: false,
            global_ba_job: None,
            global_ba_done: 0,
        });
    }

    /// The keyframe database, when place recognition is enabled (shared, e.g. with a loop
    /// closer).
    pub fn keyframe_database(&self) -> Option<Arc<parking_lot::Mutex<KeyFrameDatabase>>> {
        self.place.as_ref().map(|p| p.database.clone())
    }

    /// Adds a new keyframe to the keyframe database (no-op without place recognition).
    fn index_keyframe(&mut self, id: KeyFrameId, frame: &Frame) {
        if let Some(place) = &mut self.place {
            if place.loop_closer.is_some() {
                place.pending_loop.push(id);
            }
            let vocabulary = place.database.lock().vocabulary().clone();
            let (bow, features) = vocabulary.transform(&frame.descriptors);
            place
                .database
                .lock()
                .add_entry(id, PlaceEntry { bow, features });
        }
    }

    /// Enables loop closing ([`crate::loop_closing`]) on top of place recognition: every
    /// keyframe, once local mapping has processed it, is checked for a loop; a closed loop
    /// corrects the map and is reported by [`loop_closures`](Self::loop_closures).
    ///
    /// # Errors
    /// [`TrackingError::InvalidParameter`] when relocalisation (the keyframe database) is not
    /// enabled.
    pub fn enable_loop_closing(&mut self, settings: LoopClosingSettings) -> Result<()> {
        let pose = self.settings.pose;
        let Some(place) = &mut self.place else {
            return Err(TrackingError::InvalidParameter {
                name: "loop_closing",
                reason: "needs the keyframe database: call enable_relocalisation first".into(),
            });
        };
        place.loop_closer = Some(LoopCloser::new(settings, pose));
        place.global_ba = settings.global_bundle_adjustment;
        Ok(())
    }

    /// Every change of keyframe poses so far (closed loops, global BA write-backs), in order:
    /// what a caller that built things from keyframes (clouds, octree, objects) follows.
    pub fn map_corrections(&self) -> &[MapCorrection] {
        self.place
            .as_ref()
            .map_or(&[], |p| p.corrections.as_slice())
    }

    /// Global bundle adjustments written back so far.
    pub fn global_bundle_adjustments(&self) -> usize {
        self.place.as_ref().map_or(0, |p| p.global_ba_done)
    }

    /// Ends loop closing at the end of a run: waits for local mapping, checks the keyframes
    /// still waiting for loop detection (with a mapping thread they are only checked while it
    /// is idle, so the last ones may not have been), then waits for a global BA still running
    /// and writes it back, so that the trajectory and the maps get every correction.
    pub fn finish_loop_closing(&mut self) {
        self.wait_for_mapping();
        if let Some(mut frame) = self.last_frame.take() {
            self.close_loops(&mut frame);
            self.last_frame = Some(frame);
        }
        let Some(job) = self.place.as_mut().and_then(|p| p.global_ba_job.take()) else {
            return;
        };
        if let Some(corrections) = self.write_back_global_ba(job) {
            self.follow_correction(None, &corrections);
        }
    }

    /// Joins a finished global BA job and writes its solution into the map.
    fn write_back_global_ba(&mut self, job: GlobalBundleJob) -> Option<Vec<KeyFrameCorrection>> {
        let t = std::time::Instant::now();
        let (bundle, result) = job.join()?;
        let corrections = apply_global_bundle(&mut self.map.write(), &bundle, &result);
        tracing::info!(
            "global BA: {} keyframes, {} points, {} iterations, cost {:.1} -> {:.1} (write-back {:.1} ms)",
            bundle.free_keyframes(),
            bundle.points.len(),
            result.iterations,
            result.initial_cost,
            result.final_cost,
            t.elapsed().as_secs_f64() * 1e3
        );
        let place = self.place.as_mut()?;
        place.global_ba_done += 1;
        place.corrections.push(MapCorrection {
            cause: CorrectionCause::GlobalBundleAdjustment,
            corrections: corrections.clone(),
        });
        Some(corrections)
    }

    /// Moves the current frame (next frame's "last frame") with its reference keyframe's
    /// correction and re-resolves its matched points (fused or erased by the correction).
    fn follow_correction(&mut self, frame: Option<&mut Frame>, corrections: &[KeyFrameCorrection]) {
        let map = self.map.read();
        let moved = self.reference_keyframe.and_then(|r| {
            let r = map.resolve_keyframe(r)?;
            corrections.iter().find(|c| c.keyframe == r)
        });
        let frame = match frame {
            Some(f) => Some(f),
            None => self.last_frame.as_mut(),
        };
        let Some(frame) = frame else { return };
        if let (Some(c), Some(tcw)) = (moved, frame.camera_from_world) {
            let corrected = renormalized(
                &(tcw * c.world_from_camera_before * c.world_from_camera_after.inverse()),
            );
            frame.camera_from_world = Some(corrected);
            if self.last_good_pose.is_some() {
                self.last_good_pose = Some(corrected);
            }
        }
        for m in frame.map_points.iter_mut() {
            if let Some(matched) = m {
                match map
                    .resolve_map_point(matched.id)
                    .and_then(|id| map.map_point(id))
                {
                    Some(p) => {
                        matched.id = p.id;
                        matched.position = p.position;
                    }
                    None => *m = None,
                }
            }
        }
    }

    /// The loops closed so far, in order (each with every keyframe's pose correction).
    pub fn loop_closures(&self) -> &[LoopClosure] {
        self.place.as_ref().map_or(&[], |p| p.closures.as_slice())
    }

    /// Runs loop closing on the keyframes local mapping has finished (only while it is idle,
    /// so nothing else writes the map), and moves the tracker's current pose with a correction.
    fn close_loops(&mut self, frame: &mut Frame) {
        let idle = match &self.mapping {
            MappingBackend::Thread(mapper) => mapper.is_idle() && mapper.queued() == 0,
            _ => true,
        };
        if !idle {
            return;
        }
        // A finished global BA is written back first.
        let finished = self
            .place
            .as_mut()
            .filter(|p| p.global_ba_job.as_ref().is_some_and(|j| j.is_finished()))
            .and_then(|p| p.global_ba_job.take());
        if let Some(job) = finished {
            if let Some(corrections) = self.write_back_global_ba(job) {
                self.follow_correction(Some(frame), &corrections);
            }
        }
        let Some(place) = &mut self.place else {
            return;
        };
        if place.loop_closer.is_none() || place.pending_loop.is_empty() {
            return;
        }
        let pending = std::mem::take(&mut place.pending_loop);
        for kf in pending {
            let closure = {
                let Some(place) = &mut self.place else { return };
                let Some(closer) = &mut place.loop_closer else {
                    return;
                };
                let mut map = self.map.write();
                let mut database = place.database.lock();
                database.prune(&map);
                closer.process_keyframe(&mut map, &database, kf)
            };
            let Some(closure) = closure else {
                continue;
            };
            self.follow_correction(Some(frame), &closure.corrections);
            tracing::info!(
                "loop closed: {} <-> {} ({} matches, {} points fused)",
                closure.current,
                closure.loop_keyframe,
                closure.matches,
                closure.fused_points
            );
            let ba = self.settings.mapping.ba;
            let map = self.map.clone();
            let Some(place) = &mut self.place else { return };
            place.corrections.push(MapCorrection {
                cause: CorrectionCause::Loop {
                    current: closure.current,
                    loop_keyframe: closure.loop_keyframe,
                },
                corrections: closure.corrections.clone(),
            });
            place.closures.push(closure);
            if place.global_ba {
                // A running global BA is stale now: stop it and start over on the corrected map.
                drop(place.global_ba_job.take());
                match GlobalBundleJob::spawn(map, ba) {
                    Ok(job) => place.global_ba_job = Some(job),
                    Err(e) => tracing::warn!("cannot start the global BA thread ({e}); skipped"),
                }
                // Without a mapping thread everything is deterministic: the global BA is
                // waited for and written back at once.
                if !matches!(self.mapping, MappingBackend::Thread(_)) {
                    let job = self.place.as_mut().and_then(|p| p.global_ba_job.take());
                    if let Some(corrections) = job.and_then(|j| self.write_back_global_ba(j)) {
                        self.follow_correction(Some(frame), &corrections);
                    }
                }
            }
        }
    }

    /// Relocalises a lost frame; true on success (the frame's pose and matches are set).
    fn relocalise_frame(&mut self, frame: &mut Frame, report: &mut FrameReport) -> bool {
        let Some(place) = &mut self.place else {
            return false;
        };
        let outcome = {
            let map = self.map.read();
            let mut database = place.database.lock();
            database.prune(&map);
            relocalise(frame, &database, &map, &place.settings, &self.settings.pose)
        };
        match outcome {
            Some(r) => {
                place.failed = 0;
                report.relocalised = Some(r);
                self.reference_keyframe = Some(r.keyframe);
                // As after a re-initialisation: a wider local-map window for two frames and
                // the stricter inlier count for a while.
                self.last_reinit_frame = Some(frame.id);
                true
            }
            None => {
                if frame.depth_count() >= self.settings.min_init_features {
                    place.failed += 1;
                }
                false
            }
        }
    }

    /// Relocalises `frame` against the reference keyframe and its best covisible keyframes
    /// ([`relocalise_against`]); true on success (the frame's pose and matches are set).
    fn relocalise_near(&mut self, frame: &mut Frame, report: &mut FrameReport) -> bool {
        let Some(place) = &self.place else {
            return false;
        };
        let outcome = {
            let map = self.map.read();
            let Some(reference) = self
                .reference_keyframe
                .and_then(|r| map.resolve_keyframe(r))
            else {
                return false;
            };
            let mut nearby = vec![reference];
            if let Some(kf) = map.keyframe(reference) {
                nearby.extend(kf.best_covisibles(NEARBY_KEYFRAMES));
            }
            let database = place.database.lock();
            relocalise_against(
                frame,
                &nearby,
                &database,
                &map,
                &place.settings,
                &self.settings.pose,
            )
        };
        let Some(r) = outcome else {
            return false;
        };
        report.relocalised = Some(r);
        self.reference_keyframe = Some(r.keyframe);
        self.last_reinit_frame = Some(frame.id);
        true
    }

    /// True when a lost tracker should start a new map segment with this frame.
    fn reinit_due(&self, frame: &Frame) -> bool {
        if frame.depth_count() < self.settings.min_init_features {
            return false;
        }
        match &self.place {
            Some(place) => place.failed >= self.settings.reinit_after_lost,
            None => self.lost_frames >= self.settings.reinit_after_lost,
        }
    }

    /// Replaces the (still empty) map with a loaded one, e.g. from
    /// [`persist::load`](crate::persist::load). Only before the first frame. Every keyframe
    /// must have this tracker's calibration (camera, depth factor, bf, pyramid); the keyframes
    /// then share the tracker's calibration. The tracker starts `Lost` and localises its
    /// first frame in the map ([`crate::persist::localize_frame`]).
    pub fn load_map(&mut self, mut map: Map) -> Result<()> {
        if self.next_frame_id > 0 {
            return Err(TrackingError::InvalidParameter {
                name: "map",
                reason: "a map can only be loaded before the first frame".into(),
            });
        }
        for kf in map.keyframes.values_mut() {
            if *kf.calibration != *self.calibration {
                return Err(TrackingError::InvalidParameter {
                    name: "map",
                    reason: format!(
                        "keyframe {} of the loaded map has another calibration than the tracker \
                         (camera, depth factor, bf or ORB pyramid differ)",
                        kf.id.0
                    ),
                });
            }
            kf.calibration = self.calibration.clone();
        }
        let empty = map.keyframe_count() == 0;
        *self.map.write() = map;
        self.state = if empty {
            TrackingState::NotInitialized
        } else {
            TrackingState::Lost
        };
        Ok(())
    }

    /// Localisation-only mode: frames are tracked against the map (and localised in it when
    /// lost) but no keyframe or map point is made, no statistics are written and local mapping
    /// gets nothing, so the map stays bit-identical.
    pub fn set_localization_only(&mut self, on: bool) {
        if on {
            self.wait_for_mapping();
            self.pending_visible.clear();
            self.pending_found.clear();
        }
        self.localization_only = on;
    }

    /// True in localisation-only mode.
    pub fn is_localization_only(&self) -> bool {
        self.localization_only
    }

    /// Localises a frame in the map without a pose prior, then optimises its pose.
    fn localize_in_map(&mut self, frame: &mut Frame, times: &mut StageTimes) -> bool {
        let found = {
            let map = self.map.read();
            crate::persist::localize_frame(&map, frame, &self.localizer)
        };
        let Some(found) = found else {
            return false;
        };
        frame.map_points.iter_mut().for_each(|m| *m = None);
        for (i, id, position) in &found.matches {
            frame.map_points[*i] = Some(MatchedPoint {
                id: *id,
                position: *position,
            });
        }
        frame.camera_from_world = Some(found.camera_from_world);
        let t = Instant::now();
        let inliers = self.optimise_frame(frame);
        times.pose += t.elapsed();
        frame.discard_outliers();
        if inliers < self.settings.min_local_inliers {
            return false;
        }
        self.reference_keyframe = Some(found.keyframe);
        true
    }

    /// The shared map.
    pub fn map(&self) -> SharedMap {
        self.map.clone()
    }

    /// Where local mapping actually runs ([`LocalMappingMode::Synchronous`] when the thread
    /// was asked for but could not be started).
    pub fn mapping_mode(&self) -> LocalMappingMode {
        match self.mapping {
            MappingBackend::Off => LocalMappingMode::Off,
            MappingBackend::Synchronous(..) => LocalMappingMode::Synchronous,
            MappingBackend::Thread(_) => LocalMappingMode::Thread,
        }
    }

    /// Blocks until the mapping thread has processed every submitted keyframe (immediate in
    /// the other modes). [`camera_trajectory`](Self::camera_trajectory) calls it.
    pub fn wait_for_mapping(&self) {
        if let MappingBackend::Thread(mapper) = &self.mapping {
            mapper.wait_idle();
        }
    }

    /// What local mapping did with each keyframe so far, in processing order.
    pub fn mapping_reports(&self) -> Vec<KeyFrameMappingReport> {
        match &self.mapping {
            MappingBackend::Off => Vec::new(),
            MappingBackend::Synchronous(_, reports) => reports.clone(),
            MappingBackend::Thread(mapper) => mapper.reports(),
        }
    }

    /// True when local mapping can take a keyframe now, and whether a keyframe may be inserted
    /// at all (with a busy thread: only while its queue is short; the BA is interrupted).
    fn mapping_accepts(&self) -> (bool, bool) {
        match &self.mapping {
            MappingBackend::Off => (self.settings.mapping_idle, true),
            MappingBackend::Synchronous(..) => (true, true),
            MappingBackend::Thread(mapper) => {
                let idle = mapper.is_idle();
                (
                    idle,
                    idle || mapper.queued() < self.settings.max_queued_keyframes,
                )
            }
        }
    }

    /// Hands a keyframe just inserted in the map to local mapping.
    fn hand_to_mapping(&mut self, id: KeyFrameId) {
        match &mut self.mapping {
            MappingBackend::Off => {}
            MappingBackend::Synchronous(mapping, reports) => {
                reports.push(mapping.process_keyframe(id, &|| false, None));
            }
            MappingBackend::Thread(mapper) => mapper.submit(id),
        }
    }

    /// The calibration frames are built with.
    pub fn calibration(&self) -> &Arc<RgbdCalibration> {
        &self.calibration
    }

    /// State after the last frame.
    pub fn state(&self) -> TrackingState {
        self.state
    }

    /// The last processed frame.
    pub fn last_frame(&self) -> Option<&Frame> {
        self.last_frame.as_ref()
    }

    /// Extracts features from a grey image after checking its size against the camera.
    pub fn extract(&mut self, grey: &GrayImage) -> Result<Features> {
        let camera = &self.calibration.camera;
        if grey.width() != camera.width || grey.height() != camera.height {
            return Err(TrackingError::InvalidImage {
                what: "grey",
                reason: format!(
                    "{}x{} image but the camera is {}x{} (wrong settings file?)",
                    grey.width(),
                    grey.height(),
                    camera.width,
                    camera.height
                ),
            });
        }
        self.extractor.extract(grey)
    }

    /// [`extract`](Self::extract) with each batch of keypoint positions handed to
    /// `on_keypoints` before it is described
    /// ([`FeatureExtractor::extract_streaming`](crate::FeatureExtractor::extract_streaming)).
    pub fn extract_streaming(
        &mut self,
        grey: &GrayImage,
        on_keypoints: &mut dyn FnMut(&[nalgebra::Point2<f64>]),
    ) -> Result<Features> {
        let camera = &self.calibration.camera;
        if grey.width() != camera.width || grey.height() != camera.height {
            return self.extract(grey);
        }
        self.extractor.extract_streaming(grey, on_keypoints)
    }

    /// Tracks one RGB-D frame: extraction, then [`track_features`](Self::track_features).
    pub fn track_rgbd(
        &mut self,
        grey: &GrayImage,
        depth: &DepthImage,
        timestamp: f64,
    ) -> Result<FrameReport> {
        let start = Instant::now();
        let features = self.extract(grey)?;
        let orb = start.elapsed();
        let mut report = self.track_features(features, depth, timestamp)?;
        report.times.orb = orb;
        report.times.total = start.elapsed();
        Ok(report)
    }

    /// Tracks a frame from already extracted (and possibly filtered) features: the entry point
    /// for stages that run between extraction and matching, such as dynamic-feature rejection.
    pub fn track_features(
        &mut self,
        features: Features,
        depth: &DepthImage,
        timestamp: f64,
    ) -> Result<FrameReport> {
        self.track_features_with_flow(features, depth, timestamp, None)
    }

    /// [`track_features`](Self::track_features) with the optical flow of the features into
    /// the last tracked frame's image: `previous_positions[i]` is where keypoint `i` lies in
    /// that image (raw pixels; `None` where the flow failed), index-aligned with `features`.
    /// The flow gives the motion-model search its starting pose
    /// ([`TrackerSettings::flow_prior`]). Flow of another length than the features is ignored.
    pub fn track_features_with_flow(
        &mut self,
        features: Features,
        depth: &DepthImage,
        timestamp: f64,
        previous_positions: Option<&[Option<Point2<f64>>]>,
    ) -> Result<FrameReport> {
        let start = Instant::now();
        let camera = &self.calibration.camera;
        if depth.width() != camera.width || depth.height() != camera.height {
            return Err(TrackingError::InvalidImage {
                what: "depth",
                reason: format!(
                    "{}x{} depth image but the camera is {}x{}",
                    depth.width(),
                    depth.height(),
                    camera.width,
                    camera.height
                ),
            });
        }
        let id = self.next_frame_id;
        self.next_frame_id += 1;
        let mut frame = Frame::new(
            id,
            timestamp,
            features,
            Some(depth),
            self.calibration.clone(),
        );
        let mut times = StageTimes::default();
        let mut report = FrameReport {
            frame_id: id,
            timestamp,
            state: self.state,
            keypoints: frame.len(),
            keypoints_with_depth: frame.depth_count(),
            inliers: 0,
            keyframe: false,
            keyframe_id: None,
            new_segment: false,
            relocalised: None,
            world_from_camera: None,
            search: SearchReport::default(),
            times,
        };

        if self.state == TrackingState::Ok {
            let t = Instant::now();
            report.search.flow_prior = previous_positions
                .filter(|p| p.len() == frame.len())
                .and_then(|p| self.flow_prior(&frame, p, timestamp));
            times.flow_prior = t.elapsed();
        }
        if self.state == TrackingState::NotInitialized {
            if frame.depth_count() >= self.settings.min_init_features {
                self.start_segment(&mut frame, Isometry3::identity());
                report.new_segment = true;
                report.keyframe = true;
                report.keyframe_id = self.reference_keyframe;
                report.inliers = frame.inlier_count();
            }
        } else {
            let t0 = Instant::now();
            let mut ok = false;
            let search = &mut report.search;
            if self.state == TrackingState::Ok {
                if self.velocity.is_some() || search.flow_prior.is_some() {
                    ok = self.track_motion_model(&mut frame, &mut times, search);
                    if ok {
                        search.first_stage = FirstStage::MotionModel;
                    }
                }
                if !ok {
                    ok = self.track_reference_keyframe(
                        &mut frame,
                        self.settings.reference_window,
                        &mut times,
                        search,
                    );
                    if ok {
                        search.first_stage = FirstStage::ReferenceKeyframe;
                    }
                }
                if !ok && self.relocalise_near(&mut frame, &mut report) {
                    ok = true;
                    report.search.first_stage = FirstStage::NearbyKeyframes;
                }
            } else {
                ok = self.track_reference_keyframe(
                    &mut frame,
                    2.0 * self.settings.reference_window,
                    &mut times,
                    search,
                );
                if ok {
                    search.first_stage = FirstStage::ReferenceKeyframe;
                }
                // A loaded map (no pose yet) or localisation-only mode: localise in the map.
                if !ok && (self.localization_only || self.last_good_pose.is_none()) {
                    ok = self.localize_in_map(&mut frame, &mut times);
                    if ok {
                        report.search.first_stage = FirstStage::MapLocalisation;
                    }
                }
                if !ok && self.relocalise_near(&mut frame, &mut report) {
                    ok = true;
                    report.search.first_stage = FirstStage::NearbyKeyframes;
                }
                if !ok {
                    ok = self.relocalise_frame(&mut frame, &mut report);
                    if ok {
                        report.search.first_stage = FirstStage::Relocalisation;
                    }
                }
            }
            times.matching = t0.elapsed().saturating_sub(times.pose);
            if ok {
                let t1 = Instant::now();
                let (tracked, matches) = self.track_local_map(&mut frame);
                ok = tracked;
                report.search.local_map_matches = matches;
                times.local_map = t1.elapsed();
            }
            if ok {
                self.state = TrackingState::Ok;
                self.lost_frames = 0;
                let t2 = Instant::now();
                if !self.localization_only && self.need_new_keyframe(&frame, &mut report.search) {
                    self.insert_keyframe(&mut frame);
                    report.keyframe = true;
                    report.keyframe_id = self.reference_keyframe;
                }
                times.keyframe = t2.elapsed();
                report.inliers = frame.inlier_count();
            } else {
                self.state = TrackingState::Lost;
                self.lost_frames += 1;
                self.velocity = None;
                if !self.localization_only && self.reinit_due(&frame) {
                    let pose = self.last_good_pose.unwrap_or_else(Isometry3::identity);
                    self.start_segment(&mut frame, pose);
                    self.last_reinit_frame = Some(frame.id);
                    report.new_segment = true;
                    report.keyframe = true;
                    report.keyframe_id = self.reference_keyframe;
                    report.inliers = frame.inlier_count();
                }
            }
        }

        // Velocity and bookkeeping.
        if self.state == TrackingState::Ok {
            if let Some(tcw) = frame.camera_from_world {
                self.velocity = self
                    .last_frame
                    .as_ref()
                    .and_then(|l| l.camera_from_world)
                    .filter(|_| report.state != TrackingState::Lost || report.new_segment)
                    .map(|tlw| renormalized(&(tcw * tlw.inverse())));
                self.velocity_interval = self
                    .last_frame
                    .as_ref()
                    .map_or(0.0, |l| frame.timestamp - l.timestamp);
                if report.new_segment {
                    self.velocity = None;
                }
                self.last_good_pose = Some(tcw);
                report.world_from_camera = Some(tcw.inverse());
                if let Some(reference) = self.reference_keyframe {
                    let map = self.map.read();
                    if let Some(reference_from_world) = map.camera_from_world_resolved(reference) {
                        self.records.push(FrameRecord {
                            timestamp,
                            reference,
                            camera_from_reference: renormalized(
                                &(tcw * reference_from_world.inverse()),
                            ),
                        });
                    }
                }
                frame.reference_keyframe = self.reference_keyframe;
            }
        }
        report.state = self.state;
        if self.state != TrackingState::Ok {
            frame.camera_from_world = None;
        }
        self.close_loops(&mut frame);
        self.last_frame = Some(frame);
        times.total = start.elapsed();
        report.times = times;
        Ok(report)
    }

    /// Starts a map segment from `frame` at `camera_from_world`: a keyframe with a map point
    /// for every keypoint with depth.
    fn start_segment(&mut self, frame: &mut Frame, camera_from_world: Isometry3<f64>) {
        frame.camera_from_world = Some(camera_from_world);
        frame.map_points.iter_mut().for_each(|m| *m = None);
        frame.outliers.iter_mut().for_each(|o| *o = false);
        let mut map = self.map.write();
        let next_id = map.next_keyframe_id();
        let kf_id = map.insert_keyframe(KeyFrame::from_frame(next_id, frame, camera_from_world));
        map.mark_origin(kf_id);
        for i in 0..frame.len() {
            if let Some(position) = frame.unproject_to_world(i) {
                if let Some(id) = map.create_map_point(position, kf_id, i) {
                    frame.map_points[i] = Some(MatchedPoint { id, position });
                }
            }
        }
        drop(map);
        self.index_keyframe(kf_id, frame);
        self.hand_to_mapping(kf_id);
        self.reference_keyframe = Some(kf_id);
        self.last_keyframe_frame = frame.id;
        self.state = TrackingState::Ok;
        self.lost_frames = 0;
        self.velocity = None;
    }

    /// Optimises the frame pose from its matches; flags outliers; returns the inlier count.
    fn optimise_frame(&self, frame: &mut Frame) -> usize {
        optimise_frame_pose(frame, &self.settings.pose)
    }

    fn track_motion_model(
        &mut self,
        frame: &mut Frame,
        times: &mut StageTimes,
        search: &mut SearchReport,
    ) -> bool {
        let Some(last) = self.last_frame.as_ref() else {
            return false;
        };
        let Some(prior) = search
            .flow_prior
            .map(|p| p.camera_from_world)
            .or_else(|| self.constant_velocity_prior(frame.timestamp))
        else {
            return false;
        };
        search.motion_prior = Some(prior);
        frame.camera_from_world = Some(prior);
        let mut matches = search_last_frame(frame, last, self.settings.motion_window, true);
        if matches < self.settings.min_motion_matches {
            frame.map_points.iter_mut().for_each(|m| *m = None);
            matches = search_last_frame(frame, last, 2.0 * self.settings.motion_window, true);
        }
        search.motion_matches = matches;
        if matches < self.settings.min_motion_matches {
            frame.map_points.iter_mut().for_each(|m| *m = None);
            return false;
        }
        let t = Instant::now();
        let inliers = self.optimise_frame(frame);
        times.pose += t.elapsed();
        frame.discard_outliers();
        search.motion_inliers = inliers;
        inliers >= self.settings.min_pose_inliers
    }

    /// The constant-velocity prediction of the frame at `timestamp`: the velocity applied to
    /// the last frame's pose (scaled to the elapsed time with
    /// [`TrackerSettings::motion_model_in_time`]). `None` without a velocity or a last pose.
    fn constant_velocity_prior(&self, timestamp: f64) -> Option<Isometry3<f64>> {
        let last = self.last_frame.as_ref()?;
        let tlw = last.camera_from_world?;
        let velocity = self.velocity?;
        let velocity = if self.settings.motion_model_in_time {
            velocity_over(
                &velocity,
                self.velocity_interval,
                timestamp - last.timestamp,
            )
        } else {
            velocity
        };
        Some(renormalized(&(velocity * tlw)))
    }

    /// The optical-flow prior of `frame` ([`crate::module::flow_prior`]), started from the
    /// constant-velocity prediction (the last pose without a velocity).
    fn flow_prior(
        &self,
        frame: &Frame,
        previous_positions: &[Option<Point2<f64>>],
        timestamp: f64,
    ) -> Option<FlowPrior> {
        let settings = self.settings.flow_prior?;
        let last_from_world = self.last_frame.as_ref()?.camera_from_world?;
        let guess = self
            .constant_velocity_prior(timestamp)
            .unwrap_or(last_from_world);
        fit_flow_prior(
            frame,
            previous_positions,
            &last_from_world,
            &guess,
            &settings,
            &self.settings.pose,
        )
    }

    fn track_reference_keyframe(
        &mut self,
        frame: &mut Frame,
        window: f64,
        times: &mut StageTimes,
        report: &mut SearchReport,
    ) -> bool {
        let Some(reference) = self.reference_keyframe else {
            return false;
        };
        let Some(pose) = self.last_good_pose else {
            return false;
        };
        frame.map_points.iter_mut().for_each(|m| *m = None);
        frame.camera_from_world = Some(pose);
        let centre = pose.inverse() * nalgebra::Point3::origin();
        let mut candidates = Vec::new();
        let mut angles = Vec::new();
        {
            let map = self.map.read();
            let Some(kf) = map
                .resolve_keyframe(reference)
                .and_then(|r| map.keyframe(r))
            else {
                return false;
            };
            for (i, id) in kf.map_points.iter().enumerate() {
                let Some(p) = id.and_then(|id| map.map_point(id)) else {
                    continue;
                };
                let view = MapPointView::from(p);
                if let Some(proj) =
                    project_in_frustum(&view, &pose, &centre, &self.calibration, 0.5)
                {
                    candidates.push((view, proj));
                    angles.push(kf.keypoints[i].angle);
                }
            }
        }
        let search = ProjectionSearch {
            threshold: window,
            ratio: 0.7,
            max_distance: TH_LOW,
            check_orientation: true,
            levels_below: 1,
            levels_above: 1,
        };
        let matches = search_by_projection(frame, &candidates, Some(&angles), &search);
        report.reference_matches = matches;
        if matches < self.settings.min_reference_matches {
            return false;
        }
        let t = Instant::now();
        let inliers = self.optimise_frame(frame);
        times.pose += t.elapsed();
        frame.discard_outliers();
        inliers >= self.settings.min_pose_inliers
    }

    /// Searches the local map's points around the frame's pose and optimises it; returns
    /// whether enough inliers remain and the matches searched with.
    fn track_local_map(&mut self, frame: &mut Frame) -> (bool, usize) {
        let Some(pose) = frame.camera_from_world else {
            return (false, 0);
        };
        let centre = pose.inverse() * nalgebra::Point3::origin();
        {
            // Points fused or erased by local mapping since they were matched.
            let map = self.map.read();
            for m in frame.map_points.iter_mut() {
                if let Some(matched) = m {
                    match map
                        .resolve_map_point(matched.id)
                        .and_then(|id| map.map_point(id))
                    {
                        Some(p) => {
                            *matched = MatchedPoint {
                                id: p.id,
                                position: p.position,
                            }
                        }
                        None => *m = None,
                    }
                }
            }
        }
        let matched: Vec<MapPointId> = frame.map_points.iter().flatten().map(|m| m.id).collect();
        let mut matched_sorted = matched.clone();
        matched_sorted.sort_unstable();
        let mut candidates = Vec::new();
        let mut visible: Vec<MapPointId> = matched.clone();
        {
            let map = self.map.read();
            let (local_keyframes, reference) =
                map.local_keyframes(matched.iter().copied(), self.settings.max_local_keyframes);
            if let Some(r) = reference {
                self.reference_keyframe = Some(r);
            }
            let mut local_points: Vec<MapPointId> = local_keyframes
                .iter()
                .filter_map(|k| map.keyframe(*k))
                .flat_map(|kf| kf.map_points.iter().flatten().copied())
                .collect();
            local_points.sort_unstable();
            local_points.dedup();
            for id in local_points {
                if matched_sorted.binary_search(&id).is_ok() {
                    continue;
                }
                let Some(p) = map.map_point(id) else {
                    continue;
                };
                if let Some(proj) = project_in_frustum(p, &pose, &centre, &self.calibration, 0.5) {
                    candidates.push((MapPointView::from(p), proj));
                    visible.push(id);
                }
            }
        }
        let threshold = if self.last_reinit_frame.is_some_and(|f| frame.id < f + 2) {
            5.0
        } else {
            self.settings.local_map_window
        };
        let search = ProjectionSearch {
            threshold,
            ..ProjectionSearch::default()
        };
        search_by_projection(frame, &candidates, None, &search);
        let matches = frame.map_points.iter().flatten().count();
        let inliers = self.optimise_frame(frame);
        let found: Vec<MapPointId> = frame
            .map_points
            .iter()
            .zip(&frame.outliers)
            .filter(|(_, &o)| !o)
            .filter_map(|(m, _)| m.map(|m| m.id))
            .collect();
        // Statistics only feed point culling: never wait for the mapper's lock for them.
        // Localisation-only mode leaves the map untouched.
        if !self.localization_only {
            self.pending_visible.extend(visible);
            self.pending_found.extend(found);
            if let Some(mut map) = self.map.try_write() {
                map.add_statistics(&self.pending_visible, &self.pending_found);
                drop(map);
                self.pending_visible.clear();
                self.pending_found.clear();
            }
        }
        frame.discard_outliers();
        let needed = if self
            .last_reinit_frame
            .is_some_and(|f| frame.id < f + self.settings.max_frames_between_keyframes)
        {
            self.settings.min_local_inliers_after_reinit
        } else {
            self.settings.min_local_inliers
        };
        (inliers >= needed, matches)
    }

    fn need_new_keyframe(&self, frame: &Frame, search: &mut SearchReport) -> bool {
        let s = &self.settings;
        let since = frame.id.saturating_sub(self.last_keyframe_frame);
        let map = self.map.read();
        let keyframes = map.keyframe_count();
        let min_observations = if keyframes <= 2 { 2 } else { 3 };
        let reference_matches = self
            .reference_keyframe
            .and_then(|r| map.resolve_keyframe(r))
            .and_then(|r| map.keyframe(r))
            .map_or(0, |kf| kf.tracked_map_points(&map, min_observations));
        drop(map);
        let inliers = frame.inlier_count();
        let close = self.calibration.close_depth;
        let mut tracked_close = 0;
        let mut untracked_close = 0;
        for i in 0..frame.len() {
            let z = frame.depths[i];
            if z > 0.0 && z < close {
                if frame.map_points[i].is_some() && !frame.outliers[i] {
                    tracked_close += 1;
                } else {
                    untracked_close += 1;
                }
            }
        }
        let (idle, may_insert) = self.mapping_accepts();
        let evidence = KeyframeEvidence {
            frames_since_keyframe: since,
            keyframes,
            inliers,
            reference_tracked: reference_matches,
            tracked_close,
            untracked_close,
            mapping_idle: idle,
        };
        search.keyframe_evidence = Some(evidence);
        if !keyframe_wanted(s, &evidence) {
            return false;
        }
        if let (false, MappingBackend::Thread(mapper)) = (idle, &self.mapping) {
            mapper.interrupt_ba();
        }
        may_insert
    }

    /// Makes a keyframe of `frame`, links its matches and creates map points from depth.
    fn insert_keyframe(&mut self, frame: &mut Frame) {
        let Some(pose) = frame.camera_from_world else {
            return;
        };
        let mut map = self.map.write();
        map.add_statistics(&self.pending_visible, &self.pending_found);
        self.pending_visible.clear();
        self.pending_found.clear();
        for m in frame.map_points.iter_mut().flatten() {
            if let Some(id) = map.resolve_map_point(m.id) {
                m.id = id;
            }
        }
        let keyframe = KeyFrame::from_frame(map.next_keyframe_id(), frame, pose);
        let kf_id = map.insert_keyframe(keyframe);
        let mut by_depth: Vec<(f64, usize)> = frame
            .depths
            .iter()
            .enumerate()
            .filter(|(_, &z)| z > 0.0)
            .map(|(i, &z)| (z, i))
            .collect();
        by_depth.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut points = 0;
        for (z, i) in by_depth {
            let has_point = map
                .keyframe(kf_id)
                .is_some_and(|k| k.map_points[i].is_some());
            if !has_point {
                if let Some(position) = frame.unproject_to_world(i) {
                    if let Some(id) = map.create_map_point(position, kf_id, i) {
                        frame.map_points[i] = Some(MatchedPoint { id, position });
                        frame.outliers[i] = false;
                    }
                }
            }
            points += 1;
            if z > self.calibration.close_depth && points > self.settings.min_new_points {
                break;
            }
        }
        // Covisibility edges and the spanning-tree parent (best covisible keyframe).
        map.update_connections(kf_id);
        if self.settings.cull_recent_points && matches!(self.mapping, MappingBackend::Off) {
            map.cull_recent_points(kf_id, 3);
        }
        drop(map);
        self.index_keyframe(kf_id, frame);
        self.hand_to_mapping(kf_id);
        self.reference_keyframe = Some(kf_id);
        self.last_keyframe_frame = frame.id;
    }

    /// `(timestamp, T_wc)` of every tracked frame, from its reference keyframe's current pose
    /// (through the spanning tree when that keyframe was culled). Waits for the mapping
    /// thread to finish its queue first.
    pub fn camera_trajectory(&self) -> Vec<(f64, Isometry3<f64>)> {
        self.wait_for_mapping();
        let map = self.map.read();
        self.records
            .iter()
            .filter_map(|r| {
                let reference_from_world = map.camera_from_world_resolved(r.reference)?;
                Some((
                    r.timestamp,
                    (r.camera_from_reference * reference_from_world).inverse(),
                ))
            })
            .collect()
    }

    /// `(timestamp, T_wc)` of every keyframe.
    pub fn keyframe_trajectory(&self) -> Vec<(f64, Isometry3<f64>)> {
        self.wait_for_mapping();
        self.map
            .read()
            .keyframes()
            .map(|k| (k.timestamp, k.world_from_camera()))
            .collect()
    }
}

/// What the keyframe decision of one tracked frame looks at.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KeyframeEvidence {
    /// Frames since the last keyframe.
    pub frames_since_keyframe: u64,
    /// Keyframes in the map.
    pub keyframes: usize,
    /// The frame's pose inliers.
    pub inliers: usize,
    /// Map points the reference keyframe tracks (seen by at least 2 keyframes while the map
    /// has at most 2, else 3).
    pub reference_tracked: usize,
    /// Keypoints nearer than the close depth that track a map point ...
    pub tracked_close: usize,
    /// ... and that do not (new points a keyframe could create).
    pub untracked_close: usize,
    /// Local mapping is idle.
    pub mapping_idle: bool,
}

/// ORB-SLAM2's keyframe criterion (a keyframe is wanted when one of c1a: the frame limit,
/// c1b: local mapping idle, c1c: weak tracking, holds, and c2: the frame tracks too few of the
/// reference keyframe's points, or too few close points, with more than 15 inliers), with
/// [`TrackerSettings::weak_tracking_inliers`] added to c1c and c2. Whether the keyframe can be
/// inserted (the mapping queue) is decided apart.
fn keyframe_wanted(s: &TrackerSettings, e: &KeyframeEvidence) -> bool {
    let need_close =
        e.tracked_close < s.close_tracked_max && e.untracked_close > s.close_untracked_min;
    let ratio = if e.keyframes < 2 {
        0.4
    } else {
        s.reference_ratio
    };
    let inliers = e.inliers as f64;
    let reference = e.reference_tracked as f64;
    let weak = e.inliers < s.weak_tracking_inliers;
    let c1a = e.frames_since_keyframe >= s.max_frames_between_keyframes;
    let c1b = e.frames_since_keyframe >= s.min_frames_between_keyframes && e.mapping_idle;
    let c1c = inliers < 0.25 * reference || need_close || weak;
    let c2 = (inliers < ratio * reference || need_close || weak) && e.inliers > 15;
    (c1a || c1b || c1c) && c2
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn close(a: &Isometry3<f64>, b: &Isometry3<f64>) -> bool {
        (a.translation.vector - b.translation.vector).norm() < 1e-12
            && a.rotation.angle_to(&b.rotation) < 1e-12
    }

    /// Frame 165 of sg-sim walking_rpy (thread mode, before the weak-tracking criterion): a
    /// view of far points, 74 inliers, a reference keyframe made in the same view that tracks
    /// 70, no close points, local mapping idle.
    fn far_view(inliers: usize) -> KeyframeEvidence {
        KeyframeEvidence {
            frames_since_keyframe: 6,
            keyframes: 40,
            inliers,
            reference_tracked: 70,
            tracked_close: 0,
            untracked_close: 0,
            mapping_idle: true,
        }
    }

    #[test]
    fn weak_tracking_wants_a_keyframe_that_the_reference_ratio_does_not() {
        let orb_slam2 = TrackerSettings {
            weak_tracking_inliers: 0,
            ..TrackerSettings::default()
        };
        let ours = TrackerSettings::default();
        assert_eq!(ours.weak_tracking_inliers, 100);
        // 74 >= 0.75 * 70: ORB-SLAM2's ratio test does not fire, whatever mapping does.
        assert!(!keyframe_wanted(&orb_slam2, &far_view(74)));
        assert!(keyframe_wanted(&ours, &far_view(74)));
        // ... also while mapping is busy (c1c), not only when it is idle (c1b).
        let busy = KeyframeEvidence {
            mapping_idle: false,
            ..far_view(74)
        };
        assert!(!keyframe_wanted(&orb_slam2, &busy));
        assert!(keyframe_wanted(&ours, &busy));
        // At or above the threshold, and at 15 inliers or fewer, the rule is ORB-SLAM2's.
        for inliers in [15, 100, 120] {
            assert_eq!(
                keyframe_wanted(&ours, &far_view(inliers)),
                keyframe_wanted(&orb_slam2, &far_view(inliers)),
                "{inliers} inliers"
            );
        }
        // The ratio test itself is untouched: 50 < 0.75 * 70 wants one under both rules.
        assert!(keyframe_wanted(&orb_slam2, &far_view(50)));
    }

    #[test]
    fn velocity_over_scales_the_twist_by_the_time_ratio() {
        let velocity = Isometry3::from_parts(
            Translation3::new(0.01, -0.004, 0.02),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.003, 0.01, -0.002)),
        );
        // Twice the interval: the same motion twice (exp(2 xi) = exp(xi) exp(xi)).
        assert!(close(
            &velocity_over(&velocity, 1.0 / 30.0, 2.0 / 30.0),
            &(velocity * velocity)
        ));
        // Five frames' time (a 0.16 s gap in a 30 Hz stream).
        let five = velocity * velocity * velocity * velocity * velocity;
        let predicted = velocity_over(&velocity, 0.032, 0.16);
        assert!((predicted.translation.vector - five.translation.vector).norm() < 1e-12);
        assert!(predicted.rotation.angle_to(&five.rotation) < 1e-12);
        // Within a quarter of the interval, or without usable times: the velocity itself.
        assert_eq!(velocity_over(&velocity, 0.033, 0.036), velocity);
        assert_eq!(velocity_over(&velocity, 0.0, 0.033), velocity);
        assert_eq!(velocity_over(&velocity, 0.033, -1.0), velocity);
        assert_eq!(velocity_over(&velocity, f64::NAN, 0.033), velocity);
        // Long gaps extrapolate at most MAX_VELOCITY_SCALE intervals.
        let capped = velocity_over(&velocity, 0.033, 10.0);
        let limit = velocity_over(&velocity, 1.0, MAX_VELOCITY_SCALE);
        assert!(close(&capped, &limit));
    }
}
