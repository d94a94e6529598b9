//! `camera compare`: two datasets' camera images side by side.
use super::compare::CompareSides;
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use unicalib_sim::image_stats::{compare_rows, image_stats};

#[derive(Subcommand)]
pub enum CameraCommand {
    /// Print the statistics that tell one camera's images from another's (saturation, tone,
    /// white balance, sensor noise, texture) for two datasets side by side, each as the median
    /// over frames with the least and most, and B / A of the medians; `--json` for the numbers.
    Compare(CompareArgs),
}

#[derive(Args)]
pub struct CompareArgs {
    #[command(flatten)]
    pub sides: CompareSides,
    /// Every this many frames (consecutive frames of a drive look alike).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub stride: u32,
}

pub fn run(c: &CameraCommand) -> Result<()> {
    let CameraCommand::Compare(args) = c;
    let a = &args.sides;
    let measure = |root: &PathBuf, layout| {
        image_stats(root, layout, a.frames, args.stride)
            .with_context(|| format!("measuring {}", root.display()))
    };
    let (sa, sb) = (measure(&a.a, a.layout_a)?, measure(&a.b, a.layout_b)?);
    if a.json {
        let j = serde_json::json!({"a": sa, "b": sb});
        println!("{}", serde_json::to_string_pretty(&j)?);
        return Ok(());
    }
    for (side, path, s) in [("A", &a.a, &sa), ("B", &a.b, &sb)] {
        println!(
            "{side}: {} ({} frames, {:.0}x{:.0})",
            path.display(),
            s.frames,
            s.width.median,
            s.height.median
        );
    }
    println!(
        "\n| statistic | A median (min-max) | B median (min-max) | B / A |\n|---|---|---|---|"
    );
    for (name, x, y, r) in compare_rows(&sa, &sb) {
        let r = r.map_or("-".into(), |r| format!("{r:.2}"));
        println!("| {name} | {x} | {y} | {r} |");
    }
    Ok(())
}
