//! The glTF loader (`.gltf` with embedded data URIs, or `.glb`), and a few rays and animation
//! samples through what it loads.
#![no_main]
use libfuzzer_sys::fuzz_target;
use unicalib_sim::scene::load_gltf;

fuzz_target!(|data: &[u8]| {
    let name = if data.starts_with(b"glTF") { "scene.glb" } else { "scene.gltf" };
    let p = unicalib_fuzz::as_file(name, data);
    let Ok(scene) = load_gltf(&p) else {
        return;
    };
    for t in [0.0, 0.5 * scene.duration as f64, scene.duration as f64 + 1.0] {
        let state = scene.state_at(t);
        for k in 0..16 {
            let a = k as f32 * 0.4;
            let dir = glam::Vec3A::new(a.cos(), a.sin(), -0.2);
            let ray = obvhs::ray::Ray::new(glam::Vec3A::new(0.0, 0.0, 1.0), dir, 0.0, 100.0);
            let _ = scene.closest_hit(&ray, &state);
        }
    }
});
