//! Property tests of the filter's invariants on generated scenes (returns in some columns,
//! any velocity, heading and goal side, with and without the band), against the tracking model
//! and the candidate search written out here from the crate docs. Deterministic by default (a
//! fixed seed); `PROPTEST_RNG_SEED` picks another.

use std::f64::consts::{FRAC_PI_2, PI};

use proptest::prelude::*;
use proptest::test_runner::RngSeed;

use crate::{ACTION_DIM, STATE_DIM, ShieldParams, filter_batch};

/// `cases` cases from a fixed seed unless `PROPTEST_RNG_SEED` is set; no regression files.
fn config(cases: u32) -> ProptestConfig {
    let base = ProptestConfig::default();
    ProptestConfig {
        cases,
        failure_persistence: None,
        rng_seed: match base.rng_seed {
            RngSeed::Random => RngSeed::Fixed(0x5A1E_F11E),
            fixed => fixed,
        },
        ..base
    }
}

/// Slack for comparing clearances of a command with those of its float32 round trip.
const TOL: f64 = 1e-5;

/// One env's inputs.
#[derive(Debug, Clone)]
struct Case {
    params: ShieldParams,
    n_phi: usize,
    n_theta: usize,
    image: Vec<f32>,
    state: Vec<f32>,
    aoi: f32,
    action: [f32; 3],
}

impl Case {
    /// The obstacle points: per column the nearest return (none within 1e-3 of r_max) at the
    /// column's centre azimuth, moved back by the flight since the frame, v0 * aoi.
    fn points(&self) -> Vec<[f64; 2]> {
        let p = &self.params;
        let v0 = self.v0();
        (0..self.n_theta)
            .filter_map(|c| {
                let r = (0..self.n_phi)
                    .map(|row| f64::from(self.image[row * self.n_theta + c]))
                    .fold(f64::INFINITY, f64::min);
                (r < p.r_max - 1e-3).then(|| {
                    let theta = p.theta_min + (c as f64 + 0.5) * p.dtheta;
                    let aoi = f64::from(self.aoi);
                    [r * theta.cos() - v0[0] * aoi, r * theta.sin() - v0[1] * aoi]
                })
            })
            .collect()
    }

    fn v0(&self) -> [f64; 2] {
        [f64::from(self.state[7]), f64::from(self.state[8])]
    }

    /// (y - y_goal, sin yaw, cos yaw): the goal offset turned into the world by the attitude.
    fn band_position(&self) -> (f64, f64, f64) {
        let s = self.state.iter().map(|&v| f64::from(v)).collect::<Vec<_>>();
        let (w, x, y, z) = (s[3], s[4], s[5], s[6]);
        let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
        let world_y = 2.0 * (x * y + w * z) * s[0]
            + (1.0 - 2.0 * (x * x + z * z)) * s[1]
            + 2.0 * (y * z - w * x) * s[2];
        (-world_y, yaw.sin(), yaw.cos())
    }

    /// Least distance to any point (and to the band's edges) of the path flown under `command`
    /// (m/s): dead time, then v approaches the command at rate 1 / tau with |dv/dt| <= a_max.
    fn clearance(&self, command: [f64; 2]) -> f64 {
        let p = &self.params;
        let points = self.points();
        let band = p.half_width.map(|w| (self.band_position(), w));
        let steps = ((p.horizon / p.dt).round_ties_even() as usize).max(1);
        let (mut v, mut pos) = (self.v0(), [0.0f64; 2]);
        let mut least = f64::INFINITY;
        for t in 0..steps {
            if t as f64 * p.dt >= p.delay {
                let acc = [(command[0] - v[0]) / p.tau, (command[1] - v[1]) / p.tau];
                let norm = (acc[0] * acc[0] + acc[1] * acc[1]).sqrt();
                let scale = 1.0f64.min(p.a_max / norm.max(1e-12));
                v = [v[0] + acc[0] * scale * p.dt, v[1] + acc[1] * scale * p.dt];
            }
            pos = [pos[0] + v[0] * p.dt, pos[1] + v[1] * p.dt];
            for q in &points {
                least = least.min(((pos[0] - q[0]).powi(2) + (pos[1] - q[1]).powi(2)).sqrt());
            }
            if let Some(((lateral, s, c), w)) = band {
                least = least.min(w - (lateral + s * pos[0] + c * pos[1]).abs());
            }
        }
        least
    }

    /// The action's horizontal command in m/s (action read inside [-1, 1]).
    fn command(&self) -> [f64; 2] {
        let v = self.params.v_max;
        [
            f64::from(self.action[0]).clamp(-1.0, 1.0) * v[0],
            f64::from(self.action[1]).clamp(-1.0, 1.0) * v[1],
        ]
    }

    /// The moving candidates (every direction across +-90 deg at every speed fraction of the
    /// command's speed, clipped to the action box), then the stop.
    fn candidates(&self) -> Vec<[f64; 2]> {
        let p = &self.params;
        let c = self.command();
        let speed = (c[0] * c[0] + c[1] * c[1]).sqrt();
        let mut out = Vec::new();
        for &f in &p.speed_fractions {
            for i in 0..p.n_dirs {
                let a = -FRAC_PI_2 + PI * i as f64 / (p.n_dirs - 1) as f64;
                out.push([
                    (speed * f * a.cos()).clamp(-p.v_max[0], p.v_max[0]),
                    (speed * f * a.sin()).clamp(-p.v_max[1], p.v_max[1]),
                ]);
            }
        }
        out.push([0.0, 0.0]);
        out
    }
}

/// Run the filter on envs `cases` (all with the first case's parameters and image shape).
fn run(cases: &[Case]) -> (Vec<f32>, Vec<bool>) {
    let c0 = &cases[0];
    let flat = |f: &dyn Fn(&Case) -> Vec<f32>| cases.iter().flat_map(f).collect::<Vec<f32>>();
    let actions = flat(&|c| c.action.to_vec());
    let images = flat(&|c| c.image.clone());
    let states = flat(&|c| c.state.clone());
    let aois = flat(&|c| vec![c.aoi]);
    let mut out = vec![0.0; cases.len() * ACTION_DIM];
    let mut over = vec![false; cases.len()];
    filter_batch(
        &c0.params,
        &actions,
        &images,
        (c0.n_phi, c0.n_theta),
        &states,
        &aois,
        &mut out,
        &mut over,
    )
    .expect("generated inputs are valid");
    (out, over)
}

fn params() -> impl Strategy<Value = ShieldParams> {
    (
        0.2f64..0.5,
        prop::sample::select(vec![0.4f64, 0.8]),
        0.0f64..0.1,
        2usize..24,
        prop::sample::subsequence(vec![1.0f64, 0.7, 0.4], 1..=3),
        prop::option::of(3.0f64..6.0),
    )
        .prop_map(
            |(radius, horizon, delay, n_dirs, speed_fractions, half_width)| ShieldParams {
                radius,
                horizon,
                dt: 0.05,
                delay,
                tau: 0.3,
                a_max: 4.5,
                n_dirs,
                speed_fractions,
                half_width,
                theta_min: -FRAC_PI_2,
                dtheta: PI / 30.0,
                r_max: 10.0,
                v_max: [5.0, 5.0, 2.0],
            },
        )
}

/// An env: a 2 x 30 image with returns in a few columns, a level or slightly tilted vehicle
/// at any heading and speed inside the band, the goal ahead, an action a bit beyond the box or
/// one aimed at a return.
fn case(params: ShieldParams) -> impl Strategy<Value = Case> {
    let (n_phi, n_theta) = (2usize, 30usize);
    (
        prop::collection::vec(prop::option::weighted(0.1, 0.6f32..6.0), n_phi * n_theta),
        (-PI..PI, -0.1f64..0.1),
        prop::array::uniform2(-1.0f32..2.5),
        (1.0f32..20.0, -2.5f32..2.5),
        0.0f32..0.12,
        prop::array::uniform3(-1.3f32..1.3),
        prop::option::of((0..n_theta, 0.7f32..2.5, 0.3f32..1.0)),
    )
        .prop_map(
            move |(returns, (yaw, roll), v, (gx, gy), aoi, action, aim)| {
                let mut image: Vec<f32> = returns.iter().map(|r| r.unwrap_or(10.0)).collect();
                let mut action = action;
                // Half the envs fly at a return: the command points at column `col`'s centre.
                if let Some((col, range, speed)) = aim {
                    image[col] = range;
                    let theta = params.theta_min + (col as f64 + 0.5) * params.dtheta;
                    action[0] = speed * theta.cos() as f32;
                    action[1] = speed * theta.sin() as f32;
                }
                let (h, r) = (0.5 * yaw, 0.5 * roll);
                // q = yaw about z times roll about x, (w, x, y, z).
                let q = [
                    h.cos() * r.cos(),
                    h.cos() * r.sin(),
                    h.sin() * r.sin(),
                    h.sin() * r.cos(),
                ];
                // The goal gx ahead along world x and gy across: body frame by the yaw.
                let (sy, cy) = yaw.sin_cos();
                let (gx, gy) = (f64::from(gx), f64::from(gy));
                let mut state = vec![0.0f32; STATE_DIM];
                state[..3].copy_from_slice(&[
                    (cy * gx + sy * gy) as f32,
                    (cy * gy - sy * gx) as f32,
                    0.0,
                ]);
                for k in 0..4 {
                    state[3 + k] = q[k] as f32;
                }
                state[7..9].copy_from_slice(&v);
                Case {
                    params: params.clone(),
                    n_phi,
                    n_theta,
                    image,
                    state,
                    aoi,
                    action,
                }
            },
        )
}

proptest! {
    #![proptest_config(config(256))]

    /// A command whose predicted path keeps the radius passes bit for bit; one that does not is
    /// overridden, keeps its vertical part, and flies inside the action box: the safe candidate
    /// nearest the command (the stop only when no moving candidate is safe), or the roomiest
    /// when none is safe.
    #[test]
    fn clear_commands_pass_and_overrides_are_the_best_safe_candidate(
        c in params().prop_flat_map(case)
    ) {
        let (out, over) = run(std::slice::from_ref(&c));
        let radius = c.params.radius;
        let room = c.clearance(c.command());
        // Away from the boundary the decision is the model's.
        if (room - radius).abs() > TOL {
            prop_assert_eq!(over[0], room < radius, "clearance {}", room);
        }
        prop_assert_eq!(out[2].to_bits(), c.action[2].to_bits());
        if !over[0] {
            let bits = |a: &[f32]| a.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&out), bits(&c.action));
            return Ok(());
        }
        prop_assert!(out[..2].iter().all(|v| (-1.0..=1.0).contains(v)), "{:?}", out);
        let v = c.params.v_max;
        let chosen = [f64::from(out[0]) * v[0], f64::from(out[1]) * v[1]];
        let cands = c.candidates();
        let rooms: Vec<f64> = cands.iter().map(|&k| c.clearance(k)).collect();
        // A candidate on the boundary may be judged either way by rounding: no verdict.
        if rooms.iter().any(|r| (r - radius).abs() <= TOL) {
            return Ok(());
        }
        let stop = cands.len() - 1;
        let moving_safe = rooms[..stop].iter().any(|&r| r >= radius + TOL);
        let any_safe = moving_safe || rooms[stop] >= radius + TOL;
        let chosen_room = c.clearance(chosen);
        let cost = |k: [f64; 2]| {
            let command = c.command();
            (k[0] - command[0]).powi(2) + (k[1] - command[1]).powi(2)
        };
        if moving_safe {
            prop_assert!(chosen_room >= radius - TOL, "unsafe pick {:?}: {}", chosen, chosen_room);
            prop_assert!(chosen != [0.0, 0.0] || rooms[..stop].iter().zip(&cands)
                .any(|(&r, k)| r >= radius && *k == [0.0, 0.0]), "stopped with a safe move");
            for (k, &r) in cands[..stop].iter().zip(&rooms) {
                if r >= radius + TOL {
                    prop_assert!(cost(chosen) <= cost(*k) + 1e-4,
                        "{:?} is nearer the command than {:?}", k, chosen);
                }
            }
        } else if any_safe {
            prop_assert_eq!((out[0], out[1]), (0.0, 0.0), "the stop is the only safe candidate");
        } else {
            let best = rooms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(chosen_room >= best - TOL, "not the roomiest: {} < {}", chosen_room, best);
        }
    }

    /// An empty view and no band: every action passes unchanged.
    #[test]
    fn an_empty_view_without_band_passes_everything(
        c in params().prop_flat_map(case)
    ) {
        let mut c = c;
        c.image.iter_mut().for_each(|r| *r = 10.0);
        c.params.half_width = None;
        let (out, over) = run(std::slice::from_ref(&c));
        prop_assert!(!over[0]);
        prop_assert_eq!(out, c.action.to_vec());
    }

    /// Envs of a batch are independent and the filter is deterministic: a batch gives each env
    /// what it gets alone, twice over.
    #[test]
    fn batches_are_deterministic_and_envs_independent(
        cases in params().prop_flat_map(|p| prop::collection::vec(case(p), 1..6))
    ) {
        let (out, over) = run(&cases);
        prop_assert_eq!(run(&cases), (out.clone(), over.clone()));
        for (k, c) in cases.iter().enumerate() {
            let (one, one_over) = run(std::slice::from_ref(c));
            prop_assert_eq!(&out[3 * k..3 * k + 3], one.as_slice());
            prop_assert_eq!(over[k], one_over[0]);
        }
    }
}
