//! Files whose headers claim more than they hold, or more than a frame can be, are refused
//! with an error naming the file before memory for the claim is allocated.
use std::io::Write;
use unicalib_core::io::images::{read_depth_exr, read_rgb_png, read_u16_png, MAX_IMAGE_PIXELS};
use unicalib_core::io::kitti::{read_velodyne_bin, MAX_SCAN_BYTES};

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 == 1 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG whose IHDR (valid, with its CRC) claims `w` x `h` RGB pixels, and no pixel data.
fn png_claiming(w: u32, h: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut png = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    for (kind, data) in [(&b"IHDR"[..], &ihdr[4..]), (b"IDAT", &[]), (b"IEND", &[])] {
        png.extend((data.len() as u32).to_be_bytes());
        let chunk: Vec<u8> = kind.iter().chain(data).copied().collect();
        png.extend(&chunk);
        png.extend(crc32(&chunk).to_be_bytes());
    }
    png
}

/// A scanline EXR header (one float channel "Z", no compression) claiming `w` x `h` pixels,
/// with an offset table and no pixel data.
fn exr_claiming(w: i32, h: i32) -> Vec<u8> {
    let mut e = vec![0x76, 0x2f, 0x31, 0x01, 2, 0, 0, 0];
    let mut attr = |name: &str, kind: &str, value: &[u8]| {
        e.extend(name.as_bytes());
        e.push(0);
        e.extend(kind.as_bytes());
        e.push(0);
        e.extend((value.len() as i32).to_le_bytes());
        e.extend(value);
    };
    let mut ch = b"Z\0".to_vec();
    ch.extend(2i32.to_le_bytes()); // FLOAT
    ch.extend([0, 0, 0, 0]);
    ch.extend(1i32.to_le_bytes());
    ch.extend(1i32.to_le_bytes());
    ch.push(0);
    attr("channels", "chlist", &ch);
    attr("compression", "compression", &[0]);
    let window: Vec<u8> = [0i32, 0, w - 1, h - 1]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    attr("dataWindow", "box2i", &window);
    attr("displayWindow", "box2i", &window);
    attr("lineOrder", "lineOrder", &[0]);
    attr("pixelAspectRatio", "float", &1f32.to_le_bytes());
    attr("screenWindowCenter", "v2f", &[0; 8]);
    attr("screenWindowWidth", "float", &1f32.to_le_bytes());
    e.push(0);
    e
}

#[test]
fn image_headers_that_claim_too_much_are_refused_before_reading_pixels() {
    let dir = tempfile::tempdir().unwrap();
    // 2^14 x 2^14 = 2^28 pixels, twice the limit.
    let side = 1u32 << 14;
    assert!(side as u64 * side as u64 > MAX_IMAGE_PIXELS);
    let png = dir.path().join("huge.png");
    std::fs::write(&png, png_claiming(side, side)).unwrap();
    for e in [
        read_rgb_png(&png).err().unwrap().to_string(),
        read_u16_png(&png).err().unwrap().to_string(),
    ] {
        assert!(e.contains("huge.png") && e.contains("16384x16384"), "{e}");
    }
    // A claim within the limit but with no data is an error too (the decoder's).
    let small = dir.path().join("small.png");
    std::fs::write(&small, png_claiming(64, 32)).unwrap();
    assert!(read_rgb_png(&small)
        .err()
        .unwrap()
        .to_string()
        .contains("small.png"));
    let exr = dir.path().join("huge.exr");
    std::fs::write(&exr, exr_claiming(side as i32, side as i32)).unwrap();
    let e = read_depth_exr(&exr).err().unwrap().to_string();
    assert!(e.contains("huge.exr") && e.contains("16384x16384"), "{e}");
}

#[test]
fn a_scan_file_beyond_any_sweep_is_refused_without_reading_it() {
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("000000.bin");
    // Sparse: the claim costs no disk.
    let f = std::fs::File::create(&bin).unwrap();
    f.set_len(MAX_SCAN_BYTES + 16).unwrap();
    let e = read_velodyne_bin(&bin).err().unwrap().to_string();
    assert!(e.contains("000000.bin") && e.contains("beyond"), "{e}");
    // One point less than a whole one: named as truncated.
    let mut f = std::fs::File::create(&bin).unwrap();
    f.write_all(&[0u8; 20]).unwrap();
    drop(f);
    assert!(read_velodyne_bin(&bin)
        .err()
        .unwrap()
        .to_string()
        .contains("multiple of 16"));
}

/// Found by the kitti_bin fuzz target: a side file whose point count times 8 bytes wraps
/// (an overflow panic with debug assertions, before the checked arithmetic).
#[test]
fn a_point_side_file_whose_count_overflows_is_refused() {
    use unicalib_core::io::point_meta::{point_meta_count, read_point_meta};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("000000.bin");
    let crash = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/regressions/kitti_bin/meta_count_overflow");
    // The fuzz input behind its selector byte, and the extreme counts by hand.
    let fuzzed = std::fs::read(crash).unwrap()[1..].to_vec();
    for count in [u64::MAX, (1 << 61) - 1, 1 << 61] {
        let mut bytes = b"UCLMETA1".to_vec();
        bytes.extend(count.to_le_bytes());
        bytes.extend([0u8; 24]);
        for b in [bytes, fuzzed.clone()] {
            std::fs::write(&p, &b).unwrap();
            let e = read_point_meta(&p).unwrap_err().to_string();
            assert!(e.contains("points") || e.contains("bad header"), "{e}");
            assert!(point_meta_count(&p).is_err());
        }
    }
}
