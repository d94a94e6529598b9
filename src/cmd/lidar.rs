//! `lidar compare`: two datasets' LiDAR sweeps side by side.
use super::compare::CompareSides;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use unicalib_sim::lidar_stats::{compare_rows, lidar_stats, StatsOptions};

#[derive(Subcommand)]
pub enum LidarCommand {
    /// Print the statistics that tell one LiDAR's sweeps from another's (ring elevations
    /// against range, the ego body's shadow, range cap, intensity, azimuth steps, range
    /// noise) for two datasets side by side, with B / A; `--json` for the numbers.
    Compare(CompareArgs),
}

#[derive(Args)]
pub struct CompareArgs {
    #[command(flatten)]
    pub sides: CompareSides,
    /// Only the points that project into the camera image, on both sides (for sweeps cropped
    /// to the image, as KITTI object-detection bundles often are).
    #[arg(long)]
    pub in_image: bool,
}

pub fn run(c: &LidarCommand) -> Result<()> {
    let LidarCommand::Compare(args) = c;
    let a = &args.sides;
    let o = StatsOptions {
        in_image_only: args.in_image,
        max_frames: a.frames,
    };
    let sa = lidar_stats(&a.a, a.layout_a, &o)
        .with_context(|| format!("measuring {}", a.a.display()))?;
    let sb = lidar_stats(&a.b, a.layout_b, &o)
        .with_context(|| format!("measuring {}", a.b.display()))?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({"a": sa, "b": sb}))?
        );
        return Ok(());
    }
    println!(
        "A: {} ({} sweeps)\nB: {} ({} sweeps)",
        a.a.display(),
        sa.sweeps,
        a.b.display(),
        sb.sweeps
    );
    if args.in_image {
        println!("points that project into the image only");
    }
    println!("\n| statistic | A | B | B / A |\n|---|---|---|---|");
    for (name, x, y, r) in compare_rows(&sa, &sb) {
        let r = r.map_or("-".into(), |r| format!("{r:.2}"));
        println!("| {name} | {x} | {y} | {r} |");
    }
    for (side, s) in [("A", &sa), ("B", &sb)] {
        if !s.rings_from_metadata {
            println!("{side}: rings derived from the point order (no velodyne_meta/)");
        }
    }
    Ok(())
}
