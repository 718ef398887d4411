//! Perception timing of one environment (paper Section III-C and the AoI definition).
//!
//! Control runs at `control_hz`. A LiDAR frame is *measured* at a control tick (measurement times
//! snap to the 100 Hz tick: the TEM quantises the AoI to 0.01 s anyway, so nothing finer could
//! reach the policy), becomes *usable* after a processing latency, and the observation at each
//! tick holds the newest usable frame; its age of information is t_control - t_measurement.
//!
//! The schedule only decides times and which image slot holds what; the simulator renders the
//! frame into the slot that [`PerceptionSchedule::tick`] names, right after the call.

use asyncnav_core::EnvRng;

use crate::bytes::{Reader, Writer};
use crate::error::{SimError, invalid};

/// How perception reaches the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Timing {
    /// A new image every control step, AoI = 0 (the ideal case; curriculum stage I).
    Ideal,
    /// Frames at `perception_hz`, random phase, usable after a latency; the policy acts at every
    /// control tick on the newest usable frame (the paper's method; curriculum stage II).
    Async,
    /// The conventional baseline: one decision per perception period, on the frame measured
    /// `latency_ticks()` before it (capture -> process -> act), the action held in between. Each
    /// env's frames are measured `latency_ticks()` ticks before every period boundary of its own
    /// episode clock, so every env of a batch decides at the same batch step.
    Sync,
}

impl Timing {
    /// Every timing, with the name [`Timing::name`] gives it.
    pub const ALL: [Timing; 3] = [Timing::Ideal, Timing::Async, Timing::Sync];

    /// "ideal", "async" or "sync".
    pub const fn name(self) -> &'static str {
        match self {
            Timing::Ideal => "ideal",
            Timing::Async => "async",
            Timing::Sync => "sync",
        }
    }

    /// The timing called `name` (see [`Timing::name`]); an unknown name is an error listing
    /// the known ones.
    pub fn from_name(name: &str) -> Result<Self, SimError> {
        Self::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| unknown_name("timing", &Self::ALL.map(Self::name), name))
    }
}

/// The error for `name`, which is none of `known`: "what must be 'a', 'b' or 'c', got \"x\"".
pub(crate) fn unknown_name(what: &str, known: &[&str], name: &str) -> SimError {
    let quoted: Vec<String> = known.iter().map(|k| format!("'{k}'")).collect();
    let choices = match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    };
    SimError::InvalidConfig(format!("{what} must be {choices}, got {name:?}"))
}

/// How a frame's processing latency is drawn within [latency_min_s, latency_max_s].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatencyDistribution {
    /// Uniform over the range (the default).
    Uniform,
    /// A normal centred on the range's middle with sd = range / 4, truncated to the range
    /// (redrawn outside it): most frames near the typical latency, a few near the extremes.
    TruncatedNormal,
}

impl LatencyDistribution {
    /// Every distribution, with the name [`LatencyDistribution::name`] gives it.
    pub const ALL: [LatencyDistribution; 2] = [Self::Uniform, Self::TruncatedNormal];

    /// "uniform" or "normal" (the truncated normal).
    pub const fn name(self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::TruncatedNormal => "normal",
        }
    }

    /// The distribution called `name` (see [`LatencyDistribution::name`]); an unknown name is
    /// an error listing the known ones.
    pub fn from_name(name: &str) -> Result<Self, SimError> {
        Self::ALL
            .into_iter()
            .find(|d| d.name() == name)
            .ok_or_else(|| unknown_name("latency_distribution", &Self::ALL.map(Self::name), name))
    }

    fn draw(self, lo: f64, hi: f64, rng: &mut EnvRng) -> f64 {
        match self {
            Self::Uniform => rng.uniform(lo, hi),
            Self::TruncatedNormal => {
                let (mean, sd) = (0.5 * (lo + hi), 0.25 * (hi - lo));
                // 95 % of draws land in the range: the loop ends after about one redraw.
                for _ in 0..64 {
                    let v = mean + sd * rng.normal();
                    if (lo..=hi).contains(&v) {
                        return v;
                    }
                }
                mean
            }
        }
    }
}

/// Timing parameters shared by every env of a batch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingConfig {
    pub timing: Timing,
    /// Control rate, Hz (the paper: 100).
    pub control_hz: f64,
    /// LiDAR frame rate, Hz (the paper's low-frequency case: 10, the Mid-360's native rate).
    pub perception_hz: f64,
    /// Processing latency of a frame, uniform in [min, max] seconds (default 5-30 ms).
    pub latency_min_s: f64,
    pub latency_max_s: f64,
    pub latency_distribution: LatencyDistribution,
    /// Probability that a frame is lost (never usable).
    pub drop_prob: f64,
}

impl Default for TimingConfig {
    fn default() -> Self {
        Self {
            timing: Timing::Async,
            control_hz: 100.0,
            perception_hz: 10.0,
            latency_min_s: 0.005,
            latency_max_s: 0.030,
            latency_distribution: LatencyDistribution::Uniform,
            drop_prob: 0.0,
        }
    }
}

/// At most this many image slots per env (the newest usable frame plus frames in flight).
pub const MAX_SLOTS: usize = 8;
/// Fastest control rate taken, Hz: a control step is at least 10 us.
pub const MAX_CONTROL_HZ: f64 = 1e5;
/// Longest perception period, in control ticks (a sync step flies one period).
pub const MAX_PERIOD_TICKS: f64 = 1e5;

impl TimingConfig {
    /// Check every field; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let finite = [
            ("control_hz", self.control_hz),
            ("perception_hz", self.perception_hz),
            ("latency_min_s", self.latency_min_s),
            ("latency_max_s", self.latency_max_s),
            ("drop_prob", self.drop_prob),
        ];
        if let Some((name, v)) = finite.iter().find(|(_, v)| !v.is_finite()) {
            return invalid(format!("{name} must be finite, got {v}"));
        }
        if self.control_hz <= 0.0 {
            return invalid(format!("control_hz must be > 0, got {}", self.control_hz));
        }
        if self.control_hz > MAX_CONTROL_HZ {
            return invalid(format!(
                "control_hz must be <= {MAX_CONTROL_HZ}, got {}",
                self.control_hz
            ));
        }
        if self.perception_hz <= 0.0 || self.perception_hz > self.control_hz {
            return invalid(format!(
                "perception_hz must be in (0, control_hz = {}], got {}",
                self.control_hz, self.perception_hz
            ));
        }
        // A sync step flies one perception period of control ticks.
        if self.control_hz / self.perception_hz > MAX_PERIOD_TICKS {
            return invalid(format!(
                "perception_hz must be >= control_hz / {MAX_PERIOD_TICKS} = {} (a perception \
                 period of at most {MAX_PERIOD_TICKS} control ticks), got {}",
                self.control_hz / MAX_PERIOD_TICKS,
                self.perception_hz
            ));
        }
        if self.latency_min_s < 0.0 || self.latency_min_s > self.latency_max_s {
            return invalid(format!(
                "latency must satisfy 0 <= latency_min_s <= latency_max_s, got [{}, {}]",
                self.latency_min_s, self.latency_max_s
            ));
        }
        if !(0.0..1.0).contains(&self.drop_prob) {
            return invalid(format!(
                "drop_prob must be in [0, 1), got {}",
                self.drop_prob
            ));
        }
        if self.timing == Timing::Sync && self.latency_ticks() >= self.period_ticks() {
            return invalid(format!(
                "sync timing needs latency_max_s < one perception period ({} s), got {}",
                self.period_ticks() as f64 * self.control_dt(),
                self.latency_max_s
            ));
        }
        if self.slots() > MAX_SLOTS {
            return invalid(format!(
                "latency_max_s = {} s holds {} frames of {} Hz in flight; at most {} fit",
                self.latency_max_s,
                self.slots() - 1,
                self.perception_hz,
                MAX_SLOTS - 1
            ));
        }
        Ok(())
    }

    /// Image slots an env needs: the newest usable frame plus every frame that can be in
    /// flight at once (measured within the last latency_max_s), plus one being captured.
    pub fn slots(&self) -> usize {
        match self.timing {
            Timing::Ideal => 1,
            // Capped in f64 first: `as usize` saturates, and the + 2 would then wrap to 1.
            _ => {
                (self.latency_max_s * self.perception_hz)
                    .floor()
                    .min(f64::from(u32::MAX)) as usize
                    + 2
            }
        }
    }

    /// Control step, seconds.
    pub fn control_dt(&self) -> f64 {
        1.0 / self.control_hz
    }

    /// Control ticks per perception period (the period snaps to the control tick).
    pub fn period_ticks(&self) -> u32 {
        ((self.control_hz / self.perception_hz).round() as u32).max(1)
    }

    /// Ticks a synchronous pipeline waits for a frame: the worst-case latency, rounded up.
    pub fn latency_ticks(&self) -> u32 {
        (self.latency_max_s * self.control_hz - 1e-9)
            .ceil()
            .max(0.0) as u32
    }
}

/// A frame measured but not yet usable.
#[derive(Debug, Clone, Copy, PartialEq)]
struct InFlight {
    slot: u8,
    measured_s: f64,
    usable_s: f64,
}

/// What a control tick asks of the simulator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Render a frame of the current state into this slot now.
    pub capture_slot: Option<usize>,
    /// The newest usable frame changed at this tick (in `Sync` timing: the policy acts now).
    pub new_frame: bool,
}

/// Perception timing state of one env.
#[derive(Debug, Clone, PartialEq)]
pub struct PerceptionSchedule {
    config: TimingConfig,
    next_capture_s: f64,
    in_flight: [Option<InFlight>; MAX_SLOTS],
    latest_slot: u8,
    latest_measured_s: f64,
}

/// Half a microsecond: times within it count as equal (ticks are sums of 0.01 s).
const TIME_EPS: f64 = 5e-7;

impl PerceptionSchedule {
    /// A schedule starting at `t0`. The first frame is measured at `t0` and usable at once (the
    /// sensor ran before the episode; the vehicle is at rest at its start, so a frame of t0 is
    /// what it would have seen). The first regular frame follows after a random phase in
    /// (0, period]. The caller renders slot [`Self::latest_slot`] at `t0`.
    pub fn new(config: TimingConfig, t0: f64, rng: &mut EnvRng) -> Result<Self, SimError> {
        config.validate()?;
        let period = 1.0 / config.perception_hz;
        let dt = config.control_dt();
        let first = match config.timing {
            Timing::Sync => t0 + f64::from(config.period_ticks() - config.latency_ticks()) * dt,
            _ => t0 + period * (1.0 - rng.unit()),
        };
        Ok(Self {
            config,
            next_capture_s: first,
            in_flight: [None; MAX_SLOTS],
            latest_slot: 0,
            latest_measured_s: t0,
        })
    }

    /// Write the changing part of the schedule (its config is the batch's).
    pub(crate) fn write(&self, w: &mut Writer) {
        w.f64(self.next_capture_s);
        for frame in &self.in_flight {
            w.bool(frame.is_some());
            let f = frame.unwrap_or(InFlight {
                slot: 0,
                measured_s: 0.0,
                usable_s: 0.0,
            });
            w.u8(f.slot);
            w.f64(f.measured_s);
            w.f64(f.usable_s);
        }
        w.u8(self.latest_slot);
        w.f64(self.latest_measured_s);
    }

    /// Read what [`PerceptionSchedule::write`] wrote into this schedule.
    pub(crate) fn read(&mut self, r: &mut Reader<'_>) -> Result<(), SimError> {
        self.next_capture_s = r.f64()?;
        for frame in &mut self.in_flight {
            let present = r.bool()?;
            let f = InFlight {
                slot: r.u8()?,
                measured_s: r.f64()?,
                usable_s: r.f64()?,
            };
            if usize::from(f.slot) >= self.config.slots() {
                return invalid(format!("the snapshot names frame slot {}", f.slot));
            }
            *frame = present.then_some(f);
        }
        self.latest_slot = r.u8()?;
        if usize::from(self.latest_slot) >= self.config.slots() {
            return invalid(format!(
                "the snapshot names frame slot {}",
                self.latest_slot
            ));
        }
        self.latest_measured_s = r.f64()?;
        Ok(())
    }

    /// Slot of the newest usable frame.
    pub fn latest_slot(&self) -> usize {
        usize::from(self.latest_slot)
    }

    /// Measurement time of the newest usable frame, seconds.
    pub fn latest_measured_s(&self) -> f64 {
        self.latest_measured_s
    }

    /// Age of information at control time `t`: t - t_measurement of the newest usable frame.
    pub fn aoi(&self, t: f64) -> f64 {
        (t - self.latest_measured_s).max(0.0)
    }

    /// Advance to the control tick at time `t` (ticks strictly increasing).
    pub fn tick(&mut self, t: f64, rng: &mut EnvRng) -> Tick {
        if self.config.timing == Timing::Ideal {
            self.latest_measured_s = t;
            return Tick {
                capture_slot: Some(0),
                new_frame: true,
            };
        }
        let mut capture_slot = None;
        if t >= self.next_capture_s - TIME_EPS {
            let period = match self.config.timing {
                Timing::Sync => f64::from(self.config.period_ticks()) * self.config.control_dt(),
                _ => 1.0 / self.config.perception_hz,
            };
            // Skip whole periods a long gap (a coarse caller) may have jumped over.
            while self.next_capture_s <= t + TIME_EPS {
                self.next_capture_s += period;
            }
            if !rng.bernoulli(self.config.drop_prob) {
                let (lo, hi) = (self.config.latency_min_s, self.config.latency_max_s);
                let latency = self.config.latency_distribution.draw(lo, hi, rng);
                let slot = self.free_slot();
                self.in_flight[slot] = Some(InFlight {
                    slot: slot as u8,
                    measured_s: t,
                    usable_s: t + latency,
                });
                capture_slot = Some(slot);
            }
        }
        Tick {
            capture_slot,
            new_frame: self.promote(t),
        }
    }

    /// A slot neither the newest usable frame nor in flight. `slots()` is sized so that one is
    /// always free; if a caller's timing broke that, the oldest frame in flight gives way.
    fn free_slot(&mut self) -> usize {
        let slots = self.config.slots();
        if let Some(s) =
            (0..slots).find(|&s| s != self.latest_slot() && self.in_flight[s].is_none())
        {
            return s;
        }
        let oldest = (0..slots)
            .filter(|&s| self.in_flight[s].is_some())
            .min_by(|&a, &b| {
                let (a, b) = (self.in_flight[a].unwrap(), self.in_flight[b].unwrap());
                a.measured_s.total_cmp(&b.measured_s)
            })
            .unwrap_or(0);
        self.in_flight[oldest] = None;
        oldest
    }

    /// Make the newest frame usable by `t` the latest; frames measured before it are stale
    /// for ever and are released. Returns whether the latest frame changed.
    fn promote(&mut self, t: f64) -> bool {
        let newest = self
            .in_flight
            .iter()
            .flatten()
            .filter(|f| f.usable_s <= t + TIME_EPS)
            .max_by(|a, b| a.measured_s.total_cmp(&b.measured_s))
            .copied();
        let Some(frame) = newest else {
            return false;
        };
        self.latest_slot = frame.slot;
        self.latest_measured_s = frame.measured_s;
        for f in self.in_flight.iter_mut() {
            if f.is_some_and(|f| f.measured_s <= frame.measured_s) {
                *f = None;
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(config: TimingConfig, seed: u64, ticks: usize) -> Vec<(Tick, f64, usize)> {
        let mut rng = EnvRng::for_env(seed, 0);
        let mut s = PerceptionSchedule::new(config, 0.0, &mut rng).unwrap();
        (1..=ticks)
            .map(|k| {
                let t = k as f64 * config.control_dt();
                let tick = s.tick(t, &mut rng);
                (tick, s.aoi(t), s.latest_slot())
            })
            .collect()
    }

    #[test]
    fn ideal_timing_is_always_fresh() {
        let cfg = TimingConfig {
            timing: Timing::Ideal,
            ..Default::default()
        };
        for (tick, aoi, slot) in run(cfg, 0, 50) {
            assert_eq!(tick.capture_slot, Some(0));
            assert!(tick.new_frame);
            assert_eq!((aoi, slot), (0.0, 0));
        }
    }

    #[test]
    fn constant_latency_gives_the_sawtooth_age() {
        // 10 Hz frames, 25 ms latency, 100 Hz control: a frame measured at tick k is usable
        // from tick k + 3 (25 ms rounds up to the next tick), so at that tick the age is 30 ms,
        // and it grows by 10 ms per tick up to 120 ms before the next frame replaces it.
        let cfg = TimingConfig {
            latency_min_s: 0.025,
            latency_max_s: 0.025,
            ..Default::default()
        };
        let trace = run(cfg, 3, 400);
        let captures: Vec<usize> = trace
            .iter()
            .enumerate()
            .filter(|(_, (t, _, _))| t.capture_slot.is_some())
            .map(|(k, _)| k)
            .collect();
        assert!(
            captures.windows(2).all(|w| w[1] - w[0] == 10),
            "{captures:?}"
        );
        for &k in &captures {
            if k + 3 < trace.len() {
                assert!(trace[k + 3].0.new_frame);
                assert!((trace[k + 3].1 - 0.03).abs() < 1e-9);
            }
        }
        let ages: Vec<f64> = trace[50..].iter().map(|x| x.1).collect();
        let min = ages.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = ages.iter().cloned().fold(0.0, f64::max);
        assert!(
            (min - 0.03).abs() < 1e-9 && (max - 0.12).abs() < 1e-9,
            "{min} {max}"
        );
        let new_frames = trace.iter().filter(|x| x.0.new_frame).count();
        assert_eq!(
            new_frames,
            captures.iter().filter(|&&k| k + 3 < 400).count()
        );
    }

    #[test]
    fn random_latency_keeps_the_age_in_its_bounds_and_is_seeded() {
        let cfg = TimingConfig::default();
        let a = run(cfg, 11, 3000);
        assert_eq!(a, run(cfg, 11, 3000));
        assert_ne!(a, run(cfg, 12, 3000));
        // Age at a new frame: latency rounded up to a tick, in [10, 30] ms; overall at most one
        // period plus the largest latency.
        for (tick, aoi, _) in &a[20..] {
            if tick.new_frame {
                assert!((0.01 - 1e-9..=0.03 + 1e-9).contains(aoi), "{aoi}");
            }
            assert!(*aoi <= 0.1 + 0.03 + 1e-9, "{aoi}");
        }
        let mean = a[20..].iter().map(|x| x.1).sum::<f64>() / (a.len() - 20) as f64;
        // Mean age = mean latency rounded up (about 22 ms) + (period - tick) / 2 (45 ms).
        assert!((mean - 0.067).abs() < 0.006, "{mean}");
    }

    #[test]
    fn latency_distributions_stay_in_range_and_differ_in_shape() {
        let mut rng = EnvRng::for_env(2, 0);
        let draws = |d: LatencyDistribution, rng: &mut EnvRng| -> Vec<f64> {
            (0..20_000).map(|_| d.draw(0.005, 0.030, rng)).collect()
        };
        let uniform = draws(LatencyDistribution::Uniform, &mut rng);
        let normal = draws(LatencyDistribution::TruncatedNormal, &mut rng);
        for v in uniform.iter().chain(&normal) {
            assert!((0.005..=0.030).contains(v));
        }
        let middle = |v: &[f64]| v.iter().filter(|x| (0.01375..0.02125).contains(*x)).count();
        // The middle 30 % of the range: 30 % of uniform draws, about 46 % of truncated normal.
        assert!(
            (5_500..6_500).contains(&middle(&uniform)),
            "{}",
            middle(&uniform)
        );
        assert!(
            (8_700..9_900).contains(&middle(&normal)),
            "{}",
            middle(&normal)
        );
    }

    #[test]
    fn dropped_frames_age_the_latest() {
        let cfg = TimingConfig {
            drop_prob: 0.999_999,
            ..Default::default()
        };
        let trace = run(cfg, 5, 100);
        for (k, (tick, aoi, _)) in trace.iter().enumerate() {
            assert!(tick.capture_slot.is_none() && !tick.new_frame);
            assert!((aoi - (k + 1) as f64 * 0.01).abs() < 1e-9);
        }
    }

    #[test]
    fn latencies_longer_than_a_period_pipeline_frames() {
        let cfg = TimingConfig {
            perception_hz: 20.0,
            latency_min_s: 0.12,
            latency_max_s: 0.12,
            ..Default::default()
        };
        assert_eq!(cfg.slots(), 4);
        let trace = run(cfg, 1, 300);
        let frames = trace.iter().filter(|x| x.0.new_frame).count();
        assert!((55..=60).contains(&frames), "{frames}");
        for (tick, aoi, slot) in &trace[40..] {
            assert!(*slot < 4);
            assert!(*aoi >= 0.12 - 1e-9 && *aoi <= 0.17 + 1e-9, "{aoi}");
            if let Some(c) = tick.capture_slot {
                assert_ne!(c, *slot, "a capture never overwrites the frame in use");
            }
        }
    }

    #[test]
    fn sync_frames_are_ready_at_every_period_boundary() {
        let cfg = TimingConfig {
            timing: Timing::Sync,
            ..Default::default()
        };
        assert_eq!((cfg.period_ticks(), cfg.latency_ticks()), (10, 3));
        let trace = run(cfg, 4, 200);
        for (k, (tick, aoi, _)) in trace.iter().enumerate() {
            let tick_index = k + 1;
            assert_eq!(
                tick.capture_slot.is_some(),
                tick_index % 10 == 7,
                "tick {tick_index}"
            );
            if tick_index % 10 == 0 {
                // The decision tick: the frame measured 3 ticks ago is usable (latency <= 30 ms).
                assert!((aoi - 0.03).abs() < 1e-9, "tick {tick_index}: {aoi}");
            }
        }
        assert!(
            TimingConfig {
                latency_max_s: 0.1,
                ..cfg
            }
            .validate()
            .is_err()
        );
    }

    #[test]
    fn bad_configs_are_refused() {
        let d = TimingConfig::default();
        for bad in [
            TimingConfig {
                control_hz: 0.0,
                ..d
            },
            TimingConfig {
                perception_hz: 0.0,
                ..d
            },
            TimingConfig {
                perception_hz: 200.0,
                ..d
            },
            TimingConfig {
                latency_min_s: -0.01,
                ..d
            },
            TimingConfig {
                latency_min_s: 0.05,
                latency_max_s: 0.01,
                ..d
            },
            TimingConfig {
                drop_prob: 1.0,
                ..d
            },
            TimingConfig {
                latency_max_s: f64::NAN,
                ..d
            },
            TimingConfig {
                latency_max_s: 2.0,
                ..d
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
        assert!(d.validate().is_ok());
    }
}
