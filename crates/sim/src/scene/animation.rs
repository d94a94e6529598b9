//! glTF animation sampling (the `gltf` crate reads channels but does not sample them).
//!
//! Semantics follow the glTF 2.0 specification: before the first key a channel holds its first
//! value, after the last key its last value; LINEAR rotations are slerped (shortest arc);
//! CUBICSPLINE is the Hermite spline over (in-tangent, value, out-tangent) triples with tangents
//! scaled by the key interval; rotations are renormalised after any interpolation.
use glam::{Quat, Vec3, Vec4};

/// Local transform of a node: translation, rotation, scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trs {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Default for Trs {
    fn default() -> Self {
        Trs {
            translation: Vec3::ZERO,
            rotation: Quat::IDENTITY,
            scale: Vec3::ONE,
        }
    }
}

impl Trs {
    pub fn to_affine(&self) -> glam::Affine3A {
        glam::Affine3A::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    Step,
    Linear,
    CubicSpline,
}

/// Which property a channel drives, with its keyed values. For CUBICSPLINE each key holds three
/// entries in the order the spec gives: in-tangent, value, out-tangent.
#[derive(Clone, Debug)]
pub enum Keys {
    Translation(Vec<Vec3>),
    Rotation(Vec<Quat>),
    Scale(Vec<Vec3>),
}

/// One animation channel, validated at construction.
#[derive(Clone, Debug)]
pub struct Channel {
    pub node: usize,
    pub interpolation: Interpolation,
    times: Vec<f32>,
    keys: Keys,
}

impl Channel {
    /// Checks the key times (finite, strictly increasing, at least one) and the value count
    /// (one per key, or three for CUBICSPLINE).
    pub fn new(
        node: usize,
        interpolation: Interpolation,
        times: Vec<f32>,
        keys: Keys,
    ) -> Result<Channel, String> {
        if times.is_empty() {
            return Err("no keyframes".into());
        }
        if times.iter().any(|t| !t.is_finite()) {
            return Err("non-finite key time".into());
        }
        if times.windows(2).any(|w| w[1] <= w[0]) {
            return Err("key times are not strictly increasing".into());
        }
        let n = match &keys {
            Keys::Translation(v) | Keys::Scale(v) => {
                if v.iter().any(|x| !x.is_finite()) {
                    return Err("non-finite key value".into());
                }
                v.len()
            }
            Keys::Rotation(v) => {
                if v.iter().any(|x| !x.is_finite()) {
                    return Err("non-finite key value".into());
                }
                v.len()
            }
        };
        let per_key = if interpolation == Interpolation::CubicSpline {
            3
        } else {
            1
        };
        if n != per_key * times.len() {
            return Err(format!(
                "{} values for {} keys ({} per key expected)",
                n,
                times.len(),
                per_key
            ));
        }
        Ok(Channel {
            node,
            interpolation,
            times,
            keys,
        })
    }

    pub fn start_time(&self) -> f32 {
        self.times[0]
    }
    pub fn end_time(&self) -> f32 {
        *self.times.last().unwrap()
    }

    /// Locates t: (k, s) with t in [times[k], times[k+1]) and s in [0, 1); or a clamp.
    fn locate(&self, t: f32) -> Segment {
        let n = self.times.len();
        // A NaN time clamps too: it would otherwise index before key 0.
        if n == 1 || t <= self.times[0] || t.is_nan() {
            return Segment::Clamp(0);
        }
        if t >= self.times[n - 1] {
            return Segment::Clamp(n - 1);
        }
        // First index with times[i] > t, minus one.
        let k = self.times.partition_point(|&x| x <= t) - 1;
        let dt = self.times[k + 1] - self.times[k];
        Segment::Between {
            k,
            s: (t - self.times[k]) / dt,
            dt,
        }
    }

    /// Writes the channel's value at time `t` into `trs`.
    pub fn apply(&self, t: f32, trs: &mut Trs) {
        let seg = self.locate(t);
        match &self.keys {
            Keys::Translation(v) => trs.translation = self.sample_vec(v, seg),
            Keys::Scale(v) => trs.scale = self.sample_vec(v, seg),
            Keys::Rotation(v) => trs.rotation = self.sample_quat(v, seg),
        }
    }

    fn value_index(&self, k: usize) -> usize {
        if self.interpolation == Interpolation::CubicSpline {
            3 * k + 1
        } else {
            k
        }
    }

    fn sample_vec(&self, v: &[Vec3], seg: Segment) -> Vec3 {
        match seg {
            Segment::Clamp(k) => v[self.value_index(k)],
            Segment::Between { k, s, dt } => match self.interpolation {
                Interpolation::Step => v[k],
                Interpolation::Linear => v[k].lerp(v[k + 1], s),
                Interpolation::CubicSpline => {
                    let (p0, m0) = (v[3 * k + 1], v[3 * k + 2] * dt);
                    let (p1, m1) = (v[3 * (k + 1) + 1], v[3 * (k + 1)] * dt);
                    hermite(s, p0, m0, p1, m1)
                }
            },
        }
    }

    fn sample_quat(&self, v: &[Quat], seg: Segment) -> Quat {
        match seg {
            Segment::Clamp(k) => v[self.value_index(k)].normalize(),
            Segment::Between { k, s, dt } => match self.interpolation {
                Interpolation::Step => v[k].normalize(),
                Interpolation::Linear => v[k].normalize().slerp(v[k + 1].normalize(), s),
                Interpolation::CubicSpline => {
                    let q = |i: usize| Vec4::from(v[i]);
                    let (p0, m0) = (q(3 * k + 1), q(3 * k + 2) * dt);
                    let (p1, m1) = (q(3 * (k + 1) + 1), q(3 * (k + 1)) * dt);
                    let r = hermite(s, p0, m0, p1, m1);
                    Quat::from_vec4(r).normalize()
                }
            },
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Segment {
    Clamp(usize),
    Between { k: usize, s: f32, dt: f32 },
}

fn hermite<T>(s: f32, p0: T, m0: T, p1: T, m1: T) -> T
where
    T: std::ops::Mul<f32, Output = T> + std::ops::Add<Output = T>,
{
    let s2 = s * s;
    let s3 = s2 * s;
    p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + m0 * (s3 - 2.0 * s2 + s)
        + p1 * (-2.0 * s3 + 3.0 * s2)
        + m1 * (s3 - s2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(c: &Channel, t: f32) -> Trs {
        let mut trs = Trs::default();
        c.apply(t, &mut trs);
        trs
    }

    #[test]
    fn linear_translation_hand_values() {
        let c = Channel::new(
            0,
            Interpolation::Linear,
            vec![1.0, 3.0],
            Keys::Translation(vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(4.0, -2.0, 8.0)]),
        )
        .unwrap();
        assert_eq!(sample(&c, 0.0).translation, Vec3::ZERO); // clamped before
        assert_eq!(sample(&c, 2.0).translation, Vec3::new(2.0, -1.0, 4.0));
        assert_eq!(sample(&c, 2.5).translation, Vec3::new(3.0, -1.5, 6.0));
        assert_eq!(sample(&c, 9.0).translation, Vec3::new(4.0, -2.0, 8.0)); // clamped after
        assert_eq!(sample(&c, f32::NAN).translation, Vec3::ZERO); // no key before the first
    }

    #[test]
    fn step_holds_previous_key() {
        let c = Channel::new(
            0,
            Interpolation::Step,
            vec![0.0, 1.0, 2.0],
            Keys::Scale(vec![Vec3::splat(1.0), Vec3::splat(2.0), Vec3::splat(3.0)]),
        )
        .unwrap();
        assert_eq!(sample(&c, 0.99).scale, Vec3::splat(1.0));
        assert_eq!(sample(&c, 1.0).scale, Vec3::splat(2.0));
        assert_eq!(sample(&c, 1.5).scale, Vec3::splat(2.0));
        assert_eq!(sample(&c, 2.5).scale, Vec3::splat(3.0));
    }

    #[test]
    fn linear_rotation_is_slerp() {
        let q0 = Quat::IDENTITY;
        let q1 = Quat::from_rotation_z(std::f32::consts::FRAC_PI_2);
        let c = Channel::new(
            0,
            Interpolation::Linear,
            vec![0.0, 1.0],
            Keys::Rotation(vec![q0, q1]),
        )
        .unwrap();
        let r = sample(&c, 0.5).rotation;
        let expect = Quat::from_rotation_z(std::f32::consts::FRAC_PI_4);
        assert!(r.angle_between(expect) < 1e-5, "{r:?}");
        // Shortest arc even when the second key is stored negated.
        let c = Channel::new(
            0,
            Interpolation::Linear,
            vec![0.0, 1.0],
            Keys::Rotation(vec![q0, -q1]),
        )
        .unwrap();
        assert!(sample(&c, 0.5).rotation.angle_between(expect) < 1e-5);
    }

    #[test]
    fn cubic_spline_hand_values() {
        // Keys at t=0 (value 0, out-tangent 2) and t=2 (value 1, in-tangent 0), 1-D along x.
        // dt = 2, s = 0.5: h00=0.5, h10=0.125, h01=0.5, h11=-0.125
        // p = 0.5*0 + 0.125*(2*2) + 0.5*1 + (-0.125)*(0*2) = 1.0
        let v = |x: f32| Vec3::new(x, 0.0, 0.0);
        let c = Channel::new(
            0,
            Interpolation::CubicSpline,
            vec![0.0, 2.0],
            Keys::Translation(vec![v(9.0), v(0.0), v(2.0), v(0.0), v(1.0), v(9.0)]),
        )
        .unwrap();
        assert!((sample(&c, 1.0).translation.x - 1.0).abs() < 1e-6);
        // s = 0.25: h00 = 0.84375, h10 = 0.140625, h01 = 0.15625, h11 = -0.046875
        // p = 0 + 0.140625*4 + 0.15625*1 + 0 = 0.71875
        assert!((sample(&c, 0.5).translation.x - 0.71875).abs() < 1e-6);
        // Endpoints hit the values exactly and ignore the outermost tangents.
        assert_eq!(sample(&c, 0.0).translation.x, 0.0);
        assert_eq!(sample(&c, 2.0).translation.x, 1.0);
    }

    #[test]
    fn cubic_spline_rotation_is_normalised() {
        let q0 = Quat::IDENTITY;
        let q1 = Quat::from_rotation_y(1.0);
        let z = Quat::from_xyzw(0.0, 0.0, 0.0, 0.0);
        let c = Channel::new(
            0,
            Interpolation::CubicSpline,
            vec![0.0, 1.0],
            Keys::Rotation(vec![z, q0, z, z, q1, z]),
        )
        .unwrap();
        let r = sample(&c, 0.5).rotation;
        assert!((r.length() - 1.0).abs() < 1e-6);
        assert!(r.angle_between(Quat::from_rotation_y(0.5)) < 1e-3);
    }

    #[test]
    fn rejects_bad_channels() {
        let t = Keys::Translation(vec![Vec3::ZERO; 2]);
        assert!(Channel::new(0, Interpolation::Linear, vec![], Keys::Translation(vec![])).is_err());
        assert!(Channel::new(0, Interpolation::Linear, vec![1.0, 1.0], t.clone()).is_err());
        assert!(Channel::new(0, Interpolation::Linear, vec![0.0, f32::NAN], t.clone()).is_err());
        assert!(Channel::new(0, Interpolation::CubicSpline, vec![0.0, 1.0], t).is_err());
    }
}
