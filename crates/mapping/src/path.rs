//! A cost-to-go field over a grid: every cell's next step towards the goal, by Dijkstra.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::MappingError;

/// The next step of the goal's cell and of cells that cannot reach it (scipy's convention).
pub const NO_CELL: i64 = -9999;

/// The 8 neighbours (row, column offsets).
const NEIGHBOURS: [(isize, isize); 8] = [
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, -1),
    (0, 1),
    (1, -1),
    (1, 0),
    (1, 1),
];

/// For each cell of a (height, width) row-major grid of square cells of `cell` m with the
/// per-metre `cost` (H * W,) of each cell, the neighbour one step nearer `goal` (a flat
/// index) along the cheapest 8-connected path, [`NO_CELL`] at the goal and where the goal
/// cannot be reached. A step between neighbours a and b costs its length times the mean of
/// their costs: the same field for a path walked either way.
pub fn cost_to_go(
    cost: &[f64],
    height: usize,
    width: usize,
    cell: f64,
    goal: usize,
) -> Result<Vec<i64>, MappingError> {
    let cells = height * width;
    if cost.len() != cells {
        return Err(MappingError::LengthMismatch {
            what: "cost",
            expected: cells,
            got: cost.len(),
        });
    }
    if goal >= cells {
        return Err(MappingError::InvalidParams(format!(
            "the goal cell must be < {cells}, got {goal}"
        )));
    }
    if !(cell.is_finite() && cell > 0.0) {
        return Err(MappingError::InvalidParams(format!(
            "cell must be > 0 m, got {cell}"
        )));
    }
    if let Some((i, &value)) = cost
        .iter()
        .enumerate()
        .find(|(_, c)| !c.is_finite() || **c < 0.0)
    {
        return if value.is_finite() {
            Err(MappingError::NegativeCost { cell: i, value })
        } else {
            Err(MappingError::NonFinite { what: "cost" })
        };
    }
    let steps = NEIGHBOURS.map(|(di, dj)| cell * ((di * di + dj * dj) as f64).sqrt());
    let mut distance = vec![f64::INFINITY; cells];
    let mut next = vec![NO_CELL; cells];
    let mut done = vec![false; cells];
    // Non-negative f64s order as their bit patterns do, so the heap keys are u64.
    let mut heap = BinaryHeap::new();
    distance[goal] = 0.0;
    heap.push(Reverse((0.0f64.to_bits(), goal)));
    while let Some(Reverse((_, a))) = heap.pop() {
        if done[a] {
            continue;
        }
        done[a] = true;
        let (i, j) = ((a / width) as isize, (a % width) as isize);
        for (&(di, dj), &step) in NEIGHBOURS.iter().zip(&steps) {
            let (ni, nj) = (i + di, j + dj);
            if ni < 0 || nj < 0 || ni >= height as isize || nj >= width as isize {
                continue;
            }
            let b = ni as usize * width + nj as usize;
            if done[b] {
                continue;
            }
            let through = distance[a] + step * 0.5 * (cost[a] + cost[b]);
            if through < distance[b] {
                distance[b] = through;
                next[b] = a as i64;
                heap.push(Reverse((through.to_bits(), b)));
            }
        }
    }
    Ok(next)
}
