//! Helpers shared by the integration tests: analytic scenes built in code.
#![allow(dead_code)]
use glam::{Vec2, Vec3};
use std::path::Path;
use unicalib::scene::animation::{Channel, Interpolation, Keys, Trs};
use unicalib::scene::generate::builder::MeshBuilder;
use unicalib::scene::material::Material;
use unicalib::scene::{Scene, SceneBuilder};

pub fn bundled_scene() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/urban.gltf")
}

pub fn builder() -> SceneBuilder {
    let mut b = SceneBuilder::new();
    b.add_material(Material::new("grey", Vec3::splat(0.5)));
    b
}

/// A horizontal square at height z, half-size s.
pub fn horizontal_plane(z: f32, s: f32) -> MeshBuilder {
    let mut m = MeshBuilder::default();
    m.ground(Vec2::splat(-s), Vec2::splat(s), z, 1.0, 4, 4);
    m
}

/// A vertical wall facing -x at x = d, half-size s in y and z.
pub fn wall_x(d: f32, s: f32) -> MeshBuilder {
    let mut m = MeshBuilder::default();
    m.quad(
        [
            Vec3::new(d, s, -s),
            Vec3::new(d, -s, -s),
            Vec3::new(d, -s, s),
            Vec3::new(d, s, s),
        ],
        [Vec2::ZERO; 4],
    );
    m
}

pub fn add_static(b: &mut SceneBuilder, name: &str, m: &MeshBuilder) -> usize {
    let n = b.add_node(name, None, Trs::default());
    b.add_mesh(n, m.to_mesh_data(0));
    n
}

/// Adds a mesh on a node translated linearly from `from` (t = 0) to `to` (t = t1).
pub fn add_moving(
    b: &mut SceneBuilder,
    name: &str,
    m: &MeshBuilder,
    from: Vec3,
    to: Vec3,
    t1: f32,
) -> usize {
    let n = b.add_node(
        name,
        None,
        Trs {
            translation: from,
            ..Trs::default()
        },
    );
    b.add_mesh(n, m.to_mesh_data(0));
    b.channels.push(
        Channel::new(
            n,
            Interpolation::Linear,
            vec![0.0, t1],
            Keys::Translation(vec![from, to]),
        )
        .unwrap(),
    );
    n
}

pub fn build(b: SceneBuilder) -> Scene {
    b.build(Path::new("<test>")).unwrap()
}
