//! `dataset make` and `dataset stats`.
use crate::progress::bar;
use anyhow::{bail, Result};
use clap::Subcommand;
use std::path::PathBuf;
use unicalib_core::io::frame::Layout;
use unicalib_sim::dataset::{
    make_dataset, sequence_folders, sequence_stats, sequence_stats_in, Recipe, SequenceStats, Shard,
};

#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Render the recipe's sequences (KITTI odometry layout + ground truth). Resumable: finished
    /// frames are skipped. With --shard i/n, renders only sequences i, i+n, i+2n, ...
    Make {
        #[arg(long)]
        recipe: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value = "0/1")]
        shard: Shard,
    },
    /// Points per sweep, rings, range histogram, dynamic fractions and camera/LiDAR
    /// consistency of a dataset or sequence folder.
    Stats {
        dir: PathBuf,
        /// The data's layout (default: a rendered dataset or sequence, else told from the
        /// files); figures the layout's data cannot give print as n/a.
        #[arg(long, value_enum)]
        layout: Option<Layout>,
        /// KITTI-360's sequence folder name.
        #[arg(long)]
        sequence: Option<String>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(c: &DatasetCommand) -> Result<()> {
    match c {
        DatasetCommand::Make { recipe, out, shard } => make(recipe, out, *shard),
        DatasetCommand::Stats {
            dir,
            layout,
            sequence,
            json,
        } => {
            let layout = match (*layout, Layout::detect(dir)) {
                (Some(l), _) | (None, Some(l)) => l,
                // A unicalib dataset (sequences/NN) is odometry sequences.
                (None, None) if sequence_folders(dir).is_ok() => Layout::Odometry,
                (None, None) => bail!(
                    "{} is no dataset or sequence, and its layout cannot be told from its files: pass --layout",
                    dir.display()
                ),
            };
            let mut all = vec![];
            match layout {
                Layout::Odometry => {
                    for f in sequence_folders(dir)? {
                        all.push(sequence_stats(&f)?);
                    }
                }
                other => all.push(sequence_stats_in(other, dir, sequence.as_deref())?),
            }
            match json {
                true => println!("{}", serde_json::to_string_pretty(&all)?),
                false => print_stats(&all),
            }
            Ok(())
        }
    }
}

fn make(recipe: &std::path::Path, out: &std::path::Path, shard: Shard) -> Result<()> {
    let r = Recipe::load(recipe)?;
    let pb = bar(
        0,
        "dataset [{bar:30}] {pos}/{len} frames {elapsed} (eta {eta})",
    );
    let t = std::time::Instant::now();
    let m = make_dataset(&r, out, shard, |f| {
        if let Some(why) = f.repaired {
            crate::progress::note(
                &pb,
                format!("{} frame {}: rendered again ({why})", f.sequence, f.frame),
            );
        }
        pb.set_length(f.total);
        pb.set_position(f.done);
    })?;
    pb.finish();
    let mine: Vec<_> = (m.sequences.iter())
        .filter(|e| e.index % shard.count == shard.index)
        .collect();
    let frames: u32 = mine.iter().map(|e| e.frames).sum();
    println!(
        "dataset {}: {} sequences ({} in shard {}/{}), {frames} frames in {:.1} s, in {}",
        r.name,
        m.sequences.len(),
        mine.len(),
        shard.index,
        shard.count,
        t.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}

fn percent(v: Option<f64>) -> String {
    v.map_or("n/a".to_string(), |h| format!("{:.2}%", 100.0 * h))
}

fn print_stats(all: &[SequenceStats]) {
    println!("| sequence | frames | points/sweep (mean, min-max) | rings | dynamic points | dynamic pixels | in-view points hidden from camera | pixels hidden from LiDAR | agree | edge | disagree |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for s in all {
        println!(
            "| {} | {} | {:.0} ({}-{}) | {} | {} | {} | {} | {} | {} | {} | {} |",
            s.folder,
            s.frames,
            s.points_per_sweep_mean,
            s.points_per_sweep_min,
            s.points_per_sweep_max,
            s.rings.map_or("n/a".into(), |r| r.to_string()),
            percent(s.dynamic_point_fraction),
            percent(s.dynamic_pixel_fraction),
            percent(s.hidden_from_camera_fraction),
            percent(s.hidden_from_lidar_fraction),
            percent(s.consistency_agree),
            percent(s.consistency_edge),
            percent(s.consistency_disagree)
        );
    }
    for s in all {
        if let Some(why) = &s.hidden_not_measured {
            println!("{}: hidden fractions not measured: {why}", s.folder);
        }
    }
    println!("range histogram (returns per 10 m bin, last bin > 100 m):");
    for s in all {
        println!("  {}: {:?}", s.folder, s.range_histogram);
    }
    print_rigs(all);
}

/// The sequences' rigs (from `sequence.json`) and their spread, so a recipe's sampled rigs
/// show.
fn print_rigs(all: &[SequenceStats]) {
    let rigs: Vec<_> = all
        .iter()
        .filter_map(|s| Some((&s.folder, s.rig.as_ref()?)))
        .collect();
    if rigs.is_empty() {
        return;
    }
    println!("\n| sequence | LiDAR | height m | image | fx | cx, cy | camera azimuth deg | camera in LiDAR frame m |");
    println!("|---|---|---|---|---|---|---|---|");
    for (folder, r) in &rigs {
        let p = r.camera_in_lidar_m;
        println!(
            "| {folder} | {} | {:.2} | {}x{} | {:.1} | {:.1}, {:.1} | {:.1} | {:.2}, {:.2}, {:.2} |",
            r.lidar, r.lidar_height_m, r.width, r.height, r.fx, r.cx, r.cy, r.camera_azimuth_deg, p[0], p[1], p[2]
        );
    }
    let span = |f: &dyn Fn(&unicalib_sim::dataset::RigSummary) -> f64| {
        let v: Vec<f64> = rigs.iter().map(|(_, r)| f(r)).collect();
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        format!("{lo:.2} to {hi:.2}")
    };
    let mut lidars: Vec<&str> = rigs.iter().map(|(_, r)| r.lidar.as_str()).collect();
    lidars.sort();
    lidars.dedup();
    println!(
        "rigs: fx {}, LiDAR height {} m, camera azimuth {} deg, camera x {} m, y {} m, z {} m; LiDARs {}",
        span(&|r| r.fx),
        span(&|r| r.lidar_height_m),
        span(&|r| r.camera_azimuth_deg),
        span(&|r| r.camera_in_lidar_m[0]),
        span(&|r| r.camera_in_lidar_m[1]),
        span(&|r| r.camera_in_lidar_m[2]),
        lidars.join(", ")
    );
}
