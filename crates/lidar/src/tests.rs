use crate::*;
use asyncnav_world::{Backend, ForestParams, World};

fn forest() -> World {
    World::forest(&ForestParams {
        length: 30.0,
        width: 20.0,
        keep_clear: vec![[10.0, 0.0, 1.0]],
        seed: 3,
        ..ForestParams::default()
    })
    .unwrap()
}

fn tilted() -> Pose {
    // 20 deg roll then 15 deg pitch, some yaw: a unit quaternion (w, x, y, z).
    let q = [0.95, 0.17, 0.13, 0.2];
    let n = q.iter().map(|v: &f32| v * v).sum::<f32>().sqrt();
    Pose {
        position: [10.0, 0.0, 1.5],
        quaternion: q.map(|v| v / n),
    }
}

fn rotate(q: [f32; 4], v: [f32; 3]) -> [f32; 3] {
    crate::rotation::apply(&crate::rotation::quat_to_matrix(q, "q").unwrap(), v)
}

#[test]
fn mid360_frames_follow_the_published_facts() {
    let lidar = Lidar::new(LidarConfig::default()).unwrap();
    assert_eq!(lidar.rays_per_frame(), 20_000);
    let f0 = lidar.directions(0.0).unwrap().to_vec();
    let f1 = lidar.directions(0.1).unwrap().to_vec();
    assert_ne!(f0, f1);
    assert_eq!(f0, lidar.directions(0.05).unwrap());
    for d in &f0 {
        let zenith = d[2].clamp(-1.0, 1.0).acos().to_degrees();
        assert!((37.99..=97.01).contains(&zenith), "{zenith}");
        assert!((d.iter().map(|v| v * v).sum::<f32>() - 1.0).abs() < 1e-5);
    }
    // Bundles of four on a rotating bar 8 deg long: equally spaced (to first order in the
    // small angles), 0 to 8 deg apart in zenith.
    let angle = |a: &[f32; 3], b: &[f32; 3]| {
        let c: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        c.clamp(-1.0, 1.0).acos().to_degrees()
    };
    let (mut narrowest, mut widest) = (f32::MAX, 0f32);
    for b in f0.chunks(4) {
        let zen: Vec<f32> = b.iter().map(|d| d[2].acos().to_degrees()).collect();
        if zen.iter().any(|z| !(38.5..=96.5).contains(z)) {
            continue; // clamped at the field's edge
        }
        for k in 0..3 {
            assert!((angle(&b[k], &b[k + 1]) - 8.0 / 3.0).abs() < 0.08);
        }
        let spread = (zen[3] - zen[0]).abs();
        narrowest = narrowest.min(spread);
        widest = widest.max(spread);
    }
    assert!(narrowest < 0.2 && widest > 7.9, "{narrowest} {widest}");
    // Coverage of 1 x 1 deg cells grows with integration time.
    let cover = |frames: usize| {
        let mut hit = vec![false; 360 * 60];
        for j in 0..frames {
            for d in lidar.directions(j as f64 * 0.1).unwrap() {
                let az = (d[1].atan2(d[0]).to_degrees() + 180.0) as usize % 360;
                let ze = ((d[2].acos().to_degrees() - 38.0) as usize).min(59);
                hit[ze * 360 + az] = true;
            }
        }
        hit.iter().filter(|h| **h).count() as f64 / hit.len() as f64
    };
    let (c1, c5, c20) = (cover(1), cover(5), cover(20));
    assert!(
        c1 < 0.8 && c1 < c5 && c5 < c20 && c20 > 0.95,
        "{c1} {c5} {c20}"
    );
}

#[test]
fn tilted_scans_land_on_surfaces() {
    let world = forest();
    let mount = Mount {
        translation: [0.1, 0.0, 0.05],
        rotation: [0.9914449, 0.0, 0.1305262, 0.0], // 15 deg pitch
    };
    let lidar = Lidar::new(LidarConfig {
        mount,
        max_range: 20.0,
        ..LidarConfig::default()
    })
    .unwrap();
    let pose = tilted();
    let pts = lidar.scan_points(&world, &pose, 0.3, 0).unwrap();
    assert!(pts.len() > 5000, "{}", pts.len());
    let world_pts: Vec<[f32; 3]> = pts
        .iter()
        .map(|p| {
            let v = rotate(pose.quaternion, *p);
            [0, 1, 2].map(|k| v[k] + pose.position[k])
        })
        .collect();
    let mut dist = vec![0.0; world_pts.len()];
    world
        .distance(&world_pts, Backend::Kernel, &mut dist)
        .unwrap();
    let worst = dist.iter().cloned().fold(0.0f32, f32::max);
    assert!(worst < 2e-4, "{worst}");
    // The sensor origin in the world: every point is within range of it.
    let m = rotate(pose.quaternion, mount.translation);
    for p in &world_pts {
        let r: f32 = (0..3)
            .map(|k| (p[k] - pose.position[k] - m[k]).powi(2))
            .sum::<f32>()
            .sqrt();
        assert!((0.1..=20.0001).contains(&r));
    }
}

#[test]
fn image_path_equals_pillarizing_the_full_scan() {
    let world = forest();
    let lidar = Lidar::new(LidarConfig {
        noise: NoiseModel {
            range_std: 0.02,
            dropout: 0.1,
        },
        seed: 5,
        ..LidarConfig::default()
    })
    .unwrap();
    let pose = tilted();
    for t in [0.0, 0.1, 0.73] {
        let mut ranges = vec![0.0; lidar.rays_per_frame()];
        lidar
            .scan_ranges_into(&world, &pose, t, 2, &mut ranges)
            .unwrap();
        let p = asyncnav_pillar::RayPillarizer::new(
            lidar.config().image_grid,
            lidar.directions(t).unwrap(),
        )
        .unwrap();
        let mut want = vec![0.0; lidar.image_len()];
        p.image_into(&ranges, &mut want).unwrap();
        let mut got = vec![0.0; lidar.image_len()];
        lidar
            .scan_image_into(&world, &pose, t, 2, &mut got)
            .unwrap();
        assert_eq!(got, want);
        assert!(
            got.iter()
                .any(|v| *v < lidar.config().image_grid.empty_value())
        );
    }
}

#[test]
fn batches_equal_single_scans_and_noise_is_seeded() {
    let worlds = [
        forest(),
        World::forest(&ForestParams {
            seed: 9,
            ..ForestParams::default()
        })
        .unwrap(),
    ];
    let refs: Vec<&World> = worlds.iter().collect();
    let lidar = Lidar::new(LidarConfig {
        noise: NoiseModel {
            range_std: 0.05,
            dropout: 0.2,
        },
        ..LidarConfig::default()
    })
    .unwrap();
    let poses = [
        tilted(),
        Pose {
            position: [2.0, 1.0, 2.0],
            quaternion: [1.0, 0.0, 0.0, 0.0],
        },
    ];
    let times = [0.2, 0.5];
    let r = lidar.rays_per_frame();
    let mut batch = vec![0.0; 2 * r];
    lidar
        .scan_ranges_batch(&refs, &poses, &times, &mut batch)
        .unwrap();
    let mut images = vec![0.0; 2 * lidar.image_len()];
    lidar
        .scan_image_batch(&refs, &poses, &times, &mut images)
        .unwrap();
    for e in 0..2 {
        let mut one = vec![0.0; r];
        lidar
            .scan_ranges_into(refs[e], &poses[e], times[e], e as u64, &mut one)
            .unwrap();
        assert_eq!(one, batch[e * r..(e + 1) * r]);
        let mut img = vec![0.0; lidar.image_len()];
        lidar
            .scan_image_into(refs[e], &poses[e], times[e], e as u64, &mut img)
            .unwrap();
        assert_eq!(img, images[e * img.len()..(e + 1) * img.len()]);
    }
    // Another env index draws other noise; dropout loses about 20 % of the returns.
    let mut other = vec![0.0; r];
    lidar
        .scan_ranges_into(refs[0], &poses[0], times[0], 7, &mut other)
        .unwrap();
    assert_ne!(other, batch[..r]);
    let clean = Lidar::new(LidarConfig::default()).unwrap();
    let mut exact = vec![0.0; r];
    clean
        .scan_ranges_into(refs[0], &poses[0], times[0], 0, &mut exact)
        .unwrap();
    let hits = exact.iter().filter(|v| v.is_finite()).count() as f64;
    let kept = batch[..r].iter().filter(|v| v.is_finite()).count() as f64;
    assert!((kept / hits - 0.8).abs() < 0.03, "{}", kept / hits);
    let diffs: Vec<f64> = exact
        .iter()
        .zip(&batch[..r])
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| f64::from(b - a))
        .collect();
    let std = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
    assert!((std - 0.05).abs() < 0.005, "{std}");
}

#[test]
fn grid_pattern_and_bad_arguments() {
    let grid = Pattern::Grid {
        azimuth: (
            -std::f64::consts::PI,
            std::f64::consts::PI,
            std::f64::consts::PI / 30.0,
        ),
        elevation: ((-7f64).to_radians(), 52f64.to_radians(), 5f64.to_radians()),
    };
    let lidar = Lidar::new(LidarConfig {
        pattern: grid,
        ..LidarConfig::default()
    })
    .unwrap();
    assert_eq!(lidar.rays_per_frame(), 60 * 11);
    assert_eq!(
        lidar.directions(0.0).unwrap(),
        lidar.directions(3.3).unwrap()
    );
    assert!(
        Lidar::new(LidarConfig {
            rate_hz: 0.0,
            ..LidarConfig::default()
        })
        .is_err()
    );
    assert!(
        Lidar::new(LidarConfig {
            min_range: 50.0,
            ..LidarConfig::default()
        })
        .is_err()
    );
    let w = forest();
    let mut out = vec![0.0; lidar.rays_per_frame()];
    let bad = Pose {
        position: [0.0; 3],
        quaternion: [0.0; 4],
    };
    assert!(lidar.scan_ranges_into(&w, &bad, 0.0, 0, &mut out).is_err());
    assert!(
        lidar
            .scan_ranges_into(&w, &tilted(), f64::NAN, 0, &mut out)
            .is_err()
    );
    assert!(
        lidar
            .scan_ranges_into(&w, &tilted(), 0.0, 0, &mut out[1..])
            .is_err()
    );
}
