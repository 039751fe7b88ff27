//! A grid A* for the inflated grid: 8-connected moves with integer costs, no corner cutting,
//! allocation-free searches after the first.
//!
//! # Moves and costs
//!
//! From a free cell the robot may step to each of its 8 neighbours that is free; a diagonal
//! step also needs both cells beside it free (the robot never squeezes between two blocked
//! cells that touch at a corner). A straight step costs [`STRAIGHT_COST`] (1000), a diagonal
//! step [`DIAGONAL_COST`] (1414 = 1000 sqrt 2 rounded down), so a path's cost divided by 1000
//! is its length in cells to within 0.015 %.
//!
//! # Search
//!
//! A [`GridAstar`] copies the grid's free cells once into a flat array with a blocked one-cell
//! border, so that a neighbour is an index offset with no bounds test. Searches keep their
//! state in arrays of the grid's size that are never cleared: every search has a new
//! *generation* number, and a cell's cost-so-far and its closed flag count only when their
//! stamp equals the current generation. The open list is a binary heap ordered by `f = g + h`
//! with ties going to the larger `g` (the deeper node), stale heap entries are skipped when
//! popped. With a consistent heuristic (such as [`octile`]) a cell is expanded at most once
//! and the first goal popped is optimal; with a heuristic that is only admissible, a closed
//! cell reached again more cheaply is reopened, so the result is still optimal.

use std::collections::BinaryHeap;

use crate::grid::InflatedGrid;

/// A grid cell `(ix, iy)`.
pub type Cell = (i64, i64);

/// Cost of a straight step.
pub const STRAIGHT_COST: u64 = 1000;
/// Cost of a diagonal step (1000 sqrt 2, rounded down).
pub const DIAGONAL_COST: u64 = 1414;

/// Octile distance between cells in cost units: the exact path cost on an empty grid, hence a
/// consistent A* heuristic for these moves.
pub fn octile(a: Cell, b: Cell) -> u64 {
    let dx = (a.0 - b.0).unsigned_abs();
    let dy = (a.1 - b.1).unsigned_abs();
    STRAIGHT_COST * dx.max(dy) + (DIAGONAL_COST - STRAIGHT_COST) * dx.min(dy)
}

/// One open-list entry packed in one integer for a max-heap: bits 64..128 hold `!f` (so the
/// smallest `f` is the largest key), bits 32..64 `g` (ties go to the deeper node), bits 0..32 the
/// padded cell index. Costs are kept below 2^32 (see [`GridAstar::set_grid`]).
fn open_key(f: u64, g: u64, index: u32) -> u128 {
    (u128::from(!f) << 64) | (u128::from(g) << 32) | u128::from(index)
}

/// `(g, index)` of an open-list key.
fn open_entry(key: u128) -> (u64, u32) {
    (((key >> 32) as u64) & 0xFFFF_FFFF, key as u32)
}

/// Largest generation: stamps are `2 generation` (open) or `2 generation + 1` (closed) in 32
/// bits.
const MAX_GENERATION: u32 = u32::MAX / 2;

/// The state word of a cell: the stamp in bits 32..64, the cost so far in bits 0..32.
fn state_word(stamp: u32, g: u64) -> u64 {
    (u64::from(stamp) << 32) | g
}

/// A reusable A* planner over one inflated grid (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct GridAstar {
    width: usize,
    height: usize,
    /// Row stride of the padded arrays (`width + 2`).
    stride: usize,
    /// Padded free flags: `(width + 2) x (height + 2)`, the border blocked.
    free: Vec<bool>,
    /// Per padded cell, [`state_word`]: the stamp (`2 generation` when the cost so far is of
    /// this search, `+ 1` once closed) and the cost so far. Read for every neighbour, so it is
    /// kept to 8 bytes a cell.
    state: Vec<u64>,
    /// Predecessor (padded index), valid where the stamp is of this search; only written when a
    /// cost improves and read when the path is traced.
    parent: Vec<u32>,
    generation: u32,
    open: BinaryHeap<u128>,
    expanded: usize,
}

impl GridAstar {
    /// A planner over the free cells of `grid`.
    ///
    /// # Panics
    ///
    /// If a path cost could reach 2^32: grids of 3 million cells or more (about 1700 x 1700).
    pub fn new(grid: &InflatedGrid) -> Self {
        let mut planner = Self {
            width: 0,
            height: 0,
            stride: 2,
            free: Vec::new(),
            state: Vec::new(),
            parent: Vec::new(),
            generation: 0,
            open: BinaryHeap::new(),
            expanded: 0,
        };
        planner.set_grid(grid);
        planner
    }

    /// Switches to another grid, reusing the buffers (they grow when the grid is larger).
    ///
    /// # Panics
    ///
    /// As [`GridAstar::new`]: every path visits each cell at most once, so its cost is below
    /// `cells * DIAGONAL_COST`, which must fit in 32 bits.
    pub fn set_grid(&mut self, grid: &InflatedGrid) {
        let (w, h) = (grid.width, grid.height);
        let stride = w + 2;
        let padded = stride * (h + 2);
        assert!(
            (padded as u64).saturating_mul(DIAGONAL_COST) < u64::from(u32::MAX),
            "grid of {w} x {h} cells is too large for 32-bit path costs"
        );
        self.width = w;
        self.height = h;
        self.stride = stride;
        self.free.clear();
        self.free.resize(padded, false);
        let blocked = grid.blocked_cells();
        for y in 0..h {
            let row = &blocked[y * w..(y + 1) * w];
            let out = &mut self.free[(y + 1) * stride + 1..(y + 1) * stride + 1 + w];
            for (o, &b) in out.iter_mut().zip(row) {
                *o = !b;
            }
        }
        if self.state.len() < padded {
            self.state.resize(padded, 0);
            self.parent.resize(padded, 0);
        }
        // Stamps in the reused part may equal a later generation: start over.
        self.state.fill(0);
        self.generation = 0;
    }

    /// Grid width, cells.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Grid height, cells.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Cells expanded (popped and closed) by the last search.
    pub fn expanded(&self) -> usize {
        self.expanded
    }

    /// Whether cell `(ix, iy)` is free (false outside the grid).
    pub fn is_free(&self, (x, y): Cell) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.free[self.padded((x, y))]
    }

    fn padded(&self, (x, y): Cell) -> usize {
        (y as usize + 1) * self.stride + x as usize + 1
    }

    fn cell(&self, padded: usize) -> Cell {
        (
            (padded % self.stride) as i64 - 1,
            (padded / self.stride) as i64 - 1,
        )
    }

    /// The cheapest path from `start` to `goal` with the [`octile`] heuristic: the cells (start
    /// first, goal last) and the cost in cost units, or `None` when either end is blocked or the
    /// goal is unreachable.
    pub fn path(&mut self, start: Cell, goal: Cell) -> Option<(Vec<Cell>, u64)> {
        if !self.is_free(goal) {
            return None;
        }
        let goal_index = self.padded(goal);
        self.search_padded(
            start,
            |cell| octile(cell, goal),
            |index, _| index == goal_index,
        )
    }

    /// The cheapest path from `start` to any cell for which `is_goal` is true, guided by
    /// `heuristic`, which must never exceed the true remaining cost (admissible); it is
    /// evaluated once per generated cell. Returns the cells (start first) and the cost, or `None`
    /// when the start is blocked or no goal is reachable.
    pub fn search<H, G>(
        &mut self,
        start: Cell,
        heuristic: H,
        mut is_goal: G,
    ) -> Option<(Vec<Cell>, u64)>
    where
        H: FnMut(Cell) -> u64,
        G: FnMut(Cell) -> bool,
    {
        self.search_padded(start, heuristic, |_, cell| is_goal(cell))
    }

    fn next_generation(&mut self) -> u32 {
        if self.generation >= MAX_GENERATION {
            self.state.fill(0);
            self.generation = 0;
        }
        self.generation += 1;
        self.generation
    }

    fn search_padded<H, G>(
        &mut self,
        start: Cell,
        mut heuristic: H,
        mut is_goal: G,
    ) -> Option<(Vec<Cell>, u64)>
    where
        H: FnMut(Cell) -> u64,
        G: FnMut(usize, Cell) -> bool,
    {
        self.expanded = 0;
        self.open.clear();
        if !self.is_free(start) {
            return None;
        }
        let generation = self.next_generation();
        let stride = self.stride as isize;
        // (offset, dx, dy, cost); diagonals last, each after the two straight steps beside it.
        let straight = [
            (1isize, 1i64, 0i64),
            (-1, -1, 0),
            (stride, 0, 1),
            (-stride, 0, -1),
        ];
        let start_index = self.padded(start);
        let (open, closed) = (2 * generation, 2 * generation + 1);
        self.state[start_index] = state_word(open, 0);
        self.parent[start_index] = start_index as u32;
        self.open
            .push(open_key(heuristic(start), 0, start_index as u32));
        while let Some(key) = self.open.pop() {
            let (g, index) = open_entry(key);
            let current = index as usize;
            let word = self.state[current];
            if (word >> 32) as u32 == closed || g > word & 0xFFFF_FFFF {
                continue; // stale entry
            }
            self.state[current] = state_word(closed, g);
            self.expanded += 1;
            let cell = self.cell(current);
            if is_goal(current, cell) {
                return Some((self.trace(current), g));
            }
            let mut side_free = [false; 4];
            for (k, &(offset, dx, dy)) in straight.iter().enumerate() {
                let next = (current as isize + offset) as usize;
                side_free[k] = self.free[next];
                if side_free[k] {
                    self.relax(next, current, g + STRAIGHT_COST, open, || {
                        heuristic((cell.0 + dx, cell.1 + dy))
                    });
                }
            }
            // East/west (0, 1) by north/south (2, 3).
            for (ew, ns, dx, dy) in [(0, 2, 1, 1), (0, 3, 1, -1), (1, 2, -1, 1), (1, 3, -1, -1)] {
                if !(side_free[ew] && side_free[ns]) {
                    continue;
                }
                let next = (current as isize + straight[ew].0 + straight[ns].0) as usize;
                if self.free[next] {
                    self.relax(next, current, g + DIAGONAL_COST, open, || {
                        heuristic((cell.0 + dx, cell.1 + dy))
                    });
                }
            }
        }
        None
    }

    /// Offers `next` the cost `g` through `from`; `open` is this search's open stamp.
    #[inline]
    fn relax(
        &mut self,
        next: usize,
        from: usize,
        g: u64,
        open: u32,
        heuristic: impl FnOnce() -> u64,
    ) {
        let word = self.state[next];
        // Open or closed in this search (the stamps differ in the lowest bit only).
        if (word >> 33) as u32 == open >> 1 && g >= word & 0xFFFF_FFFF {
            return;
        }
        // Reopens a closed cell reached more cheaply (only with an inconsistent heuristic).
        // `g` is below 2^32: see `set_grid`.
        self.state[next] = state_word(open, g);
        self.parent[next] = from as u32;
        self.open
            .push(open_key(g.saturating_add(heuristic()), g, next as u32));
    }

    fn trace(&self, goal: usize) -> Vec<Cell> {
        let mut cells = vec![self.cell(goal)];
        let mut at = goal;
        while self.parent[at] as usize != at {
            at = self.parent[at] as usize;
            cells.push(self.cell(at));
        }
        cells.reverse();
        cells
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{GridExt, ObstacleRule, OccupancyGrid2D, FREE, OCCUPIED};

    fn inflated(grid: &OccupancyGrid2D) -> InflatedGrid {
        InflatedGrid::with_radius(
            grid,
            1e-9,
            ObstacleRule {
                unknown_is_obstacle: false,
                ..ObstacleRule::default()
            },
        )
    }

    #[test]
    fn empty_grid_cost_is_octile() {
        let grid = OccupancyGrid2D::filled(1.0, [0.0, 0.0], 20, 10, FREE).expect("grid");
        let mut astar = GridAstar::new(&inflated(&grid));
        for (start, goal) in [((0, 0), (19, 9)), ((3, 7), (3, 7)), ((19, 0), (0, 5))] {
            let (cells, cost) = astar.path(start, goal).expect("path");
            assert_eq!(cost, octile(start, goal));
            assert_eq!(cells.first(), Some(&start));
            assert_eq!(cells.last(), Some(&goal));
        }
    }

    #[test]
    fn no_corner_cutting_and_blocked_ends() {
        // Two blocked cells touching at a corner close the diagonal between them.
        let mut grid = OccupancyGrid2D::filled(1.0, [0.0, 0.0], 2, 2, FREE).expect("grid");
        grid.set_value(1, 0, OCCUPIED);
        grid.set_value(0, 1, OCCUPIED);
        let mut astar = GridAstar::new(&inflated(&grid));
        assert_eq!(astar.path((0, 0), (1, 1)), None);
        assert_eq!(astar.path((0, 0), (1, 0)), None, "goal blocked");
        assert_eq!(astar.path((1, 0), (0, 0)), None, "start blocked");
        assert_eq!(astar.path((0, 0), (5, 5)), None, "goal outside");
    }

    #[test]
    fn generations_do_not_leak_between_searches() {
        let mut grid = OccupancyGrid2D::filled(1.0, [0.0, 0.0], 30, 30, FREE).expect("grid");
        grid.fill_box(10.0, 0.0, 10.9, 25.0, OCCUPIED);
        let mut astar = GridAstar::new(&inflated(&grid));
        let first = astar.path((0, 0), (29, 0)).expect("path");
        for _ in 0..3 {
            assert_eq!(astar.path((0, 0), (29, 0)).as_ref(), Some(&first));
        }
        // Force the stamp wrap-around.
        astar.generation = MAX_GENERATION;
        assert_eq!(astar.path((0, 0), (29, 0)).as_ref(), Some(&first));
    }
}
