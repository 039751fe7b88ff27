//! "Go to the chair" from a run directory: read `map.yaml` (+ its PGM) and `objects.json`, plan
//! to the object, optionally drive the plan on the simulated base, and plot it. This is the
//! library side of `sg-slam goto`.
//!
//! The objects are placed on the grid with the map's `grid_from_world` key when present, else
//! with [`GridPlane::XZ`] (sg-slam's grids: world x and z, height -y). The default start is the
//! first camera's pose ([`first_camera_pose`]). Unknown cells count as obstacles, and the first
//! camera's own surroundings are usually unknown (depth is only measured from 0.5 m on), so a
//! start inside an inflated obstacle is moved to the nearest free cell within
//! [`GotoOptions::snap_start`]; the report says so ([`GotoReport::start_snapped_from`]).
//!
//! Unknown cells follow [`UnknownPolicy`] (as move_base's `allow_unknown`): by default a plan
//! through known free cells is tried first and, when none reaches the object, one that may
//! cross unknown cells; the report gives the share of the path's cells that are unknown
//! ([`GotoReport::unknown_share`]), which a robot replans as the map grows.

use std::path::PathBuf;

use nalgebra::Vector2;
use parry2d_f64::shape::Cuboid;

use crate::base::Base;
use crate::grid::{
    FootprintChecker, GridExt, InflatedGrid, InflationConfig, ObstacleRule, OccupancyGrid2D,
};
use crate::kinematics::{wrap_angle, Pose2};
use crate::mapio::{read_map_with_frame, read_objects, GridPlane, MapError};
use crate::nav::{
    follow_path, nearest_free_cell, plan_to_object, DriveConfig, FollowerConfig, GoalQuery,
    NavPlan, PathFollower, PlanError, PlannerConfig,
};
use crate::plot::{plot_plan, PlotError, PlotLayers};
use crate::sim::{SimConfig, SimError, SimulatedBase};

/// Errors of [`goto`].
#[derive(Debug, thiserror::Error)]
pub enum GotoError {
    /// Reading the maps failed.
    #[error(transparent)]
    Map(#[from] MapError),
    /// Planning failed (including the normal [`PlanError::NoPath`]).
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// Writing the plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// The simulated base failed.
    #[error("simulated base: {0}")]
    Sim(#[from] SimError),
    /// An option is invalid.
    #[error("invalid option: {0}")]
    Option(String),
}

/// Simulation settings of [`GotoOptions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Seed of the slip and noise.
    pub seed: u64,
    /// Largest wheel slip fraction.
    pub slip: f64,
    /// Wheel speed noise, rad/s.
    pub noise: f64,
}

/// How unknown cells are planned through.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UnknownPolicy {
    /// Unknown cells are obstacles.
    Obstacle,
    /// Unknown cells are free (move_base's `allow_unknown`).
    Free,
    /// Known free cells only when that reaches the object, else unknown cells are free.
    #[default]
    Fallback,
}

/// What [`goto`] does.
#[derive(Debug, Clone, PartialEq)]
pub struct GotoOptions {
    /// Run directory with `map.yaml` and `objects.json`.
    pub run_dir: PathBuf,
    /// Class name or object id.
    pub object: String,
    /// Start pose in the grid frame; `None`: the first camera's pose (the world origin, facing
    /// world +z, projected with the grid plane).
    pub start: Option<Pose2>,
    /// When the start is inside an inflated obstacle (as the first camera is when its
    /// surroundings were never observed, unknown counting as obstacle), start instead from the
    /// nearest free cell at most this far away, metres (0: never move the start).
    pub snap_start: f64,
    /// Standoff from the object's circumscribed circle, metres.
    pub standoff: f64,
    /// Robot footprint, length (along body x) and width, metres.
    pub footprint: [f64; 2],
    /// How object centres map to the grid; `None`: the map's `grid_from_world` key when present,
    /// else [`GridPlane::XZ`].
    pub plane: Option<GridPlane>,
    /// Drive the plan on the simulated base.
    pub sim: Option<SimOptions>,
    /// Plot file (`.png` or `.svg`), if any.
    pub plot: Option<PathBuf>,
    /// How unknown cells are planned through.
    pub unknown: UnknownPolicy,
    /// When no cell at `standoff` is free, the standoff may grow by up to this much, metres.
    pub max_extra_standoff: f64,
}

/// Result of driving the plan on the simulated base.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutcome {
    /// The follower reported arrival.
    pub arrived: bool,
    /// Simulated time, seconds.
    pub time: f64,
    /// Distance from the true final pose to the goal, metres.
    pub position_error: f64,
    /// Heading error at the end, radians.
    pub heading_error: f64,
    /// Distance between odometry and true pose at the end, metres.
    pub odometry_drift: f64,
    /// Trajectory poses whose footprint overlaps an occupied cell.
    pub colliding_poses: usize,
    /// The true trajectory.
    pub trajectory: Vec<Pose2>,
}

/// What [`goto`] found.
#[derive(Debug, Clone)]
pub struct GotoReport {
    /// The map read.
    pub grid: OccupancyGrid2D,
    /// Confirmed objects in `objects.json` (the navigation goals).
    pub object_count: usize,
    /// Objects in `objects.json` that are not confirmed (ignored).
    pub unconfirmed_objects: usize,
    /// Inflation radius used, metres.
    pub inflation_radius: f64,
    /// The start pose used.
    pub start: Pose2,
    /// The requested start, when it was blocked and the start was moved to the nearest free
    /// cell (see [`GotoOptions::snap_start`]).
    pub start_snapped_from: Option<Pose2>,
    /// The plan.
    pub plan: NavPlan,
    /// Whether the plan may cross unknown cells.
    pub unknown_allowed: bool,
    /// Fraction of the plan's A* cells that are unknown in the map (0 when they are all known).
    pub unknown_share: f64,
    /// The standoff of the plan (wider than [`GotoOptions::standoff`] when no cell at that
    /// standoff was free).
    pub standoff: f64,
    /// The simulation result, when asked for.
    pub sim: Option<SimOutcome>,
}

/// The first camera's pose on the grid: the world origin, heading along world +z (the camera's
/// optical axis), both projected with `plane` (heading 0 when +z is vertical in the grid).
pub fn first_camera_pose(plane: GridPlane) -> Pose2 {
    let [x, y] = plane.project([0.0, 0.0, 0.0]);
    let [fx, fy] = plane.project([0.0, 0.0, 1.0]);
    let (dx, dy) = (fx - x, fy - y);
    let theta = if dx.hypot(dy) > 1e-9 {
        dy.atan2(dx)
    } else {
        0.0
    };
    Pose2::new(x, y, theta)
}

/// Reads the run directory, plans, optionally simulates and plots (see the module docs).
pub fn goto(options: &GotoOptions) -> Result<GotoReport, GotoError> {
    let [length, width] = options.footprint;
    if !(length.is_finite() && width.is_finite() && length > 0.0 && width > 0.0) {
        return Err(GotoError::Option(format!(
            "footprint {length} x {width} must be positive"
        )));
    }
    if !(options.standoff.is_finite() && options.standoff >= 0.0) {
        return Err(GotoError::Option(format!(
            "standoff {} must be non-negative",
            options.standoff
        )));
    }
    if !(options.max_extra_standoff.is_finite() && options.max_extra_standoff >= 0.0) {
        return Err(GotoError::Option(format!(
            "max extra standoff {} must be non-negative",
            options.max_extra_standoff
        )));
    }
    let (grid, frame) = read_map_with_frame(&options.run_dir.join("map.yaml"))?;
    let plane = options
        .plane
        .unwrap_or_else(|| frame.map_or(GridPlane::XZ, GridPlane::Transform));
    let run_objects = read_objects(&options.run_dir.join("objects.json"), plane)?;
    let objects = run_objects.goals;
    let footprint = Cuboid::new(Vector2::new(length / 2.0, width / 2.0));
    let planner = PlannerConfig {
        standoff: options.standoff,
    };
    let query = GoalQuery::parse(&options.object);
    let requested = options.start.unwrap_or_else(|| first_camera_pose(plane));
    let attempts: &[bool] = match options.unknown {
        UnknownPolicy::Obstacle => &[false],
        UnknownPolicy::Free => &[true],
        UnknownPolicy::Fallback => &[false, true],
    };
    let mut outcome = None;
    let mut standoff_used = options.standoff;
    for (k, &unknown_allowed) in attempts.iter().enumerate() {
        let inflated = InflatedGrid::new(
            &grid,
            &footprint,
            InflationConfig {
                rule: ObstacleRule {
                    unknown_is_obstacle: !unknown_allowed,
                    ..ObstacleRule::default()
                },
                ..InflationConfig::default()
            },
        );
        let (start, start_snapped_from) = snapped_start(&inflated, requested, options.snap_start);
        match plan_with_wider_standoff(&inflated, start, &objects, &query, &planner, options) {
            Ok((plan, standoff)) => {
                standoff_used = standoff;
                outcome = Some((inflated, start, start_snapped_from, plan, unknown_allowed));
                break;
            }
            Err(PlanError::NoPath { .. } | PlanError::StartBlocked { .. })
                if k + 1 < attempts.len() => {}
            Err(e) => return Err(e.into()),
        }
    }
    let Some((inflated, start, start_snapped_from, plan, unknown_allowed)) = outcome else {
        return Err(GotoError::Option("no planning attempt".into()));
    };
    let unknown_cells = plan
        .cells
        .iter()
        .filter(|&&(ix, iy)| grid.value(ix, iy).is_none_or(|v| v < 0))
        .count();
    let unknown_share = unknown_cells as f64 / plan.cells.len().max(1) as f64;
    let sim = match options.sim {
        None => None,
        Some(sim) => {
            let config = SimConfig {
                start,
                ..SimConfig::with_disturbances(sim.slip, sim.noise)
            };
            let mut base = SimulatedBase::new(config, sim.seed);
            let mut follower = PathFollower::new(&plan.path, plan.goal, FollowerConfig::default());
            let drive = DriveConfig::default();
            let report = follow_path(
                &mut base,
                &mut follower,
                &drive,
                |b| Ok(b.true_pose()),
                |b, dt| b.advance(dt),
            )?;
            let end = base.true_pose();
            let odometry = base.odometry()?;
            let checker = FootprintChecker::new(
                &grid,
                &footprint,
                ObstacleRule {
                    unknown_is_obstacle: false,
                    ..ObstacleRule::default()
                },
            );
            Some(SimOutcome {
                arrived: report.arrived,
                time: base.time(),
                position_error: end.distance(&plan.goal),
                heading_error: wrap_angle(end.theta - plan.goal.theta),
                odometry_drift: odometry.pose.distance(&end),
                colliding_poses: report
                    .trajectory
                    .iter()
                    .filter(|p| checker.collides(p))
                    .count(),
                trajectory: report.trajectory,
            })
        }
    };
    if let Some(path) = &options.plot {
        plot_plan(
            path,
            &grid,
            PlotLayers {
                inflated: Some(&inflated),
                plan: Some(&plan),
                trajectory: sim.as_ref().map(|s| s.trajectory.as_slice()),
            },
            900,
        )?;
    }
    Ok(GotoReport {
        grid,
        object_count: objects.len(),
        unconfirmed_objects: run_objects.unconfirmed,
        inflation_radius: inflated.radius,
        start,
        start_snapped_from,
        plan,
        unknown_allowed,
        unknown_share,
        standoff: standoff_used,
        sim,
    })
}

/// [`plan_to_object`] at the requested standoff, and when no standoff cell of any matching
/// object is free (an object standing on a desk, whose ring lies on the desk), at standoffs
/// widened by a grid cell at a time up to [`GotoOptions::max_extra_standoff`]: the nearest
/// free approach. Returns the plan and the standoff used.
fn plan_with_wider_standoff(
    inflated: &InflatedGrid,
    start: Pose2,
    objects: &[crate::nav::NavGoalObject],
    query: &GoalQuery,
    planner: &PlannerConfig,
    options: &GotoOptions,
) -> Result<(NavPlan, f64), PlanError> {
    let first = plan_to_object(inflated, start, objects, query, planner);
    let no_free_ring = |e: &PlanError| match e {
        PlanError::NoPath { reasons, .. } => reasons
            .iter()
            .all(|(_, r)| *r == crate::nav::NoPathReason::NoFreeStandoff),
        _ => false,
    };
    let error = match first {
        Ok(plan) => return Ok((plan, planner.standoff)),
        Err(e) if no_free_ring(&e) => e,
        Err(e) => return Err(e),
    };
    let steps = (options.max_extra_standoff / inflated.resolution).floor() as usize;
    for k in 1..=steps {
        let standoff = planner.standoff + k as f64 * inflated.resolution;
        let wider = PlannerConfig { standoff };
        match plan_to_object(inflated, start, objects, query, &wider) {
            Ok(plan) => return Ok((plan, standoff)),
            Err(e) if no_free_ring(&e) => {}
            Err(e) => return Err(e),
        }
    }
    Err(error)
}

/// The start: `requested` when it is free in `inflated`, else the nearest free cell within
/// `snap` metres (with the requested pose), else `requested` (the planner reports it blocked).
fn snapped_start(inflated: &InflatedGrid, requested: Pose2, snap: f64) -> (Pose2, Option<Pose2>) {
    if inflated.is_free_at(requested.x, requested.y) {
        return (requested, None);
    }
    match nearest_free_cell(inflated, requested.x, requested.y, snap) {
        Some(((ix, iy), _)) => {
            let (x, y) = inflated.cell_centre(ix, iy);
            (Pose2::new(x, y, requested.theta), Some(requested))
        }
        None => (requested, None),
    }
}
