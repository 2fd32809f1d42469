//! A* on the occupancy grid with line-of-sight smoothing: geodesic distances
//! and waypoints for SPL, reachability checks, episode generation and the oracle.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::occupancy::{Cell, OccupancyGrid};

/// How far a start or goal may be snapped to the nearest free cell (metres).
/// Poses hugging an obstacle sit in its inflation ring although the body fits.
pub const SNAP_RADIUS: f64 = 0.3;

/// A smoothed shortest path.
#[derive(Clone, Debug, PartialEq)]
pub struct GeodesicPath {
    /// Waypoints from the start position to the goal position.
    pub waypoints: Vec<[f64; 2]>,
    /// Length of the polyline, metres.
    pub length: f64,
}

/// Why no path exists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PathError {
    /// The start has no free cell within [`SNAP_RADIUS`].
    #[error("the start is inside an obstacle's clearance zone (or outside the bounds)")]
    StartBlocked,
    /// The goal has no free cell within [`SNAP_RADIUS`].
    #[error("the goal is inside an obstacle's clearance zone (or outside the bounds)")]
    GoalBlocked,
    /// Start and goal lie in different free regions.
    #[error("no collision-free path connects start and goal")]
    Unreachable,
}

/// Shortest collision-free path for the robot centre from `from` to `to`.
pub fn shortest_path(
    grid: &OccupancyGrid,
    from: [f64; 2],
    to: [f64; 2],
) -> Result<GeodesicPath, PathError> {
    let start = grid
        .nearest_free(from, SNAP_RADIUS)
        .ok_or(PathError::StartBlocked)?;
    let goal = grid
        .nearest_free(to, SNAP_RADIUS)
        .ok_or(PathError::GoalBlocked)?;
    let cells = astar(grid, start, goal).ok_or(PathError::Unreachable)?;
    let mut raw = Vec::with_capacity(cells.len() + 2);
    raw.push(from);
    raw.extend(cells.iter().map(|&c| grid.center(c)));
    raw.push(to);
    let waypoints = smooth(grid, &raw);
    let length = polyline_length(&waypoints);
    Ok(GeodesicPath { waypoints, length })
}

/// Length of a polyline.
pub fn polyline_length(points: &[[f64; 2]]) -> f64 {
    points
        .windows(2)
        .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
        .sum()
}

fn astar(grid: &OccupancyGrid, start: Cell, goal: Cell) -> Option<Vec<Cell>> {
    let cols = grid.cols();
    let n = cols * grid.rows();
    let idx = |c: Cell| c.1 * cols + c.0;
    let res = grid.resolution();
    // Octile distance: exact on an 8-connected grid without obstacles.
    let h = |c: Cell| {
        let dx = (c.0 as f64 - goal.0 as f64).abs();
        let dy = (c.1 as f64 - goal.1 as f64).abs();
        res * (dx.max(dy) + (std::f64::consts::SQRT_2 - 1.0) * dx.min(dy))
    };
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    g[idx(start)] = 0.0;
    // Non-negative f64 orders like its bit pattern; ties broken by larger g (deeper first).
    open.push(Reverse((h(start).to_bits(), idx(start))));
    while let Some(Reverse((_, i))) = open.pop() {
        if closed[i] {
            continue;
        }
        closed[i] = true;
        let cell = (i % cols, i / cols);
        if cell == goal {
            let mut path = vec![cell];
            let mut j = i;
            while parent[j] != usize::MAX {
                j = parent[j];
                path.push((j % cols, j / cols));
            }
            path.reverse();
            return Some(path);
        }
        for (nb, cost) in grid.neighbours(cell) {
            let j = idx(nb);
            let cand = g[i] + cost;
            if !closed[j] && cand < g[j] {
                g[j] = cand;
                parent[j] = i;
                open.push(Reverse(((cand + h(nb)).to_bits(), j)));
            }
        }
    }
    None
}

/// Greedy string pulling: from each anchor jump to the furthest later point
/// still in straight-line sight. The exact start and goal points may sit in a
/// clearance ring, so sight from them is checked from their snapped cells.
fn smooth(grid: &OccupancyGrid, raw: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if raw.len() <= 2 {
        return raw.to_vec();
    }
    let last = raw.len() - 1;
    let probe = |i: usize| -> [f64; 2] {
        if i == 0 {
            raw[1]
        } else if i == last {
            raw[last - 1]
        } else {
            raw[i]
        }
    };
    let mut out = vec![raw[0]];
    let mut anchor = 0;
    while anchor < last {
        let mut next = anchor + 1;
        for j in (anchor + 2..=last).rev() {
            if grid.segment_free(probe(anchor), probe(j)) {
                next = j;
                break;
            }
        }
        out.push(raw[next]);
        anchor = next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Obstacle, ObstacleSource, Shape};
    use crate::occupancy::OccupancyConfig;

    fn grid_with(obstacles: &[Obstacle]) -> OccupancyGrid {
        let cfg = OccupancyConfig {
            resolution: 0.05,
            inflation: 0.3,
        };
        OccupancyGrid::from_obstacles([0.0, 0.0], [10.0, 10.0], obstacles, &cfg)
    }

    #[test]
    fn open_field_path_is_straight() {
        let grid = grid_with(&[]);
        let p = shortest_path(&grid, [1.0, 1.0], [8.0, 5.0]).unwrap();
        let euclid = 7f64.hypot(4.0);
        assert!((p.length - euclid).abs() < 0.05, "{} vs {euclid}", p.length);
        assert!(p.waypoints.len() <= 3, "{:?}", p.waypoints);
    }

    #[test]
    fn wall_forces_detour_through_gap() {
        // A wall across x = 5 from y = 0 to y = 8 leaves a gap at the top.
        let wall = Obstacle {
            shape: Shape::Obb {
                center: [5.0, 4.0],
                half: [0.1, 4.0],
                yaw: 0.0,
            },
            source: ObstacleSource::Wall(0),
        };
        let grid = grid_with(&[wall]);
        let p = shortest_path(&grid, [2.0, 2.0], [8.0, 2.0]).unwrap();
        // The clearance zone ends at y = 8.3 above the wall: the path is no shorter
        // than two straight legs to (5, 8.3) and no longer than going around the
        // square corners (4.6, 8.3) and (5.4, 8.3).
        let lower = 2.0 * 3f64.hypot(6.3);
        let upper = 2.0 * 2.6f64.hypot(6.3) + 0.8;
        assert!(
            p.length >= lower && p.length <= upper,
            "{} not in {lower}..{upper}",
            p.length
        );
        for w in p.waypoints.windows(2) {
            assert!(grid.segment_free(w[0], w[1]) || w[0] == [2.0, 2.0] || w[1] == [8.0, 2.0]);
        }
    }

    #[test]
    fn closed_wall_is_unreachable() {
        let wall = Obstacle {
            shape: Shape::Obb {
                center: [5.0, 5.0],
                half: [0.1, 5.0],
                yaw: 0.0,
            },
            source: ObstacleSource::Wall(0),
        };
        let grid = grid_with(&[wall]);
        assert_eq!(
            shortest_path(&grid, [2.0, 2.0], [8.0, 2.0]),
            Err(PathError::Unreachable)
        );
        assert_eq!(
            shortest_path(&grid, [5.0, 2.0], [8.0, 2.0]),
            Err(PathError::StartBlocked)
        );
    }
}
