//! Kernel tests against a direct float64 reference: every point binned by the exact formula.

use crate::classify::Isa;
use crate::{CloudView, PillarGrid, RayPillarizer};

mod properties;

/// The image by every instruction set this CPU has; they must all equal `expected`.
fn assert_all_isas(grid: &PillarGrid, view: CloudView<'_>, expected: &[f32], what: &str) {
    for isa in Isa::available() {
        assert_eq!(
            grid.pillarize_with_isa(view, isa),
            expected,
            "{what}, {isa:?}"
        );
    }
    assert_eq!(grid.pillarize(view), expected, "{what}, best");
}

/// The reference: one exact float64 bin per point, min-reduced.
fn reference(grid: &PillarGrid, points: &[[f32; 3]]) -> Vec<f32> {
    let mut img = vec![grid.empty_value(); grid.len()];
    for p in points {
        if let Some((pixel, r)) = grid.exact_bin_of_point(*p) {
            img[pixel] = img[pixel].min(r);
        }
    }
    img
}

/// A small deterministic generator, so the tests need no RNG crate.
struct SplitMix(u64);
impl SplitMix {
    fn next_f32(&mut self, lo: f32, hi: f32) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 40) as f32 / (1u64 << 24) as f32)
    }
}

fn random_cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = SplitMix(seed);
    (0..n)
        .map(|_| {
            [
                rng.next_f32(-12.0, 12.0),
                rng.next_f32(-12.0, 12.0),
                rng.next_f32(-6.0, 6.0),
            ]
        })
        .collect()
}

fn flat(points: &[[f32; 3]]) -> Vec<f32> {
    points.iter().flatten().copied().collect()
}

#[test]
fn random_clouds_match_the_reference_exactly() {
    let grids = [
        PillarGrid::default(),
        PillarGrid::new(-3.0, 3.1, 0.01, 0.0, std::f64::consts::PI, 0.02, 0.0, 5.0).unwrap(),
        PillarGrid::new(
            -std::f64::consts::PI,
            std::f64::consts::PI,
            0.3,
            1.0,
            2.0,
            0.05,
            0.5,
            30.0,
        )
        .unwrap(),
    ];
    for (g, grid) in grids.iter().enumerate() {
        for seed in 0..5 {
            let pts = random_cloud(20_000, seed * 10 + g as u64);
            let data = flat(&pts);
            let view = CloudView::new(&data, 3).unwrap();
            assert_all_isas(
                grid,
                view,
                &reference(grid, &pts),
                &format!("grid {g} seed {seed}"),
            );
        }
    }
}

#[test]
fn points_on_bin_edges_match_the_reference() {
    let grid = PillarGrid::default();
    let mut pts = Vec::new();
    // Directions exactly on every azimuth and polar edge, at several ranges.
    for i in 0..=grid.n_theta() {
        for j in 0..=grid.n_phi() {
            let theta = grid.theta_min + i as f64 * grid.dtheta;
            let phi = grid.phi_min + j as f64 * grid.dphi;
            for r in [0.1f64, 1.0, 3.3, 12.0] {
                pts.push([
                    (r * phi.sin() * theta.cos()) as f32,
                    (r * phi.sin() * theta.sin()) as f32,
                    (r * phi.cos()) as f32,
                ]);
            }
        }
    }
    // Axes, signed zeros, the r_min boundary, non-finite rows.
    for p in [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [-1.0, -0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
        [0.1, 0.0, 0.0],
        [0.0999, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [f32::NAN, 1.0, 0.0],
        [1.0, f32::INFINITY, 0.0],
        [1e30, 1e30, -1e30],
        [3e38, 1.0, -3e38],
    ] {
        pts.push(p);
    }
    let data = flat(&pts);
    assert_eq!(
        grid.pillarize(CloudView::new(&data, 3).unwrap()),
        reference(&grid, &pts)
    );
}

#[test]
fn extra_columns_are_ignored() {
    let grid = PillarGrid::default();
    let pts = random_cloud(5000, 7);
    let with_intensity: Vec<f32> = pts
        .iter()
        .flat_map(|p| [p[0], p[1], p[2], 42.0, -1.0])
        .collect();
    let view = CloudView::new(&with_intensity, 5).unwrap();
    assert_all_isas(&grid, view, &reference(&grid, &pts), "5 columns");
    // A cloud whose length is not a multiple of the SIMD width or the chunk.
    let odd = flat(&pts[..777]);
    assert_all_isas(
        &grid,
        CloudView::new(&odd, 3).unwrap(),
        &reference(&grid, &pts[..777]),
        "tail",
    );
}

#[test]
fn empty_cloud_is_all_r_max_and_bad_layouts_are_refused() {
    let grid = PillarGrid::default();
    let img = grid.pillarize(CloudView::new(&[], 3).unwrap());
    assert!(img.iter().all(|&v| v == 10.0));
    assert!(CloudView::new(&[1.0, 2.0], 2).is_err());
    assert!(CloudView::new(&[1.0, 2.0, 3.0, 4.0], 3).is_err());
    let mut short = vec![0.0; 5];
    assert!(
        grid.pillarize_into(CloudView::new(&[], 3).unwrap(), &mut short)
            .is_err()
    );
}

#[test]
fn batch_equals_one_by_one() {
    let grid = PillarGrid::default();
    let clouds: Vec<Vec<f32>> = (0..9)
        .map(|s| flat(&random_cloud(1000 + 300 * s, s as u64)))
        .collect();
    let views: Vec<CloudView<'_>> = clouds
        .iter()
        .map(|c| CloudView::new(c, 3).unwrap())
        .collect();
    let mut out = vec![0.0; views.len() * grid.len()];
    grid.pillarize_batch_into(&views, &mut out).unwrap();
    for (b, v) in views.iter().enumerate() {
        assert_eq!(
            &out[b * grid.len()..(b + 1) * grid.len()],
            grid.pillarize(*v).as_slice()
        );
    }
    assert!(grid.pillarize_batch_into(&views, &mut out[1..]).is_err());
}

#[test]
fn ray_pillarizer_equals_pillarize_of_the_ray_points() {
    let grid = PillarGrid::default();
    let mut rng = SplitMix(3);
    let dirs: Vec<[f32; 3]> = (0..4000)
        .map(|_| {
            [
                rng.next_f32(-1.0, 1.0),
                rng.next_f32(-1.0, 1.0),
                rng.next_f32(-0.8, 0.8),
            ]
        })
        .collect();
    let ranges: Vec<f32> = (0..dirs.len())
        .map(|k| match k % 7 {
            0 => f32::INFINITY,
            1 => 0.05,
            _ => rng.next_f32(0.2, 15.0),
        })
        .collect();
    let rp = RayPillarizer::new(grid, &dirs).unwrap();
    let mut img = vec![0.0; grid.len()];
    rp.image_into(&ranges, &mut img).unwrap();
    // Reference: bin the unit direction exactly, range as given.
    let mut expected = vec![grid.empty_value(); grid.len()];
    for (d, &r) in dirs.iter().zip(&ranges) {
        let [x, y, z] = d.map(f64::from);
        let n = (x * x + y * y + z * z).sqrt();
        if let Some(p) = grid.exact_bin_of_direction(x, y, z, n)
            && f64::from(r) >= grid.r_min
        {
            expected[p] = expected[p].min(r);
        }
    }
    assert_eq!(img, expected);
    // The in-view path gives the same image from only the rays that matter.
    let in_view: Vec<f32> = rp.rays_in_view().map(|k| ranges[k]).collect();
    let mut img2 = vec![0.0; grid.len()];
    rp.image_from_in_view_into(&in_view, &mut img2).unwrap();
    assert_eq!(img2, expected);
    assert!(RayPillarizer::new(grid, &[[0.0, 0.0, 0.0]]).is_err());
    assert!(rp.image_into(&ranges[1..], &mut img).is_err());
}
