//! File formats round-trip bit-exactly, and bad files give errors that name the file.
use unicalib_core::geometry::Se3;
use unicalib_core::io::images::*;
use unicalib_core::io::kitti::*;
use unicalib_core::io::point_meta::*;

#[test]
fn velodyne_bin_round_trips_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("000000.bin");
    let pts: Vec<[f32; 4]> = (0..1000)
        .map(|i| {
            let f = i as f32;
            [
                f * 0.137 - 50.0,
                (f * 1.7).sin() * 30.0,
                -1.73 + f * 1e-4,
                (i % 97) as f32 / 96.0,
            ]
        })
        .collect();
    write_velodyne_bin(&p, &pts).unwrap();
    assert_eq!(std::fs::metadata(&p).unwrap().len(), 16_000);
    let back = read_velodyne_bin(&p).unwrap();
    assert_eq!(
        pts.iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>(),
        back.iter()
            .flatten()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    );
    // Empty scans are valid files.
    write_velodyne_bin(&p, &[]).unwrap();
    assert!(read_velodyne_bin(&p).unwrap().is_empty());
}

#[test]
fn truncated_and_non_finite_bins_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.bin");
    std::fs::write(&p, [0u8; 17]).unwrap();
    let e = read_velodyne_bin(&p).unwrap_err().to_string();
    assert!(e.contains("bad.bin") && e.contains("multiple of 16"), "{e}");
    write_velodyne_bin(&p, &[[1.0, 2.0, 3.0, 0.5], [f32::NAN, 0.0, 0.0, 0.0]]).unwrap();
    let e = read_velodyne_bin(&p).unwrap_err().to_string();
    assert!(e.contains("point 1") && e.contains("not finite"), "{e}");
    write_velodyne_bin(&p, &[[1.0, f32::INFINITY, 3.0, 0.5]]).unwrap();
    assert!(read_velodyne_bin(&p).is_err());
}

#[test]
fn calib_poses_and_meta_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let (cam, ext) = unicalib_core::sensor::kitti_00::kitti_00_camera();
    let layout = unicalib_core::io::sequence::SequenceLayout::new(dir.path());
    unicalib_core::io::sequence::write_calib(&layout, &cam, &ext).unwrap();
    let (cam2, ext2) =
        unicalib_core::io::sequence::read_calib(&layout.calib(), cam.width, cam.height).unwrap();
    assert_eq!((cam.fx, cam.cx, cam.cy), (cam2.fx, cam2.cx, cam2.cy));
    assert!(
        (ext.inverse() * ext2).angle() < 1e-11
            && (ext.translation - ext2.translation).length() < 1e-11
    );
    // Image/calibration mismatch: a principal point outside a 200x100 image.
    let e = unicalib_core::io::sequence::read_calib(&layout.calib(), 200, 100)
        .unwrap_err()
        .to_string();
    assert!(e.contains("do not match"), "{e}");
    // Missing key.
    std::fs::write(layout.calib(), "P0: 1 0 0 0 0 1 0 0 0 0 1 0\n").unwrap();
    let e = unicalib_core::io::sequence::read_calib(&layout.calib(), 100, 100)
        .unwrap_err()
        .to_string();
    assert!(e.contains("P2"), "{e}");
    std::fs::write(layout.calib(), "P2 1 2 3\n").unwrap();
    let e = unicalib_core::io::sequence::read_calib(&layout.calib(), 100, 100)
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 1"), "{e}");
    // A number that is not finite is named, not reported as a short row; a text field (as in
    // KITTI raw's calib_time) is no error until its key is asked for as numbers.
    let p2 = "P2: 7 0 3 0 0 7 2 0 0 0 1 0\n";
    std::fs::write(
        layout.calib(),
        format!("calib_time: 09-Jan-2012 13:57:47\n{p2}Tr: 1 0 0 0 0 1 0 nan 0 0 1 0\n"),
    )
    .unwrap();
    let e = unicalib_core::io::sequence::read_calib(&layout.calib(), 6, 4)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("\"Tr\"") && e.contains("\"nan\" is not a finite number"),
        "{e}"
    );
    let c = unicalib_core::io::kitti::CalibFile::read(&layout.calib()).unwrap();
    assert!(c
        .get("calib_time", 2, &layout.calib())
        .unwrap_err()
        .to_string()
        .contains("09-Jan-2012"));
    assert_eq!(c.get("P2", 12, &layout.calib()).unwrap()[0], 7.0);

    let poses: Vec<Se3> = (0..5)
        .map(|i| {
            Se3::from_euler_xyz(
                0.1 * i as f64,
                -0.2,
                0.3,
                glam::DVec3::new(i as f64, 2.0, -3.0),
            )
        })
        .collect();
    let pp = dir.path().join("poses.txt");
    write_poses(&pp, &poses).unwrap();
    let back = read_poses(&pp).unwrap();
    for (a, b) in poses.iter().zip(&back) {
        assert!(
            (a.inverse() * *b).angle() < 1e-11 && (a.translation - b.translation).length() < 1e-11
        );
    }
    std::fs::write(&pp, "1 2 3\n").unwrap();
    assert!(read_poses(&pp).unwrap_err().to_string().contains("line 1"));
    std::fs::write(&pp, "1 0 0 0 0 1 0 0 0 0 1 inf\n").unwrap();
    let e = read_poses(&pp).unwrap_err().to_string();
    assert!(
        e.contains("line 1") && e.contains("inf is not a finite number"),
        "{e}"
    );
    let tp = dir.path().join("times.txt");
    std::fs::write(&tp, "0.0\n0.1\nnan\n").unwrap();
    let e = unicalib_core::io::kitti::read_times(&tp)
        .unwrap_err()
        .to_string();
    assert!(e.contains("line 3"), "{e}");

    let meta: Vec<PointMeta> = (0..300)
        .map(|i| PointMeta {
            time: i as f32 * 1e-4,
            ring: (i % 64) as u16,
            instance: (i % 3) as u16,
        })
        .collect();
    let mp = dir.path().join("meta.bin");
    write_point_meta(&mp, &meta).unwrap();
    assert_eq!(read_point_meta(&mp).unwrap(), meta);
    let bytes = std::fs::read(&mp).unwrap();
    std::fs::write(&mp, &bytes[..bytes.len() - 3]).unwrap();
    assert!(read_point_meta(&mp).is_err());
}

#[test]
fn depth_exr_and_png_round_trip_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (37u32, 21u32);
    let depth: Vec<f32> = (0..w * h)
        .map(|i| {
            if i % 7 == 0 {
                0.0
            } else {
                0.5 + i as f32 * 0.0137
            }
        })
        .collect();
    let p = dir.path().join("d.exr");
    write_depth_exr(&p, w, h, &depth).unwrap();
    let (w2, h2, back) = read_depth_exr(&p).unwrap();
    assert_eq!((w2, h2), (w, h));
    assert_eq!(
        depth.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        back.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    let ids: Vec<u16> = (0..w * h).map(|i| (i * 331 % 65535) as u16).collect();
    let p = dir.path().join("m.png");
    write_u16_png(&p, w, h, &ids).unwrap();
    assert_eq!(read_u16_png(&p).unwrap(), (w, h, ids));
    let rgb: Vec<[u8; 3]> = (0..w * h)
        .map(|i| [i as u8, (i * 7) as u8, (i * 13) as u8])
        .collect();
    let p = dir.path().join("c.png");
    write_rgb_png(&p, w, h, &rgb).unwrap();
    assert_eq!(read_rgb_png(&p).unwrap(), (w, h, rgb.clone()));
    // Wrong sizes are errors, not panics.
    assert!(write_rgb_png(&p, w + 1, h, &rgb).is_err());
    assert!(write_depth_exr(&dir.path().join("x.exr"), w, h + 1, &depth).is_err());
    std::fs::write(dir.path().join("junk.exr"), b"not an exr").unwrap();
    assert!(read_depth_exr(&dir.path().join("junk.exr")).is_err());
}

#[test]
fn depth_exr_bytes_are_deterministic() {
    // Large enough for many compressed chunks: written in parallel they could land in any
    // order, and datasets must be bit-identical for a seed.
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (640u32, 480u32);
    let depth: Vec<f32> = (0..w * h)
        .map(|i| ((i * 7919) % 10007) as f32 * 0.01)
        .collect();
    let mut first = None;
    for k in 0..6 {
        let p = dir.path().join(format!("d{k}.exr"));
        write_depth_exr(&p, w, h, &depth).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        match &first {
            None => first = Some(bytes),
            Some(f) => assert!(f == &bytes, "EXR bytes differ between writes"),
        }
    }
}
