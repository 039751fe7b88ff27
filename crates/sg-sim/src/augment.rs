//! Augmentation of a real TUM sequence with moving textured people.
//!
//! People walk back and forth on the floor of the motion-capture world in front of the first
//! camera's view. Each frame is rendered through the real camera model (rays through the
//! undistorted pixel positions of the raw, distorted image) from the ground-truth pose at the
//! RGB timestamp, and composited where a person is nearer than the real depth (a real depth of
//! 0, no measurement, counts as infinitely far). Depth is composited the same way.
//!
//! People are kept out of the space the real scene occupies. The real depth of a sample of the
//! sequence's frames is back-projected into the ground-truth world, and the surface points
//! between [`OBSTACLE_MIN_HEIGHT`] and [`OBSTACLE_MAX_HEIGHT`] above the floor mark cells of a
//! floor grid as occupied; cells the camera rays crossed at a person's height are seen empty.
//! A cell is clear when it was seen empty and no occupied cell lies within
//! [`AugmentOptions::body_radius`]. Each person has a preferred line across the first view; at
//! the nearest distance (from the preferred one outwards, in steps of 0.2 m) where an end of
//! the line lies near a clear cell, the person walks back and forth between that cell and the
//! clear cell farthest from it (at most the line's length away in a straight line) that a
//! path through clear cells reaches. Without that, a person placed by distance alone would
//! stand inside the desk of fr1_xyz, its torso meeting the desk top at the same depth: a scene
//! no camera can see, and one no depth-based method can take apart.
//!
//! Assumptions: the ground truth is TUM's (camera optical frame, motion-capture world with z up)
//! and the floor is the plane `z = floor_height` of that world (0 for the TUM rooms).

use std::path::{Path, PathBuf};

use image::{GrayImage, ImageBuffer, Luma, RgbImage};
use nalgebra::{Isometry3, Translation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_dataset::{settings_for_sequence_name, AnnotatedBox, TumOptions, TumSequence};
use sg_geometry::trajectory::Trajectory;
use sg_geometry::RgbdCameraSettings;

use crate::annotate::{silhouette_box, silhouette_box_beyond_image, visibility};
use crate::error::{Result, SimError};
use crate::output::SequenceOutput;
use crate::people::{Behaviour, Person};
use crate::photo::{PhotoCache, PhotoSources};
use crate::render::{MaterialLibrary, Renderer};
use crate::sim::{SequenceSummary, TrajectorySource, FIRST_PERSON_ID, MIN_VISIBLE_PIXELS};
use crate::wardrobe::Wardrobe;

/// How to augment a sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentOptions {
    /// Number of people (at least 1).
    pub actors: usize,
    /// Seed of every random choice.
    pub seed: u64,
    /// Only the first `frames` frames (`None` = all).
    pub frames: Option<usize>,
    /// Camera settings; `None` = chosen from the directory name (freiburg1/2/3), else
    /// freiburg1.
    pub settings: Option<RgbdCameraSettings>,
    /// Height of the floor in the ground-truth world (metres, z up).
    pub floor_height: f64,
    /// Radius of the floor disc a person needs free of real surfaces (metres); 0 disables the
    /// free-space placement (every person at its preferred distance).
    pub body_radius: f64,
    /// Farthest walking line tried (metres in front of the first camera); when no line up to
    /// here has a free walk, the person walks the preferred line.
    pub max_distance: f64,
    /// Replace a sequence already in the output folder (default: refuse to).
    pub overwrite: bool,
    /// Where the photos for the people's clothes, faces and hair are read from.
    pub photos: PhotoSources,
    /// Where the people walk and how they are drawn over the real frames.
    pub placement: Placement,
}

/// Where the composited people walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Placement {
    /// On floor the real scene leaves free (see the module documentation), drawn only where
    /// they are nearer than the real surface: a scene a camera could see.
    FreeFloor,
    /// Close in front of the first camera, from `nearest` to `farthest` metres (the people
    /// spread evenly over that range), as in the TUM walking sequences: people 0.8-2.5 m
    /// away who cover a large share of the image. In a room like fr1_xyz's, whose desk is
    /// 0.8-1.2 m from the camera, such people stand in or behind the desk.
    InFront {
        /// Distance of the nearest person's walking line (metres).
        nearest: f64,
        /// Distance of the farthest person's walking line (metres).
        farthest: f64,
        /// How they are drawn over the real frames.
        compositing: Compositing,
    },
}

/// How people placed [`Placement::InFront`] are drawn over a real frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compositing {
    /// Where they are nearer than the real surface: the desk and monitors occlude a person
    /// behind them, as a camera would see it.
    DepthTest,
    /// Over everything, with their own depth, as people cut out of photographs and pasted in
    /// front of the scene: a person behind the desk is drawn over it, with a depth farther
    /// than the desk's around it (no camera sees that; depth-based methods meet it in
    /// composites).
    Paste,
}

impl Placement {
    /// People 0.8-2.5 m in front of the first camera (as in the TUM walking sequences),
    /// drawn with `compositing`.
    pub const fn in_front(compositing: Compositing) -> Self {
        Self::InFront {
            nearest: 0.8,
            farthest: 2.5,
            compositing,
        }
    }
}

/// Real surface points lower than this above the floor (the floor itself, cables, feet) do not
/// occupy the floor grid (metres).
pub const OBSTACLE_MIN_HEIGHT: f64 = 0.2;

/// Real surface points higher than this above the floor (above people's heads: shelves,
/// lamps) do not occupy the floor grid (metres).
pub const OBSTACLE_MAX_HEIGHT: f64 = 1.9;

/// Side of a floor-grid cell (metres).
const CELL: f64 = 0.05;

/// Half the side of the floor grid around the first camera (metres).
const GRID_HALF_SIDE: f64 = 8.0;

/// Surface points a cell needs to count as occupied (isolated depth noise does not).
const MIN_POINTS_PER_CELL: u32 = 10;

/// Farthest a walk's end may move from the walking line's end to a clear cell (metres).
const ENDPOINT_REACH: f64 = 0.6;

/// Shortest walk between the two ends (metres).
const MIN_WALK: f64 = 0.8;

/// Spacing of a path's waypoints (metres).
const WAYPOINT_SPACING: f64 = 0.3;

/// Step between the walking lines tried (metres).
const DISTANCE_STEP: f64 = 0.2;

/// Frames sampled for the occupancy grid.
const OCCUPANCY_SAMPLE_FRAMES: usize = 40;

/// Pixel step of the depth samples in each direction.
const OCCUPANCY_PIXEL_STEP: u32 = 4;

impl Default for AugmentOptions {
    fn default() -> Self {
        Self {
            actors: 2,
            seed: 0,
            frames: None,
            settings: None,
            floor_height: 0.0,
            body_radius: 0.2,
            max_distance: 4.0,
            overwrite: false,
            photos: PhotoSources::system(),
            placement: Placement::FreeFloor,
        }
    }
}

/// Horizontal half-width of the view per metre of distance (a TUM Kinect: 320 px / 517 px).
const VIEW_HALF_WIDTH_PER_METRE: f64 = 0.62;

/// The walk of a person placed in front of the camera, on the line through `centre` across
/// the first view (`across`: a unit floor vector) at `distance`: a walker crosses the whole
/// view and back; a stander stands inside the view, then walks out of it and back.
fn in_front_route(
    centre: Vector3<f64>,
    across: Vector3<f64>,
    distance: f64,
    stands: bool,
) -> Vec<[f64; 2]> {
    let at = |offset: f64| {
        let p = centre + across * (offset * distance * VIEW_HALF_WIDTH_PER_METRE);
        [p.x, p.y]
    };
    if stands {
        vec![at(0.25), at(2.0)]
    } else {
        vec![at(-1.4), at(1.4)]
    }
}

/// Linear/slerp interpolation of a sorted trajectory at `t`; `None` outside its time range or
/// across a gap of more than 0.1 s.
pub fn interpolate(samples: &[(f64, Isometry3<f64>)], t: f64) -> Option<Isometry3<f64>> {
    let i = samples.partition_point(|s| s.0 <= t);
    if i == 0 {
        return (samples.first()?.0 - t < 1e-6).then(|| samples[0].1);
    }
    if i >= samples.len() {
        let last = samples.last()?;
        return (t - last.0 < 1e-6).then_some(last.1);
    }
    let (ta, a) = samples[i - 1];
    let (tb, b) = samples[i];
    if tb - ta > 0.1 {
        return None;
    }
    let f = (t - ta) / (tb - ta);
    Some(Isometry3::from_parts(
        Translation3::from(a.translation.vector.lerp(&b.translation.vector, f)),
        a.rotation.slerp(&b.rotation, f),
    ))
}

/// Composites moving people into the real sequence at `source` and writes the result to `out`.
pub fn augment(source: &Path, out: &Path, options: &AugmentOptions) -> Result<SequenceSummary> {
    if options.actors == 0 {
        return Err(SimError::InvalidParameter(
            "at least one actor is needed".into(),
        ));
    }
    let bad = |reason: String| SimError::AugmentSource {
        path: source.to_path_buf(),
        reason,
    };
    if !source.is_dir() {
        return Err(bad("not a directory".into()));
    }
    let settings = options
        .settings
        .or_else(|| settings_for_sequence_name(&source.to_string_lossy()))
        .unwrap_or_else(RgbdCameraSettings::tum_freiburg1);
    let sequence = TumSequence::open_with(source, TumOptions::from_settings(&settings))?;
    let groundtruth: Trajectory = sequence.groundtruth().cloned().ok_or_else(|| {
        bad("it has no groundtruth.txt (the camera poses are needed to place people)".into())
    })?;
    let mut samples: Vec<(f64, Isometry3<f64>)> = groundtruth
        .poses
        .iter()
        .map(|p| (p.timestamp, p.pose))
        .collect();
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let pairs = sequence.frame_pairs();
    let count = options.frames.unwrap_or(pairs.len()).min(pairs.len());
    let first = (0..count)
        .find_map(|i| interpolate(&samples, pairs[i].rgb.timestamp).map(|p| (i, p)))
        .ok_or_else(|| bad("the ground truth covers none of its frames".into()))?;
    let (first_index, mocap_from_camera0) = first;
    let t0 = pairs[first_index].rgb.timestamp;

    // Actors walk across the first view, preferably 1.3-2.3 m in front of the first camera.
    let forward = mocap_from_camera0.rotation * Vector3::z();
    let forward = Vector3::new(forward.x, forward.y, 0.0)
        .try_normalize(1e-6)
        .ok_or_else(|| bad("the first camera looks straight up or down".into()))?;
    let right = forward.cross(&Vector3::z());
    let c0 = mocap_from_camera0.translation.vector;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0x0a06_3e47);
    let camera = settings.camera;
    let factor = settings.depth_map_factor;
    let in_front = match options.placement {
        Placement::FreeFloor => None,
        Placement::InFront {
            nearest,
            farthest,
            compositing,
        } => {
            if !(nearest > 0.0 && farthest >= nearest && farthest.is_finite()) {
                return Err(SimError::InvalidParameter(format!(
                    "in-front placement needs 0 < nearest <= farthest, got {nearest}..{farthest}"
                )));
            }
            Some((nearest, farthest, compositing))
        }
    };
    let occupancy = if options.body_radius > 0.0 && in_front.is_none() {
        let stride = (count / OCCUPANCY_SAMPLE_FRAMES).max(1);
        let mut grid = FloorGrid::new(c0.x, c0.y);
        for index in (0..count).step_by(stride) {
            let Some(mocap_from_camera) = interpolate(&samples, pairs[index].rgb.timestamp) else {
                continue;
            };
            let frame = sequence.load_frame(index)?;
            grid.add_depth(
                &frame.depth.raw,
                &camera,
                factor,
                &mocap_from_camera,
                options.floor_height,
            );
        }
        let clear = grid.clear_cells(options.body_radius);
        Some((grid, clear))
    } else {
        None
    };
    let mut library = MaterialLibrary::default();
    let mut photos = PhotoCache::new(options.photos.clone());
    let wardrobe = Wardrobe::load(&mut photos);
    if !photos.missing().is_empty() {
        tracing::warn!(
            "sg-sim augment: cannot read {} photo file(s), people are procedural where they are \
             used: {}",
            photos.missing().len(),
            photos
                .missing()
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let mut people = Vec::new();
    for k in 0..options.actors {
        let preferred = match in_front {
            // Spread over the range; the jitter keeps two people off the same line.
            Some((nearest, farthest, _)) => {
                let share = if options.actors > 1 {
                    k as f64 / (options.actors - 1) as f64
                } else {
                    0.5
                };
                let jitter = rng.random_range(-0.05..0.05);
                (nearest + share * (farthest - nearest) + jitter).clamp(nearest, farthest)
            }
            None => 1.3 + 0.5 * (k % 3) as f64 + rng.random_range(-0.1..0.1),
        };
        let half_width = 0.9 + 0.25 * k as f64 + rng.random_range(0.0..0.3);
        let side = if k % 2 == 0 { 1.0 } else { -1.0 };
        let line = |distance: f64| {
            let centre = c0 + forward * distance;
            let reach = right * half_width * side;
            (
                [centre.x - reach.x, centre.y - reach.y],
                [centre.x + reach.x, centre.y + reach.y],
            )
        };
        let (a, b) = line(preferred);
        // The walk: the preferred line's ends, or with the free-space placement a free walk
        // from near an end of the nearest line (from the preferred distance outwards) that has
        // one.
        let mut route = vec![a, b];
        if in_front.is_some() {
            route = in_front_route(
                c0 + forward * preferred,
                right * side,
                preferred,
                k % 2 == 1,
            );
        }
        if let Some((grid, clear)) = &occupancy {
            let mut distance = preferred;
            while distance <= options.max_distance.max(preferred) + 1e-9 {
                let (a, b) = line(distance);
                let reach = 2.0 * half_width;
                if let Some(path) = grid
                    .free_walk(clear, a, reach)
                    .or_else(|| grid.free_walk(clear, b, reach))
                {
                    route = path;
                    break;
                }
                distance += DISTANCE_STEP;
            }
        }
        let speed = rng.random_range(0.7..1.1);
        // Every second person stands still a while at the first end of its walk (long enough
        // for its features to become map points), then walks off.
        let stands = k % 2 == 1;
        let end_pauses = if stands {
            [rng.random_range(5.0..9.0), rng.random_range(0.3..1.5)]
        } else {
            [rng.random_range(0.3..1.5), rng.random_range(0.3..1.5)]
        };
        // Back and forth along the route (the walk's polyline is closed): out through every
        // waypoint, back through the inner ones; pauses at the two ends only.
        let mut waypoints = route.clone();
        waypoints.extend(
            route
                .iter()
                .rev()
                .skip(1)
                .take(route.len().saturating_sub(2)),
        );
        let mut pauses = vec![0.0; waypoints.len()];
        pauses[0] = end_pauses[0];
        pauses[route.len() - 1] = end_pauses[1];
        let behaviour = Behaviour::Walk {
            waypoints,
            speed,
            pauses,
            // Standing people are in their stand at the sequence's start (the walk's last phase is
            // the pause at its first waypoint).
            start_offset: if stands {
                -end_pauses[0]
            } else {
                rng.random_range(0.0..4.0)
            },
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
    let renderer = Renderer::new(camera);
    let mut output =
        SequenceOutput::create(out, &camera, camera.width, camera.height, options.overwrite)?;
    let mut written = 0;
    for (index, pair) in pairs.iter().enumerate().take(count) {
        let Some(mocap_from_camera) = interpolate(&samples, pair.rgb.timestamp) else {
            continue;
        };
        let frame = sequence.load_frame(index)?;
        let t = pair.rgb.timestamp - t0;
        let mut primitives = Vec::new();
        for person in &people {
            for mut p in person.primitives(t) {
                p.centre.z += options.floor_height as f32;
                primitives.push(p);
            }
        }
        let mut rendered = renderer.render(&primitives, &library, &mocap_from_camera);
        let (w, h) = (frame.rgb.width(), frame.rgb.height());
        if (w as usize, h as usize) != (rendered.width, rendered.height) {
            return Err(bad(format!(
                "frame {} is {w}x{h} but the camera is {}x{}",
                pair.rgb.path.display(),
                camera.width,
                camera.height
            )));
        }
        let mut rgb: RgbImage = frame.rgb.clone();
        let mut depth: ImageBuffer<Luma<u16>, Vec<u16>> = frame.depth.raw.clone();
        let mut mask = GrayImage::new(w, h);
        for i in 0..rendered.label.len() {
            if rendered.empty[i] {
                rendered.label[i] = 0;
                continue;
            }
            let real = depth.as_raw()[i];
            let person_raw = (f64::from(rendered.depth[i]) * factor).round();
            let person_raw = if person_raw >= 1.0 && person_raw <= f64::from(u16::MAX) {
                person_raw as u16
            } else {
                0
            };
            let real_metres = f64::from(real) / factor;
            let pasted = matches!(in_front, Some((_, _, Compositing::Paste))) && person_raw > 0;
            if pasted || real == 0 || f64::from(rendered.depth[i]) < real_metres {
                let (x, y) = ((i % w as usize) as u32, (i / w as usize) as u32);
                rgb.put_pixel(
                    x,
                    y,
                    image::Rgb([
                        rendered.rgb[3 * i],
                        rendered.rgb[3 * i + 1],
                        rendered.rgb[3 * i + 2],
                    ]),
                );
                depth.put_pixel(x, y, Luma([person_raw]));
                mask.put_pixel(x, y, Luma([255]));
            } else {
                rendered.label[i] = 0;
            }
        }
        let camera_from_mocap = mocap_from_camera.inverse();
        let mut detections = Vec::new();
        for person in &people {
            let label = u16::try_from(person.instance_id).unwrap_or(u16::MAX);
            let visible_pixels = rendered.label.iter().filter(|&&l| l == label).count();
            if visible_pixels < MIN_VISIBLE_PIXELS {
                continue;
            }
            let parts: Vec<_> = primitives.iter().filter(|p| p.label == label).collect();
            let Some(b) = silhouette_box(&parts, &camera, &camera_from_mocap) else {
                continue;
            };
            let whole =
                silhouette_box_beyond_image(&parts, &camera, &camera_from_mocap).unwrap_or(b);
            let (total, visible) = visibility(
                &parts,
                label,
                &rendered,
                &camera,
                &mocap_from_camera,
                &whole,
            );
            detections.push(AnnotatedBox {
                class: "person".into(),
                score: 1.0,
                x: b[0],
                y: b[1],
                w: b[2] - b[0],
                h: b[3] - b[1],
                instance_id: Some(person.instance_id),
                visible_fraction: Some(if total > 0 {
                    (visible as f64 / total as f64).min(1.0)
                } else {
                    0.0
                }),
            });
        }
        output.write_frame(pair.rgb.timestamp, &rgb, &depth, &mask, detections)?;
        written += 1;
    }
    // A real sequence's static objects are unknown: the list is empty (the people are in the
    // annotations and masks).
    let name = source
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    output.write_objects(&[], &format!("{name} augmented"))?;
    let root: PathBuf = output.finish(&groundtruth)?;
    Ok(SequenceSummary {
        root,
        frames: written,
        trajectory: TrajectorySource::Replayed(source.join("groundtruth.txt")),
        unreadable_posters: 0,
        missing_photos: Vec::new(),
    })
}

/// Floor cells (of [`CELL`] metres, around the first camera) occupied by real surfaces between
/// [`OBSTACLE_MIN_HEIGHT`] and [`OBSTACLE_MAX_HEIGHT`] above the floor.
struct FloorGrid {
    origin: [f64; 2],
    side: usize,
    /// Surface points per cell.
    points: Vec<u32>,
    /// Per cell: true when a camera ray crossed it at a person's height on its way to a
    /// surface (the cell was seen empty at least once).
    seen_free: Vec<bool>,
}

impl FloorGrid {
    fn new(centre_x: f64, centre_y: f64) -> Self {
        let side = (2.0 * GRID_HALF_SIDE / CELL).ceil() as usize;
        Self {
            origin: [centre_x - GRID_HALF_SIDE, centre_y - GRID_HALF_SIDE],
            side,
            points: vec![0; side * side],
            seen_free: vec![false; side * side],
        }
    }

    fn cell(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let (i, j) = (
            ((x - self.origin[0]) / CELL).floor(),
            ((y - self.origin[1]) / CELL).floor(),
        );
        let side = self.side as f64;
        (i >= 0.0 && j >= 0.0 && i < side && j < side).then_some((i as usize, j as usize))
    }

    /// Adds every [`OCCUPANCY_PIXEL_STEP`]-th pixel's surface point of a raw depth image
    /// (0 = no measurement) seen from `mocap_from_camera`.
    fn add_depth(
        &mut self,
        depth: &ImageBuffer<Luma<u16>, Vec<u16>>,
        camera: &sg_geometry::PinholeCamera,
        factor: f64,
        mocap_from_camera: &Isometry3<f64>,
        floor_height: f64,
    ) {
        for y in (0..depth.height()).step_by(OCCUPANCY_PIXEL_STEP as usize) {
            for x in (0..depth.width()).step_by(OCCUPANCY_PIXEL_STEP as usize) {
                let raw = depth.get_pixel(x, y).0[0];
                if raw == 0 {
                    continue;
                }
                let pixel = nalgebra::Point2::new(f64::from(x), f64::from(y));
                let world =
                    mocap_from_camera * camera.back_project(&pixel, f64::from(raw) / factor);
                // The ray up to the surface (less a cell) crossed empty space.
                let origin = mocap_from_camera.translation.vector;
                let ray = world.coords - origin;
                let steps = (ray.norm() / (0.5 * CELL)).floor() as usize;
                for s in 0..steps.saturating_sub(2) {
                    let p = origin + ray * (s as f64 / steps as f64);
                    let h = p.z - floor_height;
                    if (OBSTACLE_MIN_HEIGHT..=OBSTACLE_MAX_HEIGHT).contains(&h) {
                        if let Some((i, j)) = self.cell(p.x, p.y) {
                            self.seen_free[j * self.side + i] = true;
                        }
                    }
                }
                let height = world.z - floor_height;
                if !(OBSTACLE_MIN_HEIGHT..=OBSTACLE_MAX_HEIGHT).contains(&height) {
                    continue;
                }
                if let Some((i, j)) = self.cell(world.x, world.y) {
                    self.points[j * self.side + i] += 1;
                }
            }
        }
    }

    /// Per cell: seen empty ([`seen_free`](Self::seen_free)) and no occupied cell within
    /// `radius` of its centre (a person of that radius can stand there).
    fn clear_cells(&self, radius: f64) -> Vec<bool> {
        let r = (radius / CELL).ceil() as i64;
        let side = self.side as i64;
        let mut clear: Vec<bool> = self.seen_free.clone();
        for j in 0..side {
            for i in 0..side {
                if self.points[(j * side + i) as usize] < MIN_POINTS_PER_CELL {
                    continue;
                }
                for dj in -r..=r {
                    for di in -r..=r {
                        let (x, y) = (i + di, j + dj);
                        if x < 0 || y < 0 || x >= side || y >= side {
                            continue;
                        }
                        if ((di * di + dj * dj) as f64).sqrt() * CELL <= radius {
                            clear[(y * side + x) as usize] = false;
                        }
                    }
                }
            }
        }
        clear
    }

    /// The clear cell nearest to `(x, y)` within [`ENDPOINT_REACH`], if any.
    fn nearest_clear(&self, clear: &[bool], x: f64, y: f64) -> Option<(usize, usize)> {
        let r = (ENDPOINT_REACH / CELL).ceil() as i64;
        let (ci, cj) = self.cell(x, y)?;
        let mut best: Option<(i64, (usize, usize))> = None;
        for dj in -r..=r {
            for di in -r..=r {
                let (i, j) = (ci as i64 + di, cj as i64 + dj);
                if i < 0 || j < 0 || i >= self.side as i64 || j >= self.side as i64 {
                    continue;
                }
                let d = di * di + dj * dj;
                if d > r * r || !clear[j as usize * self.side + i as usize] {
                    continue;
                }
                if best.is_none_or(|(b, _)| d < b) {
                    best = Some((d, (i as usize, j as usize)));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// A walk through clear cells (8-connected, shortest paths) from the clear cell nearest to
    /// `start` (within [`ENDPOINT_REACH`]) to the reachable clear cell farthest from it in a
    /// straight line, at most `reach` away; as waypoints about [`WAYPOINT_SPACING`] apart.
    /// `None` when `start` has no clear cell near it or no reachable cell lies [`MIN_WALK`]
    /// away.
    fn free_walk(&self, clear: &[bool], start: [f64; 2], reach: f64) -> Option<Vec<[f64; 2]>> {
        let first = self.nearest_clear(clear, start[0], start[1])?;
        let first = (first.0 as i64, first.1 as i64);
        let side = self.side as i64;
        let limit = (reach / CELL).powi(2);
        // Costs in tenths of a cell: 10 straight, 14 diagonal; only cells within `reach`.
        let parents = pathfinding::prelude::dijkstra_all(&first, |&(i, j)| {
            let mut next = Vec::with_capacity(8);
            for (di, dj) in [
                (1, 0),
                (-1, 0),
                (0, 1),
                (0, -1),
                (1, 1),
                (1, -1),
                (-1, 1),
                (-1, -1),
            ] {
                let (x, y) = (i + di, j + dj);
                let (ox, oy) = ((x - first.0) as f64, (y - first.1) as f64);
                if x >= 0
                    && y >= 0
                    && x < side
                    && y < side
                    && clear[(y * side + x) as usize]
                    && ox * ox + oy * oy <= limit
                {
                    next.push(((x, y), if di != 0 && dj != 0 { 14u32 } else { 10 }));
                }
            }
            next
        });
        let straight = |c: &(i64, i64)| ((c.0 - first.0).pow(2) + (c.1 - first.1).pow(2)) as f64;
        // Farthest cell; ties broken by the cell itself, so the choice is deterministic.
        let goal = *parents
            .keys()
            .max_by(|a, b| straight(a).total_cmp(&straight(b)).then(a.cmp(b)))?;
        if straight(&goal).sqrt() * CELL < MIN_WALK {
            return None;
        }
        let path = pathfinding::prelude::build_path(&goal, &parents);
        let centre = |c: &(i64, i64)| {
            [
                self.origin[0] + (c.0 as f64 + 0.5) * CELL,
                self.origin[1] + (c.1 as f64 + 0.5) * CELL,
            ]
        };
        let every = (WAYPOINT_SPACING / CELL).round().max(1.0) as usize;
        let mut waypoints: Vec<[f64; 2]> = path.iter().step_by(every).map(centre).collect();
        let last = centre(&goal);
        if waypoints.last() != Some(&last) {
            waypoints.push(last);
        }
        Some(waypoints)
    }
}
