//! What `lidar compare` and `camera compare` share: two datasets, each in its layout.
use clap::Args;
use std::path::PathBuf;
use unicalib_core::io::frame::Layout;

#[derive(Args)]
pub struct CompareSides {
    /// The reference dataset (e.g. real KITTI frames).
    pub a: PathBuf,
    /// The dataset to hold against it (e.g. a rendered sequence).
    pub b: PathBuf,
    #[arg(long, value_enum, default_value = "odometry")]
    pub layout_a: Layout,
    #[arg(long, value_enum, default_value = "odometry")]
    pub layout_b: Layout,
    /// At most this many frames of each.
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..))]
    pub frames: u32,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}
