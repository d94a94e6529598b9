//! Image files: 8-bit RGB PNG, 16-bit single-channel PNG (instance masks), f32 depth EXR.
use super::atomic::write_atomic_with;
use crate::error::IoError;
use std::path::Path;

/// The most pixels an image file may claim (a 16384 x 8192 frame): a header that says more is
/// refused before any pixel memory is allocated.
pub const MAX_IMAGE_PIXELS: u64 = 1 << 27;

/// Refuses a header's image size beyond [`MAX_IMAGE_PIXELS`] or with no pixels.
fn check_claimed_size(path: &Path, (w, h): (u32, u32)) -> Result<(), IoError> {
    let n = w as u64 * h as u64;
    if n == 0 || n > MAX_IMAGE_PIXELS {
        return Err(IoError::format(
            path,
            format!("the header claims a {w}x{h} image: empty, or beyond the {MAX_IMAGE_PIXELS} pixels accepted"),
        ));
    }
    Ok(())
}

pub fn write_rgb_png(path: &Path, width: u32, height: u32, rgb: &[[u8; 3]]) -> Result<(), IoError> {
    let flat: Vec<u8> = rgb.iter().flatten().copied().collect();
    let img = image::RgbImage::from_raw(width, height, flat)
        .ok_or_else(|| IoError::format(path, "pixel count does not match the image size"))?;
    write_atomic_with(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })
}

pub fn read_rgb_png(path: &Path) -> Result<(u32, u32, Vec<[u8; 3]>), IoError> {
    check_claimed_size(path, png_size(path)?)?;
    let img = image::open(path)
        .map_err(|source| IoError::Image {
            path: path.into(),
            source,
        })?
        .to_rgb8();
    let (w, h) = img.dimensions();
    Ok((w, h, img.pixels().map(|p| p.0).collect()))
}

pub fn write_u16_png(path: &Path, width: u32, height: u32, data: &[u16]) -> Result<(), IoError> {
    let img =
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(width, height, data.to_vec())
            .ok_or_else(|| IoError::format(path, "pixel count does not match the image size"))?;
    write_atomic_with(path, |tmp| {
        img.save_with_format(tmp, image::ImageFormat::Png)
            .map_err(std::io::Error::other)
    })
}

pub fn read_u16_png(path: &Path) -> Result<(u32, u32, Vec<u16>), IoError> {
    check_claimed_size(path, png_size(path)?)?;
    let img = image::open(path)
        .map_err(|source| IoError::Image {
            path: path.into(),
            source,
        })?
        .to_luma16();
    let (w, h) = img.dimensions();
    Ok((w, h, img.into_raw()))
}

/// Writes a single-channel f32 depth map as OpenEXR (channel "Z").
pub fn write_depth_exr(path: &Path, width: u32, height: u32, depth: &[f32]) -> Result<(), IoError> {
    use exr::prelude::*;
    if depth.len() != (width * height) as usize {
        return Err(IoError::format(
            path,
            "pixel count does not match the image size",
        ));
    }
    let channel = AnyChannel::new("Z", FlatSamples::F32(depth.to_vec()));
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![channel]));
    let image = Image::from_channels((width as usize, height as usize), channels);
    write_atomic_with(path, |tmp| {
        // Sequential writing: parallel compression may store chunks in any order, and a
        // dataset must be bit-identical for a seed.
        image
            .write()
            .non_parallel()
            .to_file(tmp)
            .map_err(std::io::Error::other)
    })
}

/// The size (width, height) of an EXR image from its header alone.
pub fn exr_size(path: &Path) -> Result<(u32, u32), IoError> {
    let meta = exr::meta::MetaData::read_from_file(path, false).map_err(|e| IoError::Exr {
        path: path.into(),
        reason: e.to_string(),
    })?;
    let header = meta.headers.first().ok_or_else(|| IoError::Exr {
        path: path.into(),
        reason: "no layer".into(),
    })?;
    let size = header.layer_size;
    Ok((size.0 as u32, size.1 as u32))
}

/// The size (width, height) of a PNG from its header alone.
pub fn png_size(path: &Path) -> Result<(u32, u32), IoError> {
    image::image_dimensions(path).map_err(|e| IoError::format(path, e.to_string()))
}

/// Reads a depth EXR written by [`write_depth_exr`] (or any EXR with a "Z" or single channel).
pub fn read_depth_exr(path: &Path) -> Result<(u32, u32, Vec<f32>), IoError> {
    use exr::prelude::*;
    check_claimed_size(path, exr_size(path)?)?;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| IoError::Exr {
            path: path.into(),
            reason: e.to_string(),
        })?;
    let layer = &image.layer_data;
    let size = layer.size;
    let list = &layer.channel_data.list;
    let ch = list
        .iter()
        .find(|c| c.name.eq("Z"))
        .or(if list.len() == 1 { list.first() } else { None })
        .ok_or_else(|| IoError::Exr {
            path: path.into(),
            reason: "no Z channel".into(),
        })?;
    let data: Vec<f32> = ch.sample_data.values_as_f32().collect();
    if data.len() != size.0 * size.1 {
        return Err(IoError::Exr {
            path: path.into(),
            reason: format!("{} samples for a {}x{} image", data.len(), size.0, size.1),
        });
    }
    Ok((size.0 as u32, size.1 as u32, data))
}

/// Writes a depth map as KITTI depth-completion 16-bit PNG (depth x 256, 0 = invalid).
pub fn write_depth_png16(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[f32],
) -> Result<(), IoError> {
    let v: Vec<u16> = depth
        .iter()
        .map(|&d| {
            if d > 0.0 && d.is_finite() {
                (d * 256.0).round().min(65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    write_u16_png(path, width, height, &v)
}
