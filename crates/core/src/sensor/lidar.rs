//! Spinning multi-beam LiDAR (Velodyne style), in the LiDAR frame: x forward, y left, z up.
//!
//! The head spins clockwise seen from above (azimuth = atan2(y, x) decreasing), starting at
//! `start_azimuth_deg` (180: facing backwards, as KITTI's sweeps start). Each column of beams
//! fires at its own time within the sweep, so points of one sweep are taken at different times
//! (motion distortion). Rings are numbered in the order of `elevations_deg` (presets: top
//! beam first).
use crate::error::SensorError;
use glam::Vec3A;
use serde::{Deserialize, Serialize};

/// All parameters of a spinning LiDAR. Every field can be overridden from a rig config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpinningLidarParams {
    /// Model name, for reports.
    pub name: String,
    /// Elevation of each laser in degrees (positive up); ring i is laser i.
    pub elevations_deg: Vec<f64>,
    /// Firing columns per revolution.
    pub columns: u32,
    /// Revolutions per second.
    pub rotation_hz: f64,
    /// Azimuth of the first column, degrees (180 = facing backwards).
    pub start_azimuth_deg: f64,
    /// Returns closer than this are discarded (the sensor's own housing), metres.
    pub min_range: f64,
    /// Returns beyond this are discarded, metres.
    pub max_range: f64,
    /// Standard deviation of Gaussian range noise, metres.
    pub range_noise_sigma: f64,
    /// Probability that any return is dropped.
    pub dropout_prob: f64,
    /// Extra dropout for weak returns: p += low_intensity_dropout * (1 - I / low_intensity)
    /// when the intensity I is below `low_intensity`.
    pub low_intensity_dropout: f64,
    pub low_intensity: f64,
    /// Two-way atmospheric attenuation coefficient per metre in the intensity model.
    pub attenuation_per_m: f64,
    /// Horizontal offset of each laser from its column's azimuth, degrees (positive
    /// anticlockwise seen from above, like the azimuth). Real heads have one per laser (the
    /// "rotational correction" of a Velodyne calibration file): the lasers of one firing do
    /// not line up, so the rings sample an edge at different azimuths. Empty: every laser at
    /// its column's azimuth.
    #[serde(default)]
    pub azimuth_offsets_deg: Vec<f64>,
}

impl SpinningLidarParams {
    /// Velodyne HDL-64E as on KITTI: 64 lasers from +2 to -24.8 deg in two blocks (upper 32
    /// at 1/3 deg spacing down to -8.33, lower 32 at about 1/2 deg down to -24.8), 10 Hz,
    /// 2083 columns (0.173 deg), 120 m, about 2 cm range noise, and a horizontal offset per
    /// laser ([`Self::hdl64e_azimuth_offsets`]).
    pub fn hdl64e() -> Self {
        let mut el = Vec::with_capacity(64);
        for i in 0..32 {
            el.push(2.0 - i as f64 * (10.33 / 31.0));
        }
        for i in 0..32 {
            el.push(-8.83 - i as f64 * (15.97 / 31.0));
        }
        SpinningLidarParams {
            name: "HDL-64E".into(),
            elevations_deg: el,
            columns: 2083,
            rotation_hz: 10.0,
            start_azimuth_deg: 180.0,
            min_range: 2.5,
            max_range: 120.0,
            range_noise_sigma: 0.02,
            dropout_prob: 0.02,
            low_intensity_dropout: 0.3,
            low_intensity: 0.05,
            attenuation_per_m: 0.004,
            azimuth_offsets_deg: Self::hdl64e_azimuth_offsets(),
        }
    }

    /// The HDL-64E's per-laser azimuth offsets, degrees. A real head's lasers sit side by
    /// side, so each looks off the column's azimuth by its own angle (its calibration file's
    /// "rotational correction"), and neighbouring rings sample a vertical edge at different
    /// azimuths. The values here are made up, not one unit's: four horizontal positions about
    /// 3 deg apart (17 whole column steps, so they leave the phase alone), each laser shifted
    /// by a fraction of a column step spread by the golden ratio, so that the sampling phases
    /// spread over the whole step and neighbouring rings' differ by 0.38 of it or more. (With
    /// positions exactly 3 deg apart, 17.36 steps, each position's 0.36 of a step and the
    /// golden 0.62 added up to nearly a whole step: neighbouring rings sampled a vertical edge
    /// within 0.03 of a step of each other, and their errors did not average.)
    pub fn hdl64e_azimuth_offsets() -> Vec<f64> {
        let step = 360.0 / 2083.0;
        (0..64)
            .map(|i| {
                let position = 17.0 * ((i % 4) as f64 - 1.5);
                step * (position + (i as f64 * 0.618_033_988_7).fract())
            })
            .collect()
    }

    /// Velodyne HDL-32E: 32 lasers from +10.67 to -30.67 deg (1.33 deg), 10 Hz, 1800 columns.
    pub fn hdl32e() -> Self {
        SpinningLidarParams {
            name: "HDL-32E".into(),
            elevations_deg: (0..32).map(|i| 10.67 - i as f64 * (41.34 / 31.0)).collect(),
            columns: 1800,
            max_range: 100.0,
            min_range: 1.0,
            azimuth_offsets_deg: vec![],
            ..Self::hdl64e()
        }
    }

    /// Velodyne VLP-16: 16 lasers from +15 to -15 deg (2 deg), 10 Hz, 1800 columns, 100 m.
    pub fn vlp16() -> Self {
        SpinningLidarParams {
            name: "VLP-16".into(),
            elevations_deg: (0..16).map(|i| 15.0 - 2.0 * i as f64).collect(),
            columns: 1800,
            max_range: 100.0,
            min_range: 0.5,
            range_noise_sigma: 0.03,
            azimuth_offsets_deg: vec![],
            ..Self::hdl64e()
        }
    }

    pub fn preset(name: &str) -> Result<Self, SensorError> {
        match name.to_ascii_lowercase().replace(['-', '_'], "").as_str() {
            "hdl64e" | "hdl64" => Ok(Self::hdl64e()),
            "hdl32e" | "hdl32" => Ok(Self::hdl32e()),
            "vlp16" => Ok(Self::vlp16()),
            _ => Err(SensorError::UnknownPreset(name.into())),
        }
    }

    /// A noiseless, dropout-free copy (for analytic tests and ground truth).
    pub fn ideal(mut self) -> Self {
        self.range_noise_sigma = 0.0;
        self.dropout_prob = 0.0;
        self.low_intensity_dropout = 0.0;
        self
    }

    pub fn validate(&self) -> Result<(), SensorError> {
        let bad = |s: String| Err(SensorError::Lidar(s));
        if self.elevations_deg.is_empty() || self.elevations_deg.len() > u16::MAX as usize {
            return bad(format!("{} lasers", self.elevations_deg.len()));
        }
        if self
            .elevations_deg
            .iter()
            .any(|e| !e.is_finite() || e.abs() >= 90.0)
        {
            return bad("laser elevations must be finite and within (-90, 90) degrees".into());
        }
        let lasers = self.elevations_deg.len();
        match self.azimuth_offsets_deg.len() {
            0 => {}
            n if n != lasers => {
                return bad(format!("{n} azimuth offsets for {lasers} lasers"));
            }
            _ if (self.azimuth_offsets_deg.iter()).any(|o| !o.is_finite() || o.abs() >= 180.0) => {
                return bad("azimuth offsets must be finite and within (-180, 180) degrees".into());
            }
            _ => {}
        }
        if self.columns == 0 {
            return bad("zero columns".into());
        }
        if self.columns as u64 * lasers as u64 > MAX_FIRINGS {
            return bad(format!(
                "{} columns x {lasers} lasers is more than {MAX_FIRINGS} firings per sweep",
                self.columns
            ));
        }
        if !(self.rotation_hz > 0.0 && self.rotation_hz.is_finite()) {
            return bad(format!("rotation rate {} Hz", self.rotation_hz));
        }
        if !(self.min_range >= 0.0 && self.max_range > self.min_range && self.max_range.is_finite())
        {
            return bad(format!(
                "range window [{}, {}]",
                self.min_range, self.max_range
            ));
        }
        for (name, p) in [
            ("dropout_prob", self.dropout_prob),
            ("low_intensity_dropout", self.low_intensity_dropout),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(format!("{name} {p} outside [0, 1]"));
            }
        }
        if !(self.range_noise_sigma >= 0.0
            && self.attenuation_per_m >= 0.0
            && self.low_intensity >= 0.0)
        {
            return bad("noise, attenuation and intensity thresholds must be non-negative".into());
        }
        Ok(())
    }
}

/// A spinning LiDAR with its per-ring and per-column directions precomputed.
#[derive(Clone, Debug)]
pub struct SpinningLidar {
    pub params: SpinningLidarParams,
    /// (cos elevation, sin elevation) per ring.
    ring_trig: Vec<(f64, f64)>,
    /// Azimuth offset per ring, radians.
    ring_azimuth: Vec<f64>,
    /// `direction(ring, column)` for every firing, column-major (the sweep's order), shared
    /// by clones; empty for sensors with more than `DIRECTION_TABLE_MAX` firings, whose rays
    /// are computed as they are cast.
    directions: DirectionTable,
}

/// The tabulated directions; its `Debug` says how many, not what they are.
#[derive(Clone, Default)]
struct DirectionTable(std::sync::Arc<[Vec3A]>);

impl std::fmt::Debug for DirectionTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "DirectionTable({} directions)", self.0.len())
    }
}

/// Firings per sweep up to which the directions are tabulated (64 MiB).
const DIRECTION_TABLE_MAX: usize = 1 << 22;

/// The most firings a sweep may have (columns x lasers): 230 times an HDL-64E's; a sweep's
/// points alone are then a gigabyte.
pub const MAX_FIRINGS: u64 = 1 << 26;

impl SpinningLidar {
    pub fn new(params: SpinningLidarParams) -> Result<Self, SensorError> {
        params.validate()?;
        let ring_trig = params
            .elevations_deg
            .iter()
            .map(|e| (e.to_radians().cos(), e.to_radians().sin()))
            .collect();
        let ring_azimuth = (0..params.elevations_deg.len())
            .map(|i| {
                params
                    .azimuth_offsets_deg
                    .get(i)
                    .map_or(0.0, |o| o.to_radians())
            })
            .collect();
        let mut lidar = SpinningLidar {
            params,
            ring_trig,
            ring_azimuth,
            directions: DirectionTable::default(),
        };
        let firings = lidar.rings() * lidar.columns() as usize;
        if firings <= DIRECTION_TABLE_MAX {
            lidar.directions = DirectionTable(
                (0..lidar.columns())
                    .flat_map(|c| (0..lidar.rings()).map(move |r| (r, c)))
                    .map(|(r, c)| lidar.direction(r, c))
                    .collect(),
            );
        }
        Ok(lidar)
    }

    pub fn rings(&self) -> usize {
        self.ring_trig.len()
    }
    pub fn columns(&self) -> u32 {
        self.params.columns
    }
    pub fn sweep_duration(&self) -> f64 {
        1.0 / self.params.rotation_hz
    }

    /// Time of column c after the start of the sweep, seconds.
    #[inline]
    pub fn column_time(&self, column: u32) -> f64 {
        column as f64 / (self.params.columns as f64 * self.params.rotation_hz)
    }

    /// Azimuth of column c in radians (clockwise spin: decreasing).
    #[inline]
    pub fn column_azimuth(&self, column: u32) -> f64 {
        self.params.start_azimuth_deg.to_radians()
            - std::f64::consts::TAU * column as f64 / self.params.columns as f64
    }

    /// Time after sweep start at which the head faces azimuth `az` (radians), e.g. 0 for
    /// forward: when the camera is triggered.
    pub fn time_facing(&self, az: f64) -> f64 {
        let turn =
            (self.params.start_azimuth_deg.to_radians() - az).rem_euclid(std::f64::consts::TAU);
        turn / std::f64::consts::TAU / self.params.rotation_hz
    }

    /// Unit direction of (ring, column) in the LiDAR frame: the column's azimuth plus the
    /// laser's own offset. Every laser of a column fires at the column's time.
    /// Tabulated when the sensor is built: the sine and cosine of every firing's azimuth took
    /// a sixth of a geometry-only sweep's time.
    #[inline]
    pub fn generate_ray(&self, ring: usize, column: u32) -> Vec3A {
        let i = column as usize * self.ring_trig.len() + ring;
        match self.directions.0.get(i) {
            Some(&d) if ring < self.ring_trig.len() => d,
            _ => self.direction(ring, column),
        }
    }

    fn direction(&self, ring: usize, column: u32) -> Vec3A {
        let (ce, se) = self.ring_trig[ring];
        let az = self.column_azimuth(column) + self.ring_azimuth[ring];
        Vec3A::new((ce * az.cos()) as f32, (ce * az.sin()) as f32, se as f32)
    }

    /// Return intensity in [0, 1]: Lambertian reflectivity x cos(incidence) x atmospheric
    /// attenuation exp(-a r). Like KITTI's reflectance it is range-calibrated (no 1/r^2).
    #[inline]
    pub fn intensity(&self, reflectivity: f32, cos_incidence: f32, range: f32) -> f32 {
        let a = self.params.attenuation_per_m as f32;
        (reflectivity * cos_incidence.abs() * (-a * range).exp()).clamp(0.0, 1.0)
    }

    /// Probability that a return of intensity I is lost.
    #[inline]
    pub fn dropout_probability(&self, intensity: f32) -> f64 {
        let p = &self.params;
        let mut prob = p.dropout_prob;
        if p.low_intensity > 0.0 && (intensity as f64) < p.low_intensity {
            prob += p.low_intensity_dropout * (1.0 - intensity as f64 / p.low_intensity);
        }
        prob.min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn presets_match_datasheets() {
        let h = SpinningLidarParams::hdl64e();
        assert_eq!(h.elevations_deg.len(), 64);
        assert!((h.elevations_deg[0] - 2.0).abs() < 1e-9);
        assert!((h.elevations_deg[63] + 24.8).abs() < 1e-9);
        assert!(h.elevations_deg.windows(2).all(|w| w[1] < w[0]));
        assert_eq!(h.azimuth_offsets_deg.len(), 64);
        assert!(h.azimuth_offsets_deg.iter().all(|o| o.abs() < 5.0));
        // The rings' sampling phases within a column step spread over all of it.
        let phase = |o: f64| (o / (360.0 / 2083.0)).rem_euclid(1.0);
        let mut tenths = [0; 10];
        for &o in &h.azimuth_offsets_deg {
            tenths[(phase(o) * 10.0) as usize] += 1;
        }
        assert!(tenths.iter().all(|&n| (2..=10).contains(&n)), "{tenths:?}");
        // ...and neighbouring rings' phases differ, so that one edge's rings average.
        for w in h.azimuth_offsets_deg.windows(2) {
            let d = (phase(w[1]) - phase(w[0])).rem_euclid(1.0);
            assert!(d.min(1.0 - d) > 0.3, "{w:?}: phases {d:.3} of a step apart");
        }
        assert_eq!(SpinningLidarParams::vlp16().elevations_deg.len(), 16);
        assert_eq!(
            SpinningLidarParams::preset("HDL-32E")
                .unwrap()
                .elevations_deg
                .len(),
            32
        );
        assert!(SpinningLidarParams::preset("ouster").is_err());
        for p in [
            h,
            SpinningLidarParams::vlp16(),
            SpinningLidarParams::hdl32e(),
        ] {
            p.validate().unwrap();
        }
    }
    #[test]
    fn spin_starts_backwards_and_faces_forward_mid_sweep() {
        let l = SpinningLidar::new(SpinningLidarParams::hdl64e()).unwrap();
        let d0 = l.generate_ray(0, 0);
        assert!(d0.x < -0.99, "{d0}");
        // Clockwise from the back: a quarter turn later it faces left (+y).
        let q = l.generate_ray(0, 2083 / 4);
        assert!(q.y > 0.99, "{q}");
        assert!((l.time_facing(0.0) - 0.05).abs() < 1e-12);
        assert!((l.column_time(2083) - 0.1).abs() < 1e-12);
    }
    #[test]
    fn a_laser_offset_turns_its_ray_about_the_vertical_at_the_column_time() {
        let mut p = SpinningLidarParams::vlp16();
        p.azimuth_offsets_deg = (0..16).map(|i| if i == 3 { 2.0 } else { 0.0 }).collect();
        let l = SpinningLidar::new(p).unwrap();
        let az = |d: Vec3A| (d.y as f64).atan2(d.x as f64).to_degrees();
        let col = 1800 / 2; // facing forward
        assert!((az(l.generate_ray(3, col)) - 2.0).abs() < 1e-4);
        assert!(az(l.generate_ray(2, col)).abs() < 1e-4);
        // The elevation stays the laser's.
        assert!((l.generate_ray(3, col).z as f64 - 9f64.to_radians().sin()).abs() < 1e-6);
        let bad = |offsets: Vec<f64>| {
            let mut p = SpinningLidarParams::vlp16();
            p.azimuth_offsets_deg = offsets;
            SpinningLidar::new(p).unwrap_err().to_string()
        };
        assert!(bad(vec![0.0; 15]).contains("15 azimuth offsets for 16 lasers"));
        let mut nan = vec![0.0; 16];
        nan[4] = f64::NAN;
        assert!(bad(nan).contains("finite"));
    }
    #[test]
    fn tabulated_directions_are_the_computed_ones() {
        let l = SpinningLidar::new(SpinningLidarParams::hdl64e()).unwrap();
        assert_eq!(l.directions.0.len(), 64 * l.columns() as usize);
        for c in 0..l.columns() {
            for r in 0..l.rings() {
                assert_eq!(
                    l.generate_ray(r, c),
                    l.direction(r, c),
                    "ring {r}, column {c}"
                );
            }
        }
        // Past the sweep's columns, and for sensors too big to tabulate, rays are computed.
        assert_eq!(
            l.generate_ray(5, l.columns() + 3),
            l.direction(5, l.columns() + 3)
        );
        let mut huge = SpinningLidarParams::vlp16();
        huge.columns = (DIRECTION_TABLE_MAX / 16 + 1) as u32;
        let big = SpinningLidar::new(huge).unwrap();
        assert!(big.directions.0.is_empty());
        assert_eq!(big.generate_ray(15, 7), big.direction(15, 7));
        assert!(
            format!("{l:?}").len() < 20_000,
            "Debug does not list the table"
        );
    }

    #[test]
    fn rejects_bad_params() {
        let mut p = SpinningLidarParams::vlp16();
        p.columns = 0;
        assert!(SpinningLidar::new(p).is_err());
        let mut p = SpinningLidarParams::vlp16();
        p.max_range = f64::NAN;
        assert!(SpinningLidar::new(p).is_err());
        let mut p = SpinningLidarParams::vlp16();
        p.elevations_deg.clear();
        assert!(SpinningLidar::new(p).is_err());
    }
}
