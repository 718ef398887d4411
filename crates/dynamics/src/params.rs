//! Vehicle, controller and domain-randomisation parameters, with their documented defaults.
//!
//! The default vehicle is the "Hummingbird" used by NavRL and OmniDrones: 0.716 kg,
//! inertia diag(0.007, 0.007, 0.012) kg m^2, 0.17 m arms in a + layout, thrust coefficient
//! 8.54858e-6 N/(rad/s)^2, moment coefficient 1.3677728816e-7 N m/(rad/s)^2, 838 rad/s top rotor
//! speed (6.0 N per rotor, thrust/weight 3.4) and a 33 ms first-order motor lag (the middle of the
//! 28-40 ms public range). The Lee gains are the ones used with it (velocity 2.2 1/s, attitude
//! (0.7, 0.7, 0.035) N m/rad, rate (0.1, 0.1, 0.025) N m s/rad). The drag and integral values are
//! ours, not from a public source; they are stated where they are defined.

use crate::error::DynamicsError;

/// Gains and limits of the Lee velocity controller (`crate::controller`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerParams {
    /// Proportional velocity gain per world axis, 1/s (commanded acceleration per m/s of error).
    pub velocity_gain: [f32; 3],
    /// Integral gain per world axis, 1/s^2, on the deviation from the reference model (see
    /// `crate::controller`). Default 2.0 (ours): model error decays as s^2 + 2.2 s + 2
    /// (damping 0.78, about 0.9 s time constant).
    pub integral_gain: [f32; 3],
    /// Bound on the integral term's acceleration per axis, m/s^2 (anti-windup clamp). Default
    /// 5.0 m/s^2: at hover a 20 % heavier vehicle with 10 % weaker motors needs 3.3 m/s^2.
    pub integral_limit: f32,
    /// Attitude (rotation error) torque gain per body axis, N m/rad.
    pub attitude_gain: [f32; 3],
    /// Body-rate error torque gain per body axis, N m s/rad.
    pub rate_gain: [f32; 3],
    /// Largest tilt of the commanded thrust from vertical, rad. Default 35 deg.
    pub max_tilt: f32,
    /// Largest commanded body rate per axis (roll, pitch, yaw), rad/s; also bounds the yaw-rate
    /// input. Default (4, 4, 2) rad/s.
    pub max_rate: [f32; 3],
    /// Smallest vertical component of the commanded acceleration including gravity, as a
    /// fraction of g (so the thrust always points up). Default 0.25.
    pub min_vertical_accel_fraction: f32,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            velocity_gain: [2.2, 2.2, 2.2],
            integral_gain: [2.0, 2.0, 2.0],
            integral_limit: 5.0,
            attitude_gain: [0.7, 0.7, 0.035],
            rate_gain: [0.1, 0.1, 0.025],
            max_tilt: 35f32.to_radians(),
            max_rate: [4.0, 4.0, 2.0],
            min_vertical_accel_fraction: 0.25,
        }
    }
}

/// Per-env domain randomisation: each entry is a relative half-width `r`, and every randomised
/// quantity of env `i` is `nominal * (1 + r * u)` with `u` uniform in [-1, 1) drawn from the env's
/// own stream (seed, i). Every element of a vector quantity (inertia axes, gains) is drawn
/// independently, except the linear drag, whose three axes share one factor. All zero (the
/// default) means off: every env flies the nominal vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Randomization {
    /// Mass.
    pub mass: f32,
    /// Each principal moment of inertia.
    pub inertia: f32,
    /// Thrust and moment coefficients (independently).
    pub motor_constants: f32,
    /// Motor time constant.
    pub motor_time_constant: f32,
    /// Linear drag (one factor for the three body axes) and, independently, the quadratic drag.
    pub drag: f32,
    /// Every controller gain (velocity, integral, attitude, rate; per axis).
    pub gains: f32,
}

impl Randomization {
    /// The widths `randomize=True` turns on: mass ±20 %, inertia ±20 %, motor constants ±10 %,
    /// motor time constant ±30 %, drag ±50 %, gains ±10 %.
    pub fn default_ranges() -> Self {
        Self {
            mass: 0.2,
            inertia: 0.2,
            motor_constants: 0.1,
            motor_time_constant: 0.3,
            drag: 0.5,
            gains: 0.1,
        }
    }

    /// Whether any width is non-zero.
    pub fn is_enabled(&self) -> bool {
        self.named().iter().any(|(_, v)| *v != 0.0)
    }

    pub(crate) fn named(&self) -> [(&'static str, f32); 6] {
        [
            ("randomization.mass", self.mass),
            ("randomization.inertia", self.inertia),
            ("randomization.motor_constants", self.motor_constants),
            (
                "randomization.motor_time_constant",
                self.motor_time_constant,
            ),
            ("randomization.drag", self.drag),
            ("randomization.gains", self.gains),
        ]
    }
}

/// The nominal vehicle, its controller and the randomisation around it. SI units throughout.
///
/// Rotor layout (+, seen from above, body FLU): rotor 0 at +x (front), 1 at +y (left), 2 at -x
/// (back), 3 at -y (right). Rotors 0 and 2 spin clockwise seen from above, so their drag reaction
/// yaws the body positively (counter-clockwise); rotors 1 and 3 spin counter-clockwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadrotorParams {
    /// Mass, kg.
    pub mass: f32,
    /// Principal moments of inertia about body x, y, z, kg m^2.
    pub inertia: [f32; 3],
    /// Distance from the centre of mass to each rotor, m.
    pub arm_length: f32,
    /// Rotor thrust per squared rotor speed, N/(rad/s)^2.
    pub thrust_coefficient: f32,
    /// Rotor drag torque per squared rotor speed, N m/(rad/s)^2.
    pub moment_coefficient: f32,
    /// Top rotor speed, rad/s (the rotor thrust limit is thrust_coefficient * max_rotor_speed^2).
    pub max_rotor_speed: f32,
    /// First-order lag of each rotor speed to its command, s.
    pub motor_time_constant: f32,
    /// Linear drag per body axis, N s/m: force -diag(d) v_body. Default (0.1, 0.1, 0.1) (ours:
    /// 0.35 m/s^2 of deceleration at 2.5 m/s for 0.716 kg).
    pub drag_linear: [f32; 3],
    /// Quadratic drag, N s^2/m^2: force -c |v| v. Default 0 (off).
    pub drag_quadratic: f32,
    /// Gravitational acceleration, m/s^2, along world -z.
    pub gravity: f32,
    /// The velocity controller.
    pub controller: ControllerParams,
    /// Per-env randomisation (off by default).
    pub randomization: Randomization,
}

impl Default for QuadrotorParams {
    fn default() -> Self {
        Self {
            mass: 0.716,
            inertia: [0.007, 0.007, 0.012],
            arm_length: 0.17,
            thrust_coefficient: 8.54858e-6,
            moment_coefficient: 1.367_772_9e-7,
            max_rotor_speed: 838.0,
            motor_time_constant: 0.033,
            drag_linear: [0.1, 0.1, 0.1],
            drag_quadratic: 0.0,
            gravity: 9.81,
            controller: ControllerParams::default(),
            randomization: Randomization::default(),
        }
    }
}

fn check(name: &str, v: f32, ok: bool, rule: &str) -> Result<(), DynamicsError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(DynamicsError::InvalidParams(format!(
            "{name} must be {rule}, got {v}"
        )))
    }
}

impl QuadrotorParams {
    /// Largest thrust of one rotor, N.
    pub fn max_rotor_thrust(&self) -> f32 {
        self.thrust_coefficient * self.max_rotor_speed * self.max_rotor_speed
    }

    /// Rotor speed that holds the nominal vehicle in hover, rad/s.
    pub fn hover_rotor_speed(&self) -> f32 {
        (self.mass * self.gravity / (4.0 * self.thrust_coefficient)).sqrt()
    }

    /// Check every value against its domain; the error names the first offending parameter.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let c = &self.controller;
        check("mass", self.mass, self.mass > 0.0, "> 0 kg")?;
        for (i, &v) in self.inertia.iter().enumerate() {
            check(&format!("inertia[{i}]"), v, v > 0.0, "> 0 kg m^2")?;
        }
        check(
            "arm_length",
            self.arm_length,
            self.arm_length > 0.0,
            "> 0 m",
        )?;
        check(
            "thrust_coefficient",
            self.thrust_coefficient,
            self.thrust_coefficient > 0.0,
            "> 0",
        )?;
        check(
            "moment_coefficient",
            self.moment_coefficient,
            self.moment_coefficient >= 0.0,
            ">= 0",
        )?;
        check(
            "max_rotor_speed",
            self.max_rotor_speed,
            self.max_rotor_speed > 0.0,
            "> 0 rad/s",
        )?;
        check(
            "motor_time_constant",
            self.motor_time_constant,
            self.motor_time_constant > 0.0,
            "> 0 s",
        )?;
        for (i, &v) in self.drag_linear.iter().enumerate() {
            check(&format!("drag_linear[{i}]"), v, v >= 0.0, ">= 0 N s/m")?;
        }
        check(
            "drag_quadratic",
            self.drag_quadratic,
            self.drag_quadratic >= 0.0,
            ">= 0",
        )?;
        check("gravity", self.gravity, self.gravity >= 0.0, ">= 0 m/s^2")?;
        let gains = [
            ("controller.velocity_gain", c.velocity_gain),
            ("controller.integral_gain", c.integral_gain),
            ("controller.attitude_gain", c.attitude_gain),
        ];
        for (name, g) in gains {
            for (i, &v) in g.iter().enumerate() {
                check(&format!("{name}[{i}]"), v, v >= 0.0, ">= 0")?;
            }
        }
        for (i, &v) in c.rate_gain.iter().enumerate() {
            check(&format!("controller.rate_gain[{i}]"), v, v > 0.0, "> 0")?;
        }
        for (i, &v) in c.max_rate.iter().enumerate() {
            check(
                &format!("controller.max_rate[{i}]"),
                v,
                v > 0.0,
                "> 0 rad/s",
            )?;
        }
        check(
            "controller.integral_limit",
            c.integral_limit,
            c.integral_limit >= 0.0,
            ">= 0 m/s^2",
        )?;
        check(
            "controller.max_tilt",
            c.max_tilt,
            c.max_tilt > 0.0 && c.max_tilt < 1.5,
            "in (0, 1.5) rad",
        )?;
        check(
            "controller.min_vertical_accel_fraction",
            c.min_vertical_accel_fraction,
            c.min_vertical_accel_fraction > 0.0 && c.min_vertical_accel_fraction <= 1.0,
            "in (0, 1]",
        )?;
        for (name, v) in self.randomization.named() {
            check(name, v, (0.0..0.9).contains(&v), "in [0, 0.9)")?;
        }
        let hover = self.mass * self.gravity / 4.0;
        if hover >= self.max_rotor_thrust() {
            return Err(DynamicsError::InvalidParams(format!(
                "the vehicle cannot hover: weight per rotor {hover} N >= max rotor thrust {} N",
                self.max_rotor_thrust()
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_vehicle_matches_design_notes() {
        let p = QuadrotorParams::default();
        p.validate().unwrap();
        assert!((p.max_rotor_thrust() - 6.003).abs() < 0.01);
        let tw = 4.0 * p.max_rotor_thrust() / (p.mass * p.gravity);
        assert!((tw - 3.42).abs() < 0.02, "thrust/weight {tw}");
        assert!(!p.randomization.is_enabled());
    }

    #[test]
    fn bad_values_are_named() {
        let p = QuadrotorParams {
            mass: -1.0,
            ..Default::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("mass"), "{e}");
        let mut p = QuadrotorParams::default();
        p.controller.rate_gain[2] = f32::NAN;
        assert!(
            p.validate()
                .unwrap_err()
                .to_string()
                .contains("rate_gain[2]")
        );
        let p = QuadrotorParams {
            mass: 5.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("hover"));
        let mut p = QuadrotorParams::default();
        p.randomization.mass = 1.5;
        assert!(p.validate().is_err());
    }
}
