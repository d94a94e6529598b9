//! # unicalib-sim
//!
//! The simulator: what a camera and a spinning LiDAR on one vehicle see in a glTF world with
//! moving objects, with exact ground truth. [`scene`] loads and animates glTF scenes and casts
//! rays through their BVHs (and generates worlds, one file per kind); [`rig`] carries the
//! sensors (`unicalib_core::sensor`) along a trajectory with their timing; [`render`] produces
//! camera images, depth, instance masks and LiDAR sweeps (`unicalib_core::measurement`), and
//! whole sequences in KITTI's layout; [`rig_file`] is the rig's TOML file, [`rig_sampling`] draws a recipe's rigs; [`dataset`] renders
//! many sequences from a recipe and checks them; [`view`] says what a rendered frame's view
//! holds (moving objects, what the camera cannot see); [`lidar_stats`] and [`image_stats`]
//! measure sweeps and images to hold a simulated LiDAR and camera against real ones; [`bench`] times the renderer.
//!
//! It depends on `unicalib-core` only, never on libtorch. The optional `gpu` feature adds a
//! wgpu ray caster ([`render::gpu`]). Conventions: `unicalib_core`'s crate doc.
//!
//! ```no_run
//! use unicalib_sim::{render, rig_file::RigFile, scene};
//! # fn main() -> anyhow::Result<()> {
//! let world = scene::load_gltf(std::path::Path::new("scenes/urban.gltf"))?;
//! let rig = RigFile::default().build_rig(&world)?;
//! let sweep = render::scan_rig(&world, &rig, 0, 7);
//! println!("{} LiDAR points in frame 0", sweep.points.len());
//! # Ok(())
//! # }
//! ```
pub mod bench;
pub mod dataset;
pub mod error;
pub mod image_stats;
pub mod lidar_stats;
pub mod render;
pub mod rig;
pub mod rig_file;
pub mod rig_sampling;
pub mod scene;
pub mod view;

pub use error::SceneError;
pub use rig::{Rig, Trajectory};
