//! Navigation to a semantic object: goal selection at a standoff, A* planning, line-of-sight
//! smoothing and a holonomic path follower that drives any [`Base`].
//!
//! # Goal poses
//!
//! An object with 2D size `(sx, sy)` centred at `c` is approached to the *standoff ring*: the
//! robot's centre at distance `R = hypot(sx, sy) / 2 + standoff` from `c` (the object's
//! circumscribed circle plus the standoff), facing `c`. The candidate goals are the free cells of
//! the inflated grid whose centres lie within `0.75 resolution` of that ring (a band of cells that
//! is closed under 8-connectivity). The chosen goal is the candidate with the cheapest path from
//! the start, found by one A* search with every candidate as a target and the distance to the
//! ring as the (admissible) heuristic. When the query matches several objects (a class name),
//! the object with the cheapest path wins.
//!
//! # Search
//!
//! A* runs on the inflated grid's cells, 8-connected, with integer costs 1000 per straight step
//! and 1414 per diagonal step, diagonal steps only when both side cells are free (no corner
//! cutting), and the octile heuristic (exact on an empty grid, so consistent): [`GridAstar`],
//! checked and benchmarked against the `pathfinding` crate's `astar`
//! ([`astar_cells_pathfinding`]).

pub use crate::astar::{octile, Cell, GridAstar, DIAGONAL_COST, STRAIGHT_COST};
use crate::base::Base;
use crate::grid::InflatedGrid;
use crate::kinematics::{wrap_angle, Pose2, Twist};

/// An object the robot can be sent to (from the semantic map, projected to the grid plane).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NavGoalObject {
    /// Object id (unique in its map).
    pub id: u64,
    /// Class name ("chair").
    pub class: String,
    /// Centre in the grid's world frame, metres.
    pub centre_xy: [f64; 2],
    /// Axis-aligned size in the grid plane, metres.
    pub size_xy: [f64; 2],
}

impl NavGoalObject {
    /// Radius of the object's circumscribed circle in the grid plane.
    pub fn radius(&self) -> f64 {
        0.5 * self.size_xy[0].abs().hypot(self.size_xy[1].abs())
    }
}

/// Which object to go to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GoalQuery {
    /// Any object of this class (case-insensitive); the one with the cheapest path wins.
    Class(String),
    /// The object with this id.
    Id(u64),
}

impl GoalQuery {
    /// `"7"` becomes an id, anything else a class name.
    pub fn parse(text: &str) -> Self {
        match text.trim().parse::<u64>() {
            Ok(id) => GoalQuery::Id(id),
            Err(_) => GoalQuery::Class(text.trim().to_string()),
        }
    }

    /// Whether `object` matches.
    pub fn matches(&self, object: &NavGoalObject) -> bool {
        match self {
            GoalQuery::Class(class) => object.class.eq_ignore_ascii_case(class),
            GoalQuery::Id(id) => object.id == *id,
        }
    }
}

impl std::fmt::Display for GoalQuery {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GoalQuery::Class(class) => write!(f, "class \"{class}\""),
            GoalQuery::Id(id) => write!(f, "object id {id}"),
        }
    }
}

/// Why no path exists.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoPathReason {
    /// Every cell of the standoff ring is blocked (or off the grid).
    NoFreeStandoff,
    /// Free standoff cells exist, but none is connected to the start.
    Unreachable,
}

impl NoPathReason {
    /// Why, in words a user can act on.
    pub fn explain(self) -> &'static str {
        match self {
            NoPathReason::NoFreeStandoff => {
                "no cell around the object at the standoff is free for the footprint: the \
                 gaps next to it are too small, or it stands in an obstacle or off the map"
            }
            NoPathReason::Unreachable => {
                "free cells around the object exist, but obstacles enclose them: none \
                 connects to the start"
            }
        }
    }
}

/// Planning failures. [`PlanError::NoPath`] is the normal "cannot get there" answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// No object matches the query.
    #[error("no object matches {0}")]
    ObjectNotFound(String),
    /// The start is inside an inflated obstacle or off the grid.
    #[error("start ({x:.3}, {y:.3}) is inside an inflated obstacle or off the grid")]
    StartBlocked {
        /// Start x.
        x: f64,
        /// Start y.
        y: f64,
    },
    /// No matching object can be reached.
    #[error("no path to {query}: {reasons:?}")]
    NoPath {
        /// The query.
        query: String,
        /// For each matching object: its id and why it cannot be reached.
        reasons: Vec<(u64, NoPathReason)>,
    },
}

/// Parameters of [`plan_to_object`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerConfig {
    /// Distance from the object's circumscribed circle to the robot's centre at the goal, metres.
    pub standoff: f64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self { standoff: 0.5 }
    }
}

/// A plan to an object.
#[derive(Debug, Clone, PartialEq)]
pub struct NavPlan {
    /// The object chosen.
    pub object: NavGoalObject,
    /// The goal pose: on the standoff ring, facing the object's centre.
    pub goal: Pose2,
    /// The A* path as grid cells, start cell first, goal cell last.
    pub cells: Vec<(i64, i64)>,
    /// The A* path in world coordinates: the start position, then the centres of the following
    /// cells.
    pub raw_path: Vec<(f64, f64)>,
    /// The smoothed path (line-of-sight shortcuts of `raw_path` on the inflated grid).
    pub path: Vec<(f64, f64)>,
    /// A* cost in metres (sum of cell steps).
    pub cost: f64,
}

impl NavPlan {
    /// Length of the smoothed path, metres.
    pub fn length(&self) -> f64 {
        polyline_length(&self.path)
    }
}

/// Length of a polyline.
pub fn polyline_length(points: &[(f64, f64)]) -> f64 {
    points
        .windows(2)
        .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
        .sum()
}

/// The 8 neighbours of `(ix, iy)` that can be stepped to, with their step costs.
fn neighbours(
    grid: &InflatedGrid,
    ix: i64,
    iy: i64,
) -> impl Iterator<Item = ((i64, i64), u64)> + '_ {
    const STEPS: [(i64, i64); 8] = [
        (1, 0),
        (-1, 0),
        (0, 1),
        (0, -1),
        (1, 1),
        (1, -1),
        (-1, 1),
        (-1, -1),
    ];
    STEPS.iter().filter_map(move |&(dx, dy)| {
        let (nx, ny) = (ix + dx, iy + dy);
        if !grid.is_free(nx, ny) {
            return None;
        }
        if dx != 0 && dy != 0 {
            if grid.is_free(ix + dx, iy) && grid.is_free(ix, iy + dy) {
                Some(((nx, ny), DIAGONAL_COST))
            } else {
                None
            }
        } else {
            Some(((nx, ny), STRAIGHT_COST))
        }
    })
}

/// Steps from the cell at row-major `index`: up to 8 neighbours with their costs, in a fixed
/// array (no allocation) with the number of valid entries.
fn neighbour_indices(grid: &InflatedGrid, index: u32) -> impl Iterator<Item = (u32, u64)> {
    let w = grid.width as i64;
    let (x, y) = (i64::from(index) % w, i64::from(index) / w);
    let id = |x: i64, y: i64| (y * w + x) as u32;
    let east = grid.is_free(x + 1, y);
    let west = grid.is_free(x - 1, y);
    let north = grid.is_free(x, y + 1);
    let south = grid.is_free(x, y - 1);
    let mut out = [(0u32, 0u64); 8];
    let mut n = 0;
    let mut push = |ok: bool, cell: u32, cost: u64| {
        if ok {
            out[n] = (cell, cost);
            n += 1;
        }
    };
    push(east, id(x + 1, y), STRAIGHT_COST);
    push(west, id(x - 1, y), STRAIGHT_COST);
    push(north, id(x, y + 1), STRAIGHT_COST);
    push(south, id(x, y - 1), STRAIGHT_COST);
    push(
        east && north && grid.is_free(x + 1, y + 1),
        id(x + 1, y + 1),
        DIAGONAL_COST,
    );
    push(
        east && south && grid.is_free(x + 1, y - 1),
        id(x + 1, y - 1),
        DIAGONAL_COST,
    );
    push(
        west && north && grid.is_free(x - 1, y + 1),
        id(x - 1, y + 1),
        DIAGONAL_COST,
    );
    push(
        west && south && grid.is_free(x - 1, y - 1),
        id(x - 1, y - 1),
        DIAGONAL_COST,
    );
    out.into_iter().take(n)
}

/// A* between two cells of the inflated grid ([`GridAstar`], octile heuristic). Returns the
/// cells (start first) and the cost in cost units, or `None` when an end is blocked or the goal
/// is unreachable. Plans repeatedly on one grid should keep a [`GridAstar`] instead.
pub fn astar_cells(grid: &InflatedGrid, start: Cell, goal: Cell) -> Option<(Vec<Cell>, u64)> {
    GridAstar::new(grid).path(start, goal)
}

/// The same search done by the `pathfinding` crate's `astar` (same moves, costs and heuristic):
/// the reference [`GridAstar`] is checked and benchmarked against.
pub fn astar_cells_pathfinding(
    grid: &InflatedGrid,
    start: Cell,
    goal: Cell,
) -> Option<(Vec<Cell>, u64)> {
    if !grid.is_free(start.0, start.1) || !grid.is_free(goal.0, goal.1) {
        return None;
    }
    let w = grid.width as i64;
    let to_index = |(x, y): Cell| (y * w + x) as u32;
    let to_cell = |i: u32| (i64::from(i) % w, i64::from(i) / w);
    let target = to_index(goal);
    let (indices, cost) = pathfinding::directed::astar::astar(
        &to_index(start),
        |&i| neighbour_indices(grid, i),
        |&i| octile(to_cell(i), goal),
        |&i| i == target,
    )?;
    Some((indices.into_iter().map(to_cell).collect(), cost))
}

/// Cells reachable from `start` through free cells of `grid` (flood fill; steps as in A*).
/// Row-major flags; all false when the start is blocked.
pub fn reachable_cells(grid: &InflatedGrid, start: (i64, i64)) -> Vec<bool> {
    let mut seen = vec![false; grid.width * grid.height];
    if !grid.is_free(start.0, start.1) {
        return seen;
    }
    let index = |(x, y): (i64, i64)| y as usize * grid.width + x as usize;
    let mut stack = vec![start];
    seen[index(start)] = true;
    while let Some((x, y)) = stack.pop() {
        for (next, _) in neighbours(grid, x, y) {
            if !seen[index(next)] {
                seen[index(next)] = true;
                stack.push(next);
            }
        }
    }
    seen
}

/// Free cells of the standoff ring of `object` (see the module docs).
pub fn standoff_cells(
    grid: &InflatedGrid,
    object: &NavGoalObject,
    standoff: f64,
) -> Vec<(i64, i64)> {
    let ring = object.radius() + standoff;
    let tolerance = 0.75 * grid.resolution;
    let [cx, cy] = object.centre_xy;
    let (ax, ay) = grid.world_to_cell(cx - ring - tolerance, cy - ring - tolerance);
    let (bx, by) = grid.world_to_cell(cx + ring + tolerance, cy + ring + tolerance);
    let mut cells = Vec::new();
    for iy in ay.max(0)..=by.min(grid.height as i64 - 1) {
        for ix in ax.max(0)..=bx.min(grid.width as i64 - 1) {
            let (x, y) = grid.cell_centre(ix, iy);
            if ((x - cx).hypot(y - cy) - ring).abs() <= tolerance && grid.is_free(ix, iy) {
                cells.push((ix, iy));
            }
        }
    }
    cells
}

/// The free cell of `grid` whose centre is nearest to `(x, y)` and at most `max_distance`
/// away, with that distance (ties: the lowest row, then column).
pub fn nearest_free_cell(
    grid: &InflatedGrid,
    x: f64,
    y: f64,
    max_distance: f64,
) -> Option<(Cell, f64)> {
    if !(x.is_finite() && y.is_finite() && max_distance >= 0.0) {
        return None;
    }
    let (ax, ay) = grid.world_to_cell(x - max_distance, y - max_distance);
    let (bx, by) = grid.world_to_cell(x + max_distance, y + max_distance);
    let mut best: Option<(Cell, f64)> = None;
    for iy in ay.max(0)..=by.min(grid.height as i64 - 1) {
        for ix in ax.max(0)..=bx.min(grid.width as i64 - 1) {
            if !grid.is_free(ix, iy) {
                continue;
            }
            let (cx, cy) = grid.cell_centre(ix, iy);
            let d = (cx - x).hypot(cy - y);
            if d <= max_distance && best.is_none_or(|(_, b)| d < b) {
                best = Some(((ix, iy), d));
            }
        }
    }
    best
}

/// Greedy line-of-sight shortcutting: from each kept point, jump to the farthest following
/// point that is still visible through free cells of `grid`.
pub fn smooth_path(grid: &InflatedGrid, points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    if points.len() <= 2 {
        return points.to_vec();
    }
    let mut out = vec![points[0]];
    let mut i = 0;
    while i + 1 < points.len() {
        let mut j = i + 1;
        while j + 1 < points.len() && grid.segment_is_free(points[i], points[j + 1]) {
            j += 1;
        }
        out.push(points[j]);
        i = j;
    }
    out
}

/// Plans from `start` to the standoff of the object selected by `query` (see the module docs).
pub fn plan_to_object(
    grid: &InflatedGrid,
    start: Pose2,
    objects: &[NavGoalObject],
    query: &GoalQuery,
    config: &PlannerConfig,
) -> Result<NavPlan, PlanError> {
    let matching: Vec<&NavGoalObject> = objects.iter().filter(|o| query.matches(o)).collect();
    if matching.is_empty() {
        return Err(PlanError::ObjectNotFound(query.to_string()));
    }
    let start_cell = grid.world_to_cell(start.x, start.y);
    if !grid.is_free(start_cell.0, start_cell.1) {
        return Err(PlanError::StartBlocked {
            x: start.x,
            y: start.y,
        });
    }
    let index = |(x, y): (i64, i64)| y as usize * grid.width + x as usize;
    let mut astar = GridAstar::new(grid);
    let mut reasons = Vec::new();
    let mut best: Option<(u64, &NavGoalObject, Vec<Cell>)> = None;
    for object in matching {
        let candidates = standoff_cells(grid, object, config.standoff);
        if candidates.is_empty() {
            reasons.push((object.id, NoPathReason::NoFreeStandoff));
            continue;
        }
        let ring = object.radius() + config.standoff;
        let tolerance = 0.75 * grid.resolution;
        let [ox, oy] = object.centre_xy;
        let mut is_target = vec![false; grid.width * grid.height];
        for &c in &candidates {
            is_target[index(c)] = true;
        }
        // Admissible: every target is within `tolerance` of the ring, and a path of cost C
        // (units of 1000 per cell) is at least C / 1000 * 1414 / 1414.2136 cells long.
        let heuristic = |(x, y): Cell| -> u64 {
            let (cx, cy) = grid.cell_centre(x, y);
            let gap = ((cx - ox).hypot(cy - oy) - ring).abs() - tolerance;
            (gap.max(0.0) / grid.resolution * 999.0) as u64
        };
        let found = astar.search(start_cell, heuristic, |c| is_target[index(c)]);
        match found {
            Some((cells, cost)) => {
                if best.as_ref().is_none_or(|(c, _, _)| cost < *c) {
                    best = Some((cost, object, cells));
                }
            }
            None => reasons.push((object.id, NoPathReason::Unreachable)),
        }
    }
    let Some((cost, object, cells)) = best else {
        return Err(PlanError::NoPath {
            query: query.to_string(),
            reasons,
        });
    };
    let mut raw_path = vec![(start.x, start.y)];
    raw_path.extend(cells.iter().skip(1).map(|&(x, y)| grid.cell_centre(x, y)));
    let goal_xy = cells
        .last()
        .map_or((start.x, start.y), |&(x, y)| grid.cell_centre(x, y));
    if raw_path.len() == 1 {
        // Already on the ring: go to the start cell's centre.
        raw_path.push(goal_xy);
    }
    let goal = Pose2::new(
        goal_xy.0,
        goal_xy.1,
        (object.centre_xy[1] - goal_xy.1).atan2(object.centre_xy[0] - goal_xy.0),
    );
    let path = smooth_path(grid, &raw_path);
    Ok(NavPlan {
        object: object.clone(),
        goal,
        cells,
        raw_path,
        path,
        cost: cost as f64 / STRAIGHT_COST as f64 * grid.resolution,
    })
}

/// Parameters of the [`PathFollower`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerConfig {
    /// Largest translational speed, m/s.
    pub max_speed: f64,
    /// Largest yaw rate, rad/s.
    pub max_yaw_rate: f64,
    /// Gain pulling the robot back onto the current segment, 1/s.
    pub cross_track_gain: f64,
    /// Gain of the speed ramp towards a vertex or the goal, 1/s.
    pub approach_gain: f64,
    /// Gain of the heading controller, 1/s.
    pub heading_gain: f64,
    /// Switch to the next segment when this close to the current segment's end, metres.
    pub switch_distance: f64,
    /// Position tolerance at the goal, metres.
    pub goal_tolerance: f64,
    /// Heading tolerance at the goal, radians.
    pub heading_tolerance: f64,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        Self {
            max_speed: 0.4,
            max_yaw_rate: 1.0,
            cross_track_gain: 3.0,
            approach_gain: 2.0,
            heading_gain: 2.0,
            switch_distance: 0.02,
            goal_tolerance: 0.02,
            heading_tolerance: 0.03,
        }
    }
}

/// What the follower wants next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FollowCommand {
    /// Send this body twist.
    Drive(Twist),
    /// The goal pose is reached within the tolerances: stop.
    Arrived,
}

/// A holonomic path-tracking controller.
///
/// It tracks the polyline one segment at a time: the world velocity is the segment direction
/// times a speed that ramps down towards the segment's end (to a corner speed that depends on the
/// turn, zero at the goal), plus a proportional pull onto the segment; it switches segment
/// within `switch_distance` of the vertex, so it never cuts a corner by more than that. The yaw
/// is steered towards the goal heading from the start (the footprint inflation is rotation
/// invariant). The world velocity is rotated into the body frame of the current pose.
#[derive(Debug, Clone)]
pub struct PathFollower {
    path: Vec<(f64, f64)>,
    goal: Pose2,
    segment: usize,
    config: FollowerConfig,
}

impl PathFollower {
    /// A follower of `path` (at least one point) ending at `goal` (its last point is replaced by
    /// the goal position).
    pub fn new(path: &[(f64, f64)], goal: Pose2, config: FollowerConfig) -> Self {
        let mut points = path.to_vec();
        if points.is_empty() {
            points.push((goal.x, goal.y));
        }
        if let Some(last) = points.last_mut() {
            *last = (goal.x, goal.y);
        }
        if points.len() == 1 {
            points.insert(0, (goal.x, goal.y));
        }
        Self {
            path: points,
            goal,
            segment: 0,
            config,
        }
    }

    /// The goal pose.
    pub fn goal(&self) -> Pose2 {
        self.goal
    }

    /// Index of the segment being tracked.
    pub fn segment(&self) -> usize {
        self.segment
    }

    /// The command for the robot at `pose`.
    pub fn command(&mut self, pose: Pose2) -> FollowCommand {
        let c = self.config;
        let last = self.path.len() - 2;
        let (mut a, mut along, mut length, mut s) = self.project(pose);
        while self.segment < last && length - s < c.switch_distance {
            self.segment += 1;
            (a, along, length, s) = self.project(pose);
        }
        let heading_error = wrap_angle(self.goal.theta - pose.theta);
        let to_goal = pose.distance(&self.goal);
        if self.segment == last
            && to_goal <= c.goal_tolerance
            && heading_error.abs() <= c.heading_tolerance
        {
            return FollowCommand::Arrived;
        }
        let remaining = (length - s).max(0.0);
        let corner_speed = if self.segment < last {
            let (p, q) = (self.path[self.segment + 1], self.path[self.segment + 2]);
            let next = ((q.0 - p.0), (q.1 - p.1));
            let next_len = next.0.hypot(next.1).max(1e-12);
            let cos_turn = (along.0 * next.0 + along.1 * next.1) / next_len;
            c.max_speed * cos_turn.max(0.0) * 0.5
        } else {
            0.0
        };
        let speed = (c.approach_gain * remaining + corner_speed).min(c.max_speed);
        // Foot of the perpendicular, and the pull towards it.
        let foot = (a.0 + along.0 * s, a.1 + along.1 * s);
        let (mut vx, mut vy) = (
            along.0 * speed + c.cross_track_gain * (foot.0 - pose.x),
            along.1 * speed + c.cross_track_gain * (foot.1 - pose.y),
        );
        if self.segment == last {
            // Near the goal, aim straight at it (this also handles being past the end).
            let (gx, gy) = (self.goal.x - pose.x, self.goal.y - pose.y);
            if to_goal < 2.0 * c.switch_distance.max(c.goal_tolerance) {
                vx = c.approach_gain * gx;
                vy = c.approach_gain * gy;
            }
        }
        let norm = vx.hypot(vy);
        if norm > c.max_speed {
            vx *= c.max_speed / norm;
            vy *= c.max_speed / norm;
        }
        let wz = (c.heading_gain * heading_error).clamp(-c.max_yaw_rate, c.max_yaw_rate);
        let (sin, cos) = pose.theta.sin_cos();
        FollowCommand::Drive(Twist::new(cos * vx + sin * vy, -sin * vx + cos * vy, wz))
    }

    /// Current segment's start, unit direction, length and the clamped arc position of the
    /// projection of `pose` onto it.
    fn project(&self, pose: Pose2) -> ((f64, f64), (f64, f64), f64, f64) {
        let a = self.path[self.segment];
        let b = self.path[self.segment + 1];
        let d = (b.0 - a.0, b.1 - a.1);
        let length = d.0.hypot(d.1);
        if length < 1e-12 {
            return (a, (0.0, 0.0), 0.0, 0.0);
        }
        let along = (d.0 / length, d.1 / length);
        let s = ((pose.x - a.0) * along.0 + (pose.y - a.1) * along.1).clamp(0.0, length);
        (a, along, length, s)
    }
}

/// Parameters of [`follow_path`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveConfig {
    /// Control period, seconds.
    pub dt: f64,
    /// Give up after this many control periods.
    pub max_steps: usize,
}

impl Default for DriveConfig {
    fn default() -> Self {
        Self {
            dt: 0.02,
            max_steps: 20_000,
        }
    }
}

/// What happened during [`follow_path`].
#[derive(Debug, Clone, PartialEq)]
pub struct DriveReport {
    /// The follower reported arrival (false: `max_steps` ran out).
    pub arrived: bool,
    /// Control periods used.
    pub steps: usize,
    /// Every pose the localiser reported, one per control period, the first before moving.
    pub trajectory: Vec<Pose2>,
}

/// Runs `follower` on `base` until arrival or `max_steps`: each period reads the pose from
/// `localize` (odometry, or an external localisation such as SLAM), sends the follower's twist and
/// lets `dt` seconds pass through `wait` (advance a simulation, or sleep). Stops the base at the
/// end.
pub fn follow_path<B, L, W>(
    base: &mut B,
    follower: &mut PathFollower,
    config: &DriveConfig,
    mut localize: L,
    mut wait: W,
) -> Result<DriveReport, B::Error>
where
    B: Base,
    L: FnMut(&mut B) -> Result<Pose2, B::Error>,
    W: FnMut(&mut B, f64),
{
    let mut trajectory = Vec::new();
    for step in 0..config.max_steps {
        let pose = localize(base)?;
        trajectory.push(pose);
        match follower.command(pose) {
            FollowCommand::Arrived => {
                base.stop()?;
                return Ok(DriveReport {
                    arrived: true,
                    steps: step,
                    trajectory,
                });
            }
            FollowCommand::Drive(twist) => base.set_twist(twist)?,
        }
        wait(base, config.dt);
    }
    base.stop()?;
    trajectory.push(localize(base)?);
    Ok(DriveReport {
        arrived: false,
        steps: config.max_steps,
        trajectory,
    })
}
