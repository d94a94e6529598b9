//! Materials and textures: glTF's metallic-roughness base colour (factor x texture), plus the
//! LiDAR reflectivity the glTF core spec has no field for (read from material `extras`).
use glam::{Vec2, Vec3};

/// A surface material.
#[derive(Clone, Debug)]
pub struct Material {
    pub name: String,
    /// Linear RGB base colour factor.
    pub base_color: Vec3,
    /// Index into the scene's textures, multiplied with `base_color`.
    pub texture: Option<usize>,
    /// Diffuse reflectivity at the LiDAR's wavelength (905 nm), in [0, 1]. From
    /// `extras.lidar_reflectivity` when given, otherwise estimated from the base colour.
    pub lidar_reflectivity: f32,
}

impl Material {
    pub fn new(name: &str, base_color: Vec3) -> Self {
        Material {
            name: name.into(),
            base_color,
            texture: None,
            lidar_reflectivity: reflectivity_from_albedo(base_color),
        }
    }
}

/// Near-infrared reflectivity guessed from visible albedo: bright paint and concrete return
/// more than asphalt; vegetation is bright in NIR regardless of its green.
pub fn reflectivity_from_albedo(c: Vec3) -> f32 {
    let lum = 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    (0.05 + 0.8 * lum).clamp(0.02, 0.95)
}

/// An RGB texture in linear space, sampled with repeat wrapping and bilinear filtering.
#[derive(Clone, Debug)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    texels: Vec<Vec3>,
}

impl Texture {
    /// From 8-bit sRGB texels (row-major, top row first).
    pub fn from_srgb8(width: u32, height: u32, rgb: &[u8]) -> Option<Self> {
        if width == 0 || height == 0 || rgb.len() != (width * height * 3) as usize {
            return None;
        }
        let lut: Vec<f32> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0)).collect();
        let texels = rgb
            .chunks_exact(3)
            .map(|p| Vec3::new(lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]))
            .collect();
        Some(Texture {
            width,
            height,
            texels,
        })
    }

    /// Bilinear sample at `uv` (glTF: u right, v down from the top-left corner).
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        if !uv.is_finite() {
            return self.texels[0];
        }
        let x = uv.x * self.width as f32 - 0.5;
        let y = uv.y * self.height as f32 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (w, h) = (self.width as i64, self.height as i64);
        // The texture repeats: wrap the two columns and two rows once each.
        let wrap = |i: i64, n: i64| {
            let a = i.rem_euclid(n) as usize;
            (a, if a + 1 == n as usize { 0 } else { a + 1 })
        };
        let ((xa, xb), (ya, yb)) = (wrap(x0 as i64, w), wrap(y0 as i64, h));
        let row = |yi: usize| &self.texels[yi * w as usize..(yi + 1) * w as usize];
        let (r0, r1) = (row(ya), row(yb));
        let top = r0[xa].lerp(r0[xb], fx);
        let bottom = r1[xa].lerp(r1[xb], fx);
        top.lerp(bottom, fy)
    }
}

pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Linear [0, 1] to 8-bit sRGB through a 4096-entry table (no powf per pixel).
#[inline]
pub fn linear_to_srgb8(c: f32) -> u8 {
    static LUT: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    let lut = LUT.get_or_init(|| {
        (0..4096)
            .map(|i| (linear_to_srgb(i as f32 / 4095.0) * 255.0 + 0.5) as u8)
            .collect()
    });
    let i = (c.clamp(0.0, 1.0) * 4095.0 + 0.5) as usize;
    lut[i]
}

pub fn linear_to_srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn srgb_round_trip_and_texture_wraps() {
        for i in 0..=255 {
            let c = i as f32 / 255.0;
            assert!((linear_to_srgb(srgb_to_linear(c)) - c).abs() < 1e-5);
        }
        // 2x1 texture black | white: centre of texel 1 is white, wrap makes u=1.25 white too.
        let t = Texture::from_srgb8(2, 1, &[0, 0, 0, 255, 255, 255]).unwrap();
        assert!((t.sample(Vec2::new(0.75, 0.5)).x - 1.0).abs() < 1e-6);
        assert!((t.sample(Vec2::new(1.75, 0.5)).x - 1.0).abs() < 1e-6);
        assert!(t.sample(Vec2::new(0.25, 0.5)).x.abs() < 1e-6);
        assert!(Texture::from_srgb8(2, 2, &[0; 3]).is_none());
    }
}
