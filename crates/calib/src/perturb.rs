//! Extrinsic perturbations and the evaluation protocols.
//!
//! As in the paper (section 4.1): a perturbation dT, uniform per axis (+-r degrees on each
//! Euler angle, +-t metres on each translation axis), gives the initial extrinsic
//! `T_init = dT^-1 * T_gt`. LiDAR points are moved into the initial camera frame with T_init,
//! so the ground-truth correction that maps them into the true camera frame is dT itself.
use glam::DVec3;
use serde::{Deserialize, Serialize};
use unicalib_core::geometry::Se3;
use unicalib_core::hash::Rng;

/// Perturbation range: +-rot_deg on each Euler angle, +-trans_m on each axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerturbRange {
    pub rot_deg: f64,
    pub trans_m: f64,
}

impl PerturbRange {
    /// Exp1 (DXQ-Net's setting): 5 deg, 0.10 m.
    pub const EXP1: PerturbRange = PerturbRange {
        rot_deg: 5.0,
        trans_m: 0.10,
    };
    /// Exp2 (CalibFormer's setting): 10 deg, 0.25 m.
    pub const EXP2: PerturbRange = PerturbRange {
        rot_deg: 10.0,
        trans_m: 0.25,
    };

    pub fn protocol(name: &str) -> Option<PerturbRange> {
        match name {
            "exp1" => Some(Self::EXP1),
            "exp2" | "exp3" | "exp4" => Some(Self::EXP2),
            _ => None,
        }
    }

    /// One seeded draw.
    pub fn sample(&self, rng: &mut Rng) -> Perturbation {
        let r = self.rot_deg;
        let t = self.trans_m;
        Perturbation {
            roll_deg: rng.range(-r, r),
            pitch_deg: rng.range(-r, r),
            yaw_deg: rng.range(-r, r),
            x_m: rng.range(-t, t),
            y_m: rng.range(-t, t),
            z_m: rng.range(-t, t),
        }
    }

    /// Whether `p` lies within `factor` times this range on every axis (false for NaN).
    pub fn contains_scaled(&self, p: &Perturbation, factor: f64) -> bool {
        let (r, t) = (self.rot_deg * factor, self.trans_m * factor);
        [p.roll_deg, p.pitch_deg, p.yaw_deg]
            .iter()
            .all(|a| a.abs() <= r)
            && [p.x_m, p.y_m, p.z_m].iter().all(|x| x.abs() <= t)
    }

    /// The fixed list of test perturbations for a sequence: `n` draws from `seed`.
    pub fn test_list(&self, seed: u64, n: usize) -> Vec<Perturbation> {
        let mut rng = Rng::for_index(seed, 0x7E57, 0);
        (0..n).map(|_| self.sample(&mut rng)).collect()
    }
}

/// A perturbation dT in degrees and metres (the edges of the program speak degrees).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Perturbation {
    pub roll_deg: f64,
    pub pitch_deg: f64,
    pub yaw_deg: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub z_m: f64,
}

impl Perturbation {
    /// The perturbation of a transform (Euler angles in degrees, translation in metres).
    pub fn from_se3(t: &Se3) -> Perturbation {
        let (r, p, y) = t.euler_xyz();
        Perturbation {
            roll_deg: r.to_degrees(),
            pitch_deg: p.to_degrees(),
            yaw_deg: y.to_degrees(),
            x_m: t.translation.x,
            y_m: t.translation.y,
            z_m: t.translation.z,
        }
    }

    pub fn to_se3(&self) -> Se3 {
        Se3::from_euler_xyz(
            self.roll_deg.to_radians(),
            self.pitch_deg.to_radians(),
            self.yaw_deg.to_radians(),
            DVec3::new(self.x_m, self.y_m, self.z_m),
        )
    }

    /// `T_init = dT^-1 * T_gt`.
    pub fn initial_extrinsic(&self, cam_from_lidar_gt: &Se3) -> Se3 {
        self.to_se3().inverse() * *cam_from_lidar_gt
    }
}

/// Reads a stored perturbation list, or creates it (atomically) from the range and seed. A
/// stored list shorter than `n` is extended with the same draws (the list is a prefix-stable
/// sequence), unless its entries are not the seed's draws (edited by hand): then it is kept.
pub fn load_or_create_list(
    path: &std::path::Path,
    range: &PerturbRange,
    seed: u64,
    n: usize,
) -> Result<Vec<Perturbation>, unicalib_core::error::IoError> {
    if path.exists() {
        let text = std::fs::read_to_string(path)
            .map_err(|e| unicalib_core::error::IoError::io(path, e))?;
        let stored: Vec<Perturbation> = serde_json::from_str(&text)
            .map_err(|e| unicalib_core::error::IoError::format(path, e.to_string()))?;
        if stored.len() >= n || stored != range.test_list(seed, stored.len()) {
            return Ok(stored);
        }
    }
    let list = range.test_list(seed, n);
    let text = serde_json::to_string_pretty(&list).expect("serialises");
    unicalib_core::io::atomic::write_atomic(path, text.as_bytes())?;
    Ok(list)
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn a_scaled_range_holds_what_is_inside_on_every_axis_and_never_nan() {
        let p = Perturbation {
            roll_deg: -9.0,
            pitch_deg: 4.0,
            yaw_deg: 0.0,
            x_m: 0.2,
            y_m: -0.1,
            z_m: 0.0,
        };
        let r = PerturbRange::EXP2;
        assert!(r.contains_scaled(&p, 1.0));
        assert!(!r.contains_scaled(&p, 0.5), "roll 9 deg is beyond 5");
        let far = Perturbation { z_m: -0.6, ..p };
        assert!(!r.contains_scaled(&far, 2.0) && r.contains_scaled(&far, 2.5));
        let nan = Perturbation {
            yaw_deg: f64::NAN,
            ..p
        };
        assert!(!r.contains_scaled(&nan, 100.0));
    }
    #[test]
    fn draws_stay_in_range_and_init_recovers_gt() {
        let list = PerturbRange::EXP2.test_list(4, 200);
        assert_eq!(list, PerturbRange::EXP2.test_list(4, 200));
        for p in &list {
            for a in [p.roll_deg, p.pitch_deg, p.yaw_deg] {
                assert!(a.abs() <= 10.0);
            }
            for t in [p.x_m, p.y_m, p.z_m] {
                assert!(t.abs() <= 0.25);
            }
        }
        let gt = unicalib_core::sensor::kitti_00::kitti_00_camera().1;
        let p = list[0];
        let init = p.initial_extrinsic(&gt);
        let back = p.to_se3() * init;
        assert!((back.inverse() * gt).angle() < 1e-12);
    }
}
