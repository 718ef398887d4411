//! Behaviour of the batched environment through its public API: output shapes, determinism
//! for a seed, the outcome of each way an episode ends, the autoreset that follows, age of
//! information and frame flags under each timing, and errors for bad configurations and
//! actions (which change nothing).

use asyncnav_sim::state::{DESIRED_SPEED, GOAL_OFFSET, PREVIOUS_ACTION, QUATERNION};
use asyncnav_sim::{
    EpisodeStreams, NavBatch, NavConfig, Outcome, Outputs, REWARD_TERMS, RewardConfig, STATE_DIM,
    SensorKind, SimError, TaskConfig, Timing, TimingConfig, grid_pattern_for,
};

/// Image pixels of the default grid (13 x 60).
const PIXELS: usize = 13 * 60;

fn config(num_envs: usize, seed: u64, timing: Timing) -> NavConfig {
    NavConfig {
        num_envs,
        seed,
        timing: TimingConfig {
            timing,
            ..TimingConfig::default()
        },
        ..NavConfig::default()
    }
}

/// A short, empty course: no prisms, the goal `path` m straight ahead of the start, a fixed
/// desired speed, and a time limit of `time_limit` s.
fn empty_course(num_envs: usize, path: f32, time_limit: f32) -> NavConfig {
    let v_des = 2.0;
    NavConfig {
        task: TaskConfig {
            path_length: path,
            density: (0.0, 0.0),
            lateral: 0.0,
            v_des: (v_des, v_des),
            time_limit_factor: 1e-6,
            time_limit_slack: time_limit,
            ..TaskConfig::default()
        },
        ..config(num_envs, 3, Timing::Async)
    }
}

/// Every output as floats, for bit-for-bit comparisons.
fn snapshot(o: &Outputs) -> Vec<Vec<u32>> {
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let flags = |v: &[bool]| v.iter().map(|&b| u32::from(b)).collect::<Vec<_>>();
    vec![
        bits(&o.image),
        bits(&o.state),
        bits(&o.aoi),
        flags(&o.new_frame),
        bits(&o.reward),
        bits(&o.reward_terms),
        flags(&o.terminated),
        flags(&o.truncated),
        o.outcome.iter().map(|&c| u32::from(c)).collect(),
        bits(&o.path_length),
        bits(&o.mean_speed),
        bits(&o.mean_aoi),
        bits(&o.duration),
        bits(&o.episode_return),
        bits(&o.v_des),
        bits(&o.position),
    ]
}

/// Panic naming the first step, output and entry where two runs' snapshots differ (the whole
/// vectors would be megabytes of text).
fn assert_same_run(a: &[Vec<Vec<u32>>], b: &[Vec<Vec<u32>>], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: step counts");
    for (step, (x, y)) in a.iter().zip(b).enumerate() {
        for (field, (u, v)) in x.iter().zip(y).enumerate() {
            if let Some(k) = (0..u.len().max(v.len())).find(|&k| u.get(k) != v.get(k)) {
                panic!(
                    "{what}: step {step}, output {field}, entry {k}: {:?} vs {:?}",
                    u.get(k),
                    v.get(k)
                );
            }
        }
    }
}

fn state_row(o: &Outputs, env: usize) -> &[f32] {
    &o.state[env * STATE_DIM..(env + 1) * STATE_DIM]
}

/// Step `batch` with the same action for every env until env 0's episode ends (at most
/// `max_steps`); returns the number of steps taken.
fn step_until_end(batch: &mut NavBatch, action: [f32; 3], max_steps: usize) -> usize {
    let actions: Vec<f32> = (0..batch.num_envs()).flat_map(|_| action).collect();
    for k in 1..=max_steps {
        batch.step(&actions).unwrap();
        let o = batch.outputs();
        if o.terminated[0] || o.truncated[0] {
            return k;
        }
    }
    panic!("env 0's episode did not end in {max_steps} steps");
}

#[test]
fn reset_and_step_outputs_have_their_shapes_and_ranges() {
    let n = 3;
    let mut batch = NavBatch::new(config(n, 11, Timing::Async)).unwrap();
    assert_eq!(batch.image_shape(), (13, 60));
    let check_shapes = |o: &Outputs| {
        assert_eq!(o.image.len(), n * PIXELS);
        assert_eq!(o.state.len(), n * STATE_DIM);
        assert_eq!(o.reward_terms.len(), n * REWARD_TERMS);
        assert_eq!(o.position.len(), n * 3);
        for len in [
            o.aoi.len(),
            o.reward.len(),
            o.new_frame.len(),
            o.terminated.len(),
            o.truncated.len(),
            o.outcome.len(),
            o.path_length.len(),
            o.mean_speed.len(),
            o.mean_aoi.len(),
            o.duration.len(),
            o.episode_return.len(),
            o.v_des.len(),
        ] {
            assert_eq!(len, n);
        }
        // Ranges within [0, r_max]; the quaternion is unit.
        assert!(o.image.iter().all(|&r| (0.0..=10.0).contains(&r)));
        for env in 0..n {
            let q = &state_row(o, env)[QUATERNION.range()];
            let norm: f32 = q.iter().map(|v| v * v).sum();
            assert!((norm - 1.0).abs() < 1e-5, "{q:?}");
        }
    };
    let o = batch.outputs();
    check_shapes(o);
    // A reset: a new frame at AoI 0, nothing earned, no episode over, at rest facing the goal.
    assert!(o.new_frame.iter().all(|&f| f));
    assert!(o.aoi.iter().all(|&a| a == 0.0));
    assert!(o.reward.iter().chain(&o.reward_terms).all(|&r| r == 0.0));
    assert!(!o.terminated.iter().chain(&o.truncated).any(|&f| f));
    assert!(o.outcome.iter().all(|&c| c == 0));
    for env in 0..n {
        let s = state_row(o, env);
        let (start, goal) = batch.start_goal(env).unwrap();
        let dist = start
            .iter()
            .zip(goal)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f32>();
        let offset = &s[GOAL_OFFSET.range()];
        // The goal straight ahead in the body frame (yawed towards it).
        assert!(
            (offset[0] - dist.sqrt()).abs() < 1e-3 && offset[1].abs() < 1e-3,
            "{offset:?}"
        );
        assert_eq!(s[PREVIOUS_ACTION.range()], [0.0; 3]);
        assert_eq!(s[DESIRED_SPEED.start], o.v_des[env]);
        assert!((1.0..=4.0).contains(&o.v_des[env]));
        assert_eq!(&o.position[3 * env..3 * env + 3], start.as_slice());
    }
    // One step: the action is clipped into [-1, 1] and reported back as the previous action.
    let actions = [0.3, -0.2, 0.1, 1.7, -3.0, 0.0, -0.5, 0.5, -1.0];
    batch.step(&actions).unwrap();
    let o = batch.outputs();
    check_shapes(o);
    let clipped = [[0.3, -0.2, 0.1], [1.0, -1.0, 0.0], [-0.5, 0.5, -1.0]];
    for (env, a) in clipped.iter().enumerate() {
        assert_eq!(&state_row(o, env)[PREVIOUS_ACTION.range()], a);
    }
    assert!(o.reward.iter().all(|r| r.is_finite() && *r != 0.0));
    assert_eq!(batch.boxes(n), None);
    assert!(batch.boxes(0).is_some_and(|b| !b.is_empty()));
}

#[test]
fn a_seed_determines_the_run_and_reset_with_it_starts_over() {
    let actions: Vec<f32> = (0..4 * 3)
        .map(|k| ((k * 7 % 11) as f32 / 5.5) - 1.0)
        .collect();
    let run = |batch: &mut NavBatch| {
        let mut snaps = vec![snapshot(batch.outputs())];
        for _ in 0..40 {
            batch.step(&actions).unwrap();
            snaps.push(snapshot(batch.outputs()));
        }
        snaps
    };
    let mut a = NavBatch::new(config(4, 21, Timing::Async)).unwrap();
    let mut b = NavBatch::new(config(4, 21, Timing::Async)).unwrap();
    let first = run(&mut a);
    assert_same_run(&first, &run(&mut b), "a twin batch");
    // The same seed through reset_all replays the steps (the reset's own new_frame flags: see
    // `a_reset_shows_its_first_frame_as_new`); another seed draws other worlds.
    a.reset_all(Some(21)).unwrap();
    assert_same_run(&first[1..], &run(&mut a)[1..], "reset_all with the seed");
    let mut c = NavBatch::new(config(4, 22, Timing::Async)).unwrap();
    assert_ne!(a.boxes(0), c.boxes(0));
    assert_ne!(first, run(&mut c));
}

#[test]
fn reaching_the_goal_terminates_with_the_goal_code_then_autoresets() {
    // Two envs: env 0 flies at the goal 3 m ahead, env 1 hovers.
    let mut batch = NavBatch::new(empty_course(2, 3.0, 30.0)).unwrap();
    let cfg = RewardConfig::default();
    let hover_state_before = state_row(batch.outputs(), 1).to_vec();
    let mut steps = 0;
    let actions = [0.4, 0.0, 0.0, 0.0, 0.0, 0.0];
    loop {
        batch.step(&actions).unwrap();
        steps += 1;
        if batch.outputs().terminated[0] {
            break;
        }
        assert!(steps < 400, "the goal was not reached");
        assert_eq!(batch.outputs().outcome[0], 0);
    }
    let o = batch.outputs();
    assert_eq!(o.outcome[0], Outcome::Goal.code());
    assert!(!o.truncated[0]);
    assert_eq!(o.reward_terms[REWARD_TERMS - 1], cfg.goal);
    // Within the goal radius (1 m) of a goal 3 m away: at least 2 m flown, in about 1 s.
    assert!(
        o.path_length[0] >= 2.0 && o.path_length[0] < 3.0,
        "{}",
        o.path_length[0]
    );
    assert!((o.duration[0] - steps as f32 * 0.01).abs() < 1e-4);
    assert!(o.mean_speed[0] > 0.5);
    assert!(o.episode_return[0] > cfg.goal * 0.5);
    // The hovering env runs on, untouched by env 0's ending.
    assert!(!o.terminated[1] && !o.truncated[1] && o.outcome[1] == 0);
    let positions = o.position.clone();
    // NEXT_STEP autoreset: the env starts over, its action ignored, nothing earned.
    batch.step(&[1.0, 1.0, 1.0, 0.0, 0.0, 0.0]).unwrap();
    let o = batch.outputs();
    assert!(!o.terminated[0] && !o.truncated[0] && o.outcome[0] == 0);
    assert_eq!(o.reward[0], 0.0);
    assert_eq!(o.aoi[0], 0.0);
    let (start, _) = batch.start_goal(0).unwrap();
    assert_eq!(&o.position[..3], start.as_slice());
    assert_ne!(&positions[..3], &o.position[..3]);
    assert_eq!(&state_row(o, 0)[PREVIOUS_ACTION.range()], &[0.0; 3]);
    // The hovering env kept its course (its goal offset barely moved).
    let hover = state_row(o, 1);
    assert!((hover[0] - hover_state_before[0]).abs() < 0.2);
}

#[test]
fn a_crash_a_limit_and_the_time_limit_end_episodes_with_their_codes() {
    // Down into the ground: a collision (terminated).
    let mut batch = NavBatch::new(empty_course(1, 20.0, 30.0)).unwrap();
    step_until_end(&mut batch, [0.0, 0.0, -1.0], 300);
    let o = batch.outputs();
    assert_eq!(o.outcome[0], Outcome::Collision.code());
    assert!(o.terminated[0] && !o.truncated[0]);
    assert_eq!(
        o.reward_terms[REWARD_TERMS - 1],
        RewardConfig::default().collision
    );
    assert!(o.position[2] < 0.5, "{:?}", &o.position);
    // Up through the ceiling: a limit violation (terminated).
    let mut batch = NavBatch::new(empty_course(1, 20.0, 30.0)).unwrap();
    step_until_end(&mut batch, [0.0, 0.0, 1.0], 300);
    let o = batch.outputs();
    assert_eq!(o.outcome[0], Outcome::Limit.code());
    assert!(o.terminated[0] && !o.truncated[0]);
    assert_eq!(
        o.reward_terms[REWARD_TERMS - 1],
        RewardConfig::default().limit
    );
    assert!(o.position[2] > TaskConfig::default().ceiling);
    // Hovering past a time limit of 0.5 s (and 1e-6 x 20 m / 2 m/s): a timeout at the first
    // tick at or after it (truncated, no terminal reward).
    let mut batch = NavBatch::new(empty_course(1, 20.0, 0.5)).unwrap();
    let steps = step_until_end(&mut batch, [0.0; 3], 300);
    let o = batch.outputs();
    assert_eq!(o.outcome[0], Outcome::Timeout.code());
    assert!(o.truncated[0] && !o.terminated[0]);
    assert_eq!(o.reward_terms[REWARD_TERMS - 1], 0.0);
    assert_eq!(steps, 51);
    assert!((o.duration[0] - 0.51).abs() < 1e-4);
}

#[test]
fn ideal_timing_shows_a_new_frame_at_aoi_zero_every_step() {
    let mut batch = NavBatch::new(config(2, 5, Timing::Ideal)).unwrap();
    let actions = [0.3, 0.1, 0.0, 0.3, -0.1, 0.0];
    let mut mean = 0.0;
    for _ in 0..30 {
        batch.step(&actions).unwrap();
        let o = batch.outputs();
        assert!(o.aoi.iter().all(|&a| a == 0.0), "{:?}", o.aoi);
        assert!(o.new_frame.iter().all(|&f| f));
        mean = o.mean_aoi[0];
    }
    assert_eq!(mean, 0.0);
}

#[test]
fn async_timing_ages_the_frame_between_arrivals() {
    let n = 3;
    let mut batch = NavBatch::new(config(n, 8, Timing::Async)).unwrap();
    let actions: Vec<f32> = (0..n).flat_map(|_| [0.3, 0.0, 0.0]).collect();
    let mut prev_aoi = batch.outputs().aoi.clone();
    let mut prev_image = batch.outputs().image.clone();
    let mut arrivals = vec![0; n];
    let steps = 100;
    for _ in 0..steps {
        batch.step(&actions).unwrap();
        let o = batch.outputs();
        for env in 0..n {
            let (a, before) = (o.aoi[env], prev_aoi[env]);
            let image = &o.image[env * PIXELS..(env + 1) * PIXELS];
            if o.new_frame[env] {
                arrivals[env] += 1;
                // A frame arrives 5-30 ms after it was measured, on a 10 ms tick.
                assert!((0.005..=0.041).contains(&a), "aoi {a} at an arrival");
            } else {
                // The same frame, one control tick older.
                assert!((a - before - 0.01).abs() < 1e-5, "aoi {before} -> {a}");
                assert_eq!(image, &prev_image[env * PIXELS..(env + 1) * PIXELS]);
            }
            // Never older than a period and the longest latency, plus a tick.
            assert!(a <= 0.1 + 0.03 + 0.01 + 1e-5, "aoi {a}");
        }
        prev_aoi = o.aoi.clone();
        prev_image = o.image.clone();
    }
    // 10 Hz frames over 1 s.
    for &k in &arrivals {
        assert!((9..=11).contains(&k), "{arrivals:?}");
    }
}

#[test]
fn sync_timing_decides_once_a_period_on_a_frame_as_old_as_the_latency() {
    let mut batch = NavBatch::new(config(2, 4, Timing::Sync)).unwrap();
    let actions = [0.3, 0.0, 0.0, 0.2, 0.1, 0.0];
    let start = batch.outputs().position.clone();
    for step in 1..=10 {
        batch.step(&actions).unwrap();
        let o = batch.outputs();
        assert!(o.new_frame.iter().all(|&f| f));
        // Measured latency_ticks (ceil(30 ms / 10 ms) = 3) ticks before the decision.
        for &a in &o.aoi {
            assert!((a - 0.03).abs() < 1e-5, "step {step}: aoi {a}");
        }
    }
    // Ten decisions are ten perception periods: a second of flight, not a tenth.
    let flown = (batch.outputs().position[0] - start[0]).abs();
    assert!(flown > 0.5, "{flown} m");
}

#[test]
fn bad_configurations_are_errors_that_name_the_rule() {
    let invalid = |c: NavConfig| match NavBatch::new(c) {
        Err(SimError::InvalidConfig(msg)) => msg,
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("accepted"),
    };
    assert!(invalid(config(0, 0, Timing::Async)).contains("num_envs"));
    let mut c = config(1, 0, Timing::Async);
    c.timing.perception_hz = 200.0;
    assert!(invalid(c).contains("perception_hz"));
    let mut c = config(1, 0, Timing::Async);
    c.task.goal_radius = -1.0;
    assert!(invalid(c).contains("goal_radius"));
    let mut c = config(1, 0, Timing::Async);
    c.v_max = [5.0, f32::NAN, 2.0];
    assert!(invalid(c).contains("v_max"));
    let mut c = config(1, 0, Timing::Sync);
    c.timing.latency_max_s = 0.2;
    assert!(invalid(c).contains("latency"));
}

#[test]
fn bad_actions_are_errors_and_change_nothing() {
    let n = 2;
    let mut batch = NavBatch::new(config(n, 9, Timing::Async)).unwrap();
    let mut twin = NavBatch::new(config(n, 9, Timing::Async)).unwrap();
    let good = [0.2, 0.0, 0.0, -0.1, 0.3, 0.0];
    batch.step(&good).unwrap();
    twin.step(&good).unwrap();
    let before = snapshot(batch.outputs());
    for bad in [
        vec![0.0; 3 * n - 1],
        vec![0.0; 3 * n + 3],
        vec![0.0, 0.0, f32::NAN, 0.0, 0.0, 0.0],
        vec![0.0, 0.0, 0.0, f32::INFINITY, 0.0, 0.0],
    ] {
        let err = batch.step(&bad).unwrap_err();
        assert!(matches!(err, SimError::InvalidConfig(_)), "{err}");
        assert_eq!(snapshot(batch.outputs()), before);
    }
    // The refused calls left no trace: the batch goes on exactly as its twin does.
    for _ in 0..5 {
        batch.step(&good).unwrap();
        twin.step(&good).unwrap();
        assert_eq!(snapshot(batch.outputs()), snapshot(twin.outputs()));
    }
}

/// The first observation of an episode is a frame no pilot has seen, after `reset_all` and
/// after an autoreset alike (the outputs' documented contract): a pilot that re-encodes only
/// new frames must not carry the previous episode's feature into the next.
#[test]
fn a_reset_shows_its_first_frame_as_new() {
    let mut batch = NavBatch::new(empty_course(1, 3.0, 30.0)).unwrap();
    step_until_end(&mut batch, [0.4, 0.0, 0.0], 400);
    batch.step(&[0.0; 3]).unwrap();
    assert!(batch.outputs().new_frame[0], "autoreset");
    for _ in 0..3 {
        batch.step(&[0.0; 3]).unwrap();
    }
    batch.reset_all(Some(3)).unwrap();
    assert!(batch.outputs().new_frame[0], "reset_all");
}

/// Assert that `batch`'s sensor casts `kind`'s pattern for its image grid, to the kind's range,
/// at `rate_hz` frames per second, with its noise drawn from `seed`.
fn assert_sensor(batch: &NavBatch, kind: SensorKind, rate_hz: f64, seed: u64) {
    let lidar = &batch.config().lidar;
    let grid = lidar.image_grid;
    let (pattern, range) = match kind {
        SensorKind::Grid => (grid_pattern_for(&grid), grid.r_max as f32),
        SensorKind::Mid360 => (asyncnav_lidar::Pattern::Mid360, 40.0),
    };
    assert_eq!(lidar.pattern, pattern, "pattern");
    assert_eq!(lidar.max_range, range, "max_range");
    assert_eq!(lidar.rate_hz, rate_hz, "frame rate");
    assert_eq!(lidar.seed, seed, "noise seed");
}

#[test]
fn the_sensor_follows_the_seed_and_perception_rate_however_the_config_is_built() {
    let (seed, perception_hz) = (7, 20.0);
    let noise = asyncnav_lidar::NoiseModel {
        range_std: 0.05,
        dropout: 0.1,
    };
    // Struct-update syntax: the sensor is the default's, fitted to seed 0 and 10 Hz.
    let mut updated = NavConfig {
        num_envs: 2,
        seed,
        timing: TimingConfig {
            perception_hz,
            ..TimingConfig::default()
        },
        ..NavConfig::default()
    };
    assert_ne!(updated.lidar.seed, seed);
    assert_ne!(updated.lidar.rate_hz, perception_hz);
    updated.lidar.noise = noise;
    // The sensor chosen before the seed and the timing are set.
    let mut sensor_first = NavConfig {
        num_envs: 2,
        ..NavConfig::default()
    };
    sensor_first.set_sensor(SensorKind::Mid360, noise);
    sensor_first.seed = seed;
    sensor_first.timing.perception_hz = perception_hz;

    let run = |config: NavConfig| {
        let mut batch = NavBatch::new(config).unwrap();
        assert_sensor(&batch, SensorKind::Mid360, perception_hz, seed);
        let actions = [0.5, 0.1, 0.0].repeat(batch.num_envs());
        (0..30)
            .map(|_| {
                batch.step(&actions).unwrap();
                snapshot(batch.outputs())
            })
            .collect::<Vec<_>>()
    };
    assert_same_run(
        &run(updated.clone()),
        &run(sensor_first),
        "struct update vs sensor first",
    );

    // The grid sensor takes the image grid's range and follows a rate set after it was chosen.
    let mut grid = NavConfig {
        num_envs: 1,
        ..updated
    };
    grid.set_sensor(SensorKind::Grid, noise);
    grid.timing.perception_hz = 15.0;
    let batch = NavBatch::new(grid).unwrap();
    assert_sensor(&batch, SensorKind::Grid, 15.0, seed);
}

/// The worlds (prism rows) of the trials a `num_envs`-env batch with trial streams
/// (`first`, `stride`) flies, by trial number, until `episodes` episodes have begun. Every
/// episode times out after a few steps, the envs' episodes unevenly (a random latency draw
/// shifts each env's ticks), so envs take trials out of order.
fn worlds_by_trial(
    num_envs: usize,
    first: u64,
    stride: u64,
    episodes: usize,
) -> std::collections::BTreeMap<u64, Vec<[f32; 7]>> {
    let cfg = NavConfig {
        streams: EpisodeStreams::Trials { first, stride },
        task: TaskConfig {
            time_limit_factor: 1e-6,
            time_limit_slack: 0.05,
            ..TaskConfig::default()
        },
        ..config(num_envs, 21, Timing::Async)
    };
    let mut batch = NavBatch::new(cfg).unwrap();
    let mut worlds = std::collections::BTreeMap::new();
    let action = vec![0.0f32; 3 * num_envs];
    while worlds.len() < episodes {
        for i in 0..num_envs {
            let trial = batch.outputs().episode_id[i];
            assert_eq!(trial % stride, first, "env {i} flies another batch's trial");
            let world = batch.boxes(i).unwrap();
            let before = worlds.insert(trial, world.clone());
            assert!(
                before.is_none_or(|w| w == world),
                "trial {trial} changed its world"
            );
        }
        batch.step(&action).unwrap();
    }
    worlds
}

#[test]
fn trial_streams_give_each_trial_its_world_whatever_the_batch_layout() {
    let one_batch = worlds_by_trial(4, 0, 1, 12);
    let mut two_batches = worlds_by_trial(2, 0, 2, 6);
    two_batches.extend(worlds_by_trial(3, 1, 2, 6));
    let common: Vec<u64> = (0..10).collect();
    for t in &common {
        assert_eq!(one_batch.get(t), two_batches.get(t), "trial {t}");
    }
    assert_eq!(
        one_batch.keys().take(10).copied().collect::<Vec<_>>(),
        common
    );
    assert!(one_batch.values().all(|w| !w.is_empty()));
    assert_ne!(one_batch[&0], one_batch[&4], "trials meet different worlds");
    // Trial t's world is the first world env t of a per-env batch meets.
    let per_env = NavBatch::new(config(12, 21, Timing::Async)).unwrap();
    for (trial, world) in one_batch.iter().take(10) {
        assert_eq!(
            &per_env.boxes(*trial as usize).unwrap(),
            world,
            "trial {trial}"
        );
    }
    for (first, stride) in [(0, 0), (3, 3)] {
        let bad = NavConfig {
            streams: EpisodeStreams::Trials { first, stride },
            ..config(4, 21, Timing::Async)
        };
        let err = NavBatch::new(bad).err().unwrap().to_string();
        assert!(err.contains("trial_streams"), "{err}");
    }
}

#[test]
fn a_frame_holds_the_sensors_native_frame_at_any_perception_rate() {
    let rays = |perception_hz: f64| {
        let mut config = NavConfig::default();
        config.timing.perception_hz = perception_hz;
        let lidar = config.fitted_lidar();
        assert_eq!(
            config.fitted_lidar().points_per_second,
            lidar.points_per_second
        );
        (lidar.points_per_second / lidar.rate_hz).round()
    };
    assert_eq!(rays(10.0), 20_000.0);
    assert_eq!(rays(100.0), 20_000.0);
    assert_eq!(rays(5.0), 20_000.0);
}

/// Actions that vary by env and step, and send some envs into trees (so episodes end and
/// autoreset within the run).
fn varied_actions(num_envs: usize, step: usize) -> Vec<f32> {
    (0..3 * num_envs)
        .map(|k| {
            let wiggle = (((k * 7 + step * 13) % 17) as f32 / 8.0 - 1.0) * 0.2;
            // Env e flies full speed ahead, sideways or up: each ends soon, by a tree or a limit.
            let push = if k % 3 == (k / 3) % 3 { 1.0 } else { 0.0 };
            (push + wiggle).clamp(-1.0, 1.0)
        })
        .collect()
}

#[test]
fn a_restored_snapshot_continues_exactly_where_the_batch_was() {
    for timing in [Timing::Async, Timing::Ideal, Timing::Sync] {
        let n = 6;
        let mut straight = NavBatch::new(config(n, 21, timing)).unwrap();
        for step in 0..150 {
            straight.step(&varied_actions(n, step)).unwrap();
        }
        let saved = straight.snapshot();
        let before = snapshot(straight.outputs());
        // Another reset seed and another history: all of it must be overwritten.
        let mut resumed = NavBatch::new(config(n, 21, timing)).unwrap();
        resumed.reset_all(Some(99)).unwrap();
        resumed.step(&varied_actions(n, 3)).unwrap();
        resumed.restore(&saved).unwrap();
        assert_eq!(
            snapshot(resumed.outputs())[..4],
            before[..4],
            "{timing:?} observation"
        );
        let mut ended = 0;
        for step in 150..400 {
            straight.step(&varied_actions(n, step)).unwrap();
            resumed.step(&varied_actions(n, step)).unwrap();
            assert_eq!(
                snapshot(resumed.outputs()),
                snapshot(straight.outputs()),
                "{timing:?}"
            );
            ended += straight
                .outputs()
                .outcome
                .iter()
                .filter(|&&c| c != 0)
                .count();
        }
        assert!(
            ended > 0,
            "{timing:?}: no episode ended, so no autoreset was compared"
        );
        assert_eq!(resumed.snapshot(), straight.snapshot());
    }
}

#[test]
fn a_bad_snapshot_is_refused_and_changes_nothing() {
    let mut batch = NavBatch::new(config(4, 5, Timing::Async)).unwrap();
    batch.step(&varied_actions(4, 0)).unwrap();
    let good = batch.snapshot();
    let other = NavBatch::new(config(3, 5, Timing::Async))
        .unwrap()
        .snapshot();
    let ideal = NavBatch::new(config(4, 5, Timing::Ideal))
        .unwrap()
        .snapshot();
    let built_otherwise = NavBatch::new(config(4, 6, Timing::Async))
        .unwrap()
        .snapshot();
    let mut long = good.clone();
    long.push(0);
    for (bad, says) in [
        (b"junk".to_vec(), "not a NavBatch snapshot"),
        (good[..good.len() - 3].to_vec(), "truncated"),
        (long, "too many"),
        (other, "3 envs"),
        (ideal, "another config"),
        (built_otherwise, "another config"),
    ] {
        let err = batch.restore(&bad).unwrap_err().to_string();
        assert!(err.contains(says), "{err}");
        assert_eq!(batch.snapshot(), good);
    }
}
