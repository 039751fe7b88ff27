//! Navigation on 50 seeded simulated maps: reach the standoff without collision wherever a path
//! exists (decided independently by a flood fill), report "no path" wherever none does.

use std::collections::VecDeque;

use nalgebra::Vector2;
use parry2d_f64::query;
use parry2d_f64::shape::{Ball, Cuboid};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_robot::grid::{
    FootprintChecker, GridExt, InflatedGrid, InflationConfig, ObstacleRule, OccupancyGrid2D, FREE,
    OCCUPIED,
};
use sg_robot::kinematics::{wrap_angle, Pose2};
use sg_robot::nav::{
    follow_path, plan_to_object, DriveConfig, FollowerConfig, GoalQuery, NavGoalObject,
    NoPathReason, PathFollower, PlanError, PlannerConfig,
};
use sg_robot::sim::{SimConfig, SimulatedBase};

const RES: f64 = 0.05;
const WIDTH: usize = 160; // 8 m
const HEIGHT: usize = 120; // 6 m

fn footprint() -> Cuboid {
    Cuboid::new(Vector2::new(0.2, 0.15))
}

struct Scenario {
    grid: OccupancyGrid2D,
    objects: Vec<NavGoalObject>,
    start: Pose2,
    inflated: InflatedGrid,
}

/// A cluttered 8 m x 6 m room. Every third map walls the object into a room, or walls off a
/// part of the map, with a door of random width (some narrower than the robot).
fn scenario(seed: u64) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut grid = OccupancyGrid2D::filled(RES, [-1.0, -0.5], WIDTH, HEIGHT, FREE).expect("grid");
    let (x0, y0) = (-1.0, -0.5);
    let (x1, y1) = (x0 + WIDTH as f64 * RES, y0 + HEIGHT as f64 * RES);
    // Outer walls.
    grid.fill_box(x0, y0, x1, y0 + 0.1, OCCUPIED);
    grid.fill_box(x0, y1 - 0.1, x1, y1, OCCUPIED);
    grid.fill_box(x0, y0, x0 + 0.1, y1, OCCUPIED);
    grid.fill_box(x1 - 0.1, y0, x1, y1, OCCUPIED);
    // The object.
    let size = [rng.random_range(0.3..0.7), rng.random_range(0.3..0.7)];
    let centre = [
        rng.random_range(x0 + 3.0..x1 - 1.8),
        rng.random_range(y0 + 1.8..y1 - 1.8),
    ];
    let object = NavGoalObject {
        id: 7,
        class: "chair".into(),
        centre_xy: centre,
        size_xy: size,
    };
    let kind = seed % 3;
    if kind == 1 {
        // A square room around the object, door on a random side.
        let half = rng.random_range(1.2..1.6);
        let door = rng.random_range(0.3..1.4);
        let side = rng.random_range(0..4);
        let (cx, cy) = (centre[0], centre[1]);
        let t = 0.1;
        let walls = [
            (cx - half, cy - half, cx + half, cy - half + t),
            (cx - half, cy + half - t, cx + half, cy + half),
            (cx - half, cy - half, cx - half + t, cy + half),
            (cx + half - t, cy - half, cx + half, cy + half),
        ];
        for (k, &(ax, ay, bx, by)) in walls.iter().enumerate() {
            grid.fill_box(ax, ay, bx, by, OCCUPIED);
            if k == side {
                let (mx, my) = ((ax + bx) / 2.0, (ay + by) / 2.0);
                grid.fill_box(
                    mx - door / 2.0,
                    my - door / 2.0,
                    mx + door / 2.0,
                    my + door / 2.0,
                    FREE,
                );
            }
        }
    } else if kind == 2 {
        // A wall across the map between the object and the left side, with a door.
        let wall_x = centre[0] - rng.random_range(0.9..1.3);
        let door = rng.random_range(0.3..1.4);
        let door_y = rng.random_range(y0 + 0.8..y1 - 0.8);
        grid.fill_box(wall_x, y0, wall_x + 0.1, y1, OCCUPIED);
        grid.fill_box(
            wall_x - 0.01,
            door_y - door / 2.0,
            wall_x + 0.11,
            door_y + door / 2.0,
            FREE,
        );
    }
    // Clutter, kept off the object's standoff ring so the goal is not trivially blocked.
    let ring = object.radius() + PlannerConfig::default().standoff;
    for _ in 0..rng.random_range(4..10) {
        let (w, h) = (rng.random_range(0.1..0.8), rng.random_range(0.1..0.8));
        let (x, y) = (rng.random_range(x0..x1), rng.random_range(y0..y1));
        if (x - centre[0]).hypot(y - centre[1]) < ring + 0.9 {
            continue;
        }
        if rng.random_bool(0.5) {
            grid.fill_box(x, y, x + w, y + h, OCCUPIED);
        } else {
            grid.fill_disc(x, y, w / 2.0, OCCUPIED);
        }
    }
    grid.fill_box(
        centre[0] - size[0] / 2.0,
        centre[1] - size[1] / 2.0,
        centre[0] + size[0] / 2.0,
        centre[1] + size[1] / 2.0,
        OCCUPIED,
    );
    let inflated = InflatedGrid::new(&grid, &footprint(), InflationConfig::default());
    // Start: a random free cell left of the object's room or wall.
    let mut start = None;
    for _ in 0..100_000 {
        let x = rng.random_range(x0 + 0.45..centre[0] - 2.0);
        let y = rng.random_range(y0 + 0.45..y1 - 0.45);
        if inflated.is_free_at(x, y) {
            start = Some(Pose2::new(x, y, rng.random_range(-3.0..3.0)));
            break;
        }
    }
    let start = start.unwrap_or_else(|| panic!("seed {seed}: no free start cell"));
    Scenario {
        grid,
        objects: vec![object],
        start,
        inflated,
    }
}

/// Independent existence oracle: 4-connected flood fill of the inflated grid from the start
/// (8-connected moves without corner cutting reach exactly the same cells), then: is any cell
/// centre within 0.75 resolution of the standoff ring reached?
fn path_exists(s: &Scenario) -> bool {
    let g = &s.inflated;
    let (sx, sy) = g.world_to_cell(s.start.x, s.start.y);
    let mut seen = vec![false; g.width * g.height];
    let mut queue = VecDeque::from([(sx, sy)]);
    seen[sy as usize * g.width + sx as usize] = true;
    let object = &s.objects[0];
    let ring = object.radius() + PlannerConfig::default().standoff;
    while let Some((x, y)) = queue.pop_front() {
        let (cx, cy) = g.cell_centre(x, y);
        if ((cx - object.centre_xy[0]).hypot(cy - object.centre_xy[1]) - ring).abs() <= 0.75 * RES {
            return true;
        }
        for (nx, ny) in [(x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)] {
            if g.is_free(nx, ny) && !seen[ny as usize * g.width + nx as usize] {
                seen[ny as usize * g.width + nx as usize] = true;
                queue.push_back((nx, ny));
            }
        }
    }
    false
}

#[test]
fn inflation_matches_brute_force_distances() {
    let s = scenario(3);
    let rule = ObstacleRule::default();
    let radius = s.inflated.radius;
    let cell = Cuboid::new(Vector2::new(RES / 2.0, RES / 2.0));
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut blocked_seen = 0;
    for _ in 0..400 {
        let (ix, iy) = (
            rng.random_range(0..WIDTH as i64),
            rng.random_range(0..HEIGHT as i64),
        );
        let (cx, cy) = s.grid.cell_centre(ix, iy);
        // Blocked iff a disc of the inflation radius at the centre strictly overlaps an obstacle
        // square, or reaches past the grid border (unknown space).
        let border = cx - s.grid.origin.x < radius
            || cy - s.grid.origin.y < radius
            || s.grid.origin.x + WIDTH as f64 * RES - cx < radius
            || s.grid.origin.y + HEIGHT as f64 * RES - cy < radius;
        let mut overlaps = false;
        for jy in 0..HEIGHT as i64 {
            for jx in 0..WIDTH as i64 {
                if !rule.is_obstacle(s.grid.value(jx, jy)) {
                    continue;
                }
                let (ox, oy) = s.grid.cell_centre(jx, jy);
                if (ox - cx).abs() > radius + RES || (oy - cy).abs() > radius + RES {
                    continue;
                }
                let d = query::distance(
                    &nalgebra::Isometry2::translation(cx, cy),
                    &Ball::new(0.0),
                    &nalgebra::Isometry2::translation(ox, oy),
                    &cell,
                )
                .expect("supported");
                if d < radius - 1e-9 {
                    overlaps = true;
                }
            }
        }
        let expected_blocked = overlaps || border;
        assert_eq!(
            !s.inflated.is_free(ix, iy),
            expected_blocked,
            "cell ({ix}, {iy})"
        );
        blocked_seen += usize::from(expected_blocked);
    }
    assert!(blocked_seen > 20 && blocked_seen < 380);
}

#[test]
fn fifty_seeded_maps_reach_the_standoff_or_report_no_path() {
    let planner = PlannerConfig::default();
    let (mut reached, mut no_path) = (0, 0);
    for seed in 0..50 {
        let clock = std::time::Instant::now();
        let s = scenario(seed);
        eprintln!("seed {seed}: map built in {:?}", clock.elapsed());
        let exists = path_exists(&s);
        let result = plan_to_object(
            &s.inflated,
            s.start,
            &s.objects,
            &GoalQuery::parse("chair"),
            &planner,
        );
        if !exists {
            match result {
                Err(PlanError::NoPath { reasons, .. }) => {
                    assert_eq!(reasons, vec![(7, NoPathReason::Unreachable)], "seed {seed}");
                    no_path += 1;
                }
                other => panic!("seed {seed}: no path exists but the planner said {other:?}"),
            }
            continue;
        }
        let plan = match result {
            Ok(plan) => plan,
            Err(e) => panic!("seed {seed}: a path exists but the planner said {e}"),
        };
        // The goal is on the ring, facing the object.
        let object = &s.objects[0];
        let ring = object.radius() + planner.standoff;
        let to_object =
            (object.centre_xy[0] - plan.goal.x).hypot(object.centre_xy[1] - plan.goal.y);
        assert!((to_object - ring).abs() <= 0.75 * RES + 1e-9, "seed {seed}");
        let facing = (object.centre_xy[1] - plan.goal.y).atan2(object.centre_xy[0] - plan.goal.x);
        assert!(wrap_angle(facing - plan.goal.theta).abs() < 1e-9);
        // The smoothed path is no longer than the raw one and stays in free inflated space.
        assert!(plan.length() <= sg_robot::nav::polyline_length(&plan.raw_path) + 1e-9);
        for w in plan.path.windows(2) {
            assert!(
                s.inflated.segment_is_free(w[0], w[1]),
                "seed {seed}: smoothed segment blocked"
            );
        }
        // Drive it on the simulated base with slip and noise; localisation = the true pose.
        let config = SimConfig {
            start: s.start,
            ..SimConfig::with_disturbances(0.03, 0.1)
        };
        let mut base = SimulatedBase::new(config, 1000 + seed);
        let mut follower = PathFollower::new(&plan.path, plan.goal, FollowerConfig::default());
        let report = follow_path(
            &mut base,
            &mut follower,
            &DriveConfig::default(),
            |b| Ok(b.true_pose()),
            |b, dt| b.advance(dt),
        )
        .expect("simulated base never fails");
        assert!(
            report.arrived,
            "seed {seed}: did not arrive in {} steps",
            report.steps
        );
        let end = base.true_pose();
        assert!(
            end.distance(&plan.goal) <= 0.1,
            "seed {seed}: ended {:.3} m from the goal",
            end.distance(&plan.goal)
        );
        // No collision of the real footprint with the true, uninflated obstacles.
        let shape = footprint();
        let checker = FootprintChecker::new(
            &s.grid,
            &shape,
            ObstacleRule {
                occupied_at: 65,
                unknown_is_obstacle: false,
            },
        );
        for (k, pose) in report.trajectory.iter().enumerate() {
            assert!(
                !checker.collides(pose),
                "seed {seed}: collision at step {k}, pose {pose:?}"
            );
        }
        eprintln!(
            "seed {seed}: reached in {} steps, {:?}",
            report.steps,
            clock.elapsed()
        );
        reached += 1;
    }
    assert_eq!(reached + no_path, 50);
    // Both outcomes must be exercised for the test to mean anything.
    assert!(
        no_path >= 5 && reached >= 25,
        "reached {reached}, no path {no_path}"
    );
    println!("reached {reached}, no path {no_path}");
}

#[test]
fn unknown_objects_and_blocked_starts_are_typed_errors() {
    let s = scenario(0);
    let planner = PlannerConfig::default();
    assert!(matches!(
        plan_to_object(
            &s.inflated,
            s.start,
            &s.objects,
            &GoalQuery::parse("sofa"),
            &planner
        ),
        Err(PlanError::ObjectNotFound(_))
    ));
    let inside = Pose2::new(s.objects[0].centre_xy[0], s.objects[0].centre_xy[1], 0.0);
    assert!(matches!(
        plan_to_object(&s.inflated, inside, &s.objects, &GoalQuery::Id(7), &planner),
        Err(PlanError::StartBlocked { .. })
    ));
}

/// The follower is generic over `Base`: here it closes the loop on the base's own odometry
/// (an ideal base, so odometry is the truth) instead of an external localiser.
#[test]
fn follower_runs_on_odometry_feedback_through_the_base_trait() {
    use sg_robot::base::Base;
    let planner = PlannerConfig::default();
    let mut driven = 0;
    for seed in 0..10 {
        let s = scenario(seed);
        let Ok(plan) = plan_to_object(
            &s.inflated,
            s.start,
            &s.objects,
            &GoalQuery::Id(7),
            &planner,
        ) else {
            continue;
        };
        let mut base = SimulatedBase::new(
            SimConfig {
                start: s.start,
                ..SimConfig::ideal()
            },
            seed,
        );
        let mut follower = PathFollower::new(&plan.path, plan.goal, FollowerConfig::default());
        let report = follow_path(
            &mut base,
            &mut follower,
            &DriveConfig::default(),
            |b| b.odometry().map(|o| o.pose),
            |b, dt| b.advance(dt),
        )
        .expect("simulated base never fails");
        assert!(report.arrived, "seed {seed}");
        assert!(base.true_pose().distance(&plan.goal) <= 0.1, "seed {seed}");
        assert_eq!(
            base.status().expect("status").commanded,
            sg_robot::Twist::ZERO,
            "stopped"
        );
        driven += 1;
    }
    assert!(driven >= 5);
}

/// A* returns optimal costs: compared with an independent Dijkstra (same moves: 8-connected,
/// 1000/1414, no corner cutting) on the seeded maps.
#[test]
fn astar_costs_match_an_independent_dijkstra() {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut checked = 0;
    for seed in 0..10 {
        let s = scenario(seed);
        let g = &s.inflated;
        let start = g.world_to_cell(s.start.x, s.start.y);
        let (w, h) = (g.width as i64, g.height as i64);
        let mut dist = vec![u64::MAX; g.width * g.height];
        let mut heap = BinaryHeap::from([Reverse((0u64, start))]);
        dist[(start.1 * w + start.0) as usize] = 0;
        while let Some(Reverse((d, (x, y)))) = heap.pop() {
            if d > dist[(y * w + x) as usize] {
                continue;
            }
            for dy in -1..=1_i64 {
                for dx in -1..=1_i64 {
                    if (dx, dy) == (0, 0) || !g.is_free(x + dx, y + dy) {
                        continue;
                    }
                    let diagonal = dx != 0 && dy != 0;
                    if diagonal && !(g.is_free(x + dx, y) && g.is_free(x, y + dy)) {
                        continue;
                    }
                    let nd = d + if diagonal { 1414 } else { 1000 };
                    let k = ((y + dy) * w + x + dx) as usize;
                    if nd < dist[k] {
                        dist[k] = nd;
                        heap.push(Reverse((nd, (x + dx, y + dy))));
                    }
                }
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(500 + seed);
        for _ in 0..20 {
            let goal = (rng.random_range(0..w), rng.random_range(0..h));
            let truth = dist[(goal.1 * w + goal.0) as usize];
            match sg_robot::nav::astar_cells(g, start, goal) {
                Some((cells, cost)) => {
                    assert_eq!(cost, truth, "seed {seed} goal {goal:?}");
                    assert_eq!(cells.first(), Some(&start));
                    assert_eq!(cells.last(), Some(&goal));
                    checked += 1;
                }
                None => assert_eq!(
                    truth,
                    u64::MAX,
                    "seed {seed} goal {goal:?}: A* found no path"
                ),
            }
        }
    }
    assert!(checked > 30, "{checked}");
}
