//! `GridAstar` against two independent references on random seeded grids: the `pathfinding`
//! crate's `astar` (same moves) and a plain Dijkstra written here. Optimal costs must be equal
//! exactly (integer costs), and every returned path must be a legal chain of steps whose costs
//! add up to the reported cost.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sg_robot::grid::{GridExt, InflatedGrid, ObstacleRule, OccupancyGrid2D, FREE, OCCUPIED};
use sg_robot::nav::{astar_cells_pathfinding, octile, Cell, GridAstar};

/// A `width x height` grid with random single cells (density `p`) and random boxes blocked;
/// inflated by a negligible radius so blocked cells are exactly the occupied ones.
fn random_grid(rng: &mut ChaCha8Rng, width: usize, height: usize) -> InflatedGrid {
    let mut grid = OccupancyGrid2D::filled(1.0, [0.0, 0.0], width, height, FREE).expect("grid");
    let p = rng.random_range(0.05..0.35);
    for cell in grid.cells.iter_mut() {
        if rng.random_bool(p) {
            *cell = OCCUPIED;
        }
    }
    for _ in 0..rng.random_range(0..6) {
        let (x, y) = (
            rng.random_range(0.0..width as f64),
            rng.random_range(0.0..height as f64),
        );
        let (w, h) = (rng.random_range(1.0..12.0), rng.random_range(1.0..12.0));
        grid.fill_box(x, y, x + w, y + h, OCCUPIED);
    }
    InflatedGrid::with_radius(
        &grid,
        1e-9,
        ObstacleRule {
            unknown_is_obstacle: false,
            ..ObstacleRule::default()
        },
    )
}

/// Cost of one step, or `None` if it is not a legal move.
fn step_cost(g: &InflatedGrid, a: Cell, b: Cell) -> Option<u64> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    if dx.abs() > 1 || dy.abs() > 1 || (dx, dy) == (0, 0) || !g.is_free(b.0, b.1) {
        return None;
    }
    if dx != 0 && dy != 0 {
        (g.is_free(a.0 + dx, a.1) && g.is_free(a.0, a.1 + dy)).then_some(1414)
    } else {
        Some(1000)
    }
}

/// Dijkstra from `start` over the same moves: cost to every cell (`u64::MAX` unreachable).
fn dijkstra(g: &InflatedGrid, start: Cell) -> Vec<u64> {
    let w = g.width as i64;
    let mut dist = vec![u64::MAX; g.width * g.height];
    if !g.is_free(start.0, start.1) {
        return dist;
    }
    dist[(start.1 * w + start.0) as usize] = 0;
    let mut heap = BinaryHeap::from([Reverse((0u64, start))]);
    while let Some(Reverse((d, c))) = heap.pop() {
        if d > dist[(c.1 * w + c.0) as usize] {
            continue;
        }
        for dy in -1..=1 {
            for dx in -1..=1 {
                let n = (c.0 + dx, c.1 + dy);
                if let Some(s) = step_cost(g, c, n) {
                    let k = (n.1 * w + n.0) as usize;
                    if d + s < dist[k] {
                        dist[k] = d + s;
                        heap.push(Reverse((d + s, n)));
                    }
                }
            }
        }
    }
    dist
}

fn assert_legal(g: &InflatedGrid, cells: &[Cell], start: Cell, end: Cell, cost: u64) {
    assert_eq!(cells.first(), Some(&start));
    assert_eq!(cells.last(), Some(&end));
    let total: u64 = cells
        .windows(2)
        .map(|w| step_cost(g, w[0], w[1]).expect("legal step"))
        .sum();
    assert_eq!(total, cost, "steps add up to the cost");
}

#[test]
fn grid_astar_costs_equal_pathfinding_and_dijkstra() {
    let (mut found, mut none) = (0, 0);
    for seed in 0..40 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (rng.random_range(5..90), rng.random_range(5..70));
        let g = random_grid(&mut rng, w, h);
        let mut astar = GridAstar::new(&g);
        for _ in 0..15 {
            let start = (rng.random_range(0..w as i64), rng.random_range(0..h as i64));
            let dist = dijkstra(&g, start);
            for _ in 0..4 {
                let goal = (rng.random_range(0..w as i64), rng.random_range(0..h as i64));
                let truth = dist[goal.1 as usize * w + goal.0 as usize];
                let ours = astar.path(start, goal);
                let theirs = astar_cells_pathfinding(&g, start, goal);
                match (&ours, &theirs) {
                    (Some((cells, cost)), Some((_, reference))) => {
                        assert_eq!(*cost, truth, "seed {seed} {start:?}->{goal:?} vs Dijkstra");
                        assert_eq!(cost, reference, "seed {seed} {start:?}->{goal:?} vs astar");
                        assert_legal(&g, cells, start, goal, *cost);
                        found += 1;
                    }
                    (None, None) => {
                        assert_eq!(truth, u64::MAX, "seed {seed} {start:?}->{goal:?}");
                        none += 1;
                    }
                    _ => panic!("seed {seed} {start:?}->{goal:?}: {ours:?} vs {theirs:?}"),
                }
            }
        }
    }
    assert!(found > 500 && none > 100, "found {found}, none {none}");
}

/// Multi-target search with an admissible, inconsistent heuristic: the cost is the cheapest
/// over all targets, as Dijkstra says.
#[test]
fn multi_target_search_finds_the_cheapest_target() {
    let mut checked = 0;
    for seed in 100..130 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (w, h) = (rng.random_range(10..80), rng.random_range(10..60));
        let g = random_grid(&mut rng, w, h);
        let start = (rng.random_range(0..w as i64), rng.random_range(0..h as i64));
        let targets: Vec<Cell> = (0..rng.random_range(1..8))
            .map(|_| (rng.random_range(0..w as i64), rng.random_range(0..h as i64)))
            .filter(|c| g.is_free(c.0, c.1))
            .collect();
        if targets.is_empty() {
            continue;
        }
        let dist = dijkstra(&g, start);
        let truth = targets
            .iter()
            .map(|c| dist[c.1 as usize * w + c.0 as usize])
            .min()
            .unwrap_or(u64::MAX);
        // The octile distance to the nearest target on a checkerboard of cells, 0 on the
        // others: admissible but not consistent, so closed cells get reopened; the search
        // must still be optimal.
        let heuristic = |c: Cell| {
            if (c.0 + c.1) % 2 == 0 {
                targets.iter().map(|&t| octile(c, t)).min().unwrap_or(0)
            } else {
                0
            }
        };
        let mut astar = GridAstar::new(&g);
        match astar.search(start, heuristic, |c| targets.contains(&c)) {
            Some((cells, cost)) => {
                assert_eq!(cost, truth, "seed {seed}");
                let end = *cells.last().expect("non-empty");
                assert!(targets.contains(&end));
                assert_legal(&g, &cells, start, end, cost);
                checked += 1;
            }
            None => assert_eq!(truth, u64::MAX, "seed {seed}"),
        }
    }
    assert!(checked > 10, "{checked}");
}

/// One planner switched between grids of different sizes gives the same answers as fresh ones.
#[test]
fn reused_planner_matches_fresh_planners() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let grids: Vec<InflatedGrid> = [(40, 30), (70, 20), (15, 60), (40, 30)]
        .iter()
        .map(|&(w, h)| random_grid(&mut rng, w, h))
        .collect();
    let mut reused = GridAstar::new(&grids[0]);
    for g in &grids {
        reused.set_grid(g);
        for _ in 0..20 {
            let a = (
                rng.random_range(0..g.width as i64),
                rng.random_range(0..g.height as i64),
            );
            let b = (
                rng.random_range(0..g.width as i64),
                rng.random_range(0..g.height as i64),
            );
            let fresh = GridAstar::new(g).path(a, b).map(|(_, c)| c);
            assert_eq!(reused.path(a, b).map(|(_, c)| c), fresh);
        }
    }
}
