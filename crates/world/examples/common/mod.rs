//! The reference scene, shared by the examples: 160 prisms over 40 x 20 m (density
//! 0.2, 10 m tall) and the sensor at 1.5 m inside it, with a keep-clear disc around it.
use asyncnav_world::{ForestParams, World};

/// Sensor position of the reference scene, world frame, m.
pub const SENSOR: [f32; 3] = [20.0, 0.0, 1.5];

/// The reference forest.
pub fn reference_forest() -> World {
    World::forest(&ForestParams {
        length: 40.0,
        width: 20.0,
        density: 0.2,
        side: (0.4, 0.6),
        height: (10.0, 10.0),
        keep_clear: vec![[SENSOR[0], SENSOR[1], 0.5]],
        seed: 0,
        ..ForestParams::default()
    })
    .expect("forest")
}
