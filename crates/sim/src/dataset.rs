//! Datasets in the field's layout: many rendered sequences from a recipe, resumable and
//! shardable, plus statistics.
//!
//! ```text
//! OUT/manifest.json                 the recipe, the unicalib version, the sequences
//! OUT/scenes/<kind>_<seed>.gltf     the generated worlds (with .bin and textures)
//! OUT/sequences/NN/...              one KITTI odometry sequence each (see io::sequence), with
//!                                   unicalib's ground truth beside it
//! OUT/poses/NN.txt                  KITTI's pose files
//! ```
use crate::render::sequence::{render_sequence, SequenceJob};
use crate::rig_file::RigFile;
use crate::rig_sampling::RigSampling;
use crate::scene::generate::WorldParams;
use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use unicalib_core::io::frame::Layout;
use unicalib_core::io::sequence::SequenceLayout;

/// A recipe: which worlds and rigs make up a dataset.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    pub name: String,
    /// Which of the three disjoint sets the recipe renders (the bundled recipes each say:
    /// `crates/sim/tests/recipes.rs` checks that no train or validation recipe shares a
    /// world or a rig seed with a test recipe).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<Split>,
    /// Frames per sequence unless a sequence says otherwise.
    pub frames: u32,
    /// Also write KITTI depth-completion style 16-bit depth PNGs (depth x 256).
    #[serde(default)]
    pub depth_png: bool,
    /// The rig shared by all sequences (same keys as a rig config file).
    #[serde(default)]
    pub rig: RigFile,
    /// Draw each sequence's camera, mounting and LiDAR from ranges (`rig_sampling.rs`).
    #[serde(default)]
    pub rig_sampling: Option<RigSampling>,
    #[serde(rename = "sequence")]
    pub sequences: Vec<SequenceSpec>,
}

/// The set a recipe belongs to: networks learn on *train*, every choice (stages, passes,
/// thresholds, settings, early stopping) is made on *validation*, and *test* gives only the
/// reported figures.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Validation,
    Test,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SequenceSpec {
    pub kind: String,
    pub seed: u64,
    pub frames: Option<u32>,
    /// LiDAR preset for this sequence (e.g. a different sensor for a generalisation split).
    pub lidar: Option<String>,
    /// World parameters (traffic density, pedestrians, occluders, ego speed).
    pub world: Option<WorldParams>,
    /// Scene time of the first frame, seconds.
    pub start_time: Option<f64>,
    /// The camera's mounting changing during this sequence (`[sequence.extrinsic_change]`,
    /// the fields of a rig file's `[extrinsic.change]`).
    pub extrinsic_change: Option<crate::rig::ExtrinsicChange>,
}

impl Recipe {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading recipe {}", path.display()))?;
        let r: Recipe =
            toml::from_str(&text).with_context(|| format!("parsing recipe {}", path.display()))?;
        if r.sequences.is_empty() {
            bail!("recipe {} lists no sequences", path.display());
        }
        if let Some(i) = (r.sequences.iter()).position(|s| s.frames.unwrap_or(r.frames) == 0) {
            bail!(
                "recipe {}: sequence {i} has 0 frames (frames must be at least 1)",
                path.display()
            );
        }
        Ok(r)
    }
}

/// "i/n": this machine renders the sequences whose index is i modulo n.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (a, b) = s
            .split_once('/')
            .ok_or_else(|| format!("shard {s:?}: expected i/n"))?;
        let (index, count) = (
            a.trim()
                .parse::<usize>()
                .map_err(|e| format!("shard {s:?}: {e}"))?,
            b.trim()
                .parse::<usize>()
                .map_err(|e| format!("shard {s:?}: {e}"))?,
        );
        if count == 0 || index >= count {
            return Err(format!("shard {s:?}: need 0 <= i < n"));
        }
        Ok(Shard { index, count })
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Manifest {
    pub unicalib_version: String,
    pub recipe: Recipe,
    pub sequences: Vec<ManifestEntry>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ManifestEntry {
    pub index: usize,
    pub folder: String,
    pub scene: String,
    pub kind: String,
    pub seed: u64,
    pub frames: u32,
}

/// Renders the recipe's sequences of this shard into `out`. Finished frames are skipped, so
/// an interrupted run resumes; `on_frame(done, total)` reports progress.
pub fn make_dataset(
    recipe: &Recipe,
    out: &Path,
    shard: Shard,
    mut on_frame: impl FnMut(FrameProgress<'_>),
) -> Result<Manifest> {
    let mine: Vec<usize> = (0..recipe.sequences.len())
        .filter(|i| i % shard.count == shard.index)
        .collect();
    let total: u64 = mine
        .iter()
        .map(|&i| recipe.sequences[i].frames.unwrap_or(recipe.frames) as u64)
        .sum();
    let mut done = 0u64;
    let mut entries = vec![];
    for (i, spec) in recipe.sequences.iter().enumerate() {
        let frames = spec.frames.unwrap_or(recipe.frames);
        // A world of other parameters is another scene file: its frames then never resume
        // from the old scene's (the render records the scene's digest).
        let world_tag = match &spec.world {
            None => String::new(),
            Some(w) => format!(
                "_{:08x}",
                unicalib_core::hash::fnv1a64(serde_json::to_string(w)?.as_bytes()) as u32
            ),
        };
        let scene_path = out
            .join("scenes")
            .join(format!("{}_{}{world_tag}.gltf", spec.kind, spec.seed));
        let folder = format!("sequences/{i:02}");
        entries.push(ManifestEntry {
            index: i,
            folder: folder.clone(),
            scene: scene_path.display().to_string(),
            kind: spec.kind.clone(),
            seed: spec.seed,
            frames,
        });
        if i % shard.count != shard.index {
            continue;
        }
        if !scene_path.exists() {
            let params = spec
                .world
                .clone()
                .unwrap_or_else(|| WorldParams::for_kind(&spec.kind));
            crate::scene::generate::generate_scene_with(
                &spec.kind,
                spec.seed,
                &scene_path,
                &params,
            )
            .with_context(|| format!("generating sequence {i}'s scene"))?;
        }
        let scene = crate::scene::load_gltf(&scene_path)?;
        let mut cfg = recipe.rig.clone();
        if let Some(l) = &spec.lidar {
            cfg.lidar.preset = Some(l.clone());
        }
        if let Some(t) = spec.start_time {
            cfg.timing.start_time = t;
        }
        if let Some(c) = spec.extrinsic_change {
            cfg.extrinsic.change = Some(c);
        }
        cfg.seed = unicalib_core::hash::hash4(recipe.rig.seed, i as u64, spec.seed, 0);
        if let Some(sampling) = &recipe.rig_sampling {
            let seed = unicalib_core::hash::hash4(recipe.rig.seed, i as u64, spec.seed, 1);
            sampling
                .apply(&mut cfg, seed, spec.lidar.is_some())
                .with_context(|| format!("sampling sequence {i}'s rig"))?;
        }
        let rig = cfg
            .build_rig(&scene)
            .with_context(|| format!("building sequence {i}'s rig"))?;
        let layout = SequenceLayout::new(out.join(&folder));
        let job = SequenceJob {
            scene: &scene,
            scene_name: scene_path.display().to_string(),
            rig: &rig,
            lighting: &cfg.lighting,
            options: &cfg.render,
            seed: cfg.seed,
            frames,
        };
        render_sequence(&job, &layout, |f| {
            done += 1;
            on_frame(FrameProgress {
                done,
                total,
                sequence: &folder,
                frame: f.index,
                repaired: f.repaired.as_deref(),
            });
        })?;
        if recipe.depth_png {
            for f in 0..frames {
                let png = layout.root.join(format!("depth_2_png16/{f:06}.png"));
                if !png.exists() {
                    let (w, h, d) = unicalib_core::io::images::read_depth_exr(&layout.depth(f))?;
                    unicalib_core::io::images::write_depth_png16(&png, w, h, &d)?;
                }
            }
        }
        let poses = std::fs::read(layout.poses())
            .with_context(|| format!("reading {}", layout.poses().display()))?;
        unicalib_core::io::atomic::write_atomic(&out.join(format!("poses/{i:02}.txt")), &poses)?;
    }
    let manifest = Manifest {
        unicalib_version: env!("CARGO_PKG_VERSION").into(),
        recipe: recipe.clone(),
        sequences: entries,
    };
    unicalib_core::io::atomic::write_atomic(
        &out.join("manifest.json"),
        serde_json::to_string_pretty(&manifest)?.as_bytes(),
    )?;
    Ok(manifest)
}

/// What [`make_dataset`] reports after each frame.
#[derive(Clone, Copy, Debug)]
pub struct FrameProgress<'a> {
    /// Frames done of the shard's `total`.
    pub done: u64,
    pub total: u64,
    /// The frame's sequence folder (`sequences/NN`) and index.
    pub sequence: &'a str,
    pub frame: u32,
    /// Why a frame kept from an earlier run was rendered again, if it was.
    pub repaired: Option<&'a str>,
}

/// Statistics of one sequence.
#[derive(Clone, Debug, Serialize)]
pub struct SequenceStats {
    pub folder: String,
    pub frames: u32,
    pub points_per_sweep_mean: f64,
    pub points_per_sweep_min: usize,
    pub points_per_sweep_max: usize,
    /// Rings that returned, where the data says each point's ring (`velodyne_meta/`); `None`
    /// (printed n/a) for data without it, as a user's KITTI scans.
    pub rings: Option<usize>,
    /// Counts of returns by range: 0-10, 10-20, ..., 90-100, >100 m.
    pub range_histogram: [u64; 11],
    /// Points on moving objects, where the data has per-point instance ids; `None` otherwise.
    pub dynamic_point_fraction: Option<f64>,
    /// Pixels on moving objects, where the data has instance masks (`instance_2/`).
    pub dynamic_pixel_fraction: Option<f64>,
    /// Of the points that land on a camera pixel with depth: agree with the GT depth under
    /// them, lie on a silhouette, or disagree (moving objects, parallax occlusion).
    /// Fraction of the LiDAR points inside the camera's field of view that the camera cannot
    /// see at its exposure (hidden by parallax or by something that moved): measured by ray
    /// casting in the sequence's scene, when `sequence.json` names one that still loads.
    pub hidden_from_camera_fraction: Option<f64>,
    /// The other way round: fraction of the camera pixels with a surface (not sky) inside the
    /// LiDAR's vertical field of view and range that the LiDAR cannot see from where it is at
    /// the exposure (every 4th pixel in each direction, ray cast in the scene at the exposure
    /// time: the LiDAR faces the camera's view within about 12 ms of it).
    pub hidden_from_lidar_fraction: Option<f64>,
    /// Why the two hidden fractions are not measured, when they are not (no `sequence.json`,
    /// as in a user's KITTI data; a scene that no longer loads; no per-point metadata).
    pub hidden_not_measured: Option<String>,
    /// `None` where the data has no ground-truth camera depth to compare with.
    pub consistency_agree: Option<f64>,
    pub consistency_edge: Option<f64>,
    pub consistency_disagree: Option<f64>,
    /// The sequence's rig, from `sequence.json` (absent for a user's KITTI data).
    pub rig: Option<RigSummary>,
}

/// A sequence's rig as `dataset stats` reports it (so a recipe's sampled rigs show).
#[derive(Clone, Debug, Serialize)]
pub struct RigSummary {
    pub lidar: String,
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub cx: f64,
    pub cy: f64,
    /// Azimuth of the camera's optical axis in the LiDAR frame, degrees (0 forward, 90 left).
    pub camera_azimuth_deg: f64,
    /// The camera's position in the LiDAR frame, metres.
    pub camera_in_lidar_m: [f64; 3],
    pub lidar_height_m: f64,
}

impl RigSummary {
    fn of(info: &unicalib_core::io::sequence::SequenceInfo) -> Option<Self> {
        let ext = unicalib_core::geometry::Se3::from_row_major_3x4(&info.cam_from_lidar)?;
        let lidar_from_cam = ext.inverse();
        let axis = lidar_from_cam.transform_vector(glam::DVec3::Z);
        Some(RigSummary {
            lidar: info.lidar.name.clone(),
            width: info.camera.width,
            height: info.camera.height,
            fx: info.camera.fx,
            cx: info.camera.cx,
            cy: info.camera.cy,
            camera_azimuth_deg: axis.y.atan2(axis.x).to_degrees(),
            camera_in_lidar_m: lidar_from_cam.translation.to_array(),
            lidar_height_m: info.vehicle_from_lidar[11],
        })
    }
}

/// Sequence folders under a dataset root (or the folder itself if it is a sequence).
pub fn sequence_folders(dir: &Path) -> Result<Vec<PathBuf>> {
    if dir.join("velodyne").is_dir() {
        return Ok(vec![dir.to_path_buf()]);
    }
    let seqs = dir.join("sequences");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&seqs)
        .with_context(|| {
            format!(
                "{} is neither a sequence nor a dataset (no sequences/)",
                dir.display()
            )
        })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("velodyne").is_dir())
        .collect();
    v.sort();
    if v.is_empty() {
        bail!("{} holds no sequences", seqs.display());
    }
    Ok(v)
}

/// The statistics of a rendered (or KITTI odometry) sequence folder.
pub fn sequence_stats(folder: &Path) -> Result<SequenceStats> {
    sequence_stats_in(Layout::Odometry, folder, None)
}

/// The statistics of the data at `root` in `layout` (the arguments of `read_frame`). Only
/// unicalib's own sequences (odometry layout with side files) have rings, moving objects,
/// ground-truth depth and a scene: for other data those figures are `None`.
pub fn sequence_stats_in(
    data_layout: Layout,
    folder: &Path,
    sequence: Option<&str>,
) -> Result<SequenceStats> {
    use unicalib_core::io::{
        images::read_depth_exr, images::read_u16_png, point_meta::read_point_meta,
    };
    let layout = SequenceLayout::new(folder);
    let odometry = data_layout == Layout::Odometry;
    let n = match odometry {
        true => layout.frame_count()?,
        false => data_layout.frame_count(folder, sequence, 1 << 20),
    };
    if n == 0 {
        bail!(
            "{} has no frames in the {data_layout:?} layout",
            folder.display()
        );
    }
    let (mut counts, mut hist, mut rings) = (vec![], [0u64; 11], std::collections::BTreeSet::new());
    let (mut dyn_pts, mut all_pts, mut dyn_px, mut all_px) = (0u64, 0u64, 0u64, 0u64);
    let (mut agree, mut edge, mut vis, mut dis) = (0usize, 0usize, 0usize, 0usize);
    // The ray-cast parallax figures, or why they cannot be measured.
    let mut parallax = match odometry {
        true => Parallax::new(&layout),
        false => Err(format!("{data_layout:?} data has no scene to ray cast in")),
    };
    let mut hidden_counts = ParallaxCounts::default();
    let (mut with_meta, mut with_mask) = (0u32, 0u32);
    for f in 0..n {
        let frame = unicalib_core::io::frame::read_frame(data_layout, folder, f, sequence)?;
        let pts = &frame.points;
        counts.push(pts.len());
        for p in pts {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            hist[((r / 10.0) as usize).min(10)] += 1;
        }
        let meta = if odometry && layout.velodyne_meta(f).exists() {
            let m = read_point_meta(&layout.velodyne_meta(f))?;
            if m.len() != pts.len() {
                bail!(
                    "{} describes {} points, {} holds {}",
                    layout.velodyne_meta(f).display(),
                    m.len(),
                    layout.velodyne(f).display(),
                    pts.len()
                );
            }
            Some(m)
        } else {
            None
        };
        let ids: Vec<u16> = meta.as_ref().map_or(vec![0; pts.len()], |m| {
            m.iter().map(|x| x.instance).collect()
        });
        if let Some(m) = &meta {
            with_meta += 1;
            rings.extend(m.iter().map(|x| x.ring));
            dyn_pts += m.iter().filter(|x| x.instance != 0).count() as u64;
        }
        all_pts += pts.len() as u64;
        let depth = if odometry && layout.depth(f).exists() {
            // `read_frame` has checked the maps' sizes against the image.
            Some(read_depth_exr(&layout.depth(f))?)
        } else {
            None
        };
        if let Ok(px) = &parallax {
            let counted = match &meta {
                Some(m) => px
                    .frame(f, pts, m, depth.as_ref().map(|(w, h, d)| (*w, *h, &d[..])))
                    .map_err(|e| format!("frame {f}: {e:#}")),
                None => Err(format!(
                    "frame {f} has no {}",
                    layout.velodyne_meta(f).display()
                )),
            };
            match counted {
                Ok(c) => hidden_counts.add(&c),
                Err(why) => parallax = Err(why),
            }
        }
        if let (Some((_, _, depth)), true) = (&depth, layout.instance(f).exists()) {
            let (_, _, mask) = read_u16_png(&layout.instance(f))?;
            with_mask += 1;
            dyn_px += mask.iter().filter(|&&v| v != 0).count() as u64;
            all_px += mask.len() as u64;
            if let Some(ext) = frame.cam_from_lidar {
                let r = unicalib_core::check::depth_consistency(
                    pts,
                    &ids,
                    &frame.camera,
                    &ext,
                    depth,
                    &mask,
                    0.01,
                    1,
                )?;
                agree += r.agree;
                edge += r.edge;
                vis += r.visible;
                dis += r.disagree_dynamic + r.disagree_static;
            }
        }
    }
    // A figure the data cannot give is None, not 0: every frame must have what it needs.
    let v = vis as f64;
    let share = |a: usize| (vis > 0).then(|| a as f64 / v);
    let ((hidden, hidden_px), hidden_not_measured) = match &parallax {
        Ok(_) => (hidden_counts.fractions(), None),
        Err(why) => ((None, None), Some(why.clone())),
    };
    Ok(SequenceStats {
        folder: folder.display().to_string(),
        frames: n,
        points_per_sweep_mean: counts.iter().sum::<usize>() as f64 / counts.len().max(1) as f64,
        points_per_sweep_min: counts.iter().copied().min().unwrap_or(0),
        points_per_sweep_max: counts.iter().copied().max().unwrap_or(0),
        rings: (with_meta == n).then_some(rings.len()),
        range_histogram: hist,
        dynamic_point_fraction: (with_meta == n).then(|| dyn_pts as f64 / all_pts.max(1) as f64),
        dynamic_pixel_fraction: (with_mask == n).then(|| dyn_px as f64 / all_px.max(1) as f64),
        hidden_from_camera_fraction: hidden,
        hidden_from_lidar_fraction: hidden_px,
        hidden_not_measured,
        consistency_agree: share(agree),
        consistency_edge: share(edge),
        consistency_disagree: share(dis),
        rig: unicalib_core::io::sequence::SequenceInfo::read(&layout)
            .ok()
            .and_then(|info| RigSummary::of(&info)),
    })
}

/// Parallax by ray casting in a rendered sequence's scene, frame by frame: the in-view LiDAR
/// points the camera cannot see, and the camera pixels the LiDAR cannot see (see
/// [`SequenceStats`]; the evaluator reports the first per sample). Needs the sequence's
/// `sequence.json` and scene; [`Parallax::new`] says which is missing.
pub struct Parallax {
    info: unicalib_core::io::sequence::SequenceInfo,
    scene: crate::scene::Scene,
    /// The LiDAR's elevation range, radians, with a little slack.
    elevation: std::ops::RangeInclusive<f64>,
}

/// What [`Parallax::frame`] counted (or a sum over frames).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ParallaxCounts {
    /// In-view LiDAR points hidden from the camera, of `total`.
    pub hidden: usize,
    pub total: usize,
    /// Camera pixels (every 4th each way) the LiDAR cannot see, of `total_px`.
    pub hidden_px: usize,
    pub total_px: usize,
}

impl ParallaxCounts {
    pub fn add(&mut self, o: &ParallaxCounts) {
        self.hidden += o.hidden;
        self.total += o.total;
        self.hidden_px += o.hidden_px;
        self.total_px += o.total_px;
    }

    /// (points hidden from the camera, pixels hidden from the LiDAR), each None of nothing.
    pub fn fractions(&self) -> (Option<f64>, Option<f64>) {
        let frac = |a: usize, n: usize| (n > 0).then(|| a as f64 / n as f64);
        (
            frac(self.hidden, self.total),
            frac(self.hidden_px, self.total_px),
        )
    }
}

impl Parallax {
    /// The probe for a sequence folder, or why there can be none (no `sequence.json`, as in a
    /// user's KITTI data; one that does not parse; a scene that does not load).
    pub fn new(layout: &SequenceLayout) -> Result<Self, String> {
        if !layout.info().exists() {
            return Err(format!(
                "no {} (not rendered by unicalib)",
                layout.info().display()
            ));
        }
        let info =
            unicalib_core::io::sequence::SequenceInfo::read(layout).map_err(|e| e.to_string())?;
        let scene = crate::scene::load_gltf(Path::new(&info.scene))
            .map_err(|e| format!("its scene {}: {e}", info.scene))?;
        let el = &info.lidar.elevations_deg;
        let lo = el.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = el.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Ok(Parallax {
            elevation: lo.to_radians() - 0.003..=hi.to_radians() + 0.003,
            info,
            scene,
        })
    }

    /// Counts frame `index`'s hidden points (its scan `pts` as stored, with their `meta`)
    /// and, given the camera's ground-truth depth, its hidden pixels; nothing for a frame
    /// that `sequence.json` does not list.
    pub fn frame(
        &self,
        index: u32,
        pts: &[[f32; 4]],
        meta: &[unicalib_core::io::point_meta::PointMeta],
        depth: Option<(u32, u32, &[f32])>,
    ) -> Result<ParallaxCounts> {
        use glam::DVec3;
        use unicalib_core::geometry::Se3;
        let mut n = ParallaxCounts::default();
        let Some(f) = self.info.frames.iter().find(|f| f.index == index) else {
            return Ok(n);
        };
        let (info, scene) = (&self.info, &self.scene);
        let state = scene.state_at(f.camera_time);
        let world_from_cam =
            Se3::from_row_major_3x4(&f.world_from_cam).context("world_from_cam")?;
        let cam_from_world = world_from_cam.inverse();
        let w0 = Se3::from_row_major_3x4(&f.world_from_lidar_at_sweep_start).context("pose")?;
        let wc = Se3::from_row_major_3x4(&f.world_from_lidar_at_camera).context("pose")?;
        for (p, m) in pts.iter().zip(meta) {
            // The LiDAR pose at the point's firing time, linear in time through the two stored
            // poses (sweep start, exposure): exact at constant velocity, within millimetres for
            // the generator's gentle accelerations over one 0.1 s sweep.
            let tc = (f.camera_time - f.sweep_start).max(1e-9);
            let a = m.time as f64 / tc;
            let pose = Se3::new(
                w0.rotation.slerp(wc.rotation, a),
                w0.translation.lerp(wc.translation, a),
            );
            let w = pose.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            let pc = cam_from_world.transform_point(w);
            let Some(uv) = info.camera.project(pc, 0.1) else {
                continue;
            };
            if info.camera.pixel_of(uv).is_none() {
                continue;
            }
            n.total += 1;
            let d = w - world_from_cam.translation;
            let dist = d.length();
            let ray = obvhs::ray::Ray::new(
                world_from_cam.translation.as_vec3a(),
                (d / dist).as_vec3a(),
                0.0,
                (dist - 0.05) as f32,
            );
            if scene.occluded(&ray, &state) {
                n.hidden += 1;
            }
        }
        // Camera pixels: their surface point, seen from the LiDAR's origin at the exposure.
        let Some((w, h, depth)) = depth else {
            return Ok(n);
        };
        let lidar_from_world = wc.inverse();
        for r in (0..h).step_by(4) {
            for c in (0..w).step_by(4) {
                let d = depth[(r * w + c) as usize];
                if !(d.is_finite() && d > 0.0) {
                    continue; // sky
                }
                let p_cam = info.camera.generate_ray(c as f64, r as f64).as_dvec3() * d as f64;
                let p_world = world_from_cam.transform_point(p_cam);
                let p_l = lidar_from_world.transform_point(p_world);
                let range = p_l.length();
                let elevation = p_l.z.atan2(p_l.x.hypot(p_l.y));
                if !self.elevation.contains(&elevation)
                    || !(info.lidar.min_range..=info.lidar.max_range).contains(&range)
                {
                    continue; // outside what the LiDAR can see at all
                }
                n.total_px += 1;
                let ray = obvhs::ray::Ray::new(
                    wc.translation.as_vec3a(),
                    ((p_world - wc.translation) / range).as_vec3a(),
                    0.0,
                    (range - (0.05f64).max(0.002 * range)) as f32,
                );
                if scene.occluded(&ray, &state) {
                    n.hidden_px += 1;
                }
            }
        }
        Ok(n)
    }
}
