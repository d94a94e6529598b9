//! Rendering a whole sequence to disk (see [`crate::io::sequence`] for the layout).
use crate::error::IoError;
use crate::geometry::Se3;
use crate::io::kitti::{write_poses, write_times};
use crate::io::sequence::{write_calib, write_frame, FrameInfo, SequenceInfo, SequenceLayout};
use crate::render::{render_rig_camera, scan_rig, CameraRenderOptions, Lighting};
use crate::scene::Scene;
use crate::sensor::Rig;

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

/// Renders every frame, writes it, then the sequence files. `on_frame` is called after each
/// frame (for progress bars).
pub fn render_sequence(
    job: &SequenceJob,
    layout: &SequenceLayout,
    mut on_frame: impl FnMut(u32),
) -> Result<SequenceInfo, IoError> {
    let (scene, rig) = (job.scene, job.rig);
    write_calib(layout, &rig.camera, &rig.cam_from_lidar)?;
    let mut frames = vec![];
    let mut cam_poses = vec![];
    let mut times = vec![];
    for i in 0..job.frames {
        // Resume: a frame whose files all exist was finished (each is written atomically).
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
        let (points, dyn_pts, dyn_px, px) = if files.iter().all(|p| p.exists()) {
            let meta = crate::io::point_meta::read_point_meta(&layout.velodyne_meta(i))?;
            let (_, _, mask) = crate::io::images::read_u16_png(&layout.instance(i))?;
            let d = meta.iter().filter(|m| m.instance != 0).count();
            (
                meta.len(),
                d,
                mask.iter().filter(|&&v| v != 0).count(),
                mask.len(),
            )
        } else {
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
            dynamic_point_fraction: dyn_pts as f64 / points.max(1) as f64,
            dynamic_pixel_fraction: dyn_px as f64 / px.max(1) as f64,
        });
        cam_poses.push(world_from_cam);
        times.push(tc);
        on_frame(i);
    }
    // KITTI poses: each camera pose in the first camera's frame.
    let first_from_world: Se3 = cam_poses.first().map(|p| p.inverse()).unwrap_or_default();
    let rel: Vec<Se3> = cam_poses.iter().map(|p| first_from_world * *p).collect();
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
