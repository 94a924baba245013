//! Any bytes as a texture image: `Texture::decode` must return a texture or an error, never panic,
//! and never allocate past its budget (64 MiB, checked from the header before decoding); an
//! accepted texture samples to finite values in [0, 1] anywhere.
#![no_main]

use glam::Vec2;
use libfuzzer_sys::fuzz_target;
use rt::texture::Texture;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(texture) = Texture::decode(data, Path::new("fuzz.img"), 64 << 20) else { return };
    assert!(texture.width > 0 && texture.height > 0);
    assert_eq!(texture.bytes(), 3 * u64::from(texture.width) * u64::from(texture.height));
    for uv in [Vec2::ZERO, Vec2::new(0.5, 0.5), Vec2::new(-3.7, 12.25), Vec2::new(f32::NAN, 1.0)] {
        let c = texture.sample(uv);
        assert!(c.is_finite() && c.cmpge(glam::Vec3::ZERO).all() && c.cmple(glam::Vec3::ONE).all(), "{c}");
    }
});
