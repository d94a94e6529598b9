//! KITTI binary scan files: `velodyne/*.bin` (float32 x, y, z, reflectance) and the
//! `velodyne_meta/*.bin` per-point ring/time/instance records.
#![no_main]
use libfuzzer_sys::fuzz_target;
use unicalib_core::io::{kitti, point_meta};

fuzz_target!(|data: &[u8]| {
    let Some((which, rest)) = unicalib_fuzz::selector(data) else {
        return;
    };
    if which % 2 == 0 {
        let p = unicalib_fuzz::as_file("000000.bin", rest);
        if let Ok(points) = kitti::read_velodyne_bin(&p) {
            assert_eq!(points.len() * 16, rest.len());
        }
    } else {
        let p = unicalib_fuzz::as_file("meta.bin", rest);
        let count = point_meta::point_meta_count(&p);
        if let Ok(meta) = point_meta::read_point_meta(&p) {
            assert_eq!(count.ok(), Some(meta.len()));
        }
    }
});
