//! KITTI text files: `calib.txt` (and the raw and object layouts' calibration keys),
//! `poses.txt` and `times.txt`.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;
use unicalib_core::io::kitti;

fuzz_target!(|data: &[u8]| {
    let Some((which, rest)) = unicalib_fuzz::selector(data) else {
        return;
    };
    match which % 3 {
        0 => {
            if let Ok(text) = std::str::from_utf8(rest) {
                if let Ok(calib) = kitti::CalibFile::parse(text, Path::new("calib.txt")) {
                    for key in ["P2", "Tr", "Tr_velo_to_cam", "R0_rect", "R_rect_00"] {
                        let _ = calib.get_3x4(key, Path::new("calib.txt"));
                    }
                }
            }
        }
        1 => {
            let p = unicalib_fuzz::as_file("poses.txt", rest);
            let _ = kitti::read_poses(&p);
        }
        _ => {
            let p = unicalib_fuzz::as_file("times.txt", rest);
            let _ = kitti::read_times(&p);
        }
    }
});
