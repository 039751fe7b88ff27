//! Synthetic sequences: the furnished room, people, a camera path, and per-frame rendering with
//! exact ground truth (poses, 2D boxes, dynamic masks, 3D object boxes).

use std::path::{Path, PathBuf};

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use sg_dataset::{tum_timestamp, AnnotatedBox, Trajectory};
use sg_geometry::{PinholeCamera, RgbdCameraSettings};

use crate::annotate::{silhouette_box, silhouette_box_beyond_image, visibility};
use crate::error::{Result, SimError};
use crate::noise::DepthNoise;
use crate::people::{Behaviour, Person};
use crate::photo::{PhotoCache, PhotoSources};
use crate::preset::Preset;
use crate::render::{MaterialLibrary, RenderedFrame, Renderer};
use crate::scene::{Room, RoomOptions};
use crate::sensor::{apply_gain, exposure_gain, motion_blur, Pinhole, Sensor};
use crate::shapes::Primitive;
use crate::trajectory::{AnalyticPath, CameraPath};
use crate::wardrobe::Wardrobe;

/// Frame rate of all sequences.
pub const FPS: f64 = 30.0;
/// Depth units per metre in the written depth images.
pub const DEPTH_FACTOR: f64 = 5000.0;
/// First instance id given to people (static objects use 1, 2, ...).
pub const FIRST_PERSON_ID: u32 = 101;
/// Detections with fewer visible pixels than this are not annotated.
pub const MIN_VISIBLE_PIXELS: usize = 20;

/// How close the walkers of the walking presets come to the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Crowd {
    /// As in the real fr3 walking sequences, where two people walk in front of the desk "often
    /// covering half of the image or more" (`shared/data/README.md`), as far as the sensor's
    /// range allows: looping paths 1.25-1.9 m in front of the first camera and across its view,
    /// no walker's centre nearer than 0.65 m to the camera (the Kinect's 0.5 m minimum range
    /// plus a torso's half-depth). People cover a median 19-30% of the image, a quarter or more
    /// in 29-79% of the frames, at most 44-50% (`cargo run --release -p sg-sim --example
    /// coverage`).
    #[default]
    Fr3,
    /// Paths 1.5-2.2 m in front of the first camera reaching 1.8 m to either side, in and out
    /// of view (sg-sim's walking presets before 2026-12-13): people cover a median 12-16% of
    /// the image, at most 29-55%.
    Light,
}

impl Crowd {
    /// The crowd's name (`fr3`, `light`).
    pub fn name(self) -> &'static str {
        match self {
            Crowd::Fr3 => "fr3",
            Crowd::Light => "light",
        }
    }

    /// Waypoints (room floor plane, m) and pauses (s) of the two walkers.
    fn scripts(self) -> [(Vec<[f64; 2]>, Vec<f64>); 2] {
        match self {
            Crowd::Fr3 => [
                (
                    vec![[-1.0, 0.45], [0.3, 0.45], [0.9, 0.6], [0.0, 0.9]],
                    vec![0.5, 2.0, 1.0, 1.5],
                ),
                (
                    vec![[1.0, 0.8], [-0.2, 0.4], [-0.9, 0.7], [-0.4, 0.25]],
                    vec![1.0, 2.5, 1.0, 1.0],
                ),
            ],
            Crowd::Light => [
                (
                    vec![[-1.8, 0.5], [0.4, 0.55], [1.8, 0.8], [0.2, 1.05]],
                    vec![0.5, 2.0, 1.0, 1.5],
                ),
                (
                    vec![[1.6, 1.05], [-0.3, 0.8], [-1.8, 1.2], [-0.6, 0.45]],
                    vec![1.0, 2.5, 1.0, 1.0],
                ),
            ],
        }
    }
}

impl std::fmt::Display for Crowd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Crowd {
    type Err = SimError;

    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        [Crowd::Fr3, Crowd::Light]
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                SimError::InvalidParameter(format!("unknown crowd {s:?} (known: fr3, light)"))
            })
    }
}

/// How a synthetic sequence is made.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// The preset.
    pub preset: Preset,
    /// Number of frames; `None` = the real sequence's duration times 30.
    pub frames: Option<usize>,
    /// Seed of every random choice (textures, people, jitter, noise).
    pub seed: u64,
    /// Directory with the real ground truth `fr3_*.txt` files; when the preset's file is there
    /// the camera replays it, otherwise the built-in analytic path is used.
    pub groundtruth_dir: Option<PathBuf>,
    /// Directory with poster images (`*.jpg`, `*.png`) for the walls.
    pub poster_dir: Option<PathBuf>,
    /// Kinect-like depth noise; `None` (default) = exact depth.
    pub depth_noise: Option<DepthNoise>,
    /// How close the walkers come (walking presets only; default [`Crowd::Fr3`]).
    pub crowd: Crowd,
    /// Where the real photos for people's clothes, faces and hair are read from (default: the
    /// installed packages' sample data, plus the shared directory with
    /// [`with_shared_dir`](Self::with_shared_dir)); [`PhotoSources::none`] = procedural people.
    pub photos: PhotoSources,
    /// How the RGB-D sensor degrades the rendering (default: [`Sensor::kinect`] for the presets
    /// with people, [`Sensor::ideal`] for `static`).
    pub sensor: Sensor,
    /// Replace a sequence already in the output folder (default: refuse to).
    pub overwrite: bool,
}

impl SimOptions {
    /// Defaults for `preset`: full length, seed 0, built-in trajectory and textures, no noise.
    pub fn new(preset: Preset) -> Self {
        Self {
            preset,
            frames: None,
            seed: 0,
            groundtruth_dir: None,
            poster_dir: None,
            depth_noise: None,
            crowd: Crowd::default(),
            photos: PhotoSources::system(),
            sensor: if preset.has_walkers() || preset == Preset::SittingStatic {
                Sensor::kinect()
            } else {
                Sensor::ideal()
            },
            overwrite: false,
        }
    }

    /// Uses the shared data directory (`data/trajectories/groundtruth`, `data/images`) where
    /// those folders exist.
    pub fn with_shared_dir(mut self, shared: &Path) -> Self {
        let gt = shared.join("data/trajectories/groundtruth");
        if gt.is_dir() {
            self.groundtruth_dir = Some(gt);
        }
        self.photos.shared_dir = Some(shared.to_path_buf());
        self
    }
}

/// Where a sequence's camera motion came from.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectorySource {
    /// Replayed from a real ground-truth file.
    Replayed(PathBuf),
    /// The built-in analytic path.
    Analytic,
}

/// A static object's ground-truth 3D box in the world frame (the first camera's frame).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WorldObject {
    /// PASCAL VOC class.
    pub class: String,
    /// Instance id (as in `annotations.json`).
    pub instance_id: u32,
    /// Box centre (metres, world frame).
    pub centre: [f64; 3],
    /// Full box size along the box's own axes (metres).
    pub size: [f64; 3],
    /// Rotation `world_from_box` as a quaternion `[qx, qy, qz, qw]`.
    pub rotation_xyzw: [f64; 4],
    /// The same rotation as a row-major 3x3 matrix (columns = box axes in the world frame).
    pub rotation_matrix: [[f64; 3]; 3],
}

/// One rendered frame with its ground truth.
#[derive(Debug, Clone)]
pub struct SimFrame {
    /// Frame index.
    pub index: usize,
    /// Timestamp (s), already rounded to the microsecond as written in `rgb.txt`.
    pub timestamp: f64,
    /// Ground-truth pose, world = first camera frame.
    pub world_from_camera: Isometry3<f64>,
    /// Colour image.
    pub rgb: RgbImage,
    /// Depth image (`DEPTH_FACTOR` units per metre, 0 = invalid), after optional noise.
    pub depth: ImageBuffer<Luma<u16>, Vec<u16>>,
    /// Exact depth (metres along z) before noise and quantisation.
    pub depth_metres: Vec<f32>,
    /// 255 where a person is the nearest surface.
    pub dynamic_mask: GrayImage,
    /// Per-pixel instance id of the nearest surface (0 = room or unlabelled clutter).
    pub instance_ids: Vec<u16>,
    /// Ground-truth 2D boxes of the visible people and static objects.
    pub detections: Vec<AnnotatedBox>,
}

impl SimFrame {
    /// The visible (modal) box `[x0, y0, x1, y1]` of an instance in this frame: the bounding
    /// rectangle of the pixels where it is the nearest surface (see
    /// [`annotate::visible_box`](crate::annotate::visible_box)). `None` when it is not visible.
    ///
    /// The boxes of [`detections`](Self::detections) are amodal (the whole silhouette, also
    /// where it is occluded); a real detector reports this visible extent instead.
    pub fn visible_box(&self, instance_id: u32) -> Option<[f64; 4]> {
        let label = u16::try_from(instance_id).ok()?;
        let width = self.depth.width() as usize;
        crate::annotate::visible_box(&self.instance_ids, width, label)
    }

    /// [`detections`](Self::detections) with each box replaced by its instance's
    /// [`visible_box`](Self::visible_box) (what a detector would report), in the same order;
    /// boxes without an instance id are kept as they are.
    pub fn visible_detections(&self) -> Vec<AnnotatedBox> {
        self.detections
            .iter()
            .filter_map(|d| {
                let Some(id) = d.instance_id else {
                    return Some(d.clone());
                };
                let b = self.visible_box(id)?;
                Some(AnnotatedBox {
                    x: b[0],
                    y: b[1],
                    w: b[2] - b[0],
                    h: b[3] - b[1],
                    ..d.clone()
                })
            })
            .collect()
    }
}

/// The exact axis-aligned bounds of a static object's geometry in the world frame (see
/// [`Simulation::world_object_bounds`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectBounds {
    /// PASCAL VOC class name.
    pub class: String,
    /// Instance id (as in [`WorldObject`] and the annotations).
    pub instance_id: u32,
    /// Smallest world coordinates of the object's solid (metres).
    pub min: [f64; 3],
    /// Largest world coordinates of the object's solid (metres).
    pub max: [f64; 3],
}

impl ObjectBounds {
    /// Centre of the bounds.
    pub fn centre(&self) -> [f64; 3] {
        std::array::from_fn(|i| 0.5 * (self.min[i] + self.max[i]))
    }

    /// Edge lengths along world x, y, z.
    pub fn size(&self) -> [f64; 3] {
        std::array::from_fn(|i| self.max[i] - self.min[i])
    }
}

/// Summary of a written sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceSummary {
    /// Directory written.
    pub root: PathBuf,
    /// Frames written.
    pub frames: usize,
    /// Camera motion source.
    pub trajectory: TrajectorySource,
    /// Poster images that could not be read (replaced by procedural posters).
    pub unreadable_posters: usize,
    /// Photo files that could not be read (their textures are procedural).
    pub missing_photos: Vec<PathBuf>,
}

/// A synthetic sequence, ready to render frame by frame.
#[derive(Debug, Clone)]
pub struct Simulation {
    options: SimOptions,
    renderer: Renderer,
    room: Room,
    people: Vec<Person>,
    library: MaterialLibrary,
    path: CameraPath,
    scene_from_world: Isometry3<f64>,
    base_timestamp: f64,
    frames: usize,
    source: TrajectorySource,
    unreadable_posters: usize,
    missing_photos: Vec<PathBuf>,
}

fn jitter(rng: &mut ChaCha8Rng, p: [f64; 2], amount: f64) -> [f64; 2] {
    [
        p[0] + rng.random_range(-amount..amount),
        p[1] + rng.random_range(-amount..amount),
    ]
}

impl Simulation {
    /// Builds the scene, people and camera path of `options`.
    pub fn new(options: SimOptions) -> Result<Self> {
        let camera = PinholeCamera::tum_freiburg3();
        let poster_images = options
            .poster_dir
            .as_deref()
            .map(Room::poster_images_in)
            .unwrap_or_default();
        let mut photos = PhotoCache::new(options.photos.clone());
        let room_options = RoomOptions {
            poster_images,
            chairs_in_front: options.preset == Preset::SittingStatic,
        };
        let (room, unreadable_posters) =
            Room::build_with_photos(options.seed, &room_options, &mut photos)?;
        let mut library = room.library.clone();
        let wardrobe = Wardrobe::load(&mut photos);
        let missing_photos = photos.missing().to_vec();
        if !missing_photos.is_empty() {
            tracing::warn!(
                "sg-sim: cannot read {} photo file(s), their textures are procedural: {}",
                missing_photos.len(),
                missing_photos
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x00b0_d1e5);
        let preset = options.preset;
        let mut people = Vec::new();
        if preset.has_walkers() {
            let scripts = options.crowd.scripts();
            for (k, (waypoints, pauses)) in scripts.into_iter().enumerate() {
                let waypoints = waypoints
                    .into_iter()
                    .map(|p| jitter(&mut rng, p, 0.12))
                    .collect();
                let pauses = pauses
                    .into_iter()
                    .map(|p| p * rng.random_range(0.7..1.3))
                    .collect();
                let behaviour = Behaviour::Walk {
                    waypoints,
                    speed: rng.random_range(0.95..1.3),
                    pauses,
                    start_offset: rng.random_range(0.0..3.0) + 4.0 * k as f64,
                };
                let seed: u64 = rng.random();
                let outfit = wardrobe.dress(seed, &mut library)?;
                people.push(Person::dressed(
                    FIRST_PERSON_ID + k as u32,
                    behaviour,
                    seed,
                    &mut library,
                    outfit,
                )?);
            }
        } else if preset == Preset::SittingStatic {
            for (k, &(seat, seat_height, yaw)) in room.seats.iter().enumerate().take(2) {
                let behaviour = Behaviour::Sit {
                    seat,
                    seat_height,
                    yaw,
                };
                let seed: u64 = rng.random();
                let outfit = wardrobe.dress(seed, &mut library)?;
                people.push(Person::dressed(
                    FIRST_PERSON_ID + k as u32,
                    behaviour,
                    seed,
                    &mut library,
                    outfit,
                )?);
            }
        }
        let (start, target) = match preset {
            Preset::SittingStatic => ([0.0, -0.9], Point3::new(0.0, 1.6, 0.8)),
            _ => ([0.0, -1.0], Point3::new(0.0, 1.6, 0.8)),
        };
        let gt_file = options
            .groundtruth_dir
            .as_ref()
            .map(|d| d.join(preset.groundtruth_file()));
        let (path, source, base_timestamp) = match gt_file.filter(|f| f.is_file()) {
            Some(file) => {
                let gt = sg_dataset::read_tum_trajectory(&file)?;
                let heading = [target.x - start[0], target.y - start[1]];
                let base = gt
                    .poses
                    .iter()
                    .map(|p| p.timestamp)
                    .fold(f64::INFINITY, f64::min);
                (
                    CameraPath::from_groundtruth(&gt, start, heading, &file)?,
                    TrajectorySource::Replayed(file),
                    base,
                )
            }
            None => {
                let start3 = Point3::new(start[0], start[1], 1.4);
                let path = AnalyticPath::new(preset.motion(), start3, target, options.seed);
                (
                    CameraPath::Analytic(path),
                    TrajectorySource::Analytic,
                    1_341_846_313.0,
                )
            }
        };
        let frames = match options.frames {
            Some(0) => {
                return Err(SimError::InvalidParameter(
                    "frame count must be at least 1".into(),
                ))
            }
            Some(n) => n,
            None => (preset.duration() * FPS).round() as usize,
        };
        let scene_from_world = path.pose(0.0);
        Ok(Self {
            options,
            renderer: Renderer::new(camera),
            room,
            people,
            library,
            path,
            scene_from_world,
            base_timestamp,
            frames,
            source,
            unreadable_posters,
            missing_photos,
        })
    }

    /// Photo files that were configured but could not be read (procedural textures instead).
    pub fn missing_photos(&self) -> &[PathBuf] {
        &self.missing_photos
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames
    }

    /// True when the sequence has no frames (never: at least one is required).
    pub fn is_empty(&self) -> bool {
        self.frames == 0
    }

    /// The camera (TUM freiburg3 intrinsics, 640x480, no distortion).
    pub fn camera(&self) -> &PinholeCamera {
        self.renderer.camera()
    }

    /// The renderer (e.g. to toggle edge antialiasing).
    pub fn renderer_mut(&mut self) -> &mut Renderer {
        &mut self.renderer
    }

    /// Where the camera motion comes from.
    pub fn trajectory_source(&self) -> &TrajectorySource {
        &self.source
    }

    /// The options.
    pub fn options(&self) -> &SimOptions {
        &self.options
    }

    /// The people.
    pub fn people(&self) -> &[Person] {
        &self.people
    }

    /// The room.
    pub fn room(&self) -> &Room {
        &self.room
    }

    /// `scene_from_world`: the first camera's pose in the room's frame (z up).
    pub fn scene_from_world(&self) -> Isometry3<f64> {
        self.scene_from_world
    }

    /// Timestamp of frame `index` (rounded to the microsecond, as written).
    pub fn timestamp(&self, index: usize) -> f64 {
        tum_timestamp(self.base_timestamp + index as f64 / FPS)
    }

    /// Seconds since the start of frame `index`.
    pub fn time(&self, index: usize) -> f64 {
        index as f64 / FPS
    }

    /// Ground-truth `scene_from_camera` of frame `index`.
    pub fn scene_from_camera(&self, index: usize) -> Isometry3<f64> {
        self.path.pose(self.time(index))
    }

    /// Ground-truth `world_from_camera` of frame `index` (world = first camera frame).
    pub fn world_from_camera(&self, index: usize) -> Isometry3<f64> {
        self.scene_from_world.inverse() * self.scene_from_camera(index)
    }

    /// The ground-truth trajectory of all frames.
    pub fn groundtruth(&self) -> Trajectory {
        let mut t = Trajectory::default();
        for i in 0..self.frames {
            t.push(self.timestamp(i), self.world_from_camera(i));
        }
        t
    }

    /// The static objects' 3D boxes in the world frame.
    pub fn world_objects(&self) -> Vec<WorldObject> {
        let world_from_scene = self.scene_from_world.inverse();
        self.room
            .objects
            .iter()
            .map(|o| {
                let pose = world_from_scene * o.scene_from_box;
                let q = pose.rotation;
                let m = q.to_rotation_matrix().into_inner();
                WorldObject {
                    class: o.class.clone(),
                    instance_id: o.instance_id,
                    centre: pose.translation.vector.into(),
                    size: o.size.into(),
                    rotation_xyzw: [q.i, q.j, q.k, q.w],
                    rotation_matrix: [
                        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
                        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
                        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
                    ],
                }
            })
            .collect()
    }

    /// The exact world-frame axis-aligned bounds of every static object's geometry (the union
    /// of its primitives' exact bounds), in [`world_objects`](Self::world_objects) order.
    ///
    /// The world frame (the first camera's) is not aligned with the objects' boxes, so these
    /// bounds differ from the axis-aligned hull of a rotated [`WorldObject`] box where the
    /// object does not fill its box's corners (a chair's back, a plant's foliage): this is the
    /// quantity an axis-aligned map object of the world frame measures.
    pub fn world_object_bounds(&self) -> Vec<ObjectBounds> {
        let world_from_scene = self.scene_from_world.inverse();
        self.room
            .objects
            .iter()
            .map(|o| {
                let mut min = [f64::INFINITY; 3];
                let mut max = [f64::NEG_INFINITY; 3];
                for &i in &o.primitives {
                    if let Some(p) = self.room.primitives.get(i) {
                        let (lo, hi) = p.bounds_in(&world_from_scene);
                        for k in 0..3 {
                            min[k] = min[k].min(lo[k]);
                            max[k] = max[k].max(hi[k]);
                        }
                    }
                }
                ObjectBounds {
                    class: o.class.clone(),
                    instance_id: o.instance_id,
                    min,
                    max,
                }
            })
            .collect()
    }

    /// All primitives at frame `index`: the room, then the people (each person's primitives
    /// carry its instance id as label).
    pub fn primitives(&self, index: usize) -> (Vec<Primitive>, usize) {
        let mut primitives = self.room.primitives.clone();
        let first_person = primitives.len();
        let t = self.time(index);
        for person in &self.people {
            primitives.extend(person.primitives(t));
        }
        (primitives, first_person)
    }

    /// Renders frame `index` (colour, depth, instance ids), without annotations.
    pub fn render_raw(&self, index: usize) -> RenderedFrame {
        let (primitives, _) = self.primitives(index);
        self.renderer
            .render(&primitives, &self.library, &self.scene_from_camera(index))
    }

    /// Renders frame `index` with all ground truth.
    pub fn frame(&self, index: usize) -> SimFrame {
        let (primitives, first_person) = self.primitives(index);
        let scene_from_camera = self.scene_from_camera(index);
        let mut rendered = self
            .renderer
            .render(&primitives, &self.library, &scene_from_camera);
        self.expose(index, &mut rendered);
        let camera = *self.camera();
        let camera_from_scene = scene_from_camera.inverse();
        let mut pixel_counts = std::collections::HashMap::<u16, usize>::new();
        for &l in &rendered.label {
            *pixel_counts.entry(l).or_default() += 1;
        }
        let mut detections = Vec::new();
        let mut groups: Vec<(String, u32, Vec<&Primitive>)> = self
            .room
            .objects
            .iter()
            .map(|o| {
                (
                    o.class.clone(),
                    o.instance_id,
                    o.primitives.iter().map(|&i| &primitives[i]).collect(),
                )
            })
            .collect();
        for person in &self.people {
            let label = u16::try_from(person.instance_id).unwrap_or(u16::MAX);
            let parts = primitives[first_person..]
                .iter()
                .filter(|p| p.label == label)
                .collect();
            groups.push(("person".to_string(), person.instance_id, parts));
        }
        for (class, instance_id, parts) in groups {
            let label = u16::try_from(instance_id).unwrap_or(u16::MAX);
            if pixel_counts.get(&label).copied().unwrap_or(0) < MIN_VISIBLE_PIXELS {
                continue;
            }
            let Some(b) = silhouette_box(&parts, &camera, &camera_from_scene) else {
                continue;
            };
            let whole =
                silhouette_box_beyond_image(&parts, &camera, &camera_from_scene).unwrap_or(b);
            let (total, visible) = visibility(
                &parts,
                label,
                &rendered,
                &camera,
                &scene_from_camera,
                &whole,
            );
            let fraction = if total > 0 {
                (visible as f64 / total as f64).min(1.0)
            } else {
                0.0
            };
            detections.push(AnnotatedBox {
                class,
                score: 1.0,
                x: b[0],
                y: b[1],
                w: b[2] - b[0],
                h: b[3] - b[1],
                instance_id: Some(instance_id),
                visible_fraction: Some(fraction),
            });
        }
        let person_labels: Vec<u16> = self
            .people
            .iter()
            .map(|p| u16::try_from(p.instance_id).unwrap_or(u16::MAX))
            .collect();
        self.finish_frame(index, rendered, detections, &person_labels)
    }

    /// Applies the sensor's motion blur and exposure gain to a rendered frame's colour.
    fn expose(&self, index: usize, rendered: &mut RenderedFrame) {
        let sensor = self.options.sensor;
        let t = self.time(index);
        if sensor.exposure > 0.0 {
            let half = 0.5 * sensor.exposure;
            let (start, centre, end) = (
                self.path.pose(t - half),
                self.path.pose(t),
                self.path.pose(t + half),
            );
            let velocities: Vec<(u16, Vector3<f64>)> = self
                .people
                .iter()
                .map(|p| {
                    let (a, b) = (p.walk_state(t - half), p.walk_state(t + half));
                    let v = Vector3::new(
                        b.position[0] - a.position[0],
                        b.position[1] - a.position[1],
                        0.0,
                    ) / sensor.exposure;
                    (u16::try_from(p.instance_id).unwrap_or(u16::MAX), v)
                })
                .collect();
            let velocity = |label: u16| {
                velocities
                    .iter()
                    .find(|(l, _)| *l == label)
                    .map(|(_, v)| *v)
            };
            let c = self.camera();
            motion_blur(
                &mut rendered.rgb,
                rendered.width,
                rendered.height,
                &rendered.depth,
                &rendered.label,
                &Pinhole {
                    fx: c.fx,
                    fy: c.fy,
                    cx: c.cx,
                    cy: c.cy,
                },
                [&start, &centre, &end],
                sensor.exposure,
                &velocity,
            );
        }
        if sensor.gain_variation > 0.0 {
            apply_gain(
                &mut rendered.rgb,
                exposure_gain(t, sensor.gain_variation, self.options.seed),
            );
        }
    }

    fn finish_frame(
        &self,
        index: usize,
        rendered: RenderedFrame,
        detections: Vec<AnnotatedBox>,
        person_labels: &[u16],
    ) -> SimFrame {
        let (w, h) = (rendered.width as u32, rendered.height as u32);
        let mut depth_noisy = rendered.depth.clone();
        let noise = self.options.depth_noise.or_else(|| {
            self.options
                .sensor
                .depth_noise
                .then(|| DepthNoise::kinect(self.options.seed))
        });
        if let Some(noise) = &noise {
            noise.apply(
                &mut depth_noisy,
                rendered.width,
                rendered.height,
                index as u64,
            );
        }
        let depth_raw: Vec<u16> = depth_noisy.iter().map(|&z| quantise_depth(z)).collect();
        let mask: Vec<u8> = rendered
            .label
            .iter()
            .map(|l| if person_labels.contains(l) { 255 } else { 0 })
            .collect();
        SimFrame {
            index,
            timestamp: self.timestamp(index),
            world_from_camera: self.world_from_camera(index),
            rgb: RgbImage::from_raw(w, h, rendered.rgb).unwrap_or_else(|| RgbImage::new(w, h)),
            depth: ImageBuffer::from_raw(w, h, depth_raw).unwrap_or_else(|| ImageBuffer::new(w, h)),
            depth_metres: rendered.depth,
            dynamic_mask: GrayImage::from_raw(w, h, mask).unwrap_or_else(|| GrayImage::new(w, h)),
            instance_ids: rendered.label,
            detections,
        }
    }

    /// Writes the whole sequence to `out` (see the crate docs for the layout).
    pub fn write(&self, out: &Path) -> Result<SequenceSummary> {
        self.write_with_progress(out, &|_| {})
    }

    /// [`write`](Self::write), calling `progress(frames_done)` after each frame.
    pub fn write_with_progress(
        &self,
        out: &Path,
        progress: &dyn Fn(usize),
    ) -> Result<SequenceSummary> {
        let mut output = crate::output::SequenceOutput::create(
            out,
            self.camera(),
            self.camera().width,
            self.camera().height,
            self.options.overwrite,
        )?;
        for index in 0..self.frames {
            let frame = self.frame(index);
            output.write_frame(
                frame.timestamp,
                &frame.rgb,
                &frame.depth,
                &frame.dynamic_mask,
                frame.detections,
            )?;
            progress(index + 1);
        }
        output.write_objects(&self.world_objects(), self.options.preset.name())?;
        let root = output.finish(&self.groundtruth())?;
        Ok(SequenceSummary {
            root,
            frames: self.frames,
            trajectory: self.source.clone(),
            unreadable_posters: self.unreadable_posters,
            missing_photos: self.missing_photos.clone(),
        })
    }
}

/// Metres to raw depth units (`DEPTH_FACTOR` per metre, rounded); 0 for no surface or
/// beyond the 16-bit range.
pub fn quantise_depth(z: f32) -> u16 {
    let v = (f64::from(z) * DEPTH_FACTOR).round();
    if z > 0.0 && v >= 1.0 && v <= f64::from(u16::MAX) {
        v as u16
    } else {
        0
    }
}

/// The ORB-SLAM2 settings text for a camera (`%YAML:1.0`, TUM conventions: bf 40, ThDepth 40,
/// DepthMapFactor 5000, 30 fps, RGB order, 1000 ORB features).
pub fn orb_slam_settings(camera: &PinholeCamera) -> String {
    let s = RgbdCameraSettings {
        camera: *camera,
        ..RgbdCameraSettings::tum_freiburg3()
    };
    let d = camera.distortion;
    format!(
        "%YAML:1.0\n\n# Camera of a sequence written by sg-sim.\nCamera.fx: {}\nCamera.fy: {}\nCamera.cx: {}\nCamera.cy: {}\n\n\
         Camera.k1: {}\nCamera.k2: {}\nCamera.p1: {}\nCamera.p2: {}\nCamera.k3: {}\n\n\
         Camera.width: {}\nCamera.height: {}\n\nCamera.fps: {:.1}\nCamera.bf: {:.1}\nCamera.RGB: 1\n\nThDepth: {:.1}\nDepthMapFactor: {:.1}\n\n\
         ORBextractor.nFeatures: 1000\nORBextractor.scaleFactor: 1.2\nORBextractor.nLevels: 8\nORBextractor.iniThFAST: 20\nORBextractor.minThFAST: 7\n",
        camera.fx, camera.fy, camera.cx, camera.cy, d.k1, d.k2, d.p1, d.p2, d.k3, camera.width, camera.height, s.fps, s.bf, s.th_depth, DEPTH_FACTOR
    )
}

/// Projects the 8 corners of a world-frame box with a camera pose; returns the bounding
/// rectangle `[x0, y0, x1, y1]` of the projections (all corners must be in front).
pub fn project_box(
    object: &WorldObject,
    world_from_camera: &Isometry3<f64>,
    camera: &PinholeCamera,
) -> Option<[f64; 4]> {
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        object.rotation_xyzw[3],
        object.rotation_xyzw[0],
        object.rotation_xyzw[1],
        object.rotation_xyzw[2],
    ));
    let world_from_box = Isometry3::from_parts(Vector3::from(object.centre).into(), q);
    let camera_from_box = world_from_camera.inverse() * world_from_box;
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for i in 0..8 {
        let s = |bit: usize, k: usize| {
            if i & bit == 0 {
                -0.5 * object.size[k]
            } else {
                0.5 * object.size[k]
            }
        };
        let p = camera.project(&(camera_from_box * Point3::new(s(1, 0), s(2, 1), s(4, 2))))?;
        b = [b[0].min(p.x), b[1].min(p.y), b[2].max(p.x), b[3].max(p.y)];
    }
    Some(b)
}
