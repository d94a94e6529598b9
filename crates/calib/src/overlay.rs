//! LiDAR points drawn on the camera image, coloured by depth: the picture every calibration
//! user checks first. Far points are drawn first so near ones stay on top.
use glam::DVec3;
use unicalib_core::geometry::Se3;
use unicalib_core::sensor::PinholeCamera;

/// Turbo colour map (Google's polynomial approximation), t in [0, 1].
pub fn turbo(t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let r = 0.13572138
        + t * (4.61539260
            + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))));
    let g = 0.09140261
        + t * (2.19418839
            + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))));
    let b = 0.10667330
        + t * (12.64194608
            + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))));
    let c = |v: f64| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    [c(r), c(g), c(b)]
}

/// A LiDAR point projected into the image.
#[derive(Clone, Copy, Debug)]
pub struct Projected {
    pub u: f64,
    pub v: f64,
    pub depth: f64,
    pub index: usize,
}

/// Projects LiDAR-frame points with `cam_from_lidar`; drops points behind the camera
/// (depth <= 0.1 m) or outside the image.
pub fn project_points(
    points: &[[f32; 4]],
    camera: &PinholeCamera,
    cam_from_lidar: &Se3,
) -> Vec<Projected> {
    points
        .iter()
        .enumerate()
        .filter_map(|(index, p)| {
            let pc =
                cam_from_lidar.transform_point(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            let uv = camera.project(pc, 0.1)?;
            camera.pixel_of(uv)?;
            Some(Projected {
                u: uv.x,
                v: uv.y,
                depth: pc.z,
                index,
            })
        })
        .collect()
}

/// Draws projected points as dots of `radius` pixels, coloured by depth over [0, max_depth].
pub fn draw_overlay(
    rgb: &mut [[u8; 3]],
    width: u32,
    height: u32,
    projected: &[Projected],
    max_depth: f64,
    radius: i32,
) {
    let mut order: Vec<&Projected> = projected.iter().collect();
    order.sort_by(|a, b| b.depth.total_cmp(&a.depth));
    for p in order {
        let color = turbo(1.0 - (p.depth / max_depth).sqrt());
        let (cu, cv) = ((p.u + 0.5).floor() as i32, (p.v + 0.5).floor() as i32);
        for dv in -radius..=radius {
            for du in -radius..=radius {
                if du * du + dv * dv > radius * radius + radius {
                    continue;
                }
                let (x, y) = (cu + du, cv + dv);
                if x >= 0 && y >= 0 && (x as u32) < width && (y as u32) < height {
                    rgb[(y as u32 * width + x as u32) as usize] = color;
                }
            }
        }
    }
}

/// Parses "roll,pitch,yaw,x,y,z" (degrees and metres) into a perturbation transform.
pub fn parse_perturbation(s: &str) -> Result<Se3, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    let v = v.map_err(|e| format!("perturbation {s:?}: {e}"))?;
    if v.len() != 6 || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "perturbation {s:?}: expected 6 finite numbers roll,pitch,yaw (deg),x,y,z (m)"
        ));
    }
    // Beyond a half turn an angle means another one; beyond a kilometre, a unit mistake.
    if v[..3].iter().any(|a| a.abs() > 180.0) || v[3..].iter().any(|t| t.abs() > 1e3) {
        return Err(format!(
            "perturbation {s:?}: angles must lie within +-180 deg and offsets within +-1000 m"
        ));
    }
    Ok(Se3::from_euler_xyz(
        v[0].to_radians(),
        v[1].to_radians(),
        v[2].to_radians(),
        DVec3::new(v[3], v[4], v[5]),
    ))
}

/// The paper's qualitative figure: the image with the LiDAR drawn under each labelled
/// extrinsic (e.g. initial / estimated / ground truth), stacked top to bottom.
pub fn overlay_panels(
    rgb: &[[u8; 3]],
    camera: &PinholeCamera,
    points: &[[f32; 4]],
    panels: &[(&str, Se3)],
) -> crate::plot::Canvas {
    let (w, h) = (camera.width, camera.height);
    let mut canvas = crate::plot::Canvas::new(w, h * panels.len() as u32);
    for (i, (label, ext)) in panels.iter().enumerate() {
        let mut img = rgb.to_vec();
        draw_overlay(
            &mut img,
            w,
            h,
            &project_points(points, camera, ext),
            60.0,
            1,
        );
        let off = (i as u32 * h * w) as usize;
        canvas.rgb[off..off + img.len()].copy_from_slice(&img);
        let y = (i as u32 * h) as i64;
        for dy in 0..18 {
            for dx in 0..(label.len() as i64 * 12 + 8) {
                canvas.set(dx, y + dy, [0, 0, 0]);
            }
        }
        canvas.text(4, y + 3, &label.to_uppercase(), 2, [255, 255, 255]);
    }
    canvas
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perturbations_parse_in_degrees_and_metres_and_bad_ones_are_named() {
        let t = parse_perturbation("0, 0, 90, 0.1, -0.2, 0.3").unwrap();
        assert!((t.transform_vector(DVec3::X) - DVec3::Y).length() < 1e-12);
        assert_eq!(t.translation, DVec3::new(0.1, -0.2, 0.3));
        for (bad, says) in [
            ("1,2,3", "6 finite numbers"),
            ("nan,0,0,0,0,0", "6 finite numbers"),
            ("a,0,0,0,0,0", "invalid float"),
            ("1e308,0,0,0,0,0", "+-180 deg"),
            ("0,0,0,0,0,5000", "+-1000 m"),
        ] {
            let e = parse_perturbation(bad).unwrap_err();
            assert!(e.contains(says) && e.contains(bad), "{bad}: {e}");
        }
    }
}
