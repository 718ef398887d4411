//! Behaviour of the filter on hand-built scenes; tests/test_safety.py checks it against the
//! numpy reference and the simulator.

use super::*;
use std::f64::consts::{FRAC_PI_2, PI};

mod properties;

const N_PHI: usize = 13;
const N_THETA: usize = 60;

fn params() -> ShieldParams {
    ShieldParams {
        radius: 0.33,
        horizon: 0.8,
        dt: 0.05,
        delay: 0.06,
        tau: 0.3,
        a_max: 4.5,
        n_dirs: 37,
        speed_fractions: vec![1.0, 0.7, 0.4],
        half_width: None,
        theta_min: -FRAC_PI_2,
        dtheta: PI / 60.0,
        r_max: 10.0,
        v_max: [5.0, 5.0, 2.0],
    }
}

/// An empty image, and a level state flying +x at `speed` with the goal 20 m ahead.
fn scene(speed: f32) -> (Vec<f32>, Vec<f32>) {
    let image = vec![10.0; N_PHI * N_THETA];
    let mut state = vec![0.0; STATE_DIM];
    state[0] = 20.0;
    state[3] = 1.0;
    state[7] = speed;
    (image, state)
}

/// One env through the filter: (safe action, overridden), or the filter's error.
fn try_run(
    p: &ShieldParams,
    action: &[f32],
    image: &[f32],
    n_phi: usize,
    state: &[f32],
) -> Result<([f32; 3], bool), ShieldError> {
    let mut out = [0.0; 3];
    let mut over = [false];
    filter_batch(
        p,
        action,
        image,
        (n_phi, N_THETA),
        state,
        &[0.0],
        &mut out,
        &mut over,
    )?;
    Ok((out, over[0]))
}

fn run(p: &ShieldParams, action: [f32; 3], image: &[f32], state: &[f32]) -> ([f32; 3], bool) {
    try_run(p, &action, image, N_PHI, state).unwrap()
}

#[test]
fn an_empty_view_passes_the_action_bit_for_bit() {
    let (image, state) = scene(2.5);
    let action = [0.4321, -0.1234, 0.05];
    assert_eq!(run(&params(), action, &image, &state), (action, false));
}

#[test]
fn a_return_ahead_turns_the_command_and_keeps_its_vertical_part() {
    let (mut image, state) = scene(2.5);
    for row in 0..N_PHI {
        image[row * N_THETA + 29] = 1.6;
        image[row * N_THETA + 30] = 1.6;
    }
    let (out, over) = run(&params(), [0.5, 0.0, 0.1], &image, &state);
    assert!(over);
    assert_eq!(out[2], 0.1);
    assert!(out[1].abs() > 0.05, "turned aside: {out:?}");
}

#[test]
fn a_wall_all_round_stops_the_vehicle() {
    let (mut image, state) = scene(0.0);
    image.iter_mut().for_each(|r| *r = 0.6);
    let (out, over) = run(&params(), [0.5, 0.0, 0.0], &image, &state);
    assert!(over);
    assert_eq!((out[0], out[1]), (0.0, 0.0));
}

#[test]
fn the_band_edge_turns_a_command_that_leaves_it() {
    let (image, mut state) = scene(0.0);
    state[1] = -4.6; // the goal 4.6 m to the right: the vehicle is at y - y_goal = 4.6
    let mut p = params();
    p.half_width = Some(5.0);
    let (out, over) = run(&p, [0.0, 0.5, 0.0], &image, &state);
    assert!(over);
    assert!(out[1] < 0.5, "{out:?}");
    p.half_width = None;
    assert!(!run(&p, [0.0, 0.5, 0.0], &image, &state).1);
}

#[test]
fn bad_buffers_and_parameters_are_errors_not_panics() {
    let (image, state) = scene(0.0);
    let short = try_run(&params(), &[0.0; 2], &image, N_PHI, &state);
    assert!(matches!(
        short,
        Err(ShieldError::LengthMismatch {
            what: "actions",
            ..
        })
    ));
    let nan = try_run(&params(), &[f32::NAN, 0.0, 0.0], &image, N_PHI, &state);
    assert_eq!(
        nan,
        Err(ShieldError::NonFinite {
            what: "action",
            env: 0
        })
    );
    let empty = try_run(&params(), &[0.0; 3], &[], 0, &state);
    assert!(matches!(empty, Err(ShieldError::EmptyImage { .. })));
    let mut p = params();
    p.dt = 0.5;
    assert!(p.validate().unwrap_err().to_string().contains("dt <= tau"));
    p = params();
    p.horizon = f64::INFINITY;
    assert!(p.validate().unwrap_err().to_string().contains("finite"));
    p = params();
    p.radius = 0.0;
    p.n_dirs = 1;
    let message = p.validate().unwrap_err().to_string();
    assert!(
        message.contains("radius > 0") && message.contains("n_dirs >= 2"),
        "{message}"
    );
}
