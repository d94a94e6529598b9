//! What each frame's view holds, from a rendered sequence's ground truth: the share of the
//! in-image LiDAR points on moving objects, of the camera's pixels showing them, and of the
//! in-image points the camera cannot see (ray cast in the sequence's scene, [`Parallax`]).
//! The evaluation reports them beside each sample's error; data without that ground truth
//! (a user's KITTI data) gets `None`.
use crate::dataset::Parallax;
use anyhow::{bail, Result};
use unicalib_core::check::{moving_pixel_fraction, moving_points_in_view};
use unicalib_core::geometry::Se3;
use unicalib_core::io::images::read_u16_png;
use unicalib_core::io::point_meta::{read_point_meta, PointMeta};
use unicalib_core::io::sequence::SequenceLayout;
use unicalib_core::sensor::PinholeCamera;

/// A frame as the view shares need it: its points, camera and extrinsic.
pub struct ViewedFrame<'a> {
    pub points: &'a [[f32; 4]],
    pub camera: &'a PinholeCamera,
    pub cam_from_lidar: &'a Se3,
}

/// What a frame's view holds, from the sequence's ground truth (`None` where the data lacks
/// it, as a user's KITTI data does).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ViewShares {
    /// Of the LiDAR points in the image, those on moving objects (`velodyne_meta/`'s ids).
    pub moving_points: Option<f64>,
    /// Of the camera's pixels, those showing a moving object (`instance_2/`).
    pub moving_pixels: Option<f64>,
    /// Of the LiDAR points in the image, those the camera cannot see (ray cast in the
    /// sequence's scene: parallax, or something in between; [`Parallax`]).
    pub hidden_from_camera: Option<f64>,
}

/// Each frame's per-point ground truth (`velodyne_meta/`), where the data has it: read once,
/// for the shares in view and for `--drop-moving-points`.
pub fn point_metas(
    layout: &SequenceLayout,
    frames: &[ViewedFrame],
) -> Result<Vec<Option<Vec<PointMeta>>>> {
    let mut out = vec![];
    for (f, frame) in frames.iter().enumerate() {
        let path = layout.velodyne_meta(f as u32);
        if !path.exists() {
            out.push(None);
            continue;
        }
        let meta = read_point_meta(&path)?;
        if meta.len() != frame.points.len() {
            bail!(
                "{} describes {} points, the scan holds {}",
                path.display(),
                meta.len(),
                frame.points.len()
            );
        }
        out.push(Some(meta));
    }
    Ok(out)
}

/// Each frame's [`ViewShares`], and why the hidden share is not measured where it is not
/// although the data has per-point ground truth (`metas`, from [`point_metas`]).
pub fn view_shares(
    layout: &SequenceLayout,
    frames: &[ViewedFrame],
    metas: &[Option<Vec<PointMeta>>],
) -> Result<(Vec<ViewShares>, Option<String>)> {
    let mut parallax = None;
    let mut why_not = None;
    let mut out = vec![];
    for (f, (frame, meta)) in frames.iter().zip(metas).enumerate() {
        let f = f as u32;
        let mut v = ViewShares::default();
        if let Some(meta) = meta {
            let ids: Vec<u16> = meta.iter().map(|m| m.instance).collect();
            let (camera, cam_from_lidar) = (frame.camera, frame.cam_from_lidar);
            v.moving_points = moving_points_in_view(frame.points, &ids, camera, cam_from_lidar);
            // The scene is loaded once per sequence, on the first frame that needs it.
            let probe = parallax.get_or_insert_with(|| Parallax::new(layout));
            match probe {
                Ok(p) => match p.frame(f, frame.points, meta, None) {
                    Ok(c) => v.hidden_from_camera = c.fractions().0,
                    Err(e) => why_not = Some(format!("frame {f}: {e:#}")),
                },
                Err(why) => why_not = Some(why.clone()),
            }
        }
        let mask_path = layout.instance(f);
        if mask_path.exists() {
            let (w, h, mask) = read_u16_png(&mask_path)?;
            let (cw, ch) = (frame.camera.width, frame.camera.height);
            if (w, h) != (cw, ch) {
                bail!("{} is {w}x{h}, the image {cw}x{ch}", mask_path.display());
            }
            v.moving_pixels = Some(moving_pixel_fraction(&mask));
        }
        out.push(v);
    }
    Ok((out, why_not))
}
