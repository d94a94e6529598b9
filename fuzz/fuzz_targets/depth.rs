//! Depth maps and images: OpenEXR and 16-bit PNG depth, `.npy` arrays (what `--camera-depth`
//! reads), and the RGB camera image.
#![no_main]
use libfuzzer_sys::fuzz_target;
use unicalib_calib::depth::camera_depth::read_depth_file;
use unicalib_core::io::images;

fuzz_target!(|data: &[u8]| {
    let Some((which, rest)) = unicalib_fuzz::selector(data) else {
        return;
    };
    let name = ["depth.exr", "depth.png", "depth.npy", "image.png"][which as usize % 4];
    let p = unicalib_fuzz::as_file(name, rest);
    if name == "image.png" {
        if let Ok((w, h, rgb)) = images::read_rgb_png(&p) {
            assert_eq!(rgb.len() as u64, w as u64 * h as u64);
        }
    } else if let Ok((w, h, depth)) = read_depth_file(&p) {
        assert_eq!(depth.len() as u64, w as u64 * h as u64);
    }
});
