//! The measurements shared by the simulator, the file formats and calibration: one camera
//! exposure ([`CameraImage`]) and one LiDAR sweep ([`LidarScan`] of [`LidarPoint`]s).

/// What the camera measured at one exposure: the image, and its ground truth where the
/// frame was rendered. Row-major, top row first.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraImage {
    pub width: u32,
    pub height: u32,
    /// sRGB, 8 bits per channel.
    pub rgb: Vec<[u8; 3]>,
    /// Planar depth (camera z) in metres; 0 where the ray hit nothing (sky).
    pub depth: Vec<f32>,
    /// Instance id of the visible surface; 0 for static geometry and sky.
    pub instance: Vec<u16>,
    /// Planar depth averaged over each pixel's area (`area_depth`): where a depth edge
    /// crosses a pixel, not only which side its centre is on. `None` when
    /// the renderer's `area_depth_grid` is 0.
    pub depth_area: Option<Vec<f32>>,
}

impl CameraImage {
    pub fn depth_at(&self, col: u32, row: u32) -> f32 {
        self.depth[(row * self.width + col) as usize]
    }
    pub fn instance_at(&self, col: u32, row: u32) -> u16 {
        self.instance[(row * self.width + col) as usize]
    }
}

/// One LiDAR return, in the LiDAR frame at the time it was measured (not motion compensated,
/// as in KITTI's .bin files).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarPoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    /// Reflectance in [0, 1].
    pub intensity: f32,
    pub ring: u16,
    /// Seconds after the sweep start.
    pub time: f32,
    /// 0 for static geometry, otherwise the dynamic object's id.
    pub instance: u16,
}

impl LidarPoint {
    pub fn range(&self) -> f32 {
        (self.x * self.x + self.y * self.y + self.z * self.z).sqrt()
    }
}

/// One sweep, in firing order (column by column, rings in table order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LidarScan {
    /// Scene time of the sweep start.
    pub sweep_start: f64,
    pub points: Vec<LidarPoint>,
}
