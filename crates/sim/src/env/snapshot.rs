//! [`NavBatch::snapshot`] and [`NavBatch::restore`]: the whole changing state of a batch as
//! bytes, so that a training run stopped between two steps continues on the same episodes.
//!
//! An episode's world is not stored: it is redrawn from the episode's stream, which is what
//! drew it in the first place. Neither are the plant and gains of the vehicles (they follow
//! from the parameters and the seed) nor the last step's outputs (rewritten from the state).

use asyncnav_core::EnvRng;

use super::{EnvSlot, EpisodeStats, NavBatch};
use crate::bytes::{Reader, Writer};
use crate::config::EpisodeStreams;
use crate::error::{SimError, invalid};
use crate::reward::{Outcome, RewardTerms};
use crate::schedule::PerceptionSchedule;
use crate::task::Episode;

const MAGIC: &[u8; 8] = b"ASNVSNP1";

/// FNV-1a of the config but its env count and the seed of its latest reset (both restored
/// or checked on their own): the snapshot of another config is refused. The sensor's noise
/// seed, fixed when the batch was built, stays in: a batch built with another seed would
/// draw other noise.
fn fingerprint(batch: &NavBatch) -> u64 {
    let mut cfg = batch.config.clone();
    cfg.seed = 0;
    cfg.num_envs = 0;
    format!("{cfg:?}")
        .bytes()
        .fold(0xcbf2_9ce4_8422_2325, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        })
}

fn outcome_of(code: u8) -> Result<Outcome, SimError> {
    [
        Outcome::Running,
        Outcome::Goal,
        Outcome::Collision,
        Outcome::Limit,
        Outcome::Timeout,
    ]
    .into_iter()
    .find(|o| o.code() == code)
    .map_or_else(
        || invalid(format!("the snapshot holds outcome code {code}")),
        Ok,
    )
}

impl NavBatch {
    /// Every env's episode, clock, perception schedule, frames, random stream and vehicle.
    pub fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::default();
        w.bytes.extend_from_slice(MAGIC);
        w.u64(fingerprint(self));
        w.u64(self.envs.len() as u64);
        w.u64(self.config.seed);
        w.u64(self.episodes_begun);
        w.f32s(&self.quads.state_words());
        for env in &self.envs {
            w.u64(env.rng.state());
            w.u64(env.noise_key);
            w.u64(env.episode_id);
            w.u64(env.episode_number);
            env.schedule.write(&mut w);
            w.f32s(&env.images);
            w.f64(env.t);
            env.a_prev.iter().for_each(|&v| w.f32(v));
            env.prev_position.iter().for_each(|&v| w.f32(v));
            let s = &env.stats;
            w.f32(s.path_length);
            w.f64(s.speed_sum);
            w.f64(s.aoi_sum);
            w.u64(s.ticks);
            w.f64(s.episode_return);
            w.u8(env.outcome.code());
            w.bool(env.needs_reset);
            w.bool(env.new_frame);
        }
        w.bytes
    }

    /// Continue from a [`NavBatch::snapshot`] of a batch of the same config (any seed: the
    /// snapshot's is taken). An error leaves this batch as it was: everything is read and
    /// checked before anything is changed.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), SimError> {
        if bytes.len() < MAGIC.len() || &bytes[..MAGIC.len()] != MAGIC {
            return invalid("not a NavBatch snapshot".into());
        }
        let mut r = Reader::new(&bytes[MAGIC.len()..]);
        if r.u64()? != fingerprint(self) {
            return invalid("the snapshot is of envs of another config".into());
        }
        let n = r.u64()?;
        if n != self.envs.len() as u64 {
            return invalid(format!(
                "the snapshot holds {n} envs, this batch {}",
                self.envs.len()
            ));
        }
        let seed = r.u64()?;
        let episodes_begun = r.u64()?;
        let words = r.f32s(self.quads.state_word_count(), "vehicle states")?;
        let records = (0..self.envs.len())
            .map(|i| self.read_env(i, seed, &mut r))
            .collect::<Result<Vec<_>, _>>()?;
        r.finish()?;
        self.quads
            .restore_state(&words)
            .map_err(|e| SimError::component("vehicle", e))?;
        self.config.seed = seed;
        self.episodes_begun = episodes_begun;
        for (env, record) in self.envs.iter_mut().zip(records) {
            record.apply(env);
        }
        self.vehicles.read(&self.quads)?;
        self.resize_outputs();
        let none = vec![false; self.envs.len()];
        self.write_outputs(&none, &none);
        Ok(())
    }

    /// Env `i`'s part of a snapshot of seed `seed`, its world redrawn.
    fn read_env(&self, i: usize, seed: u64, r: &mut Reader<'_>) -> Result<EnvRecord, SimError> {
        let env = &self.envs[i];
        let rng = EnvRng::from_state(r.u64()?);
        let noise_key = r.u64()?;
        let episode_id = r.u64()?;
        let episode_number = r.u64()?;
        // The episode's stream, as `begin_episode` chose it, redraws its world.
        let (stream, k) = match self.config.streams {
            EpisodeStreams::PerEnv => (i as u64, episode_id),
            EpisodeStreams::Trials { .. } => (episode_id, 0),
        };
        let mut draw = EnvRng::for_episode(seed, stream, k);
        let mut episode = Episode::draw(&self.config.task, &mut draw)?;
        let mut schedule = env.schedule.clone();
        schedule.read(r)?;
        let images = r.f32s(env.images.len(), "frames")?;
        let t = r.f64()?;
        if !(t.is_finite() && t >= 0.0) {
            return invalid(format!("the snapshot's clock of env {i} is {t} s"));
        }
        episode
            .world
            .set_time(t)
            .map_err(|e| SimError::component("world", e))?;
        Ok(EnvRecord {
            rng,
            noise_key,
            episode_id,
            episode_number,
            episode,
            schedule,
            images,
            t,
            a_prev: [r.f32()?, r.f32()?, r.f32()?],
            prev_position: [r.f32()?, r.f32()?, r.f32()?],
            stats: EpisodeStats {
                path_length: r.f32()?,
                speed_sum: r.f64()?,
                aoi_sum: r.f64()?,
                ticks: r.u64()?,
                episode_return: r.f64()?,
            },
            outcome: outcome_of(r.u8()?)?,
            needs_reset: r.bool()?,
            new_frame: r.bool()?,
        })
    }
}

/// One env's state read from a snapshot, applied only once the whole snapshot has been read.
struct EnvRecord {
    rng: EnvRng,
    noise_key: u64,
    episode_id: u64,
    episode_number: u64,
    episode: Episode,
    schedule: PerceptionSchedule,
    images: Vec<f32>,
    t: f64,
    a_prev: [f32; 3],
    prev_position: [f32; 3],
    stats: EpisodeStats,
    outcome: Outcome,
    needs_reset: bool,
    new_frame: bool,
}

impl EnvRecord {
    fn apply(self, env: &mut EnvSlot) {
        env.rng = self.rng;
        env.noise_key = self.noise_key;
        env.episode_id = self.episode_id;
        env.episode_number = self.episode_number;
        env.episode = self.episode;
        env.schedule = self.schedule;
        env.images = self.images;
        env.t = self.t;
        env.a_prev = self.a_prev;
        env.prev_position = self.prev_position;
        env.stats = self.stats;
        env.outcome = self.outcome;
        env.needs_reset = self.needs_reset;
        env.new_frame = self.new_frame;
        env.step_reward = 0.0;
        env.step_terms = RewardTerms::default();
        env.summary = None;
        env.error = None;
    }
}
