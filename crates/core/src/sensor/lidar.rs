//! Spinning multi-beam LiDAR (Velodyne style), in the LiDAR frame: x forward, y left, z up.
//!
//! The head spins clockwise seen from above (azimuth = atan2(y, x) decreasing), starting at
//! `start_azimuth_deg` (180: facing backwards, as KITTI's sweeps start). Each column of beams
//! fires at its own time within the sweep, so points of one sweep are taken at different times
//! (motion distortion). Rings are numbered in the order of `elevations_deg` (presets: top
//! beam first).
use crate::error::SensorError;
use crate::sensor::beam_tables;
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
    /// Offset of each laser's origin from the sensor origin along the beam's upward
    /// perpendicular, metres (a Velodyne calibration's "vertical offset correction"). The
    /// lasers sit one above the other in the head, so a ring's elevation seen from the sensor
    /// origin depends on the range: KITTI's top ring is at +4.3 deg at 4-8 m and +2.2 deg
    /// beyond 30 m. Empty: every laser at the origin.
    #[serde(default)]
    pub vertical_offsets_m: Vec<f64>,
    /// Offset of each laser's origin to the left of its beam (seen from above), metres (the
    /// "horizontal offset correction"). Empty: none.
    #[serde(default)]
    pub horizontal_offsets_m: Vec<f64>,
    /// Standard deviation of each firing column's azimuth about its nominal one, degrees: the
    /// encoder's and the spin rate's jitter (all lasers of a column share it). 0: exact.
    #[serde(default)]
    pub azimuth_jitter_deg: f64,
    /// Intensity model, see [`SpinningLidar::intensity`]: the signal is multiplied by this
    /// gain (the receiver's amplification)...
    #[serde(default = "one")]
    pub intensity_gain: f64,
    /// ...follows cos(incidence)^k with this k (1: Lambertian; real asphalt and walls return
    /// more at grazing incidence than a Lambertian surface)...
    #[serde(default = "one")]
    pub intensity_incidence_exponent: f64,
    /// ...weakens as (r0 / r)^2 beyond this range r0, metres, where the receiver's range
    /// compensation ends (0: never)...
    #[serde(default)]
    pub intensity_falloff_start_m: f64,
    /// ...varies from return to return by this relative standard deviation (speckle, the
    /// surface's texture; `Rng::normal_fast`, within +-3.46 sigma)...
    #[serde(default)]
    pub intensity_noise: f64,
    /// ...has this noise floor subtracted, so weak returns report exactly 0 (a tenth of
    /// KITTI's returns do, most of those beyond 40 m)...
    #[serde(default)]
    pub intensity_floor: f64,
    /// ...and is reported in steps of this size (KITTI: 0.01). 0: continuous.
    #[serde(default)]
    pub intensity_quantum: f64,
    /// The frame the sensor reports its points in, turned from the frame of its spin by
    /// (roll about x, then pitch about y), degrees, right-handed: the rings, cones about the
    /// spin axis, are seen tilted, a ring's elevation rising and falling once a turn. On
    /// three full sweeps of KITTI's HDL-64E from two drives every ring's elevation beyond
    /// 20 m is 0.21, 0.24 and 0.29 deg lower to the left than to the right (roll -0.25):
    /// the reported frame is not the spin's. 0, 0: the same frame.
    #[serde(default)]
    pub frame_tilt_deg: [f64; 2],
}

fn one() -> f64 {
    1.0
}

impl SpinningLidarParams {
    /// Velodyne HDL-64E as on KITTI: the 64 lasers of a published factory calibration
    /// ([`beam_tables::HDL64E_S3`]: elevations from +1.96 to -24.56 deg, each laser with its
    /// own azimuth offset and its origin 0.14-0.22 m off the axis), 10 Hz, 2083 columns with
    /// 0.028 deg of azimuth jitter, returns from 1.5 m to KITTI's 80 m, 1.2 cm range noise, and
    /// an intensity quantised to 0.01 with a noise floor under which returns read 0, its
    /// points reported in a frame rolled 0.25 deg from its spin's. The intensity, noise and
    /// tilt figures are fitted to real KITTI sweeps with `unicalib lidar compare`
    /// (`docs/simulator.md`).
    pub fn hdl64e() -> Self {
        let t = &beam_tables::HDL64E_S3;
        SpinningLidarParams {
            name: "HDL-64E".into(),
            elevations_deg: t.iter().map(|l| l[0]).collect(),
            columns: 2083,
            rotation_hz: 10.0,
            start_azimuth_deg: 180.0,
            min_range: 1.5,
            max_range: 80.0,
            range_noise_sigma: 0.012,
            dropout_prob: 0.02,
            low_intensity_dropout: 0.0,
            low_intensity: 0.0,
            attenuation_per_m: 0.004,
            azimuth_offsets_deg: t.iter().map(|l| l[1]).collect(),
            vertical_offsets_m: t.iter().map(|l| l[2]).collect(),
            horizontal_offsets_m: t.iter().map(|l| l[3]).collect(),
            azimuth_jitter_deg: 0.028,
            intensity_gain: 1.6,
            intensity_incidence_exponent: 0.3,
            intensity_falloff_start_m: 25.0,
            intensity_noise: 0.2,
            intensity_floor: 0.075,
            intensity_quantum: 0.01,
            frame_tilt_deg: [-0.25, 0.0],
        }
    }

    /// The simulator's earlier HDL-64E: 64 lasers from +2 to -24.8 deg in two evenly spaced
    /// blocks (upper 32 at 1/3 deg down to -8.33, lower 32 at about 1/2 deg down to -24.8),
    /// every laser at the sensor origin, made-up azimuth offsets
    /// ([`Self::hdl64e_azimuth_offsets`]), 2.5-120 m, 2 cm range noise, a continuous intensity
    /// that never reads 0. The ideal-world cascade was trained on its sweeps; kept to make
    /// their data and for diagnostics.
    pub fn hdl64e_ideal() -> Self {
        let mut el = Vec::with_capacity(64);
        for i in 0..32 {
            el.push(2.0 - i as f64 * (10.33 / 31.0));
        }
        for i in 0..32 {
            el.push(-8.83 - i as f64 * (15.97 / 31.0));
        }
        SpinningLidarParams {
            name: "HDL-64E (ideal)".into(),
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
            vertical_offsets_m: vec![],
            horizontal_offsets_m: vec![],
            azimuth_jitter_deg: 0.0,
            intensity_gain: 1.0,
            intensity_incidence_exponent: 1.0,
            intensity_falloff_start_m: 0.0,
            intensity_noise: 0.0,
            intensity_floor: 0.0,
            intensity_quantum: 0.0,
            frame_tilt_deg: [0.0, 0.0],
        }
    }

    /// Made-up per-laser azimuth offsets of [`Self::hdl64e_ideal`], degrees: four horizontal
    /// positions 17 column steps apart (so they leave the phase alone), each laser shifted by
    /// a fraction of a column step spread by the golden ratio, so that the sampling phases
    /// spread over the whole step and neighbouring rings' differ by 0.38 of it or more.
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
            ..Self::hdl64e_ideal()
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
            ..Self::hdl64e_ideal()
        }
    }

    /// Velodyne VLP-32C: 32 lasers with the non-uniform spacing of its published beam table
    /// ([`beam_tables::VLP32C`]: dense around the horizon, -25 to +15 deg) and their azimuth
    /// offsets (+-1.4 and +-4.2 deg), 10 Hz, 1800 columns, 0.5-200 m, 3 cm noise, an intensity
    /// quantised to 1/255.
    pub fn vlp32c() -> Self {
        let t = &beam_tables::VLP32C;
        SpinningLidarParams {
            name: "VLP-32C".into(),
            elevations_deg: t.iter().map(|l| l[0]).collect(),
            azimuth_offsets_deg: t.iter().map(|l| l[1]).collect(),
            columns: 1800,
            min_range: 0.5,
            max_range: 200.0,
            range_noise_sigma: 0.03,
            vertical_offsets_m: vec![],
            horizontal_offsets_m: vec![],
            intensity_quantum: 1.0 / 255.0,
            frame_tilt_deg: [0.0, 0.0],
            ..Self::hdl64e()
        }
    }

    /// Ouster OS1-64 (Gen 1) in 1024x10 mode: one unit's beam intrinsics
    /// ([`beam_tables::OS1_64`]: +16.4 to -17.2 deg, four azimuth columns +-3.2 and +-1.1 deg
    /// apart), 1024 columns at 10 Hz, 0.3-120 m, 3 cm noise, an intensity in 1/255 steps. Its
    /// beams' 12 mm radial origin offset is left out (under a column's spacing at 1 m).
    pub fn os1_64() -> Self {
        let t = &beam_tables::OS1_64;
        SpinningLidarParams {
            name: "OS1-64".into(),
            elevations_deg: t.iter().map(|l| l[0]).collect(),
            azimuth_offsets_deg: t.iter().map(|l| -l[1]).collect(),
            columns: 1024,
            min_range: 0.3,
            max_range: 120.0,
            range_noise_sigma: 0.03,
            vertical_offsets_m: vec![],
            horizontal_offsets_m: vec![],
            intensity_quantum: 1.0 / 255.0,
            frame_tilt_deg: [0.0, 0.0],
            ..Self::hdl64e()
        }
    }

    /// Ouster OS1-128 in 1024x10 mode: one unit's beam intrinsics ([`beam_tables::OS1_128`]:
    /// +20.95 to -21.82 deg, four azimuth columns at +-1.4 and +-4.2 deg), 1024 columns at
    /// 10 Hz, 0.3-120 m, 3 cm noise, an intensity in 1/255 steps. Its beams' 15.8 mm radial
    /// origin offset is left out, as the OS1-64's.
    pub fn os1_128() -> Self {
        let t = &beam_tables::OS1_128;
        SpinningLidarParams {
            name: "OS1-128".into(),
            elevations_deg: t.iter().map(|l| l[0]).collect(),
            azimuth_offsets_deg: t.iter().map(|l| -l[1]).collect(),
            ..Self::os1_64()
        }
    }

    /// Hesai Pandar64 at 10 Hz: Hesai's default angle correction ([`beam_tables::PANDAR64`]:
    /// +14.9 to -24.9 deg, crowded around the horizon; azimuth offsets -5.2 to +5.2 deg),
    /// 1800 columns (0.2 deg), 0.3-200 m, 2 cm noise (the data sheet's accuracy beyond
    /// 0.5 m), an 8-bit intensity.
    pub fn pandar64() -> Self {
        let t = &beam_tables::PANDAR64;
        SpinningLidarParams {
            name: "Pandar64".into(),
            elevations_deg: t.iter().map(|l| l[0]).collect(),
            azimuth_offsets_deg: t.iter().map(|l| -l[1]).collect(),
            columns: 1800,
            min_range: 0.3,
            max_range: 200.0,
            range_noise_sigma: 0.02,
            vertical_offsets_m: vec![],
            horizontal_offsets_m: vec![],
            intensity_quantum: 1.0 / 255.0,
            frame_tilt_deg: [0.0, 0.0],
            ..Self::hdl64e()
        }
    }

    pub fn preset(name: &str) -> Result<Self, SensorError> {
        match name.to_ascii_lowercase().replace(['-', '_'], "").as_str() {
            "hdl64e" | "hdl64" => Ok(Self::hdl64e()),
            "hdl64eideal" | "hdl64ideal" => Ok(Self::hdl64e_ideal()),
            "vlp32c" | "vlp32" => Ok(Self::vlp32c()),
            "os164" | "os1" => Ok(Self::os1_64()),
            "os1128" => Ok(Self::os1_128()),
            "pandar64" => Ok(Self::pandar64()),
            "hdl32e" | "hdl32" => Ok(Self::hdl32e()),
            "vlp16" => Ok(Self::vlp16()),
            _ => Err(SensorError::UnknownPreset(name.into())),
        }
    }

    /// The names [`Self::preset`] knows.
    pub const PRESETS: [&'static str; 8] = [
        "hdl64e",
        "hdl64e-ideal",
        "hdl32e",
        "vlp16",
        "vlp32c",
        "os1-64",
        "os1-128",
        "pandar64",
    ];

    /// A noiseless, dropout-free, jitter-free copy (for analytic tests and ground truth).
    pub fn ideal(mut self) -> Self {
        self.azimuth_jitter_deg = 0.0;
        self.range_noise_sigma = 0.0;
        self.dropout_prob = 0.0;
        self.low_intensity_dropout = 0.0;
        self
    }

    /// Height of the lowest laser's origin above the sensor origin, metres: its vertical
    /// offset times the cosine of its elevation (the offset is along the beam's upward
    /// perpendicular); 0 for lasers at the origin.
    pub fn lowest_laser_origin_m(&self) -> f64 {
        let h = self
            .vertical_offsets_m
            .iter()
            .zip(&self.elevations_deg)
            .map(|(v, e)| v * e.to_radians().cos())
            .fold(f64::INFINITY, f64::min);
        if h.is_finite() {
            h
        } else {
            0.0
        }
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
        for (name, v, limit) in [
            ("vertical offsets", &self.vertical_offsets_m, 10.0),
            ("horizontal offsets", &self.horizontal_offsets_m, 10.0),
        ] {
            if !v.is_empty() && v.len() != lasers {
                return bad(format!("{} {name} for {lasers} lasers", v.len()));
            }
            if v.iter().any(|o| !o.is_finite() || o.abs() > limit) {
                return bad(format!("{name} must be finite and within {limit} m"));
            }
        }
        if self
            .frame_tilt_deg
            .iter()
            .any(|t| !t.is_finite() || t.abs() > 5.0)
        {
            return bad(format!(
                "frame tilt {:?} deg (each within 5 deg)",
                self.frame_tilt_deg
            ));
        }
        if !(0.0..10.0).contains(&self.azimuth_jitter_deg) {
            return bad(format!("azimuth jitter {} deg", self.azimuth_jitter_deg));
        }
        for (name, x) in [
            ("intensity_gain", self.intensity_gain),
            (
                "intensity_incidence_exponent",
                self.intensity_incidence_exponent,
            ),
            ("intensity_falloff_start_m", self.intensity_falloff_start_m),
            ("intensity_floor", self.intensity_floor),
            ("intensity_noise", self.intensity_noise),
            ("intensity_quantum", self.intensity_quantum),
        ] {
            if !(0.0..1e6).contains(&x) {
                return bad(format!("{name} {x} must be finite and non-negative"));
            }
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
    /// (vertical, horizontal) origin offset per ring, metres; empty when every laser sits at
    /// the origin.
    ring_origin: Vec<(f32, f32)>,
    /// The reported frame's rotation from the spin's (`frame_tilt_deg`); `None` without one.
    tilt: Option<glam::Mat3A>,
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
        let offset = |v: &[f64], i: usize| v.get(i).copied().unwrap_or(0.0) as f32;
        let ring_origin =
            if params.vertical_offsets_m.is_empty() && params.horizontal_offsets_m.is_empty() {
                vec![]
            } else {
                (0..params.elevations_deg.len())
                    .map(|i| {
                        (
                            offset(&params.vertical_offsets_m, i),
                            offset(&params.horizontal_offsets_m, i),
                        )
                    })
                    .collect()
            };
        let [roll, pitch] = params.frame_tilt_deg;
        let tilt = (roll != 0.0 || pitch != 0.0).then(|| {
            glam::Mat3A::from_rotation_y((pitch as f32).to_radians())
                * glam::Mat3A::from_rotation_x((roll as f32).to_radians())
        });
        let mut lidar = SpinningLidar {
            params,
            tilt,
            ring_trig,
            ring_azimuth,
            ring_origin,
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

    /// Unit direction of (ring, column) in the spin's frame (the reported frame without its
    /// `frame_tilt_deg`; [`Self::firing`] turns it into the reported one): the column's
    /// azimuth plus the laser's own offset. Every laser of a column fires at the column's time.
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

    /// Where (ring, column)'s laser sits in the LiDAR frame, given its beam direction `dir`:
    /// its vertical offset along the beam's upward perpendicular plus its horizontal offset
    /// to the left of the beam. Zero for sensors whose lasers all sit at the origin.
    #[inline]
    pub fn beam_origin(&self, ring: usize, dir: Vec3A) -> Vec3A {
        let Some(&(v, h)) = self.ring_origin.get(ring) else {
            return Vec3A::ZERO;
        };
        // The beam's horizontal heading (cos a, sin a) and (cos e, sin e) from its direction.
        let ce = (dir.x * dir.x + dir.y * dir.y).sqrt().max(1e-9);
        let (ca, sa) = (dir.x / ce, dir.y / ce);
        let up = Vec3A::new(-dir.z * ca, -dir.z * sa, ce);
        let left = Vec3A::new(-sa, ca, 0.0);
        up * v + left * h
    }

    /// The origin and direction of (ring, column)'s firing in the reported frame, with the
    /// column's azimuth turned by `jitter` = (cos, sin) of its jitter angle (anticlockwise
    /// seen from above, about the spin axis).
    #[inline]
    pub fn firing(&self, ring: usize, column: u32, jitter: (f32, f32)) -> (Vec3A, Vec3A) {
        let mut dir = self.generate_ray(ring, column);
        if jitter.1 != 0.0 {
            let (c, s) = jitter;
            dir = Vec3A::new(c * dir.x - s * dir.y, s * dir.x + c * dir.y, dir.z);
        }
        let origin = self.beam_origin(ring, dir);
        match &self.tilt {
            Some(t) => (*t * origin, *t * dir),
            None => (origin, dir),
        }
    }

    /// The signal of a return before the noise floor: gain x reflectivity x
    /// cos(incidence)^k x atmospheric attenuation exp(-a r) x (r0 / r)^2 beyond the range r0
    /// where the receiver's range compensation ends. Up to r0 it is range-calibrated like
    /// KITTI's reflectance (no 1/r^2).
    #[inline]
    pub fn signal(&self, reflectivity: f32, cos_incidence: f32, range: f32) -> f32 {
        let p = &self.params;
        let a = p.attenuation_per_m as f32;
        let r0 = p.intensity_falloff_start_m as f32;
        let falloff = if r0 > 0.0 && range > r0 {
            (r0 / range) * (r0 / range)
        } else {
            1.0
        };
        let k = p.intensity_incidence_exponent as f32;
        let incidence = if k == 1.0 {
            cos_incidence.abs()
        } else {
            cos_incidence.abs().powf(k)
        };
        p.intensity_gain as f32 * reflectivity * incidence * (-a * range).exp() * falloff
    }

    /// The reported intensity in [0, 1] of a return with this signal: the noise floor
    /// subtracted (weak returns read exactly 0), clamped, and quantised down to the sensor's
    /// step.
    #[inline]
    pub fn reported_intensity(&self, signal: f32) -> f32 {
        let p = &self.params;
        let i = (signal - p.intensity_floor as f32).clamp(0.0, 1.0);
        let q = p.intensity_quantum as f32;
        if q > 0.0 {
            // The small epsilon keeps a signal that is a whole number of steps on its step.
            ((i / q + 1e-4).floor() * q).min(1.0)
        } else {
            i
        }
    }

    /// The reported intensity of a return: [`Self::reported_intensity`] of [`Self::signal`].
    #[inline]
    pub fn intensity(&self, reflectivity: f32, cos_incidence: f32, range: f32) -> f32 {
        self.reported_intensity(self.signal(reflectivity, cos_incidence, range))
    }

    /// Probability that a return of signal I ([`Self::signal`]) is lost.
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
        let h = SpinningLidarParams::hdl64e_ideal();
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
        // The real HDL-64E: its published table, top beam first, upper block's origins
        // higher off the axis than the lower block's.
        let r = SpinningLidarParams::hdl64e();
        assert!(r.elevations_deg.windows(2).all(|w| w[1] < w[0]));
        assert!((r.elevations_deg[0] - 1.9601).abs() < 1e-9);
        assert!((r.elevations_deg[63] + 24.555).abs() < 1e-3);
        assert!(r.vertical_offsets_m[..32]
            .iter()
            .all(|v| (0.2..0.22).contains(v)));
        assert!(r.vertical_offsets_m[32..]
            .iter()
            .all(|v| (0.14..0.17).contains(v)));
        assert!(r
            .horizontal_offsets_m
            .iter()
            .all(|h| (h.abs() - 0.026).abs() < 1e-6));
        let v = SpinningLidarParams::vlp32c();
        assert_eq!(v.elevations_deg.len(), 32);
        assert!(v.elevations_deg.windows(2).all(|w| w[1] < w[0]));
        assert_eq!((v.elevations_deg[0], v.elevations_deg[31]), (15.0, -25.0));
        let o = SpinningLidarParams::os1_64();
        assert_eq!((o.elevations_deg.len(), o.columns), (64, 1024));
        assert!(o.elevations_deg.windows(2).all(|w| w[1] < w[0]));
        assert_eq!(
            (o.elevations_deg[0], o.elevations_deg[63]),
            (16.367, -17.188)
        );
        let o = SpinningLidarParams::os1_128();
        assert_eq!((o.elevations_deg.len(), o.columns), (128, 1024));
        assert!(o.elevations_deg.windows(2).all(|w| w[1] < w[0]));
        assert_eq!(
            (o.elevations_deg[0], o.elevations_deg[127]),
            (20.95, -21.82)
        );
        // Ouster's clockwise +4.21 deg first column is anticlockwise -4.21 here.
        assert_eq!(o.azimuth_offsets_deg[0], -4.21);
        let p = SpinningLidarParams::preset("Pandar64").unwrap();
        assert_eq!((p.elevations_deg.len(), p.columns), (64, 1800));
        assert!(p.elevations_deg.windows(2).all(|w| w[1] < w[0]));
        assert_eq!(
            (p.elevations_deg[0], p.elevations_deg[63]),
            (14.882, -24.897)
        );
        assert_eq!(p.azimuth_offsets_deg[8], -5.208);
        assert_eq!(SpinningLidarParams::vlp16().elevations_deg.len(), 16);
        assert_eq!(
            SpinningLidarParams::preset("HDL-32E")
                .unwrap()
                .elevations_deg
                .len(),
            32
        );
        assert!(SpinningLidarParams::preset("ouster").is_err());
        for name in SpinningLidarParams::PRESETS {
            SpinningLidarParams::preset(name)
                .unwrap()
                .validate()
                .unwrap();
        }
        assert_eq!(SpinningLidarParams::preset("hdl64e-ideal").unwrap(), h);
    }

    /// A laser whose origin sits v above the axis, fired at elevation e, reaches the
    /// horizontal plane z = -H at range (H + v cos e) / sin(-e), and its ring's elevation seen
    /// from the sensor origin tends to e with range: the published HDL-64E's top ring at
    /// 4-8 m and beyond 30 m as measured on KITTI. In the spin's own frame (the preset's
    /// frame tilt, tested apart, set aside).
    #[test]
    fn a_laser_offset_vertically_sees_a_plane_at_its_known_range() {
        let mut spin_frame = SpinningLidarParams::hdl64e();
        spin_frame.frame_tilt_deg = [0.0, 0.0];
        let l = SpinningLidar::new(spin_frame).unwrap();
        let (h, col) = (1.73f32, 2083 / 2);
        for ring in [40, 52, 63] {
            let (o, d) = l.firing(ring, col, (1.0, 0.0));
            let e = (l.params.elevations_deg[ring] as f32).to_radians();
            let v = l.params.vertical_offsets_m[ring] as f32;
            let range = (-h - o.z) / d.z;
            let expected = (h + v * e.cos()) / (-e).sin();
            assert!(
                (range - expected).abs() < 1e-4,
                "ring {ring}: {range} vs {expected}"
            );
            // The point's height is the plane's.
            assert!(((o + d * range).z + h).abs() < 1e-5);
        }
        let seen = |r: f32| {
            let (o, d) = l.firing(0, col, (1.0, 0.0));
            let p = o + d * r;
            (p.z).atan2((p.x * p.x + p.y * p.y).sqrt()).to_degrees()
        };
        assert!((seen(5.0) - 4.3).abs() < 0.4, "{}", seen(5.0));
        assert!((seen(40.0) - 2.2).abs() < 0.15, "{}", seen(40.0));
        // The horizontal offset moves the origin sideways, off the beam's vertical plane.
        let (o, d) = l.firing(1, col, (1.0, 0.0));
        let left = Vec3A::new(-d.y, d.x, 0.0).normalize();
        assert!((o.dot(left) - 0.026).abs() < 1e-5, "{o} {d}");
        // Jitter turns origin and direction together about the vertical.
        let a = 0.01f32;
        let (oj, dj) = l.firing(1, col, (a.cos(), a.sin()));
        let turn = |v: Vec3A| {
            Vec3A::new(
                a.cos() * v.x - a.sin() * v.y,
                a.sin() * v.x + a.cos() * v.y,
                v.z,
            )
        };
        assert!((dj - turn(d)).length() < 1e-6 && (oj - turn(o)).length() < 1e-6);
    }

    /// The intensity of a return at a known reflectivity, incidence and range.
    #[test]
    fn intensity_at_a_known_incidence_and_range() {
        let l = SpinningLidar::new(SpinningLidarParams::hdl64e()).unwrap();
        let p = &l.params;
        let (rho, inc) = (0.3f32, 60f32.to_radians());
        // Within the range compensation: gain x rho x cos^k x exp(-a r), less the floor.
        let (r, k) = (10.0f32, p.intensity_incidence_exponent as f32);
        let signal = (p.intensity_gain as f32)
            * rho
            * inc.cos().powf(k)
            * (-(p.attenuation_per_m as f32) * r).exp();
        assert!((l.signal(rho, inc.cos(), r) - signal).abs() < 1e-6);
        let reported = l.intensity(rho, inc.cos(), r);
        assert!((reported - (signal - p.intensity_floor as f32)).abs() <= 0.01 + 1e-6);
        assert!(
            ((reported * 100.0).round() - reported * 100.0).abs() < 1e-3,
            "{reported}"
        );
        // Beyond r0 the signal falls as (r0 / r)^2: at 2 r0, a quarter (times attenuation).
        let r0 = p.intensity_falloff_start_m as f32;
        let ratio = l.signal(rho, 1.0, 2.0 * r0) / l.signal(rho, 1.0, r0);
        let expected = 0.25 * (-(p.attenuation_per_m as f32) * r0).exp();
        assert!((ratio - expected).abs() < 1e-5, "{ratio} vs {expected}");
        // A weak return reads exactly 0; a bright one saturates at 1.
        assert_eq!(l.intensity(0.02, 0.5, 70.0), 0.0);
        assert_eq!(l.intensity(1.0, 1.0, 1.0), 1.0);
        // The ideal preset's is continuous and never 0 for a lit surface.
        let ideal = SpinningLidar::new(SpinningLidarParams::hdl64e_ideal()).unwrap();
        let i = ideal.intensity(0.02, 0.5, 70.0);
        assert!(i > 0.0 && (i - 0.01 * (-0.004f32 * 70.0).exp()).abs() < 1e-7);
    }

    #[test]
    fn per_laser_tables_must_fit_the_lasers() {
        let bad = |f: &dyn Fn(&mut SpinningLidarParams)| {
            let mut p = SpinningLidarParams::hdl64e();
            f(&mut p);
            p.validate().unwrap_err().to_string()
        };
        assert!(bad(&|p| p.vertical_offsets_m.pop().map_or((), drop))
            .contains("63 vertical offsets for 64 lasers"));
        assert!(bad(&|p| p.horizontal_offsets_m[3] = f64::NAN)
            .contains("horizontal offsets must be finite"));
        assert!(bad(&|p| p.azimuth_jitter_deg = -1.0).contains("azimuth jitter"));
        assert!(bad(&|p| p.intensity_floor = f64::INFINITY).contains("intensity_floor"));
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
    fn a_tilted_frame_sees_each_ring_rise_and_fall_once_a_turn() {
        // One horizontal laser 0.2 m above the axis, reported in a frame rolled -0.25 deg.
        let mut p = SpinningLidarParams::vlp16();
        p.elevations_deg = vec![0.0];
        p.vertical_offsets_m = vec![0.2];
        p.frame_tilt_deg = [-0.25, 0.0];
        let l = SpinningLidar::new(p.clone()).unwrap();
        let columns = l.columns();
        let el = |d: Vec3A| (d.z as f64).asin().to_degrees();
        // Facing left (+y) a quarter turn after the start (the spin starts facing backwards,
        // clockwise), forward at half a turn, right at three quarters.
        for (col, want) in [
            (columns / 4, -0.25),
            (columns / 2, 0.0),
            (3 * columns / 4, 0.25),
        ] {
            let (o, d) = l.firing(0, col, (1.0, 0.0));
            assert!((el(d) - want).abs() < 1e-3, "column {col}: {} deg", el(d));
            // The origin turns with it: still 0.2 m from the axis, square to the beam.
            assert!((o.length() - 0.2).abs() < 1e-6 && o.dot(d).abs() < 1e-6);
        }
        // Untilted, the firing is the spin frame's.
        p.frame_tilt_deg = [0.0, 0.0];
        let flat = SpinningLidar::new(p.clone()).unwrap();
        let (_, d) = flat.firing(0, columns / 4, (1.0, 0.0));
        assert_eq!(d, flat.generate_ray(0, columns / 4));
        // A pitch tilts it forward instead: positive pitch about y lowers the front.
        p.frame_tilt_deg = [0.0, 0.25];
        let pitched = SpinningLidar::new(p.clone()).unwrap();
        let (_, d) = pitched.firing(0, columns / 2, (1.0, 0.0));
        assert!((el(d) + 0.25).abs() < 1e-3, "{} deg", el(d));
        p.frame_tilt_deg = [6.0, 0.0];
        let e = SpinningLidar::new(p).unwrap_err().to_string();
        assert!(e.contains("frame tilt"), "{e}");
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
