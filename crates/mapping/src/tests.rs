//! Against brute force: Bellman-Ford relaxation for the cost-to-go, a hand-placed frame for
//! the fusion; the elastic band against the distance field of a disc.

use proptest::prelude::*;

use crate::{
    ClearanceField, FuseParams, Grid2, MappingError, NO_CELL, cost_to_go, fuse_frame, smooth_path,
};

/// Path cost from every cell to the goal by relaxing every edge until nothing changes.
fn bellman_ford(cost: &[f64], h: usize, w: usize, cell: f64, goal: usize) -> Vec<f64> {
    let mut d = vec![f64::INFINITY; h * w];
    d[goal] = 0.0;
    loop {
        let mut changed = false;
        for a in 0..h * w {
            for di in -1isize..=1 {
                for dj in -1isize..=1 {
                    let (ni, nj) = ((a / w) as isize + di, (a % w) as isize + dj);
                    if (di, dj) == (0, 0)
                        || ni < 0
                        || nj < 0
                        || ni >= h as isize
                        || nj >= w as isize
                    {
                        continue;
                    }
                    let b = ni as usize * w + nj as usize;
                    let step =
                        cell * ((di * di + dj * dj) as f64).sqrt() * 0.5 * (cost[a] + cost[b]);
                    if d[b] + step < d[a] - 1e-12 {
                        d[a] = d[b] + step;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            return d;
        }
    }
}

/// The cost of walking the next steps from `start` to the goal.
fn walked(next: &[i64], cost: &[f64], w: usize, cell: f64, start: usize) -> f64 {
    let (mut a, mut total) = (start, 0.0);
    while next[a] != NO_CELL {
        let b = next[a] as usize;
        let (di, dj) = (
            (a / w) as f64 - (b / w) as f64,
            (a % w) as f64 - (b % w) as f64,
        );
        total += cell * di.hypot(dj) * 0.5 * (cost[a] + cost[b]);
        a = b;
    }
    total
}

proptest! {
    #[test]
    fn every_next_step_walks_the_cheapest_path(
        (h, w, cost, goal) in (1usize..7, 1usize..7).prop_flat_map(|(h, w)| (
            Just(h), Just(w), prop::collection::vec(0.5f64..20.0, h * w), 0..h * w,
        ))
    ) {
        let next = cost_to_go(&cost, h, w, 0.1, goal).unwrap();
        let best = bellman_ford(&cost, h, w, 0.1, goal);
        prop_assert_eq!(next[goal], NO_CELL);
        for (start, best) in best.iter().enumerate() {
            let total = walked(&next, &cost, w, 0.1, start);
            prop_assert!((total - best).abs() < 1e-9, "cell {start}: {total} vs {best}");
        }
    }
}

#[test]
fn cells_round_to_the_nearest_centre_ties_to_even() {
    let grid = Grid2::new([0.0, 0.0], 1.0, 1, 10).unwrap();
    for (x, cell) in [
        (0.49, Some(0)),
        (0.5, Some(0)),
        (1.5, Some(2)),
        (2.5, Some(2)),
        (2.51, Some(3)),
    ] {
        assert_eq!(grid.cell_of(x, 0.0), cell, "x = {x}");
    }
    for x in [-0.51, 9.5, f64::NAN, f64::INFINITY, 1e300] {
        assert_eq!(grid.cell_of(x, 0.0), None, "x = {x}");
    }
    for v in [-3.5f64, -2.5, -0.5, 0.5, 3.5, 1e10 + 0.5, 7.3, -7.7] {
        assert_eq!(crate::round_ties_even(v), v.round_ties_even(), "v = {v}");
    }
}

#[test]
fn a_wall_of_costly_cells_is_walked_round() {
    // 3 x 5, the goal at the left of the middle row, a costly column in the middle but for
    // its top cell: the path from the right goes over the top.
    let (h, w) = (3, 5);
    let mut cost = vec![1.0; h * w];
    cost[w + 2] = 100.0;
    cost[2 * w + 2] = 100.0;
    let next = cost_to_go(&cost, h, w, 1.0, w).unwrap();
    let mut path = vec![w + 4];
    while next[*path.last().unwrap()] != NO_CELL {
        path.push(next[*path.last().unwrap()] as usize);
    }
    assert!(path.contains(&2), "path {path:?} does not go over the top");
    assert_eq!(*path.last().unwrap(), w);
}

#[test]
fn bad_costs_are_refused() {
    assert!(matches!(
        cost_to_go(&[1.0, -1.0], 1, 2, 0.1, 0),
        Err(MappingError::NegativeCost { cell: 1, .. })
    ));
    assert!(matches!(
        cost_to_go(&[1.0, f64::NAN], 1, 2, 0.1, 0),
        Err(MappingError::NonFinite { .. })
    ));
    assert!(matches!(
        cost_to_go(&[1.0; 3], 1, 2, 0.1, 0),
        Err(MappingError::LengthMismatch { .. })
    ));
    assert!(cost_to_go(&[1.0; 2], 1, 2, 0.1, 2).is_err());
}

fn params() -> FuseParams {
    FuseParams {
        ground_cut: 0.6,
        hit_depth: 0.0,
        carve_dz: 0.8,
        carve_margin: 0.2,
        hit: 0.85,
        miss: -0.4,
        bounds: (-2.0, 3.5),
    }
}

#[test]
fn a_level_ray_clears_up_to_its_return_and_marks_it() {
    // 1 x 20 cells of 0.1 m along x from x = 0; the sensor at x = 0.05 (cell 0 or 1: a tie,
    // rounded to even), a return at x = 1.5 (cell 15).
    let grid = Grid2::new([0.0, 0.0], 0.1, 1, 20).unwrap();
    let mut log_odds = vec![0.0; 20];
    let ends = [[1.5, 0.0, 1.5]];
    fuse_frame(
        &mut log_odds,
        &grid,
        [0.05, 0.0, 1.5],
        &ends,
        &[true],
        &[true],
        &params(),
    )
    .unwrap();
    assert_eq!(log_odds[15], 0.85);
    // Cleared up to 0.2 short of the return: samples to x = 0.05 + 1.25 = 1.30.
    for (i, v) in log_odds.iter().enumerate().take(14) {
        assert_eq!(*v, -0.4, "cell {i}");
    }
    assert_eq!(log_odds[14], 0.0);
    assert!(log_odds[16..].iter().all(|v| *v == 0.0));
}

#[test]
fn the_ground_and_far_climbing_rays_do_not_count() {
    let grid = Grid2::new([0.0, 0.0], 0.1, 1, 40).unwrap();
    let mut log_odds = vec![0.0; 40];
    // A ground return (z = 0.3) marks nothing; a ray climbing 1 m over 3 m clears only
    // while within 0.8 m of the sensor's height: 2.4 m of its 3.16.
    let ends = [[2.0, 0.0, 0.3], [3.0, 0.0, 2.5]];
    fuse_frame(
        &mut log_odds,
        &grid,
        [0.0, 0.0, 1.5],
        &ends,
        &[true, false],
        &[false, true],
        &params(),
    )
    .unwrap();
    assert!(log_odds.iter().all(|v| *v <= 0.0), "{log_odds:?}");
    let cleared = log_odds.iter().filter(|v| **v < 0.0).count();
    assert_eq!(cleared, 25, "{log_odds:?}"); // x = 0 .. 2.4 m
}

#[test]
fn repeated_hits_saturate_at_the_bound() {
    let grid = Grid2::new([0.0, 0.0], 0.1, 1, 5).unwrap();
    let mut log_odds = vec![0.0; 5];
    for _ in 0..10 {
        fuse_frame(
            &mut log_odds,
            &grid,
            [0.0, 0.0, 1.5],
            &[[0.3, 0.0, 1.5]],
            &[true],
            &[false],
            &params(),
        )
        .unwrap();
    }
    assert_eq!(log_odds[3], 3.5);
}

#[test]
fn bad_frames_are_refused() {
    let grid = Grid2::new([0.0, 0.0], 0.1, 1, 5).unwrap();
    let mut log_odds = vec![0.0; 5];
    let nan = [[f64::NAN, 0.0, 1.0]];
    assert!(matches!(
        fuse_frame(
            &mut log_odds,
            &grid,
            [0.0; 3],
            &nan,
            &[true],
            &[true],
            &params()
        ),
        Err(MappingError::NonFinite { what: "ends" })
    ));
    assert!(matches!(
        fuse_frame(
            &mut log_odds,
            &grid,
            [0.0; 3],
            &[[0.0; 3]],
            &[true, false],
            &[true],
            &params()
        ),
        Err(MappingError::LengthMismatch {
            what: "returns",
            ..
        })
    ));
    for bad in [
        FuseParams {
            carve_margin: -0.1,
            ..params()
        },
        FuseParams {
            hit: -1.0,
            ..params()
        },
        FuseParams {
            miss: 0.4,
            ..params()
        },
        FuseParams {
            bounds: (1.0, -1.0),
            ..params()
        },
        FuseParams {
            ground_cut: f64::NAN,
            ..params()
        },
    ] {
        let refused = fuse_frame(
            &mut log_odds,
            &grid,
            [0.0; 3],
            &[[0.0; 3]],
            &[true],
            &[true],
            &bad,
        );
        assert!(
            matches!(refused, Err(MappingError::InvalidParams(_))),
            "{bad:?}"
        );
    }
    assert!(Grid2::new([0.0, 0.0], 0.0, 1, 5).is_err());
    assert!(Grid2::new([0.0, 0.0], 0.1, 0, 5).is_err());
}

/// The clearance of a disc of `radius` at the origin on a (n x n) grid of `cell` m centred
/// on it.
fn disc_grid(radius: f64, cell: f64, n: usize) -> (Vec<f64>, [f64; 2]) {
    let origin = [-(n as f64 - 1.0) * cell / 2.0; 2];
    let values = (0..n * n)
        .map(|k| {
            let (i, j) = (k / n, k % n);
            let (x, y) = (origin[0] + cell * j as f64, origin[1] + cell * i as f64);
            x.hypot(y) - radius
        })
        .collect();
    (values, origin)
}

#[test]
fn the_band_reads_the_disc_and_keeps_its_floor() {
    let n = 161;
    let (values, origin) = disc_grid(1.0, 0.05, n);
    let field = ClearanceField::new(&values, n, n, origin, 0.05).unwrap();
    assert!((field.at([2.0, 0.0]) - 1.0).abs() < 1e-3);
    let g = field.gradient([0.0, 2.03]);
    assert!(g[0].abs() < 0.02 && (g[1] - 1.0).abs() < 0.02, "{g:?}");
    // A bow round the disc at 1.6 m from its centre, between fixed ends on the x axis.
    let mut path: Vec<[f64; 2]> = (0..=40)
        .map(|k| {
            let a = std::f64::consts::PI * (1.0 - k as f64 / 40.0);
            [1.6 * a.cos(), 1.6 * a.sin()]
        })
        .collect();
    path.insert(0, [-3.0, 0.0]);
    path.push([3.0, 0.0]);
    let length = |p: &[[f64; 2]]| {
        p.windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .sum::<f64>()
    };
    let before = length(&path);
    smooth_path(&mut path, &field, 0.8, 0.4, 300, 0.3).unwrap();
    assert!(length(&path) < before);
    assert!(path.iter().all(|p| field.at(*p) >= 0.4 - 1e-9));
    assert_eq!((path[0], path[path.len() - 1]), ([-3.0, 0.0], [3.0, 0.0]));
    let mut straight = vec![[-3.0, 2.0], [0.0, 2.0], [3.0, 2.0]];
    smooth_path(&mut straight, &field, 0.5, 0.4, 50, 0.3).unwrap();
    assert!(straight[1][0].abs() < 1e-12 && (straight[1][1] - 2.0).abs() < 1e-12);
}

#[test]
fn the_band_refuses_bad_input() {
    let (values, origin) = disc_grid(1.0, 0.1, 11);
    assert!(ClearanceField::new(&values[1..], 11, 11, origin, 0.1).is_err());
    assert!(ClearanceField::new(&values, 11, 11, origin, 0.0).is_err());
    let field = ClearanceField::new(&values, 11, 11, origin, 0.1).unwrap();
    let mut path = vec![[0.0, 0.0], [f64::NAN, 0.0], [1.0, 0.0]];
    assert!(smooth_path(&mut path, &field, 0.5, 0.4, 5, 0.3).is_err());
    let mut path = vec![[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]];
    assert!(smooth_path(&mut path, &field, f64::INFINITY, 0.4, 5, 0.3).is_err());
}
