//! A* on a 400 x 400 grid (20 m x 20 m at 5 cm) with seeded clutter, corner to corner: our
//! `GridAstar` (reused, and built fresh per call) side by side with the `pathfinding` crate's
//! `astar` on the same inflated grids; then the full plan to an object (multi-target A* +
//! smoothing) and the inflation on the same grid.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::Vector2;
use parry2d_f64::shape::Cuboid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_robot::grid::{GridExt, InflatedGrid, InflationConfig, OccupancyGrid2D, FREE, OCCUPIED};
use sg_robot::kinematics::Pose2;
use sg_robot::nav::{
    astar_cells, astar_cells_pathfinding, plan_to_object, GoalQuery, GridAstar, NavGoalObject,
    PlannerConfig,
};

fn cluttered_grid(seed: u64) -> OccupancyGrid2D {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut grid = OccupancyGrid2D::filled(0.05, [0.0, 0.0], 400, 400, FREE).expect("grid");
    for _ in 0..60 {
        let (x, y) = (rng.random_range(1.0..19.0), rng.random_range(1.0..19.0));
        let (w, h) = (rng.random_range(0.2..2.0), rng.random_range(0.2..2.0));
        grid.fill_box(x, y, x + w, y + h, OCCUPIED);
    }
    // Long walls with gaps force detours.
    for k in 1..4 {
        let x = 5.0 * k as f64;
        let gap = rng.random_range(2.0..18.0);
        grid.fill_box(x, 0.0, x + 0.1, gap - 0.6, OCCUPIED);
        grid.fill_box(x, gap + 0.6, x + 0.1, 20.0, OCCUPIED);
    }
    grid.fill_box(0.0, 0.0, 1.0, 1.0, FREE);
    grid.fill_box(19.0, 19.0, 20.0, 20.0, FREE);
    grid
}

fn bench(c: &mut Criterion) {
    let footprint = Cuboid::new(Vector2::new(0.2, 0.15));
    // The first seed whose clutter leaves the far corner reachable (deterministic).
    let (grid, inflated, start, goal, path, cost) = (1..100)
        .find_map(|seed| {
            let grid = cluttered_grid(seed);
            let inflated = InflatedGrid::new(&grid, &footprint, InflationConfig::default());
            let start = inflated.world_to_cell(0.6, 0.6);
            let goal = inflated.world_to_cell(19.4, 19.4);
            let (path, cost) = astar_cells(&inflated, start, goal)?;
            eprintln!("clutter seed {seed}");
            Some((grid, inflated, start, goal, path, cost))
        })
        .expect("some seed below 100 has a path");
    eprintln!(
        "400x400 A*: {} cells, cost {:.2} m",
        path.len(),
        cost as f64 / 1000.0 * 0.05
    );
    let empty = OccupancyGrid2D::filled(0.05, [0.0, 0.0], 400, 400, FREE).expect("grid");
    let empty_inflated = InflatedGrid::new(&empty, &footprint, InflationConfig::default());
    let empty_ends = ((10, 10), (389, 389));
    for (name, g, (a, b)) in [
        ("cluttered", &inflated, (start, goal)),
        ("empty", &empty_inflated, empty_ends),
    ] {
        let mut reused = GridAstar::new(g);
        let ours = reused.path(a, b).map(|(_, c)| c);
        let theirs = astar_cells_pathfinding(g, a, b).map(|(_, c)| c);
        assert_eq!(ours, theirs, "{name}: equal optimal costs");
        eprintln!("{name}: GridAstar expands {} cells", reused.expanded());
        let mut group = c.benchmark_group(format!("astar_400x400_{name}"));
        group.bench_function(BenchmarkId::new("grid_astar", "reused"), |bench| {
            bench.iter(|| reused.path(black_box(a), black_box(b)))
        });
        group.bench_function(BenchmarkId::new("grid_astar", "fresh"), |bench| {
            bench.iter(|| astar_cells(black_box(g), a, b))
        });
        group.bench_function(BenchmarkId::new("pathfinding_astar", "u32"), |bench| {
            bench.iter(|| astar_cells_pathfinding(black_box(g), a, b))
        });
        group.finish();
    }
    let objects = vec![NavGoalObject {
        id: 1,
        class: "chair".into(),
        centre_xy: [18.0, 18.0],
        size_xy: [0.5, 0.5],
    }];
    let query = GoalQuery::parse("chair");
    c.bench_function("plan_to_object_400x400", |b| {
        b.iter(|| {
            plan_to_object(
                black_box(&inflated),
                Pose2::new(0.6, 0.6, 0.0),
                &objects,
                &query,
                &PlannerConfig::default(),
            )
        })
    });
    c.bench_function("inflate_400x400", |b| {
        b.iter(|| InflatedGrid::new(black_box(&grid), &footprint, InflationConfig::default()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
