//! The per-task kernel: commands to lanes, controller, integration, and the SIMD dispatch.

use crate::blocks::{ControlBlock, GainBlock, LANES, Lane, PlantBlock, StateBlock, ZERO};
use crate::controller::{CommandBlock, ControllerModel, control_block};
use crate::math::clamp;
use crate::model::{Integrator, PlantShared, integrate_block};
#[cfg(target_arch = "x86_64")]
use crate::simd::{Avx2, Avx512};
use crate::simd::{Isa, Scalar};

/// Per-call values every block reads.
pub(crate) struct StepContext {
    pub shared: PlantShared,
    pub model: ControllerModel,
    pub dt: f32,
    pub h: f32,
    pub substeps: usize,
    pub num_envs: usize,
    pub integrator: Integrator,
    pub path: Path,
}

/// What drives the rotors during one control step.
#[derive(Clone, Copy)]
pub(crate) enum Drive<'a> {
    /// (N, 3) heading-frame velocity commands and optional (N,) yaw rates.
    Velocity(&'a [f32], Option<&'a [f32]>),
    /// (N, 4) rotor thrust commands, N.
    Rotors(&'a [f32]),
}

/// Gather lane commands of block `b` from a row-major (N, cols) slice; padding lanes get 0.
#[inline(always)]
fn gather<const C: usize>(data: &[f32], b: usize, num_envs: usize) -> [Lane; C] {
    let mut out = [ZERO; C];
    if let Some(rows) = data.get(b * LANES * C..(b + 1) * LANES * C) {
        // A full block: one bounds check, constant offsets.
        for l in 0..LANES {
            for (k, o) in out.iter_mut().enumerate() {
                o[l] = rows[l * C + k];
            }
        }
        return out;
    }
    for l in 0..LANES {
        let env = b * LANES + l;
        if env < num_envs {
            for (k, o) in out.iter_mut().enumerate() {
                o[l] = data[env * C + k];
            }
        }
    }
    out
}

/// Blocks whose controllers run back to back before their plants are integrated (see
/// `task_body`).
const CHUNK: usize = 8;

/// The rotor speed commands (rad/s) of block `b` under `drive`, updating its controller memory.
#[inline(always)]
fn rotor_commands<I: Isa>(
    isa: I,
    s: &StateBlock,
    m: &mut ControlBlock,
    g: &GainBlock,
    b: usize,
    drive: Drive<'_>,
    ctx: &StepContext,
) -> [Lane; 4] {
    let mut rotor_cmd = [ZERO; 4];
    match drive {
        Drive::Velocity(v, yaw) => {
            let yaw_rate = match yaw {
                Some(y) => gather::<1>(y, b, ctx.num_envs)[0],
                None => ZERO,
            };
            let cmd = CommandBlock {
                velocity: gather::<3>(v, b, ctx.num_envs),
                yaw_rate,
            };
            control_block(isa, s, m, g, &ctx.model, &cmd, ctx.dt, &mut rotor_cmd);
        }
        Drive::Rotors(t) => {
            let thrust = gather::<4>(t, b, ctx.num_envs);
            let max = ctx.model.mixer.max_thrust;
            for l in 0..LANES {
                for i in 0..4 {
                    rotor_cmd[i][l] =
                        (clamp(thrust[i][l], 0.0, max) * ctx.model.inv_thrust_coefficient).sqrt();
                }
            }
        }
    }
    rotor_cmd
}

/// The controllers of up to `CHUNK` blocks, then their plants. The controller of one block is a
/// long dependent chain (five square roots and four divisions in a row), and with the plant's
/// integration after it in the same iteration the out-of-order window could not reach the next
/// block's controller; run back to back, independent controllers overlap. `isa` is the build
/// (and, for the AVX ones, the proof that the CPU has it).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn task_body<I: Isa>(
    isa: I,
    state: &mut [StateBlock],
    memory: &mut [ControlBlock],
    plant: &[PlantBlock],
    gains: &[GainBlock],
    first_block: usize,
    drive: Drive<'_>,
    ctx: &StepContext,
) {
    let mut rotor_cmd = [[ZERO; 4]; CHUNK];
    for (c, (((s, m), p), g)) in state
        .chunks_mut(CHUNK)
        .zip(memory.chunks_mut(CHUNK))
        .zip(plant.chunks(CHUNK))
        .zip(gains.chunks(CHUNK))
        .enumerate()
    {
        let b0 = first_block + c * CHUNK;
        for (i, ((s, m), g)) in s.iter().zip(m.iter_mut()).zip(g).enumerate() {
            rotor_cmd[i] = rotor_commands(isa, s, m, g, b0 + i, drive, ctx);
        }
        for ((s, p), cmd) in s.iter_mut().zip(p).zip(&rotor_cmd) {
            integrate_block(
                isa,
                s,
                p,
                &ctx.shared,
                cmd,
                ctx.h,
                ctx.substeps,
                ctx.integrator,
            );
        }
    }
}

/// `task_body` compiled for AVX2 + FMA (8 f32 lanes per instruction). The token `isa` proves
/// the CPU has them; the `target_feature` lets the intrinsics inline.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn task_body_avx2(
    isa: Avx2,
    state: &mut [StateBlock],
    memory: &mut [ControlBlock],
    plant: &[PlantBlock],
    gains: &[GainBlock],
    first_block: usize,
    drive: Drive<'_>,
    ctx: &StepContext,
) {
    task_body(isa, state, memory, plant, gains, first_block, drive, ctx);
}

/// `task_body` compiled for AVX-512F (one 16-lane block per instruction). The token `isa`
/// proves the CPU has it; the `target_feature` lets the intrinsics inline.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(clippy::too_many_arguments)]
fn task_body_avx512(
    isa: Avx512,
    state: &mut [StateBlock],
    memory: &mut [ControlBlock],
    plant: &[PlantBlock],
    gains: &[GainBlock],
    first_block: usize,
    drive: Drive<'_>,
    ctx: &StepContext,
) {
    task_body(isa, state, memory, plant, gains, first_block, drive, ctx);
}

/// Which build `run_task` uses (tests pick one per batch).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(not(test), allow(dead_code))]
pub(crate) enum Path {
    /// The widest the CPU has (always, outside tests).
    Auto,
    Baseline,
    Avx2,
}

/// Run one task's blocks with the widest SIMD the CPU has (AVX-512F, else AVX2 + FMA, else the
/// baseline build; `ctx.path` can ask for a narrower one). The builds agree to rounding, not bit
/// for bit: fused multiply-adds, and AVX-512's square-root and reciprocal estimates (see
/// `crate::simd`).
pub(crate) fn run_task(
    state: &mut [StateBlock],
    memory: &mut [ControlBlock],
    plant: &[PlantBlock],
    gains: &[GainBlock],
    first_block: usize,
    drive: Drive<'_>,
    ctx: &StepContext,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if ctx.path == Path::Auto
            && let Some(isa) = Avx512::detect()
        {
            // SAFETY: `task_body_avx512` needs AVX-512F, which the token `isa` proves this CPU
            // has (`Avx512::detect` made it).
            unsafe { task_body_avx512(isa, state, memory, plant, gains, first_block, drive, ctx) };
            return;
        }
        if ctx.path != Path::Baseline
            && let Some(isa) = Avx2::detect()
        {
            // SAFETY: `task_body_avx2` needs AVX2 and FMA, which the token `isa` proves this CPU
            // has (`Avx2::detect` made it).
            unsafe { task_body_avx2(isa, state, memory, plant, gains, first_block, drive, ctx) };
            return;
        }
    }
    // Only the x86_64 builds can be chosen; elsewhere every path is the baseline.
    #[cfg(not(target_arch = "x86_64"))]
    let _ = ctx.path;
    task_body(Scalar, state, memory, plant, gains, first_block, drive, ctx);
}
