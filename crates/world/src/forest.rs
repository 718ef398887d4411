//! The paper's forest: upright rectangular prisms of random sides, heights and yaws standing on
//! the ground over a rectangle, none of them over a keep-clear disc (start and goal).

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::error::WorldError;
use crate::prism::{Prism, PrismKernel};
use crate::shapes::{Shape, ShapeKind};

/// Attempts per prism before the generator gives up on a crowded keep-clear layout.
const ATTEMPTS_PER_PRISM: usize = 1000;

/// What a forest's trunks are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Trunk {
    /// Upright rectangular prisms (the paper's forest), cast by the prism kernels.
    #[default]
    Prism,
    /// Upright cylinders, each inscribed in the footprint of the prism drawn for it (its
    /// diameter is the prism's shorter side), cast through parry3d.
    Cylinder,
}

impl Trunk {
    /// Every kind, with the name [`Trunk::name`] gives it.
    pub const ALL: [Trunk; 2] = [Trunk::Prism, Trunk::Cylinder];

    /// "prism" or "cylinder".
    pub const fn name(self) -> &'static str {
        match self {
            Trunk::Prism => "prism",
            Trunk::Cylinder => "cylinder",
        }
    }

    /// The kind called `name`; an unknown name is an error listing the known ones.
    pub fn from_name(name: &str) -> Result<Self, WorldError> {
        Self::ALL
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| {
                WorldError::BadForest(format!(
                    "trunk must be one of {:?}, got {name:?}",
                    Self::ALL.map(Self::name)
                ))
            })
    }

    /// The upright cylinder inscribed in `p`'s footprint, as tall as `p`: inside it, so every
    /// rule the generator keeps for the prism (keep-clear discs) holds for the cylinder.
    pub fn cylinder_in(p: &Prism) -> Shape {
        Shape::upright(
            ShapeKind::Cylinder {
                radius: 0.5 * p.size[0].min(p.size[1]),
                height: p.size[2],
            },
            p.center,
        )
    }
}

/// Parameters of [`forest`]; lengths in metres, density in prisms per square metre.
#[derive(Debug, Clone, PartialEq)]
pub struct ForestParams {
    /// Extent along x: prism centres lie in [0, length].
    pub length: f32,
    /// Extent along y: prism centres lie in [-width / 2, width / 2].
    pub width: f32,
    /// round(density x length x width) prisms are placed.
    pub density: f32,
    /// Range (min, max) of the horizontal full sides, each side sampled uniformly.
    pub side: (f32, f32),
    /// Range (min, max) of the heights, sampled uniformly; prisms stand on z = 0.
    pub height: (f32, f32),
    /// Discs (x, y, radius) that no footprint may touch.
    pub keep_clear: Vec<[f32; 3]>,
    /// Seed of the generator: the same parameters and seed give the same forest.
    pub seed: u64,
    /// What the trunks are; the same seed places them where it places the prisms.
    pub trunk: Trunk,
}

impl Default for ForestParams {
    /// The reference forest: 20 x 10 m, 0.2 prisms/m^2, sides 0.4..0.6 m, heights 3..6 m.
    fn default() -> Self {
        Self {
            length: 20.0,
            width: 10.0,
            density: 0.2,
            side: (0.4, 0.6),
            height: (3.0, 6.0),
            keep_clear: Vec::new(),
            seed: 0,
            trunk: Trunk::Prism,
        }
    }
}

impl ForestParams {
    /// The number of prisms these parameters ask for.
    pub fn count(&self) -> usize {
        (f64::from(self.density) * f64::from(self.length) * f64::from(self.width)).round() as usize
    }

    fn validate(&self) -> Result<(), WorldError> {
        let bad = |m: String| Err(WorldError::BadForest(m));
        for (name, v) in [("length", self.length), ("width", self.width)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("{name} must be finite and > 0, got {v}"));
            }
        }
        if !(self.density.is_finite() && self.density >= 0.0) {
            return bad(format!(
                "density must be finite and >= 0, got {}",
                self.density
            ));
        }
        for (name, (lo, hi)) in [("side", self.side), ("height", self.height)] {
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi) {
                return bad(format!(
                    "{name} must be (min, max) with 0 < min <= max, got ({lo}, {hi})"
                ));
            }
        }
        for (k, d) in self.keep_clear.iter().enumerate() {
            if !(d.iter().all(|v| v.is_finite()) && d[2] >= 0.0) {
                return bad(format!(
                    "keep_clear[{k}] must be finite (x, y, radius) with radius >= 0, got {d:?}"
                ));
            }
        }
        if self.count() > 10_000_000 {
            return bad(format!("asks for {} prisms, more than 1e7", self.count()));
        }
        Ok(())
    }
}

/// Sample the forest of `params`.
pub fn forest(params: &ForestParams) -> Result<Vec<Prism>, WorldError> {
    params.validate()?;
    let requested = params.count();
    let mut rng = Pcg64Mcg::seed_from_u64(params.seed);
    let mut out = Vec::with_capacity(requested);
    let sample = |rng: &mut Pcg64Mcg, (lo, hi): (f32, f32)| {
        if lo < hi {
            rng.random_range(lo..=hi)
        } else {
            lo
        }
    };
    let mut attempts = 0usize;
    while out.len() < requested {
        if attempts >= ATTEMPTS_PER_PRISM * requested {
            return Err(WorldError::ForestFull {
                placed: out.len(),
                requested,
            });
        }
        attempts += 1;
        let x = rng.random_range(0.0..=params.length);
        let y = rng.random_range(-0.5 * params.width..=0.5 * params.width);
        let sx = sample(&mut rng, params.side);
        let sy = sample(&mut rng, params.side);
        let h = sample(&mut rng, params.height);
        let yaw = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
        let p = Prism {
            center: [x, y, 0.5 * h],
            size: [sx, sy, h],
            yaw,
        };
        let k = PrismKernel::from(&p);
        let clear = params
            .keep_clear
            .iter()
            .all(|d| k.footprint_distance([d[0], d[1], 0.0]) > d[2]);
        if clear {
            out.push(p);
        }
    }
    Ok(out)
}
