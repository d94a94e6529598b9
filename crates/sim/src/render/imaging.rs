//! The camera's image sensor: what turns the scene's linear radiance at a pixel into the
//! 8-bit value a real camera writes. Exposure (fixed, or metered per frame as a camera's auto
//! exposure does; the sensor clips at full well, so the sky blows out as on KITTI's frames),
//! vignetting, and photon (shot) and read noise, drawn with
//! `Rng::normal_fast` (Box-Muller per channel would make the shaded frame 1.6x slower) from
//! a hash of (seed, pixel, channel), so the output stays bit-identical at any thread count.
//! Motion blur during the exposure is not modelled: KITTI's exposures are a few milliseconds.
use crate::scene::material::linear_to_srgb8;
use serde::{Deserialize, Serialize};
use unicalib_core::hash::Rng;

/// Random stream of the sensor noise, apart from the anti-aliasing jitter's.
const STREAM_SENSOR_NOISE: u64 = 0x5E4E_5052;

/// Image sensor parameters. Radiance is linear, 1 = the brightest value the sensor records.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Imaging {
    /// Multiplies the radiance before the sensor clips it at 1 (a pixel at or above 1 reads
    /// 255 in that channel, without noise). With `auto_exposure_grey` above 0, each frame's
    /// metered exposure replaces it.
    pub exposure: f32,
    /// Auto exposure: the mean grey (mean of the 8-bit sRGB channels over the frame, clipping
    /// and vignetting included, noise not) each frame is exposed for, from its own radiance,
    /// as a camera meters the scene before it opens the shutter. 0: `exposure` is fixed.
    pub auto_exposure_grey: f32,
    /// Brightness lost towards the corners: the gain is 1 - vignetting x (r / r_corner)^2.
    pub vignetting: f32,
    /// Photon noise: standard deviation shot_noise x sqrt(signal) (linear units).
    pub shot_noise: f32,
    /// Read noise: standard deviation in linear units, whatever the signal.
    pub read_noise: f32,
}

/// The squared distance of pixel (column, row) of a `width` x `height` image from its centre,
/// relative to the corner's: the `r2` that [`Imaging::record`]'s vignetting takes.
pub fn corner_r2(width: usize, height: usize) -> impl Fn(usize, usize) -> f32 + Copy {
    let (half_w, half_h) = ((width as f32 - 1.0) / 2.0, (height as f32 - 1.0) / 2.0);
    let inv_corner2 = 1.0 / (half_w * half_w + half_h * half_h).max(1e-6);
    move |col, row| {
        let (x, y) = (col as f32 - half_w, row as f32 - half_h);
        (x * x + y * y) * inv_corner2
    }
}

impl Imaging {
    /// A perfect sensor: the radiance as rendered, clipped at 1.
    pub const IDEAL: Imaging = Imaging {
        exposure: 1.0,
        auto_exposure_grey: 0.0,
        vignetting: 0.0,
        shot_noise: 0.0,
        read_noise: 0.0,
    };

    /// A KITTI-like camera (KITTI's Point Grey Flea2, exposed for the road), against three
    /// real KITTI photographs (`tests/imaging.rs`, docs/simulator.md): the sky blows out
    /// (4.6-23% of KITTI's pixels have a channel at 255; 5.6-6.1% of the bundled urban
    /// scene's, nearly all its visible sky), 25% darker corners, photon noise of 1.1% at full
    /// signal and 0.3% read noise (median |Laplacian| 6.7-7.7 on the bundled scene, KITTI's
    /// 3.0-8.0; the noise itself about twice KITTI's, standing in for texture the worlds
    /// lack). Fixed exposure: under auto exposure the generated worlds, whose sky is barely
    /// brighter than their sunlit ground, would not blow out at all.
    pub const KITTI: Imaging = Imaging {
        exposure: 1.6,
        auto_exposure_grey: 0.0,
        vignetting: 0.25,
        shot_noise: 0.011,
        read_noise: 0.003,
    };

    /// The linear value the sensor records for `radiance` (one channel) at a pixel whose
    /// squared distance from the image centre, relative to the corner's, is `r2`.
    #[inline]
    pub fn record(&self, radiance: f32, r2: f32, rng: &mut Rng) -> f32 {
        let signal = radiance * self.exposure * (1.0 - self.vignetting * r2);
        if signal >= 1.0 {
            return 1.0;
        }
        let signal = signal.max(0.0);
        if self.shot_noise == 0.0 && self.read_noise == 0.0 {
            return signal;
        }
        let sigma =
            (self.shot_noise * self.shot_noise * signal + self.read_noise * self.read_noise).sqrt();
        (signal + sigma * rng.normal_fast()).clamp(0.0, 1.0)
    }

    /// This sensor as it exposes one frame: with auto exposure, the exposure whose image
    /// (clipped, vignetted, without noise) has the target mean grey, metered on every 4th
    /// pixel of every 4th row of the frame's linear radiance `radiance` (`width` per row);
    /// otherwise itself. Serial over a fixed subsample, so the same on any thread count.
    pub fn metered(&self, radiance: &[[f32; 3]], width: usize) -> Imaging {
        if self.auto_exposure_grey <= 0.0 || width == 0 || radiance.is_empty() {
            return *self;
        }
        let height = radiance.len() / width;
        let r2 = corner_r2(width, height);
        let samples: Vec<f32> = (0..height)
            .step_by(4)
            .flat_map(|y| (0..width).step_by(4).map(move |x| (x, y)))
            .flat_map(|(x, y)| {
                let gain = 1.0 - self.vignetting * r2(x, y);
                radiance[y * width + x].map(|v| v.max(0.0) * gain)
            })
            .collect();
        let grey = |exposure: f32| {
            let sum: u64 = samples
                .iter()
                .map(|&v| linear_to_srgb8(v * exposure) as u64)
                .sum();
            sum as f64 / samples.len() as f64
        };
        // The mean grey rises with the exposure: bisect its logarithm.
        let target = self.auto_exposure_grey.min(254.0) as f64;
        let (mut lo, mut hi) = (1e-3f32.ln(), 1e3f32.ln());
        for _ in 0..24 {
            let mid = 0.5 * (lo + hi);
            if grey(mid.exp()) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Imaging {
            exposure: (0.5 * (lo + hi)).exp(),
            ..*self
        }
    }

    /// The noise draws of pixel `pixel` (three channels from one stream).
    #[inline]
    pub fn rng(seed: u64, pixel: u64) -> Rng {
        Rng::for_index(seed ^ STREAM_SENSOR_NOISE, 0, pixel)
    }

    pub fn validate(&self) -> Result<(), String> {
        let ok = |x: f32, hi: f32| x.is_finite() && (0.0..=hi).contains(&x);
        let sound = self.exposure > 0.0
            && self.exposure <= 1e3
            && self.auto_exposure_grey.is_finite()
            && (0.0..=254.0).contains(&self.auto_exposure_grey)
            && ok(self.vignetting, 1.0)
            && ok(self.shot_noise, 1.0)
            && ok(self.read_noise, 1.0);
        if !sound {
            return Err(format!(
                "imaging: exposure must be in (0, 1000], auto_exposure_grey in [0, 254], vignetting and noises in [0, 1]: {self:?}"
            ));
        }
        Ok(())
    }
}

impl Default for Imaging {
    fn default() -> Self {
        Imaging::KITTI
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saturated_pixel_stays_at_full_scale_and_a_dark_one_is_noisy_about_its_value() {
        let k = Imaging::KITTI;
        let mut rng = Imaging::rng(1, 7);
        // Anything the exposure lifts to 1 or beyond reads full scale, noise or not.
        for _ in 0..100 {
            assert_eq!(k.record(1.001 / k.exposure, 0.0, &mut rng), 1.0);
            assert_eq!(k.record(5.0, 0.7, &mut rng), 1.0);
        }
        assert_eq!(crate::scene::material::linear_to_srgb8(1.0), 255);
        // Below it: mean the exposed, vignetted signal, spread the two noises together.
        let (radiance, r2) = (0.2, 0.5);
        let expect = radiance * k.exposure * (1.0 - k.vignetting * r2);
        let v: Vec<f32> = (0..20_000)
            .map(|i| k.record(radiance, r2, &mut Imaging::rng(3, i)))
            .collect();
        let mean = v.iter().sum::<f32>() / v.len() as f32;
        let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / v.len() as f32).sqrt();
        let sigma = (k.shot_noise.powi(2) * expect + k.read_noise.powi(2)).sqrt();
        assert!(
            (mean - expect).abs() < 3.0 * sigma / 100.0,
            "{mean} vs {expect}"
        );
        assert!((sd / sigma - 1.0).abs() < 0.03, "{sd} vs {sigma}");
        // The ideal sensor records the radiance itself.
        assert_eq!(Imaging::IDEAL.record(0.3, 0.9, &mut rng), 0.3);
        assert!(Imaging { exposure: 0.0, ..k }.validate().is_err());
        assert!(Imaging {
            read_noise: f32::NAN,
            ..k
        }
        .validate()
        .is_err());
    }

    /// Auto exposure: a frame of known radiance is exposed so that its mean grey is the
    /// target (within a grey level), brighter frames get less exposure than darker ones, and
    /// a sensor without it keeps its own exposure.
    #[test]
    fn auto_exposure_meets_its_mean_grey_and_fixed_exposure_is_kept() {
        let (w, h) = (64usize, 48usize);
        let frame = |scale: f32| -> Vec<[f32; 3]> {
            (0..w * h)
                .map(|i| {
                    // A bright band (the sky) over a darker ramp (the ground).
                    let (x, y) = (i % w, i / w);
                    let v = if y < h / 4 {
                        2.0
                    } else {
                        0.05 + 0.4 * x as f32 / w as f32
                    };
                    [v * scale, v * scale * 0.9, v * scale * 1.1]
                })
                .collect()
        };
        let auto = Imaging {
            auto_exposure_grey: 90.0,
            ..Imaging::KITTI
        };
        let mean_grey = |im: &Imaging, f: &[[f32; 3]]| {
            let r2 = corner_r2(w, h);
            let sum: u64 = (0..h)
                .step_by(4)
                .flat_map(|y| (0..w).step_by(4).map(move |x| (x, y)))
                .flat_map(|(x, y)| {
                    let g = 1.0 - im.vignetting * r2(x, y);
                    f[y * w + x].map(|v| linear_to_srgb8(v * im.exposure * g) as u64)
                })
                .sum();
            sum as f64 / ((h / 4) * (w / 4) * 3) as f64
        };
        let (dim, bright) = (frame(0.5), frame(2.0));
        let (a, b) = (auto.metered(&dim, w), auto.metered(&bright, w));
        for (m, f) in [(&a, &dim), (&b, &bright)] {
            let g = mean_grey(m, f);
            assert!((g - 90.0).abs() < 1.0, "{g}");
        }
        assert!(
            a.exposure > 3.0 * b.exposure,
            "{} {}",
            a.exposure,
            b.exposure
        );
        assert_eq!(Imaging::KITTI.metered(&bright, w), Imaging::KITTI);
        assert!(Imaging {
            auto_exposure_grey: 300.0,
            ..auto
        }
        .validate()
        .is_err());
    }
}
