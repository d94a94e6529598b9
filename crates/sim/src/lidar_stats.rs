//! What a spinning LiDAR's sweeps look like, as numbers: the statistics that tell a real
//! HDL-64E's sweeps from a simulated one's (ring elevations and their dependence on range,
//! the ego body's shadow, the range cap, the intensity distribution, the azimuth sampling,
//! the range noise). `unicalib lidar compare A B` prints them side by side for any two
//! datasets, so a user can hold their own sensor against its simulation.
//!
//! Rings come from the points' side file (`velodyne_meta/`) when there is one; otherwise from
//! the order of the points, as KITTI stores them: laser by laser, each through its
//! revolution (azimuth increasing), so a new ring starts where the azimuth jumps back (by
//! about -360 deg in a full sweep, by the image's width in one cropped to the image); a jump
//! forward is a sector without returns (the ego body's shadow), not a new ring.
use std::path::Path;
use unicalib_core::error::IoError;
use unicalib_core::io::frame::{read_frame, Layout};
use unicalib_core::io::point_meta::read_point_meta;

/// One point as the statistics see it.
#[derive(Clone, Copy, Debug)]
struct Ret {
    az: f64,
    el: f64,
    range: f64,
    intensity: f32,
}

/// The statistics of a set of sweeps. `None`: not measurable on these sweeps (say, no point
/// at that range, or no calibration to project with).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct LidarStats {
    pub sweeps: usize,
    pub points_per_sweep: f64,
    /// Of the points within the camera's horizontal field of view, the share that projects
    /// into the image.
    pub in_image_share: Option<f64>,
    pub rings: usize,
    /// Whether rings were read from per-point metadata (else derived from the point order).
    pub rings_from_metadata: bool,
    /// Elevation seen from the sensor origin, 0.1th and 99.9th percentiles, degrees.
    pub elevation_min_deg: Option<f64>,
    pub elevation_max_deg: Option<f64>,
    /// The top ring's mean elevation at 4-8 m and beyond 30 m, degrees: equal for lasers at
    /// the origin, apart for lasers above it.
    pub top_ring_elevation_near_deg: Option<f64>,
    pub top_ring_elevation_far_deg: Option<f64>,
    /// Median over rings of the standard deviation of a ring's elevation beyond 20 m, degrees.
    pub ring_elevation_spread_deg: Option<f64>,
    /// The most any of the lowest 8 rings lacks against the median ring's point count (mean
    /// over sweeps).
    pub lowest_rings_loss: Option<f64>,
    /// The median of the lowest 8 rings' losses (mean over sweeps).
    pub lowest_rings_median_loss: Option<f64>,
    /// Returns at 1.5-3 m, median per sweep (off the ego vehicle's body, mostly; the median
    /// so that one sweep beside a parked car does not decide it).
    pub close_returns_per_sweep: f64,
    /// Share of the points behind the sensor (|azimuth| > 150 deg), median per sweep: 1/6
    /// for an even coverage, less with a rear gap (or a wall close behind).
    pub rear_share: f64,
    /// The ego body's shadow: per 10 deg of azimuth from -180 deg, the elevation of the
    /// lowest ring that keeps at least half a full ring's returns there (a full ring: the
    /// 75th percentile of the rings' counts in that sector), median over the sweeps, degrees.
    /// Without a body it is the lowest laser's elevation all round.
    pub lowest_seen_elevation_deg: Vec<Option<f64>>,
    pub range_p999_m: Option<f64>,
    pub range_max_m: Option<f64>,
    pub beyond_80m_share: f64,
    pub intensity_mean: Option<f64>,
    pub intensity_median: Option<f64>,
    pub intensity_p95: Option<f64>,
    pub intensity_max: Option<f64>,
    pub intensity_zero_share: Option<f64>,
    /// Share of intensities that are whole hundredths (1: quantised to 0.01).
    pub intensity_hundredths_share: Option<f64>,
    pub intensity_zero_share_beyond_40m: Option<f64>,
    /// Median azimuth step between consecutive returns of a ring, degrees.
    pub azimuth_step_median_deg: Option<f64>,
    /// Share of steps under 0.75 of the median (half steps, jitter).
    pub azimuth_half_step_share: Option<f64>,
    /// The most points one ring holds in one sweep.
    pub max_points_per_ring: usize,
    /// Median |r[i-1] - 2 r[i] + r[i+1]| along a ring over consecutive returns within 1.5
    /// median steps and 5% in range of each other, centimetres: range noise plus the
    /// surfaces' own curvature.
    pub range_second_difference_cm: Option<f64>,
}

/// Options of [`lidar_stats`].
#[derive(Clone, Copy, Debug)]
pub struct StatsOptions {
    /// Only the points that project into the camera image (for sweeps cropped to the image,
    /// as KITTI's object detection bundles often are).
    pub in_image_only: bool,
    /// At most this many frames.
    pub max_frames: u32,
}

impl Default for StatsOptions {
    fn default() -> Self {
        StatsOptions {
            in_image_only: false,
            max_frames: u32::MAX,
        }
    }
}

/// Reads frames 0, 1, ... of `root` in `layout` until one is missing (at most
/// `max_frames`) and measures their sweeps.
pub fn lidar_stats(root: &Path, layout: Layout, o: &StatsOptions) -> Result<LidarStats, IoError> {
    let mut sweeps: Vec<Vec<Vec<Ret>>> = vec![];
    let mut in_fov = (0usize, 0usize);
    let mut from_meta = true;
    for index in 0..o.max_frames {
        let frame = match read_frame(layout, root, index, None) {
            Ok(f) => f,
            Err(_) if index > 0 && !velodyne_exists(layout, root, index) => break,
            Err(e) => return Err(e),
        };
        let meta_path = frame
            .velodyne_path
            .parent()
            .and_then(|d| d.parent())
            .map(|d| {
                d.join("velodyne_meta")
                    .join(frame.velodyne_path.file_name().unwrap_or_default())
            });
        let rings: Option<Vec<u16>> = match meta_path.filter(|p| p.exists()) {
            Some(p) => {
                let m = read_point_meta(&p)?;
                if m.len() != frame.points.len() {
                    return Err(IoError::format(
                        &p,
                        format!(
                            "describes {} points, the sweep has {}",
                            m.len(),
                            frame.points.len()
                        ),
                    ));
                }
                Some(m.iter().map(|x| x.ring).collect())
            }
            None => None,
        };
        from_meta &= rings.is_some();
        let hfov = (frame.camera.width as f64 / 2.0 / frame.camera.fx)
            .atan()
            .to_degrees();
        let rings = rings.unwrap_or_else(|| rings_from_order(&frame.points));
        let mut rets: Vec<(u32, Ret)> = Vec::with_capacity(frame.points.len());
        for (q, &r) in frame.points.iter().zip(&rings) {
            let (x, y, z) = (q[0] as f64, q[1] as f64, q[2] as f64);
            let range = (x * x + y * y + z * z).sqrt();
            if !(range > 1e-3 && range.is_finite()) {
                continue;
            }
            let az = y.atan2(x).to_degrees();
            let r = r as u32;
            let in_image = frame.cam_from_lidar.is_some_and(|t| {
                let p = t.transform_point(glam::DVec3::new(x, y, z));
                frame
                    .camera
                    .project(p, 0.1)
                    .is_some_and(|uv| frame.camera.pixel_of(uv).is_some())
            });
            if az.abs() < hfov && frame.cam_from_lidar.is_some() {
                in_fov.0 += 1;
                in_fov.1 += in_image as usize;
            }
            if o.in_image_only && !in_image {
                continue;
            }
            let el = (z / range).asin().to_degrees();
            rets.push((
                r,
                Ret {
                    az,
                    el,
                    range,
                    intensity: q[3],
                },
            ));
        }
        sweeps.push(group_rings(rets));
    }
    if sweeps.is_empty() {
        return Err(IoError::format(root, "holds no frame to measure"));
    }
    let mut s = measure(&sweeps);
    s.rings_from_metadata = from_meta;
    s.in_image_share = (in_fov.0 > 0).then(|| in_fov.1 as f64 / in_fov.0 as f64);
    Ok(s)
}

/// Rings of points stored as KITTI stores them: laser by laser, each through its revolution,
/// so a new ring starts where the azimuth jumps back, against the way it turns, by more than
/// 20 deg. Which way it turns is the sign most steps have.
pub fn rings_from_order(points: &[[f32; 4]]) -> Vec<u16> {
    let az: Vec<f64> = points
        .iter()
        .map(|q| (q[1] as f64).atan2(q[0] as f64).to_degrees())
        .collect();
    let forward = az.windows(2).filter(|w| w[1] > w[0]).count();
    let turn = if 2 * forward >= az.len().saturating_sub(1) {
        1.0
    } else {
        -1.0
    };
    let mut ring = 0u16;
    let mut rings = Vec::with_capacity(az.len());
    for (i, &a) in az.iter().enumerate() {
        if i > 0 && turn * (a - az[i - 1]) < -20.0 {
            ring = ring.saturating_add(1);
        }
        rings.push(ring);
    }
    rings
}

fn velodyne_exists(layout: Layout, root: &Path, index: u32) -> bool {
    let name = format!("{index:06}.bin");
    match layout {
        Layout::Odometry | Layout::Object => root.join("velodyne").join(name).exists(),
        Layout::Raw => root
            .join("velodyne_points/data")
            .join(format!("{index:010}.bin"))
            .exists(),
        Layout::Kitti360 => true,
        Layout::Folder => layout.velodyne_path(root, index, None).exists(),
    }
}

/// Rings of one sweep, sorted top ring first by their median elevation beyond 10 m (the
/// order KITTI stores them in is the head's laser order, not the elevation's).
fn group_rings(rets: Vec<(u32, Ret)>) -> Vec<Vec<Ret>> {
    let n = rets.iter().map(|r| r.0 as usize + 1).max().unwrap_or(0);
    let mut rings: Vec<Vec<Ret>> = vec![vec![]; n];
    for (r, ret) in rets {
        rings[r as usize].push(ret);
    }
    rings.retain(|r| !r.is_empty());
    let key = |r: &Vec<Ret>| {
        let mut far: Vec<f64> = r.iter().filter(|x| x.range > 10.0).map(|x| x.el).collect();
        if far.is_empty() {
            far = r.iter().map(|x| x.el).collect();
        }
        median(&mut far).unwrap_or(0.0)
    };
    rings.sort_by(|a, b| key(b).total_cmp(&key(a)));
    rings
}

/// Azimuth sectors of [`LidarStats::lowest_seen_elevation_deg`].
pub const SHADOW_SECTORS: usize = 36;

/// In one sweep (rings top first), per azimuth sector of [`SHADOW_SECTORS`] from -180 deg,
/// the median elevation of the lowest ring holding at least half a full ring's returns there
/// (a full ring: the 75th percentile of the rings' counts in the sector); `None` for a
/// sector without returns. One pass over the points sorts them into sectors.
fn lowest_seen_in(rings: &[Vec<Ret>]) -> Vec<Option<f64>> {
    let width = 360.0 / SHADOW_SECTORS as f64;
    // [sector][ring] -> elevations, rings top first.
    let mut inside = vec![vec![Vec::<f64>::new(); rings.len()]; SHADOW_SECTORS];
    for (k, ring) in rings.iter().enumerate() {
        for x in ring {
            let sector = (((x.az + 180.0) / width) as usize).min(SHADOW_SECTORS - 1);
            inside[sector][k].push(x.el);
        }
    }
    inside
        .into_iter()
        .map(|per_ring| {
            let mut counts: Vec<f64> = per_ring.iter().map(|v| v.len() as f64).collect();
            let full = quantile(&mut counts, 0.75)?;
            if full < 1.0 {
                return None;
            }
            let mut lowest = per_ring
                .into_iter()
                .rev()
                .find(|v| v.len() as f64 >= 0.5 * full)?;
            median(&mut lowest)
        })
        .collect()
}

/// The mean of `v`'s sectors whose azimuths fall in `ranges` (degrees), where measured.
fn sectors_mean(v: &[Option<f64>], ranges: &[(f64, f64)]) -> Option<f64> {
    let width = 360.0 / v.len().max(1) as f64;
    let picked: Vec<f64> = v
        .iter()
        .enumerate()
        .filter(|(k, _)| {
            let mid = -180.0 + (*k as f64 + 0.5) * width;
            ranges.iter().any(|&(a, b)| mid > a && mid < b)
        })
        .filter_map(|(_, x)| *x)
        .collect();
    mean(&picked)
}

/// The median of `v` by [`quantile`].
pub(crate) fn median(v: &mut [f64]) -> Option<f64> {
    quantile(v, 0.5)
}

/// The sample at quantile `q` (the nearer rank), sorting `v`; `None` for an empty list.
pub(crate) fn quantile(v: &mut [f64], q: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[((v.len() - 1) as f64 * q).round() as usize])
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn share(n: usize, of: usize) -> Option<f64> {
    (of > 0).then(|| n as f64 / of as f64)
}

fn measure(sweeps: &[Vec<Vec<Ret>>]) -> LidarStats {
    let all: Vec<&Ret> = sweeps.iter().flatten().flatten().collect();
    let n_sweeps = sweeps.len();
    let mut els: Vec<f64> = all.iter().map(|r| r.el).collect();
    let mut ranges: Vec<f64> = all.iter().map(|r| r.range).collect();
    let mut intens: Vec<f64> = all.iter().map(|r| r.intensity as f64).collect();
    let far_int: Vec<f64> = all
        .iter()
        .filter(|r| r.range > 40.0)
        .map(|r| r.intensity as f64)
        .collect();
    let top = |lo: f64, hi: f64| {
        let v: Vec<f64> = sweeps
            .iter()
            .filter_map(|s| s.first())
            .flatten()
            .filter(|r| r.range >= lo && r.range < hi)
            .map(|r| r.el)
            .collect();
        mean(&v)
    };
    let mut spreads: Vec<f64> = sweeps
        .iter()
        .flatten()
        .filter_map(|ring| {
            let v: Vec<f64> = ring
                .iter()
                .filter(|r| r.range > 20.0)
                .map(|r| r.el)
                .collect();
            let m = mean(&v)?;
            (v.len() >= 10)
                .then(|| (v.iter().map(|e| (e - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt())
        })
        .collect();
    let per_sweep: Vec<Vec<Option<f64>>> = sweeps.iter().map(|s| lowest_seen_in(s)).collect();
    let lowest_seen = (0..SHADOW_SECTORS)
        .map(|k| median(&mut per_sweep.iter().filter_map(|s| s[k]).collect::<Vec<_>>()))
        .collect();
    // Per sweep, the lowest 8 rings' losses against the median ring's count; the mean
    // over sweeps of their largest and of their median.
    let lowest_losses: Vec<Vec<f64>> = sweeps
        .iter()
        .filter(|s| s.len() >= 16)
        .filter_map(|s| {
            // In ring order (top first); `median` sorts, so it gets a copy.
            let counts: Vec<f64> = s.iter().map(|r| r.len() as f64).collect();
            let reference = median(&mut counts.clone())?;
            Some(
                counts[counts.len() - 8..]
                    .iter()
                    .map(|c| 1.0 - c / reference)
                    .collect(),
            )
        })
        .collect();
    let lowest_loss = mean(
        &lowest_losses
            .iter()
            .filter_map(|l| l.iter().copied().reduce(f64::max))
            .collect::<Vec<_>>(),
    );
    let lowest_median_loss = mean(
        &lowest_losses
            .iter()
            .filter_map(|l| median(&mut l.clone()))
            .collect::<Vec<_>>(),
    );
    // Azimuth steps and second differences along each ring, in the ring's stored order.
    let mut steps = vec![];
    for ring in sweeps.iter().flatten() {
        for w in ring.windows(2) {
            let d = (w[0].az - w[1].az).rem_euclid(360.0);
            let d = d.min(360.0 - d);
            if d > 0.0 && d < 2.0 {
                steps.push(d);
            }
        }
    }
    let step_median = median(&mut steps.clone());
    let mut second = vec![];
    if let Some(m) = step_median {
        for ring in sweeps.iter().flatten() {
            for w in ring.windows(3) {
                let near = |a: &Ret, b: &Ret| {
                    let d = (a.az - b.az).rem_euclid(360.0);
                    d.min(360.0 - d) < 1.5 * m && (a.range - b.range).abs() < 0.05 * a.range
                };
                if near(&w[0], &w[1]) && near(&w[1], &w[2]) {
                    second.push((w[0].range - 2.0 * w[1].range + w[2].range).abs() * 100.0);
                }
            }
        }
    }
    let zeros = intens.iter().filter(|&&i| i == 0.0).count();
    let hundredths = intens
        .iter()
        .filter(|&&i| ((i * 100.0).round() - i * 100.0).abs() < 1e-3)
        .count();
    LidarStats {
        sweeps: n_sweeps,
        points_per_sweep: all.len() as f64 / n_sweeps as f64,
        in_image_share: None,
        rings: sweeps.iter().map(|s| s.len()).max().unwrap_or(0),
        rings_from_metadata: false,
        elevation_min_deg: quantile(&mut els, 0.001),
        elevation_max_deg: quantile(&mut els, 0.999),
        top_ring_elevation_near_deg: top(4.0, 8.0),
        top_ring_elevation_far_deg: top(30.0, f64::INFINITY),
        ring_elevation_spread_deg: median(&mut spreads),
        lowest_rings_loss: lowest_loss,
        lowest_rings_median_loss: lowest_median_loss,
        close_returns_per_sweep: median(
            &mut sweeps
                .iter()
                .map(|s| {
                    s.iter()
                        .flatten()
                        .filter(|r| (1.5..3.0).contains(&r.range))
                        .count() as f64
                })
                .collect::<Vec<_>>(),
        )
        .unwrap_or(0.0),
        rear_share: median(
            &mut sweeps
                .iter()
                .filter_map(|s| {
                    let n = s.iter().map(Vec::len).sum();
                    share(s.iter().flatten().filter(|r| r.az.abs() > 150.0).count(), n)
                })
                .collect::<Vec<_>>(),
        )
        .unwrap_or(0.0),
        lowest_seen_elevation_deg: lowest_seen,
        range_p999_m: quantile(&mut ranges, 0.999),
        range_max_m: ranges.last().copied(),
        beyond_80m_share: share(all.iter().filter(|r| r.range > 80.0).count(), all.len())
            .unwrap_or(0.0),
        intensity_mean: mean(&intens),
        intensity_median: median(&mut intens),
        intensity_p95: quantile(&mut intens, 0.95),
        intensity_max: intens.last().copied(),
        intensity_zero_share: share(zeros, intens.len()),
        intensity_hundredths_share: share(hundredths, intens.len()),
        intensity_zero_share_beyond_40m: share(
            far_int.iter().filter(|&&i| i == 0.0).count(),
            far_int.len(),
        ),
        azimuth_step_median_deg: step_median,
        azimuth_half_step_share: step_median
            .and_then(|m| share(steps.iter().filter(|&&d| d < 0.75 * m).count(), steps.len())),
        max_points_per_ring: sweeps.iter().flatten().map(|r| r.len()).max().unwrap_or(0),
        range_second_difference_cm: median(&mut second),
    }
}

/// The rows of a side-by-side table: (statistic, value of A, value of B), each formatted.
pub fn compare_rows(a: &LidarStats, b: &LidarStats) -> Vec<(String, String, String, Option<f64>)> {
    let f =
        |v: Option<f64>, digits: usize| v.map_or("n/a".to_string(), |x| format!("{x:.digits$}"));
    let ratio = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) if x.abs() > 1e-12 => Some(y / x),
        _ => None,
    };
    let mut rows = vec![];
    let mut row = |name: &str, x: Option<f64>, y: Option<f64>, digits: usize| {
        rows.push((name.to_string(), f(x, digits), f(y, digits), ratio(x, y)));
    };
    row(
        "points per sweep",
        Some(a.points_per_sweep),
        Some(b.points_per_sweep),
        0,
    );
    row(
        "in-image share of points in the horizontal FOV",
        a.in_image_share,
        b.in_image_share,
        3,
    );
    row("rings", Some(a.rings as f64), Some(b.rings as f64), 0);
    row(
        "elevation min (p0.1), deg",
        a.elevation_min_deg,
        b.elevation_min_deg,
        2,
    );
    row(
        "elevation max (p99.9), deg",
        a.elevation_max_deg,
        b.elevation_max_deg,
        2,
    );
    row(
        "top ring elevation at 4-8 m, deg",
        a.top_ring_elevation_near_deg,
        b.top_ring_elevation_near_deg,
        2,
    );
    row(
        "top ring elevation beyond 30 m, deg",
        a.top_ring_elevation_far_deg,
        b.top_ring_elevation_far_deg,
        2,
    );
    row(
        "elevation spread within a ring (>20 m), deg",
        a.ring_elevation_spread_deg,
        b.ring_elevation_spread_deg,
        3,
    );
    row(
        "lowest 8 rings' largest loss",
        a.lowest_rings_loss,
        b.lowest_rings_loss,
        3,
    );
    row(
        "lowest 8 rings' median loss",
        a.lowest_rings_median_loss,
        b.lowest_rings_median_loss,
        3,
    );
    row(
        "returns at 1.5-3 m per sweep (median)",
        Some(a.close_returns_per_sweep),
        Some(b.close_returns_per_sweep),
        1,
    );
    row(
        "share behind (azimuth beyond +-150 deg; median)",
        Some(a.rear_share),
        Some(b.rear_share),
        3,
    );
    for (name, ranges) in [
        (
            "lowest elevation seen ahead (within 10 deg), deg",
            &[(-10.0, 10.0)][..],
        ),
        (
            "lowest elevation seen behind (within 10 deg), deg",
            &[(-180.0, -170.0), (170.0, 180.0)][..],
        ),
        (
            "lowest elevation seen 20-40 deg off the rear, deg",
            &[(-160.0, -140.0), (140.0, 160.0)][..],
        ),
        (
            "lowest elevation seen to the sides (80-100 deg), deg",
            &[(-100.0, -80.0), (80.0, 100.0)][..],
        ),
    ] {
        row(
            name,
            sectors_mean(&a.lowest_seen_elevation_deg, ranges),
            sectors_mean(&b.lowest_seen_elevation_deg, ranges),
            2,
        );
    }
    row("range p99.9, m", a.range_p999_m, b.range_p999_m, 1);
    row("range max, m", a.range_max_m, b.range_max_m, 1);
    row(
        "share beyond 80 m",
        Some(a.beyond_80m_share),
        Some(b.beyond_80m_share),
        4,
    );
    row("intensity mean", a.intensity_mean, b.intensity_mean, 3);
    row(
        "intensity median",
        a.intensity_median,
        b.intensity_median,
        3,
    );
    row("intensity p95", a.intensity_p95, b.intensity_p95, 3);
    row("intensity max", a.intensity_max, b.intensity_max, 3);
    row(
        "intensity exactly 0",
        a.intensity_zero_share,
        b.intensity_zero_share,
        3,
    );
    row(
        "intensity in whole hundredths",
        a.intensity_hundredths_share,
        b.intensity_hundredths_share,
        3,
    );
    row(
        "intensity exactly 0 beyond 40 m",
        a.intensity_zero_share_beyond_40m,
        b.intensity_zero_share_beyond_40m,
        3,
    );
    row(
        "azimuth step median, deg",
        a.azimuth_step_median_deg,
        b.azimuth_step_median_deg,
        4,
    );
    row(
        "azimuth half-step share",
        a.azimuth_half_step_share,
        b.azimuth_half_step_share,
        3,
    );
    row(
        "most points in one ring",
        Some(a.max_points_per_ring as f64),
        Some(b.max_points_per_ring as f64),
        0,
    );
    row(
        "range 2nd difference along a ring, cm",
        a.range_second_difference_cm,
        b.range_second_difference_cm,
        2,
    );
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three lasers stored ring by ring like KITTI's, through a full turn at 0.2 deg steps,
    /// each at its elevation and range; the top one 0.2 m above the axis. The lowest one
    /// has no returns behind (|azimuth| > 150 deg), where an ego body would hide the ground.
    fn kitti_ordered_sweep() -> Vec<[f32; 4]> {
        let mut pts = vec![];
        for (el, range, lift) in [(2.0f64, 40.0, 0.2), (0.0, 30.0, 0.0), (-2.0, 6.0, 0.0)] {
            for i in 0..1800 {
                let az_deg = -180.0 + 0.2 * i as f64 + 0.1;
                if el < 0.0 && (az_deg.abs() > 150.0 || az_deg.abs() < 12.0) {
                    continue;
                }
                let az = az_deg.to_radians();
                let (ce, se) = (el.to_radians().cos(), el.to_radians().sin());
                let p = [
                    range * ce * az.cos(),
                    range * ce * az.sin(),
                    range * se + lift,
                ];
                pts.push([
                    p[0] as f32,
                    p[1] as f32,
                    p[2] as f32,
                    (i % 100) as f32 / 100.0,
                ]);
            }
        }
        pts
    }

    #[test]
    fn rings_come_from_the_order_and_the_statistics_from_the_geometry() {
        let pts = kitti_ordered_sweep();
        let rings = rings_from_order(&pts);
        assert_eq!((rings[0], rings[1799], rings[1800]), (0, 0, 1));
        // The lowest ring's gap ahead is a jump forward: no new ring.
        assert_eq!(*rings.last().unwrap(), 2);
        // Turning the other way, the order reversed: the same three rings.
        let mut reversed = pts.clone();
        reversed.reverse();
        assert_eq!(*rings_from_order(&reversed).last().unwrap(), 2);
        let rets = pts
            .iter()
            .zip(&rings)
            .map(|(q, &r)| {
                let (x, y, z) = (q[0] as f64, q[1] as f64, q[2] as f64);
                let range = (x * x + y * y + z * z).sqrt();
                let ret = Ret {
                    az: y.atan2(x).to_degrees(),
                    el: (z / range).asin().to_degrees(),
                    range,
                    intensity: q[3],
                };
                (r as u32, ret)
            })
            .collect();
        let s = measure(&[group_rings(rets)]);
        assert_eq!((s.rings, s.max_points_per_ring), (3, 1800));
        // The lifted top laser at 40 m is seen 0.2 m higher: 0.29 deg above its elevation.
        let top = s.top_ring_elevation_far_deg.unwrap();
        let expected = (40.0 * 2f64.to_radians().sin() + 0.2)
            .atan2(40.0 * 2f64.to_radians().cos())
            .to_degrees();
        assert!((top - expected).abs() < 1e-3, "{top} vs {expected}");
        assert!((s.azimuth_step_median_deg.unwrap() - 0.2).abs() < 1e-3);
        assert_eq!(s.azimuth_half_step_share, Some(0.0));
        assert!(s.range_second_difference_cm.unwrap() < 0.01);
        let zeros = pts.iter().filter(|q| q[3] == 0.0).count() as f64 / pts.len() as f64;
        assert!((s.intensity_zero_share.unwrap() - zeros).abs() < 1e-9);
        assert_eq!(s.intensity_hundredths_share, Some(1.0));
        // Two full rings of 1800 and one of 1380 points, none of the latter behind.
        let expected_rear = 2.0 * 300.0 / 4980.0;
        assert!(
            (s.rear_share - expected_rear).abs() < 1e-3,
            "{}",
            s.rear_share
        );
        // The shadow: behind and ahead, the lowest ring seen is the horizontal one; elsewhere
        // the -2 deg one.
        let seen = &s.lowest_seen_elevation_deg;
        assert_eq!(seen.len(), SHADOW_SECTORS);
        for (k, v) in seen.iter().enumerate() {
            let mid = -175.0 + 10.0 * k as f64;
            let want = if mid.abs() > 150.0 || mid.abs() < 10.0 {
                0.0
            } else {
                -2.0
            };
            assert!((v.unwrap() - want).abs() < 1e-3, "sector {mid}: {v:?}");
        }
        assert!(s.lowest_rings_loss.is_none());
        assert_eq!(s.beyond_80m_share, 0.0);
        assert_eq!(s.top_ring_elevation_near_deg, None);
    }
}
