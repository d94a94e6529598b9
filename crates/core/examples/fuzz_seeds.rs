//! Writes the fuzz targets' seed inputs (`fuzz/seeds/<target>/`): a small, valid file of every
//! format the readers take, written by unicalib's own writers, each behind the selector byte
//! its target expects (see `fuzz/fuzz_targets/*.rs`). Text seeds (calibration, poses, times,
//! recipes, rigs) and glTF seeds are copied from the repository by `make fuzz-seeds`.
//!
//! Run: `cargo run --release -p unicalib-core --example fuzz_seeds -- fuzz/seeds`
use std::path::Path;
use unicalib_core::io::{images, kitti, point_meta};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args().nth(1).ok_or("usage: fuzz_seeds OUT_DIR")?;
    let out = Path::new(&out);
    let scratch = tempdir(out)?;
    let with_selector = |target: &str, name: &str, selector: u8, file: &Path| {
        let dir = out.join(target);
        std::fs::create_dir_all(&dir)?;
        let mut bytes = vec![selector];
        bytes.extend(std::fs::read(file)?);
        std::fs::write(dir.join(name), bytes)
    };
    let (w, h) = (12u32, 5u32);
    let depth: Vec<f32> = (0..w * h).map(|i| 2.0 + 0.25 * i as f32).collect();

    let p = scratch.join("v.bin");
    let points: Vec<[f32; 4]> = (0..24)
        .map(|i| [i as f32, -0.5 * i as f32, 1.5, 0.1])
        .collect();
    kitti::write_velodyne_bin(&p, &points)?;
    with_selector("kitti_bin", "velodyne", 0, &p)?;
    let p = scratch.join("m.bin");
    let meta: Vec<point_meta::PointMeta> = (0..24)
        .map(|i| point_meta::PointMeta {
            time: 0.004 * i as f32,
            ring: (i % 16) as u16,
            instance: (i % 3) as u16,
        })
        .collect();
    point_meta::write_point_meta(&p, &meta)?;
    with_selector("kitti_bin", "velodyne_meta", 1, &p)?;

    let p = scratch.join("d.exr");
    images::write_depth_exr(&p, w, h, &depth)?;
    with_selector("depth", "depth_exr", 0, &p)?;
    let p = scratch.join("d.png");
    images::write_depth_png16(&p, w, h, &depth)?;
    with_selector("depth", "depth_png16", 1, &p)?;
    let p = scratch.join("d.npy");
    std::fs::write(&p, npy(h as usize, w as usize, &depth))?;
    with_selector("depth", "depth_npy", 2, &p)?;
    let p = scratch.join("i.png");
    let rgb: Vec<[u8; 3]> = (0..w * h).map(|i| [i as u8, 40, 200 - i as u8]).collect();
    images::write_rgb_png(&p, w, h, &rgb)?;
    with_selector("depth", "image_png", 3, &p)?;

    let dir = out.join("safetensors");
    std::fs::create_dir_all(&dir)?;
    std::fs::write(dir.join("two_tensors"), safetensors())?;
    std::fs::remove_dir_all(&scratch)?;
    Ok(())
}

fn tempdir(out: &Path) -> std::io::Result<std::path::PathBuf> {
    let d = out.join(".scratch");
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// A 2-D little-endian float32 `.npy` array (format version 1.0).
fn npy(h: usize, w: usize, data: &[f32]) -> Vec<u8> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({h}, {w}), }}").into_bytes();
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(b' ');
    }
    header.push(b'\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header);
    bytes.extend(data.iter().flat_map(|v| v.to_le_bytes()));
    bytes
}

/// A safetensors file as a checkpoint has them: a float tensor, a byte-string `__meta__`.
fn safetensors() -> Vec<u8> {
    let weights: Vec<u8> = [0.25f32, -1.5, 3.0, 0.0, 1.0, 2.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let meta = br#"{"step":3}"#;
    let header = format!(
        r#"{{"__metadata__":{{"format":"pt"}},"conv.weight":{{"dtype":"F32","shape":[2,3],"data_offsets":[0,{}]}},"__meta__":{{"dtype":"U8","shape":[{}],"data_offsets":[{},{}]}}}}"#,
        weights.len(),
        meta.len(),
        weights.len(),
        weights.len() + meta.len()
    );
    let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
    bytes.extend(header.as_bytes());
    bytes.extend(weights);
    bytes.extend(meta);
    bytes
}
