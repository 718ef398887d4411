//! Obstacle worlds for asyncnav: upright rectangular prisms with a yaw (the paper's forest),
//! shapes of any kind and triangle meshes, prisms moving at constant velocity on the world's
//! clock, and the ground plane z = 0.
//!
//! # Representation and kernels
//!
//! The ray kernels exploit what the worlds are, upright prisms over a plane, and are what
//! [`Backend::Kernel`] (the default) runs. The `parry_backend` module puts the same prisms in
//! parry3d cuboids in a `Compound` with its BVH: the general representation, the fallback
//! ([`Backend::Parry`]) and the cross-check of the tests, built for each parry query (a
//! simulator that draws a world per episode and queries the kernels never pays for it).
//! The kernels:
//!
//! * rays from one origin (a LiDAR frame) use a per-scan [`SectorIndex`]: the prisms binned
//!   by the azimuth interval they subtend from the origin and sorted by distance, so that a ray
//!   tests the one or two prisms ahead of it and stops;
//! * rays from many origins walk a 2-D uniform grid over the xy-plane with a DDA and test the
//!   prisms of each cell crossed with an exact slab test in the prism's yawed frame;
//! * the ground is analytic.
//!
//! Why both: on the reference scene (160 prisms, one 20k-ray Mid-360 frame, 20 m, one thread,
//! `benches/bench_raycast.py`, 2-core shared Xeon) parry3d's BVH casts about 4-7 M rays/s, no
//! faster than Open3D's Embree (6-8 M rays/s) and far below the 30 M rays/s per core the
//! simulator targets. The kernels know the shapes are upright prisms over a plane:
//! the per-scan index casts 31-36 M rays/s including its build (about 10 us per frame; 4.7x-5.4x
//! Embree), the grid walk 16-19 M rays/s from arbitrary origins. Figures and their spread in
//! BENCHMARKS.md; `cargo bench -p asyncnav-world` and `cargo run --release -p asyncnav-world
//! --example profile` reproduce the Rust side.
//!
//! Every other obstacle (cuboids at any orientation, cylinders, balls, capsules, triangle
//! meshes) is a [`Shape`] or a [`Mesh`] of the world's [`ShapeScene`], answered by parry3d's
//! BVHs (meshes' ray casts by obvhs's eight-wide BVH, about twice as fast). The choice is
//! automatic: every query asks the prism kernels, then the shapes where the world has any, so
//! a prism-only world pays one branch per ray for them.
//!
//! Moving obstacles are few: the per-scan index includes them at the world's current time; the
//! grid walk and the parry path test them one by one after the static prisms.
//!
//! # Conventions
//!
//! SI units, world frame x forward, y left, z up; all arrays float32. Ray casts count the
//! ground and treat prisms and the ground as solid: a ray starting inside has range 0.

mod body;
mod cylinders;
mod error;
mod forest;
mod grid;
mod mesh_bvh;
mod movers;
mod parry_backend;
mod prism;
mod sector;
mod shapes;
mod world;

#[cfg(test)]
mod tests;

pub use error::WorldError;
pub use forest::{ForestParams, Trunk, forest};
pub use movers::{GRAVITY, Motion, Mover, MovingScene};
pub use prism::Prism;
pub use sector::SectorIndex;
pub use shapes::{IDENTITY, Mesh, Shape, ShapeKind, ShapeScene};
pub use world::{
    Backend, FrameCast, FrameCaster, MAX_MOVER_STEP, MovingObstacle, Origins, ShapedCaster, World,
};
