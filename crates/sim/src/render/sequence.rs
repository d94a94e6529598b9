//! Rendering a whole sequence to disk (see [`unicalib_core::io::sequence`] for the layout).
use crate::render::{render_rig_camera, scan_rig, CameraRenderOptions, Lighting};
use crate::rig::Rig;
use crate::scene::Scene;
use serde::Serialize;
use serde_json::Value;
use unicalib_core::error::IoError;
use unicalib_core::geometry::Se3;
use unicalib_core::io::atomic::write_atomic;
use unicalib_core::io::kitti::{write_poses, write_times};
use unicalib_core::io::sequence::{
    write_calib, write_frame, FrameInfo, SequenceInfo, SequenceLayout,
};
use unicalib_core::sensor::{PinholeCamera, SpinningLidarParams};

/// What to render.
pub struct SequenceJob<'a> {
    pub scene: &'a Scene,
    pub scene_name: String,
    pub rig: &'a Rig,
    pub lighting: &'a Lighting,
    pub options: &'a CameraRenderOptions,
    pub seed: u64,
    pub frames: u32,
}

/// Everything that decides what a frame holds, written to `render_job.json` before the first
/// frame. A folder's frames are resumed only under the same settings: a changed rig, scene or
/// seed with old frames kept would give a sequence whose files disagree with each other.
#[derive(Debug, Serialize)]
pub struct RenderSettings<'a> {
    /// [`Scene::source_digest`]: the scene files' contents (not their path, which may change
    /// with the folder a dataset is moved to).
    pub scene_digest: u64,
    pub seed: u64,
    pub camera: PinholeCamera,
    pub lidar: &'a SpinningLidarParams,
    pub cam_from_lidar: [f64; 12],
    pub vehicle_from_lidar: [f64; 12],
    pub trajectory: String,
    pub start_time: f64,
    pub frame_rate: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub extrinsic_change: Option<crate::rig::ExtrinsicChange>,
    pub lighting: &'a Lighting,
    pub options: &'a CameraRenderOptions,
}

impl SequenceJob<'_> {
    pub fn settings(&self) -> RenderSettings<'_> {
        let rig = self.rig;
        RenderSettings {
            scene_digest: self.scene.source_digest,
            seed: self.seed,
            camera: rig.camera,
            lidar: &rig.lidar.params,
            cam_from_lidar: rig.cam_from_lidar.to_row_major_3x4(),
            vehicle_from_lidar: rig.vehicle_from_lidar.to_row_major_3x4(),
            trajectory: format!("{:?}", rig.trajectory),
            start_time: rig.start_time,
            frame_rate: rig.frame_rate,
            extrinsic_change: rig.extrinsic_change,
            lighting: self.lighting,
            options: self.options,
        }
    }
}

/// The keys of two JSON objects whose values differ.
fn differing_keys(a: &Value, b: &Value) -> Vec<String> {
    let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
        return vec!["(the whole file)".into()];
    };
    let mut keys: Vec<String> = (a.keys().chain(b.keys()))
        .filter(|k| a.get(*k) != b.get(*k))
        .cloned()
        .collect();
    keys.sort();
    keys.dedup();
    keys
}

fn has_frames(layout: &SequenceLayout) -> bool {
    layout
        .frame_dirs()
        .iter()
        .any(|d| std::fs::read_dir(d).is_ok_and(|mut e| e.next().is_some()))
}

fn settings_value(layout: &SequenceLayout, job: &SequenceJob) -> Result<Value, IoError> {
    serde_json::to_value(job.settings()).map_err(|e| IoError::format(&layout.root, e.to_string()))
}

/// The settings in which the frames already in `layout` differ from `job`'s, by name: empty
/// when the folder holds no frames or frames of the same settings (a resume).
pub fn stale_settings(layout: &SequenceLayout, job: &SequenceJob) -> Result<Vec<String>, IoError> {
    differing_settings(layout, &settings_value(layout, job)?)
}

fn differing_settings(layout: &SequenceLayout, new: &Value) -> Result<Vec<String>, IoError> {
    if !has_frames(layout) {
        return Ok(vec![]);
    }
    let read = |path: &std::path::Path| -> Result<Value, IoError> {
        let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
        serde_json::from_str(&text).map_err(|e| IoError::format(path, e.to_string()))
    };
    let path = layout.render_job();
    if path.exists() {
        return Ok(differing_keys(&read(&path)?, new));
    }
    // Frames from before render_job.json existed: resumable where sequence.json (written after
    // the frames) agrees on what it records.
    let old = read(&layout.info()).map_err(|_| {
        IoError::format(
            &layout.root,
            "holds frames but no render_job.json or sequence.json saying how they were \
             rendered: delete them or choose another folder",
        )
    })?;
    let keys = [
        "seed",
        "camera",
        "lidar",
        "cam_from_lidar",
        "vehicle_from_lidar",
    ];
    let pick = |v: &Value| -> Value {
        (keys.iter())
            .map(|k| (k.to_string(), v[k].clone()))
            .collect()
    };
    Ok(differing_keys(&pick(&old), &pick(new)))
}

/// Refuses to resume frames rendered with other settings, then records these.
fn claim_folder(layout: &SequenceLayout, job: &SequenceJob) -> Result<(), IoError> {
    let bad = |m: String| IoError::format(&layout.root, m);
    let new = settings_value(layout, job)?;
    let differ = differing_settings(layout, &new)?;
    if !differ.is_empty() {
        return Err(bad(format!(
            "holds frames rendered with other settings ({} differ): delete them or choose \
             another folder",
            differ.join(", ")
        )));
    }
    let text = serde_json::to_string_pretty(&new).map_err(|e| bad(e.to_string()))?;
    write_atomic(&layout.render_job(), text.as_bytes())
}

/// Removes every frame file (only those: other files in the folder stay), so that the next
/// render starts afresh.
pub fn clear_frames(layout: &SequenceLayout) -> Result<(), IoError> {
    remove_frames_from(layout, 0)
}

/// Removes the frames from index `first` on: what a longer render of the same settings left.
fn remove_frames_from(layout: &SequenceLayout, first: u32) -> Result<(), IoError> {
    for dir in layout.frame_dirs() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let index =
                (p.file_stem().and_then(|s| s.to_str())).and_then(|s| s.parse::<u32>().ok());
            if index.is_some_and(|i| i >= first) {
                std::fs::remove_file(&p).map_err(|e| IoError::io(&p, e))?;
            }
        }
    }
    Ok(())
}

/// A frame of [`render_sequence`] done: rendered, or kept from an earlier run.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameDone {
    pub index: u32,
    /// Why a kept frame was rendered again (a file of it that did not parse or fit).
    pub repaired: Option<String>,
}

/// Why a frame already in the folder is not kept.
enum KeptFrame {
    /// A file of it is not there (never finished).
    Missing,
    /// A file of it is there but broken.
    Broken(String),
}

/// Point and pixel counts of frame `i` as an earlier run left it, each of its files parsed
/// and checked against the others and the rig (image, depth, mask and area depth of the
/// camera's size, one metadata record per point).
fn kept_frame(
    layout: &SequenceLayout,
    i: u32,
    job: &SequenceJob,
) -> Result<(usize, usize, usize, usize), KeptFrame> {
    use unicalib_core::io::images::{read_depth_exr, read_rgb_png, read_u16_png};
    let mut files = vec![
        layout.image(i),
        layout.velodyne(i),
        layout.velodyne_meta(i),
        layout.depth(i),
        layout.instance(i),
    ];
    if job.options.area_depth_grid > 0 {
        files.push(layout.depth_area(i));
    }
    if !files.iter().all(|p| p.exists()) {
        return Err(KeptFrame::Missing);
    }
    let broken = |e: IoError| KeptFrame::Broken(e.to_string());
    let cam = (job.rig.camera.width, job.rig.camera.height);
    let fits = |path: &std::path::Path, size: (u32, u32)| match size == cam {
        true => Ok(()),
        false => Err(KeptFrame::Broken(format!(
            "{} is {}x{}, the camera {}x{}",
            path.display(),
            size.0,
            size.1,
            cam.0,
            cam.1
        ))),
    };
    let (w, h, _) = read_rgb_png(&layout.image(i)).map_err(broken)?;
    fits(&layout.image(i), (w, h))?;
    let (w, h, _) = read_depth_exr(&layout.depth(i)).map_err(broken)?;
    fits(&layout.depth(i), (w, h))?;
    if job.options.area_depth_grid > 0 {
        let (w, h, _) = read_depth_exr(&layout.depth_area(i)).map_err(broken)?;
        fits(&layout.depth_area(i), (w, h))?;
    }
    let (w, h, mask) = read_u16_png(&layout.instance(i)).map_err(broken)?;
    fits(&layout.instance(i), (w, h))?;
    let points =
        unicalib_core::io::kitti::read_velodyne_bin(&layout.velodyne(i)).map_err(broken)?;
    let meta =
        unicalib_core::io::point_meta::read_point_meta(&layout.velodyne_meta(i)).map_err(broken)?;
    if meta.len() != points.len() {
        return Err(KeptFrame::Broken(format!(
            "{} describes {} points, {} holds {}",
            layout.velodyne_meta(i).display(),
            meta.len(),
            layout.velodyne(i).display(),
            points.len()
        )));
    }
    let d = meta.iter().filter(|m| m.instance != 0).count();
    let dyn_px = mask.iter().filter(|&&v| v != 0).count();
    Ok((meta.len(), d, dyn_px, mask.len()))
}

/// Renders every frame, writes it, then the sequence files. `on_frame` is called after each
/// frame (for progress bars, and to say which kept frames were broken and rendered again). Frames already in the folder are kept if they were rendered with
/// the same settings (a resume) and refused otherwise; frames past the last are removed.
pub fn render_sequence(
    job: &SequenceJob,
    layout: &SequenceLayout,
    mut on_frame: impl FnMut(FrameDone),
) -> Result<SequenceInfo, IoError> {
    let (scene, rig) = (job.scene, job.rig);
    claim_folder(layout, job)?;
    write_calib(layout, &rig.camera, &rig.cam_from_lidar)?;
    let mut frames = vec![];
    let mut cam_poses = vec![];
    let mut times = vec![];
    let mut repaired = None;
    for i in 0..job.frames {
        // Resume: a frame whose files all parse and fit each other was finished (each is
        // written atomically); one that does not is rendered again, and the caller told why.
        let kept = match kept_frame(layout, i, job) {
            Ok(k) => Some(k),
            Err(KeptFrame::Missing) => None,
            Err(KeptFrame::Broken(why)) => {
                repaired = Some(why);
                None
            }
        };
        let (points, dyn_pts, dyn_px, px) = match kept {
            Some(k) => k,
            None => {
                let cam = render_rig_camera(scene, rig, i, job.lighting, job.options, job.seed);
                let scan = scan_rig(scene, rig, i, job.seed);
                write_frame(layout, i, &cam, &scan)?;
                let d = scan.points.iter().filter(|p| p.instance != 0).count();
                (
                    scan.points.len(),
                    d,
                    cam.instance.iter().filter(|&&v| v != 0).count(),
                    cam.instance.len(),
                )
            }
        };
        let tc = rig.camera_time(i);
        let world_from_cam = rig.world_from_cam(scene, tc);
        frames.push(FrameInfo {
            index: i,
            sweep_start: rig.sweep_start(i),
            camera_time: tc,
            world_from_lidar_at_sweep_start: rig
                .world_from_lidar(scene, rig.sweep_start(i))
                .to_row_major_3x4(),
            world_from_lidar_at_camera: rig.world_from_lidar(scene, tc).to_row_major_3x4(),
            world_from_cam: world_from_cam.to_row_major_3x4(),
            points,
            cam_from_lidar: (rig.extrinsic_change.is_some())
                .then(|| rig.cam_from_lidar_at(tc).to_row_major_3x4()),
            dynamic_point_fraction: dyn_pts as f64 / points.max(1) as f64,
            dynamic_pixel_fraction: dyn_px as f64 / px.max(1) as f64,
        });
        cam_poses.push(world_from_cam);
        times.push(tc);
        on_frame(FrameDone {
            index: i,
            repaired: repaired.take(),
        });
    }
    // KITTI poses: each camera pose in the first camera's frame.
    let first_from_world: Se3 = cam_poses.first().map(|p| p.inverse()).unwrap_or_default();
    let rel: Vec<Se3> = cam_poses.iter().map(|p| first_from_world * *p).collect();
    remove_frames_from(layout, job.frames)?;
    write_poses(&layout.poses(), &rel)?;
    write_times(&layout.times(), &times)?;
    let info = SequenceInfo {
        unicalib_version: env!("CARGO_PKG_VERSION").into(),
        scene: job.scene_name.clone(),
        seed: job.seed,
        camera: rig.camera,
        lidar: rig.lidar.params.clone(),
        cam_from_lidar: rig.cam_from_lidar.to_row_major_3x4(),
        vehicle_from_lidar: rig.vehicle_from_lidar.to_row_major_3x4(),
        frame_rate: rig.frame_rate,
        instances: scene
            .instances
            .iter()
            .map(|i| (i.id, i.name.clone()))
            .collect(),
        frames,
    };
    info.write(layout)?;
    Ok(info)
}
