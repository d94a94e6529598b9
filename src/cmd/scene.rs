//! `scene generate` and `scene info`.
use crate::cmd::render::load_scene;
use anyhow::{Context, Result};
use clap::Subcommand;
use std::path::PathBuf;
use unicalib_sim::scene::generate::{generate_scene_with, WorldParams};

#[derive(Subcommand)]
pub enum SceneCommand {
    /// Write a procedural scene as glTF 2.0 (.gltf + .bin + textures).
    Generate {
        #[arg(long, default_value = "urban")]
        kind: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// Moving vehicles per 100 m of lane (any value replaces the curated urban traffic).
        #[arg(long)]
        traffic_density: Option<f32>,
        /// Crossing pedestrians (not on the highway).
        #[arg(long)]
        pedestrians: Option<u32>,
        /// Ego cruising speed, m/s.
        #[arg(long)]
        ego_speed: Option<f32>,
    },
    /// Print what a glTF scene holds (triangles, dynamic objects, warnings).
    Info {
        #[arg(long)]
        scene: PathBuf,
    },
}

pub fn run(c: &SceneCommand) -> Result<()> {
    match c {
        SceneCommand::Generate {
            kind,
            seed,
            out,
            traffic_density,
            pedestrians,
            ego_speed,
        } => {
            let mut params = WorldParams::for_kind(kind);
            params.traffic_density = traffic_density.unwrap_or(params.traffic_density);
            params.pedestrians = pedestrians.unwrap_or(params.pedestrians);
            params.ego_speed = ego_speed.unwrap_or(params.ego_speed);
            let path = generate_scene_with(kind, *seed, out, &params)?;
            let scene =
                unicalib_sim::scene::load_gltf(&path).context("re-loading the generated scene")?;
            println!(
                "wrote {} ({} static + {} dynamic triangles, {} moving objects)",
                path.display(),
                scene.static_triangle_count(),
                scene.dynamic_triangle_count(),
                scene.instances.len()
            );
        }
        SceneCommand::Info { scene } => {
            let s = load_scene(scene)?;
            println!("scene: {}", scene.display());
            println!("static triangles: {}", s.static_triangle_count());
            println!("dynamic triangles: {}", s.dynamic_triangle_count());
            println!("animation length: {:.2} s", s.duration);
            println!("moving objects:");
            for i in &s.instances {
                println!("  {:>3} {}", i.id, i.name);
            }
        }
    }
    Ok(())
}
