//! Occupancy grid of a scene, inflated by the robot's footprint, for shortest
//! paths, reachability and episode generation.

use serde::{Deserialize, Serialize};

use crate::geometry::{obstacles, Obstacle};
use crate::scene::Scene;

/// How to rasterise a scene into an occupancy grid.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OccupancyConfig {
    /// Cell size in metres.
    pub resolution: f64,
    /// Obstacles (and the scene bounds) are grown by this radius, so a free
    /// cell is one where the robot's centre may be. The default is the Husky's
    /// half width (0.335 m) plus 0.115 m of clearance: doorways narrower than
    /// 0.9 m are closed, and the robot can turn a little next to walls.
    pub inflation: f64,
}

impl Default for OccupancyConfig {
    fn default() -> Self {
        OccupancyConfig {
            resolution: 0.05,
            inflation: 0.45,
        }
    }
}

/// A grid cell index (column, row).
pub type Cell = (usize, usize);

/// Boolean occupancy over the scene bounds.
#[derive(Clone, Debug)]
pub struct OccupancyGrid {
    origin: [f64; 2],
    resolution: f64,
    cols: usize,
    rows: usize,
    blocked: Vec<bool>,
}

impl OccupancyGrid {
    /// Rasterises every obstacle of `scene`, inflated per `config`.
    pub fn build(scene: &Scene, config: &OccupancyConfig) -> Self {
        Self::from_obstacles(
            scene.bounds.min,
            scene.bounds.max,
            &obstacles(scene),
            config,
        )
    }

    /// Rasterises the given obstacles over the rectangle `min..max`.
    pub fn from_obstacles(
        min: [f64; 2],
        max: [f64; 2],
        obstacles: &[Obstacle],
        config: &OccupancyConfig,
    ) -> Self {
        let res = config.resolution;
        let cols = (((max[0] - min[0]) / res).ceil() as usize).max(1);
        let rows = (((max[1] - min[1]) / res).ceil() as usize).max(1);
        let mut grid = OccupancyGrid {
            origin: min,
            resolution: res,
            cols,
            rows,
            blocked: vec![false; cols * rows],
        };
        let r = config.inflation;
        for row in 0..rows {
            for col in 0..cols {
                let p = grid.center((col, row));
                let near_edge = p[0] - min[0] < r
                    || max[0] - p[0] < r
                    || p[1] - min[1] < r
                    || max[1] - p[1] < r;
                if near_edge {
                    grid.blocked[row * cols + col] = true;
                }
            }
        }
        for o in obstacles {
            let (lo, hi) = o.shape.aabb();
            let (c0, r0) = grid.clamped_cell([lo[0] - r, lo[1] - r]);
            let (c1, r1) = grid.clamped_cell([hi[0] + r, hi[1] + r]);
            for row in r0..=r1 {
                for col in c0..=c1 {
                    let idx = row * cols + col;
                    if !grid.blocked[idx] && o.shape.signed_distance(grid.center((col, row))) <= r {
                        grid.blocked[idx] = true;
                    }
                }
            }
        }
        grid
    }

    /// Cell size in metres.
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    /// Number of columns (along x).
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Number of rows (along y).
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// World position of a cell's centre.
    pub fn center(&self, (col, row): Cell) -> [f64; 2] {
        [
            self.origin[0] + (col as f64 + 0.5) * self.resolution,
            self.origin[1] + (row as f64 + 0.5) * self.resolution,
        ]
    }
    /// The cell holding a point, if inside the grid.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<Cell> {
        let c = ((p[0] - self.origin[0]) / self.resolution).floor();
        let r = ((p[1] - self.origin[1]) / self.resolution).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.cols && (r as usize) < self.rows)
            .then_some((c as usize, r as usize))
    }
    fn clamped_cell(&self, p: [f64; 2]) -> Cell {
        let c = ((p[0] - self.origin[0]) / self.resolution).floor().max(0.0) as usize;
        let r = ((p[1] - self.origin[1]) / self.resolution).floor().max(0.0) as usize;
        (c.min(self.cols - 1), r.min(self.rows - 1))
    }
    /// Whether a cell is free.
    pub fn is_free(&self, (col, row): Cell) -> bool {
        !self.blocked[row * self.cols + col]
    }
    /// Whether the robot centre may stand at a point.
    pub fn is_free_point(&self, p: [f64; 2]) -> bool {
        self.cell_of(p).is_some_and(|c| self.is_free(c))
    }
    /// Fraction of cells that are free.
    pub fn free_fraction(&self) -> f64 {
        self.blocked.iter().filter(|b| !**b).count() as f64 / self.blocked.len() as f64
    }

    /// Whether the straight segment `a -> b` crosses only free cells
    /// (sampled at a quarter cell).
    pub fn segment_free(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = ((len / (self.resolution * 0.25)).ceil() as usize).max(1);
        (0..=n).all(|i| {
            let t = i as f64 / n as f64;
            self.is_free_point([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])])
        })
    }

    /// The free cell nearest to `p` within `max_radius` metres (the cell of `p` itself when free).
    pub fn nearest_free(&self, p: [f64; 2], max_radius: f64) -> Option<Cell> {
        let reach = (max_radius / self.resolution).ceil() as i64;
        let col = ((p[0] - self.origin[0]) / self.resolution).floor() as i64;
        let row = ((p[1] - self.origin[1]) / self.resolution).floor() as i64;
        let mut best: Option<(f64, Cell)> = None;
        for dr in -reach..=reach {
            for dc in -reach..=reach {
                let (c, r) = (col + dc, row + dr);
                if c < 0 || r < 0 || c as usize >= self.cols || r as usize >= self.rows {
                    continue;
                }
                let cell = (c as usize, r as usize);
                if !self.is_free(cell) {
                    continue;
                }
                let q = self.center(cell);
                let d = (q[0] - p[0]).hypot(q[1] - p[1]);
                if d <= max_radius && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, cell));
                }
            }
        }
        best.map(|(_, c)| c)
    }

    /// Connected-component label of every free cell (8-connected, no corner
    /// cutting); `u32::MAX` for blocked cells. Labels count from 0.
    pub fn components(&self) -> Vec<u32> {
        let mut label = vec![u32::MAX; self.blocked.len()];
        let mut next = 0u32;
        let mut stack = Vec::new();
        for start in 0..self.blocked.len() {
            if self.blocked[start] || label[start] != u32::MAX {
                continue;
            }
            label[start] = next;
            stack.push(start);
            while let Some(i) = stack.pop() {
                let cell = (i % self.cols, i / self.cols);
                for (n, _) in self.neighbours(cell) {
                    let j = n.1 * self.cols + n.0;
                    if label[j] == u32::MAX {
                        label[j] = next;
                        stack.push(j);
                    }
                }
            }
            next += 1;
        }
        label
    }

    /// Cells per free region, indexed by the labels of [`OccupancyGrid::components`].
    fn region_sizes(labels: &[u32]) -> Vec<usize> {
        let mut sizes = Vec::new();
        for &l in labels.iter().filter(|l| **l != u32::MAX) {
            if sizes.len() <= l as usize {
                sizes.resize(l as usize + 1, 0);
            }
            sizes[l as usize] += 1;
        }
        sizes
    }

    /// Indices (`row * cols + col`) of the free cells of the largest free
    /// region, the lowest label among equals; empty when nothing is free.
    pub fn main_region(&self) -> Vec<usize> {
        let labels = self.components();
        let sizes = Self::region_sizes(&labels);
        let Some(main) = (0..sizes.len()).rev().max_by_key(|&l| sizes[l]) else {
            return Vec::new();
        };
        (0..labels.len())
            .filter(|&i| labels[i] == main as u32)
            .collect()
    }

    /// Free cells outside the largest free region: grows when an obstacle cuts a region off.
    pub fn cells_outside_main_region(&self) -> usize {
        let sizes = Self::region_sizes(&self.components());
        sizes.iter().sum::<usize>() - sizes.iter().copied().max().unwrap_or(0)
    }

    /// Free 8-neighbours of a cell with their step cost in metres; a diagonal
    /// step needs both orthogonal cells free so paths never cut corners.
    pub fn neighbours(&self, (col, row): Cell) -> impl Iterator<Item = (Cell, f64)> + '_ {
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
        let res = self.resolution;
        STEPS.iter().filter_map(move |&(dc, dr)| {
            let c = col as i64 + dc;
            let r = row as i64 + dr;
            if c < 0 || r < 0 || c as usize >= self.cols || r as usize >= self.rows {
                return None;
            }
            let cell = (c as usize, r as usize);
            if !self.is_free(cell) {
                return None;
            }
            if dc != 0
                && dr != 0
                && !(self.is_free((c as usize, row)) && self.is_free((col, r as usize)))
            {
                return None;
            }
            let cost = if dc != 0 && dr != 0 {
                res * std::f64::consts::SQRT_2
            } else {
                res
            };
            Some((cell, cost))
        })
    }
}
