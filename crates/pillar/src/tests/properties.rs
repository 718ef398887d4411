//! Property tests: generated grids and clouds (random points, points on bin edges, signed
//! zeros, non-finite, too near and too far), the kernel under every instruction set against
//! paper Eq. 1-2 written out here in float64, independent of the crate's own exact path.
//! Deterministic by default (a fixed seed); `PROPTEST_RNG_SEED` picks another.

use std::f64::consts::PI;

use proptest::prelude::*;
use proptest::test_runner::RngSeed;

use crate::classify::Isa;
use crate::{CloudView, PillarGrid, RayPillarizer};

/// `cases` cases from a fixed seed unless `PROPTEST_RNG_SEED` is set; no regression files.
fn config(cases: u32) -> ProptestConfig {
    let base = ProptestConfig::default();
    ProptestConfig {
        cases,
        failure_persistence: None,
        rng_seed: match base.rng_seed {
            RngSeed::Random => RngSeed::Fixed(0x9111_A125),
            fixed => fixed,
        },
        ..base
    }
}

/// The pixel of direction (x, y, z) with norm r by Eq. 1: theta = atan2(y, x),
/// phi = arccos(z / r), column floor((theta - theta_min) / dtheta), row
/// floor((phi - phi_min) / dphi); None outside the grid's n_phi x n_theta bins.
fn eq1_pixel(g: &PillarGrid, [x, y, z]: [f64; 3], r: f64) -> Option<usize> {
    let theta = y.atan2(x);
    let phi = (z / r).acos();
    let col = ((theta - g.theta_min) / g.dtheta).floor();
    let row = ((phi - g.phi_min) / g.dphi).floor();
    let (rows, cols) = g.shape();
    if col >= 0.0 && col < cols as f64 && row >= 0.0 && row < rows as f64 {
        Some(row as usize * cols + col as usize)
    } else {
        None
    }
}

/// Eq. 2: every pixel the least float32 range r = |p| of its points, r_max when none comes
/// nearer. A point with a non-finite coordinate, r < r_min or r = 0 is ignored.
fn eq2_image(g: &PillarGrid, points: &[[f32; 3]]) -> Vec<f32> {
    let mut img = vec![g.r_max as f32; g.len()];
    for p in points {
        let q = p.map(f64::from);
        let r = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
        if !(r.is_finite() && r >= g.r_min && r > 0.0) {
            continue;
        }
        if let Some(pixel) = eq1_pixel(g, q, r) {
            let r = r as f32;
            if r < img[pixel] {
                img[pixel] = r;
            }
        }
    }
    img
}

/// A valid grid: any azimuth window up to a full turn, any polar window in [0, pi], steps that
/// are or are not divisors of the span, any range window.
fn grid() -> impl Strategy<Value = PillarGrid> {
    (
        -PI..0.5,
        0.2..2.0 * PI,
        1usize..90,
        0.0..2.6,
        0.05..PI,
        1usize..40,
        prop::bool::ANY,
        0.0..1.0,
        0.5..30.0,
    )
        .prop_filter_map(
            "a grid with bins",
            |(t0, t_span, nt, p0, p_span, np, exact, r_min, r_span): (
                f64,
                f64,
                usize,
                f64,
                f64,
                usize,
                bool,
                f64,
                f64,
            )| {
                let p1 = (p0 + p_span).min(PI);
                let stretch = if exact { 1.0 } else { 1.37 };
                PillarGrid::new(
                    t0,
                    t0 + t_span,
                    stretch * t_span / nt as f64,
                    p0,
                    p1,
                    stretch * (p1 - p0) / np as f64,
                    r_min,
                    r_min + r_span,
                )
                .ok()
            },
        )
}

/// A point: anywhere around the sensor, on a bin edge of `g`, or one of the awkward values.
fn point(g: PillarGrid) -> impl Strategy<Value = [f32; 3]> {
    let reach = 1.5 * g.r_max as f32;
    let (rows, cols) = g.shape();
    prop_oneof![
        6 => prop::array::uniform3(-reach..reach),
        3 => (0..=cols, 0..=rows, 0.0..1.5 * g.r_max).prop_map(move |(i, j, r)| {
            let theta = g.theta_min + i as f64 * g.dtheta;
            let phi = g.phi_min + j as f64 * g.dphi;
            [
                (r * phi.sin() * theta.cos()) as f32,
                (r * phi.sin() * theta.sin()) as f32,
                (r * phi.cos()) as f32,
            ]
        }),
        1 => prop::sample::select(vec![
            [0.0f32, 0.0, 0.0],
            [-1.0, -0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
            [f32::NAN, 1.0, 0.0],
            [1.0, f32::INFINITY, 0.0],
            [0.0, 0.0, f32::NEG_INFINITY],
            [1e-30, 1e-30, 0.0],
            [1e30, 1e30, -1e30],
            [3e38, 1.0, -3e38],
        ]),
    ]
}

/// A grid, a cloud in it and extra columns per row (0: plain x, y, z rows).
fn scene() -> impl Strategy<Value = (PillarGrid, Vec<[f32; 3]>, usize)> {
    grid().prop_flat_map(|g| (Just(g), prop::collection::vec(point(g), 0..700), 0usize..3))
}

proptest! {
    #![proptest_config(config(96))]

    /// Every instruction set's image, the default one, and the batch call equal Eq. 1-2 bit
    /// for bit, whatever the extra columns hold.
    #[test]
    fn images_equal_eq_1_2((g, points, extra) in scene()) {
        let want = eq2_image(&g, &points);
        let stride = 3 + extra;
        let data: Vec<f32> = points
            .iter()
            .flat_map(|p| p.iter().copied().chain((0..extra).map(|k| -7.0 - k as f32)))
            .collect();
        let view = CloudView::new(&data, stride).unwrap();
        for isa in Isa::available() {
            prop_assert_eq!(g.pillarize_with_isa(view, isa), want.clone(), "{:?}", isa);
        }
        prop_assert_eq!(g.pillarize(view), want.clone());
        // The batch: the cloud and its first half, one task each.
        let half = &data[..(points.len() / 2) * stride];
        let views = [view, CloudView::new(half, stride).unwrap()];
        let mut batch = vec![0.0; 2 * g.len()];
        g.pillarize_batch_into(&views, &mut batch).unwrap();
        prop_assert_eq!(&batch[..g.len()], want.as_slice());
        let want_half = eq2_image(&g, &points[..points.len() / 2]);
        prop_assert_eq!(&batch[g.len()..], want_half.as_slice());
    }

    /// Ranges along fixed directions: each ray's pixel is its direction's by Eq. 1, and the
    /// pixel holds the least range >= r_min (NaN, inf and too-near ranges leave r_max).
    #[test]
    fn ray_images_equal_eq_1_2(
        (g, rays) in grid().prop_flat_map(|g| {
            let reach = 1.5 * g.r_max as f32;
            let range = prop_oneof![
                6 => 0.0f32..reach,
                1 => prop::sample::select(vec![f32::NAN, f32::INFINITY, 0.0, -1.0]),
            ];
            let dir = point(g).prop_filter("finite, non-zero", |d| {
                let n: f64 = d.iter().map(|&v| f64::from(v).powi(2)).sum();
                n.is_finite() && n > 0.0
            });
            (Just(g), prop::collection::vec((dir, range), 1..400))
        })
    ) {
        let (dirs, ranges): (Vec<[f32; 3]>, Vec<f32>) = rays.into_iter().unzip();
        let mut want = vec![g.r_max as f32; g.len()];
        let mut in_view = Vec::new();
        for (k, (d, &r)) in dirs.iter().zip(&ranges).enumerate() {
            let q = d.map(f64::from);
            let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
            if let Some(pixel) = eq1_pixel(&g, q, n) {
                in_view.push(k);
                if f64::from(r) >= g.r_min && r < want[pixel] {
                    want[pixel] = r;
                }
            }
        }
        let rp = RayPillarizer::new(g, &dirs).unwrap();
        prop_assert_eq!(rp.rays_in_view().collect::<Vec<_>>(), in_view.clone());
        let mut img = vec![0.0; g.len()];
        rp.image_into(&ranges, &mut img).unwrap();
        prop_assert_eq!(&img, &want);
        let seen: Vec<f32> = in_view.iter().map(|&k| ranges[k]).collect();
        rp.image_from_in_view_into(&seen, &mut img).unwrap();
        prop_assert_eq!(&img, &want);
    }
}
