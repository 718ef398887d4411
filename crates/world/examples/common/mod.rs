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

/// 20,000 unit directions spread like a Mid-360 frame: four emitters 0.05 rad apart, the
/// azimuth turning 1.3 deg a firing, the elevation over -7..52 deg by a golden-ratio sequence.
#[allow(dead_code)] // not every example casts a frame
pub fn frame_directions() -> Vec<[f32; 3]> {
    let (lo, hi) = ((-7f32).to_radians(), 52f32.to_radians());
    (0..20000)
        .map(|k| {
            let az = (k / 4) as f32 * 1.3f32.to_radians();
            let el = lo + (hi - lo) * (((k / 4) as f32 * 0.618_034) % 1.0) + (k % 4) as f32 * 0.05;
            [el.cos() * az.cos(), el.cos() * az.sin(), el.sin()]
        })
        .collect()
}
