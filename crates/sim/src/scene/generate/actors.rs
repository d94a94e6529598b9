//! What moves in a generated world: traffic in lanes, crossing pedestrians, near-sensor
//! occluders and the ego's speed profile, as glTF animation channels.
use super::builder::MeshBuilder;
use super::params::Occluder;
use super::props::{car_meshes, cyclist_parts, person_mesh, Mats, X0, X1};
use super::writer::{ChannelSpec, GltfWriter};
use glam::{Quat, Vec2, Vec3};
use unicalib_core::hash::Rng;

/// Length of the generated animations, seconds.
pub const DURATION: f32 = 20.0;

/// Where a vehicle of [`drive_channel`] is along x at time `t`.
fn drive_x(x0: f32, speed: f32, stop: Option<(f32, f32)>, t: f32) -> f32 {
    let moving = match stop {
        Some((t0, t1)) => t.min(t0) + (t - t1).max(0.0),
        None => t,
    };
    x0 + speed * moving
}

/// A LINEAR translation channel for `node`: constant speed along x from `start`, with an
/// optional stop [t0, t1].
pub(crate) fn drive_channel(
    node: usize,
    start: Vec3,
    speed: f32,
    stop: Option<(f32, f32)>,
) -> ChannelSpec {
    let mut times = vec![0.0];
    let mut xs = vec![start.x];
    if let Some((t0, t1)) = stop {
        times.extend([t0, t1]);
        xs.extend([start.x + speed * t0, start.x + speed * t0]);
        times.push(DURATION);
        xs.push(start.x + speed * (t0 + DURATION - t1));
    } else {
        times.push(DURATION);
        xs.push(start.x + speed * DURATION);
    }
    let values = xs.iter().flat_map(|&x| [x, start.y, start.z]).collect();
    ChannelSpec {
        node,
        path: "translation",
        interpolation: "LINEAR",
        times,
        values,
    }
}

/// Moving vehicles in lanes at `lanes` (y, direction), density per 100 m.
#[allow(clippy::too_many_arguments)] // the scene's knobs, each documented at the call
pub(super) fn traffic(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    lanes: &[(f32, f32)],
    density: f32,
    speed: (f32, f32),
    channels: &mut Vec<ChannelSpec>,
    ego_path: &EgoPath,
) {
    // Length, width and height of each kind; the footprint is the first two.
    const CAR: [f32; 3] = [4.3, 1.8, 1.5];
    const VAN: [f32; 3] = [5.5, 2.1, 2.6];
    const CYCLIST: [f32; 2] = [1.7, 0.4]; // the bike's length, the rider's width (cyclist_parts)
    let (car_b, car_g, car_w) = car_meshes(CAR[0], CAR[1], CAR[2]);
    let (van_b, van_g, van_w) = car_meshes(VAN[0], VAN[1], VAN[2]);
    let (bike, rider) = cyclist_parts();
    let half = |size: &[f32]| Vec2::new(size[0], size[1]) * 0.5;
    let mut n = 0;
    for &(y, dir) in lanes {
        let count = ((X1 - X0) / 100.0 * density).round() as usize;
        for _ in 0..count {
            let start = Vec3::new(rng.range(X0 as f64 + 10.0, X1 as f64 - 10.0) as f32, y, 0.0);
            let in_ego_lane = (y - ego_path.start.y).abs() < 2.5;
            if in_ego_lane && (start.x - ego_path.start.x).abs() < 8.0 {
                continue; // keep the ego's start free
            }
            let kind = rng.below(10);
            let paint = m.paints[rng.below(m.paints.len() as u64) as usize];
            let (v, footprint) = match kind {
                0 => (rng.range(4.0, 7.0) as f32, half(&CYCLIST)),
                1 | 2 => (rng.range(speed.0 as f64, speed.1 as f64) as f32, half(&VAN)),
                _ => (rng.range(speed.0 as f64, speed.1 as f64) as f32, half(&CAR)),
            };
            let stop = (rng.uniform() < 0.25).then(|| {
                let t0 = rng.range(2.0, 12.0) as f32;
                (t0, t0 + rng.range(1.0, 4.0) as f32)
            });
            // Nothing drives through the ego: a vehicle of its lane that would reach it (a
            // faster one from behind, a slower or stopping one ahead) is left out.
            if in_ego_lane
                && ego_path.meets(footprint, |t| {
                    Vec2::new(drive_x(start.x, dir * v, stop, t), start.y)
                })
            {
                continue;
            }
            let mesh = match kind {
                0 => w.mesh("cyclist", &[(&bike, m.pole), (&rider, m.cloth)]),
                1 | 2 => w.mesh(
                    "van",
                    &[(&van_b, paint), (&van_g, m.glass), (&van_w, m.tyre)],
                ),
                _ => w.mesh(
                    "car",
                    &[(&car_b, paint), (&car_g, m.glass), (&car_w, m.tyre)],
                ),
            }
            .unwrap();
            let yaw = if dir < 0.0 { std::f32::consts::PI } else { 0.0 };
            let node = w.node(
                &format!("moving_{n}"),
                Some(mesh),
                start,
                Quat::from_rotation_z(yaw),
                None,
            );
            channels.push(drive_channel(node, start, dir * v, stop));
            n += 1;
        }
    }
}

/// Pedestrians walking across from y_from to y_to at random x, turning back at the far side.
#[allow(clippy::too_many_arguments)] // the scene's knobs, each documented at the call
pub(super) fn pedestrians(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    n: u32,
    ego_path: &EgoPath,
    y_from: f32,
    y_to: f32,
    channels: &mut Vec<ChannelSpec>,
) {
    let mesh = person_mesh(w, m);
    for i in 0..n {
        let x = ego_path.start.x + rng.range(10.0, 60.0) as f32;
        let v = rng.range(1.0, 1.6) as f32;
        let (ya, yb) = if rng.uniform() < 0.5 {
            (y_from, y_to)
        } else {
            (y_to, y_from)
        };
        let t_cross = (yb - ya).abs() / v;
        let t0 = rng.range(0.0, 5.0) as f32;
        let times = vec![
            0.0,
            t0,
            t0 + t_cross,
            (t0 + 2.0 * t_cross).min(DURATION).max(t0 + t_cross + 0.1),
        ];
        let back = ya + (yb - ya) * ((times[3] - times[2]) / t_cross).min(1.0);
        let keys = [ya, ya, yb, back].map(|y| Vec2::new(x, y));
        // Nobody is walked through by the ego: one whose crossing meets it is left out.
        if ego_path.meets(Vec2::splat(0.3), |t| at_keys(&times, &keys, t)) {
            continue;
        }
        let node = w.node(
            &format!("pedestrian_{i}"),
            Some(mesh),
            Vec3::new(x, ya, 0.0),
            Quat::IDENTITY,
            None,
        );
        let values = [[x, ya, 0.0], [x, ya, 0.0], [x, yb, 0.0], [x, back, 0.0]].concat();
        channels.push(ChannelSpec {
            node,
            path: "translation",
            interpolation: "LINEAR",
            times: times.clone(),
            values,
        });
        let face = |yaw: f32| Quat::from_rotation_z(yaw).to_array();
        let s = (yb - ya).signum();
        channels.push(ChannelSpec {
            node,
            path: "rotation",
            interpolation: "STEP",
            times: vec![0.0, times[2]],
            values: [
                face(s * std::f32::consts::FRAC_PI_2),
                face(-s * std::f32::consts::FRAC_PI_2),
            ]
            .concat(),
        });
    }
}

/// The ego's drive along x: accelerate at 1.5 m/s^2 to `speed`, cruise, brake at 2 m/s^2
/// to a stop at the end. Traffic and pedestrians keep clear of its body.
#[derive(Clone, Copy, Debug)]
pub(super) struct EgoPath {
    pub start: Vec3,
    /// Cruising speed, m/s.
    pub speed: f32,
}

impl EgoPath {
    /// Footprint of the ego's body about its node (KITTI's car, `EgoBody::kitti_passat`,
    /// and a little), x forward and y left: min and max corners, metres.
    const FOOTPRINT: [Vec2; 2] = [Vec2::new(-2.8, -0.95), Vec2::new(2.1, 0.95)];
    /// Gap kept between the ego's footprint and another body's, metres.
    const CLEARANCE: f32 = 1.0;

    pub(super) fn new(start: Vec3, speed: f32) -> EgoPath {
        EgoPath {
            start,
            speed: speed.clamp(0.0, 40.0),
        }
    }

    /// The distance driven by time `t`, metres.
    fn driven(&self, t: f32) -> f32 {
        let (a, b, v) = (1.5f32, 2.0f32, self.speed);
        let (ta, tb) = (v / a, v / b);
        let t_brake = (DURATION - tb).max(ta);
        if t < ta {
            0.5 * a * t * t
        } else if t < t_brake {
            0.5 * a * ta * ta + v * (t - ta)
        } else {
            let s0 = 0.5 * a * ta * ta + v * (t_brake - ta);
            let dt = (t - t_brake).min(tb);
            s0 + v * dt - 0.5 * b * dt * dt
        }
    }

    fn meets(&self, half: Vec2, at: impl Fn(f32) -> Vec2) -> bool {
        meets_ego(
            |t| Vec2::new(self.start.x + self.driven(t), self.start.y),
            half,
            at,
        )
    }
}

/// Whether a body of footprint half-extents `half` centred at `at(t)` (world x, y) comes
/// within [`EgoPath::CLEARANCE`] of the footprint of an ego heading along +x at `ego(t)` at
/// any time of the animation (sampled every 50 ms: at 40 m/s, 2 m, under the footprints'
/// sizes).
pub(super) fn meets_ego(ego: impl Fn(f32) -> Vec2, half: Vec2, at: impl Fn(f32) -> Vec2) -> bool {
    let steps = (DURATION / 0.05).round() as usize;
    (0..=steps).any(|k| {
        let t = k as f32 * 0.05;
        let e = ego(t);
        let (lo, hi) = (e + EgoPath::FOOTPRINT[0], e + EgoPath::FOOTPRINT[1]);
        let p = at(t);
        let gap = half + Vec2::splat(EgoPath::CLEARANCE);
        p.x + gap.x > lo.x && p.x - gap.x < hi.x && p.y + gap.y > lo.y && p.y - gap.y < hi.y
    })
}

/// A LINEAR channel's value at `t`: its keyframes (`times` ascending) interpolated, held
/// before the first and after the last.
pub(super) fn at_keys(times: &[f32], keys: &[Vec2], t: f32) -> Vec2 {
    match times.iter().position(|&k| k > t) {
        None => keys[keys.len() - 1],
        Some(0) => keys[0],
        Some(j) => keys[j - 1].lerp(keys[j], (t - times[j - 1]) / (times[j] - times[j - 1])),
    }
}

/// The ego's node, an empty that drives `path`.
pub(super) fn ego(w: &mut GltfWriter, path: &EgoPath, channels: &mut Vec<ChannelSpec>) {
    let start = path.start;
    let node = w.node("ego", None, start, Quat::IDENTITY, None);
    let mut times = vec![];
    let mut values = vec![];
    let mut t = 0.0f32;
    while t <= DURATION + 1e-3 {
        times.push(t);
        values.extend([start.x + path.driven(t), start.y, start.z]);
        t += 0.25;
    }
    channels.push(ChannelSpec {
        node,
        path: "translation",
        interpolation: "LINEAR",
        times,
        values,
    });
}

pub(super) fn occluders(
    w: &mut GltfWriter,
    m: &Mats,
    start: Vec3,
    ego_v: f32,
    list: &[Occluder],
    channels: &mut Vec<ChannelSpec>,
) {
    for (i, o) in list.iter().enumerate() {
        match *o {
            Occluder::Pole { ahead, lateral } => {
                let mut p = MeshBuilder::default();
                p.cylinder(Vec3::ZERO, 0.2, 4.0, 12);
                let mesh = w.mesh("occluder_pole", &[(&p, m.pole)]).unwrap();
                w.node(
                    &format!("occluder_{i}_pole"),
                    Some(mesh),
                    start + Vec3::new(ahead, -lateral, 0.0),
                    Quat::IDENTITY,
                    None,
                );
            }
            Occluder::PassingTruck { ahead } => {
                let (b, g, wh) = car_meshes(9.0, 2.5, 3.6);
                let mesh = w
                    .mesh(
                        "occluder_truck",
                        &[(&b, m.paints[1]), (&g, m.glass), (&wh, m.tyre)],
                    )
                    .unwrap();
                let s = start + Vec3::new(ahead, 3.7, 0.0);
                let node = w.node(
                    &format!("occluder_{i}_truck"),
                    Some(mesh),
                    s,
                    Quat::IDENTITY,
                    None,
                );
                channels.push(drive_channel(node, s, ego_v * 0.9, None));
            }
            Occluder::ParkedVan { ahead, lateral } => {
                let (b, g, wh) = car_meshes(5.2, 2.1, 2.7);
                let mesh = w
                    .mesh(
                        "occluder_van",
                        &[(&b, m.paints[1]), (&g, m.glass), (&wh, m.tyre)],
                    )
                    .unwrap();
                w.node(
                    &format!("occluder_{i}_van"),
                    Some(mesh),
                    start + Vec3::new(ahead, -lateral, 0.0),
                    Quat::IDENTITY,
                    None,
                );
            }
            Occluder::Cyclist { ahead } => {
                let (bike, rider) = cyclist_parts();
                let mesh = w
                    .mesh("occluder_cyclist", &[(&bike, m.pole), (&rider, m.cloth)])
                    .unwrap();
                let s = start + Vec3::new(ahead, 0.6, 0.0);
                let node = w.node(
                    &format!("occluder_{i}_cyclist"),
                    Some(mesh),
                    s,
                    Quat::IDENTITY,
                    None,
                );
                channels.push(drive_channel(node, s, ego_v.min(7.0), None));
            }
        }
    }
}
