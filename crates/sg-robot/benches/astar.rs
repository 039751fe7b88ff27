//! A* on a 400 x 400 grid (20 m x 20 m at 5 cm) with seeded clutter, corner to corner: our
//! `GridAstar` (reused, and built fresh per call) side by side with the `pathfinding` crate's
//! `astar` on the same inflated grids; then the full plan to an object (multi-target A* +
//! smoothing) and the inflation on the same grid.
//!
//! The machine is shared, so the A* pair is measured twice: in wall time (criterion's default)
//! and in this thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`), which other processes' load
//! inflates much less.
#![allow(missing_docs)] // criterion_group! generates undocumented items

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use nalgebra::Vector2;
use parry2d_f64::shape::Cuboid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_robot::grid::{GridExt, InflatedGrid, InflationConfig, OccupancyGrid2D, FREE, OCCUPIED};
use sg_robot::kinematics::Pose2;
use sg_robot::nav::{
    astar_cells, astar_cells_pathfinding, plan_to_object, Cell, GoalQuery, GridAstar,
    NavGoalObject, PlannerConfig,
};

/// CPU time of the calling thread, nanoseconds.
struct ThreadCpuTime;

fn thread_cpu_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec to write to; the clock id is a constant Linux supports.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

impl Measurement for ThreadCpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns().saturating_sub(start)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, value: &u64) -> f64 {
        *value as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

/// Formats nanoseconds of CPU time.
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if typical < 1e3 {
            (1.0, "ns cpu")
        } else if typical < 1e6 {
            (1e-3, "us cpu")
        } else if typical < 1e9 {
            (1e-6, "ms cpu")
        } else {
            (1e-9, "s cpu")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }
    fn scale_throughputs(
        &self,
        _: f64,
        throughput: &Throughput,
        values: &mut [f64],
    ) -> &'static str {
        let per = match throughput {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => *n,
        } as f64;
        values.iter_mut().for_each(|v| *v = per * 1e9 / *v);
        "elements/s cpu"
    }
    fn scale_for_machines(&self, _: &mut [f64]) -> &'static str {
        "ns cpu"
    }
}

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

/// The cluttered grid (first seed with a corner-to-corner path), its inflation, the two corner
/// cells, and the empty grid's inflation.
fn bench_grids() -> (OccupancyGrid2D, InflatedGrid, Cell, Cell, InflatedGrid) {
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
    (grid, inflated, start, goal, empty_inflated)
}

/// Ours (reused and fresh) and the `pathfinding` crate's A* on the same grids and ends, after
/// checking that both find the same optimal cost.
fn astar_pair<M: Measurement>(c: &mut Criterion<M>, suffix: &str) {
    let (_, inflated, start, goal, empty_inflated) = bench_grids();
    for (name, g, (a, b)) in [
        ("cluttered", &inflated, (start, goal)),
        ("empty", &empty_inflated, ((10, 10), (389, 389))),
    ] {
        let mut reused = GridAstar::new(g);
        let ours = reused.path(a, b).map(|(_, c)| c);
        let theirs = astar_cells_pathfinding(g, a, b).map(|(_, c)| c);
        assert_eq!(ours, theirs, "{name}: equal optimal costs");
        eprintln!("{name}: GridAstar expands {} cells", reused.expanded());
        let mut group = c.benchmark_group(format!("astar_400x400_{name}{suffix}"));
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
}

fn astar_wall(c: &mut Criterion) {
    astar_pair(c, "");
}

fn astar_cpu(c: &mut Criterion<ThreadCpuTime>) {
    astar_pair(c, "_cpu");
}

fn planning(c: &mut Criterion) {
    let (grid, inflated, _, _, _) = bench_grids();
    let footprint = Cuboid::new(Vector2::new(0.2, 0.15));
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

criterion_group!(wall, astar_wall, planning);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = astar_cpu
}
criterion_main!(wall, cpu);
