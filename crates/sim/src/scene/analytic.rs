//! Analytic scenes built in code, for tests with known answers (a plane at a known height, a
//! wall at a known distance, an object moving at a known speed): here and in the calibration
//! crate's tests, and for users unit-testing their own pipeline.
use super::animation::{Channel, Interpolation, Keys, Trs};
use super::generate::builder::MeshBuilder;
use super::material::Material;
use super::{Scene, SceneBuilder};
use crate::error::SceneError;
use glam::{Vec2, Vec3};
use std::path::Path;

/// A scene builder with one grey material.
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

/// Adds a static mesh on its own node; the node's index.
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
        .expect("two increasing key times"),
    );
    n
}

/// Builds the scene (BVHs and all), named `<analytic>` in messages.
pub fn build(b: SceneBuilder) -> Result<Scene, SceneError> {
    b.build(Path::new("<analytic>"))
}
