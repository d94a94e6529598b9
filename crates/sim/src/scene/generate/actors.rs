//! What moves in a generated world: traffic in lanes, crossing pedestrians, near-sensor
//! occluders and the ego's speed profile, as glTF animation channels.
use super::builder::MeshBuilder;
use super::params::Occluder;
use super::props::{car_meshes, cyclist_parts, person_mesh, Mats, X0, X1};
use super::writer::{ChannelSpec, GltfWriter};
use glam::{Quat, Vec3};
use unicalib_core::hash::Rng;

/// Length of the generated animations, seconds.
pub const DURATION: f32 = 20.0;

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
    avoid_x: f32,
) {
    let (car_b, car_g, car_w) = car_meshes(4.3, 1.8, 1.5);
    let (van_b, van_g, van_w) = car_meshes(5.5, 2.1, 2.6);
    let (bike, rider) = cyclist_parts();
    let mut n = 0;
    for &(y, dir) in lanes {
        let count = ((X1 - X0) / 100.0 * density).round() as usize;
        for _ in 0..count {
            let start = Vec3::new(rng.range(X0 as f64 + 10.0, X1 as f64 - 10.0) as f32, y, 0.0);
            if (start.x - avoid_x).abs() < 8.0 && (y - (-2.0)).abs() < 2.5 {
                continue; // keep the ego's start free
            }
            let kind = rng.below(10);
            let paint = m.paints[rng.below(m.paints.len() as u64) as usize];
            let (mesh, v) = match kind {
                0 => (
                    w.mesh("cyclist", &[(&bike, m.pole), (&rider, m.cloth)])
                        .unwrap(),
                    rng.range(4.0, 7.0) as f32,
                ),
                1 | 2 => (
                    w.mesh(
                        "van",
                        &[(&van_b, paint), (&van_g, m.glass), (&van_w, m.tyre)],
                    )
                    .unwrap(),
                    rng.range(speed.0 as f64, speed.1 as f64) as f32,
                ),
                _ => (
                    w.mesh(
                        "car",
                        &[(&car_b, paint), (&car_g, m.glass), (&car_w, m.tyre)],
                    )
                    .unwrap(),
                    rng.range(speed.0 as f64, speed.1 as f64) as f32,
                ),
            };
            let yaw = if dir < 0.0 { std::f32::consts::PI } else { 0.0 };
            let node = w.node(
                &format!("moving_{n}"),
                Some(mesh),
                start,
                Quat::from_rotation_z(yaw),
                None,
            );
            let stop = (rng.uniform() < 0.25).then(|| {
                let t0 = rng.range(2.0, 12.0) as f32;
                (t0, t0 + rng.range(1.0, 4.0) as f32)
            });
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
    near_x: f32,
    y_from: f32,
    y_to: f32,
    channels: &mut Vec<ChannelSpec>,
) {
    let mesh = person_mesh(w, m);
    for i in 0..n {
        let x = near_x + rng.range(10.0, 60.0) as f32;
        let v = rng.range(1.0, 1.6) as f32;
        let (ya, yb) = if rng.uniform() < 0.5 {
            (y_from, y_to)
        } else {
            (y_to, y_from)
        };
        let t_cross = (yb - ya).abs() / v;
        let t0 = rng.range(0.0, 5.0) as f32;
        let node = w.node(
            &format!("pedestrian_{i}"),
            Some(mesh),
            Vec3::new(x, ya, 0.0),
            Quat::IDENTITY,
            None,
        );
        let times = vec![
            0.0,
            t0,
            t0 + t_cross,
            (t0 + 2.0 * t_cross).min(DURATION).max(t0 + t_cross + 0.1),
        ];
        let back = ya + (yb - ya) * ((times[3] - times[2]) / t_cross).min(1.0);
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

/// The ego path: accelerate at 1.5 m/s^2 to `v`, cruise, brake at 2 m/s^2 to a stop at the end.
pub(super) fn ego(w: &mut GltfWriter, start: Vec3, v: f32, channels: &mut Vec<ChannelSpec>) {
    let node = w.node("ego", None, start, Quat::IDENTITY, None);
    let (a, b) = (1.5f32, 2.0f32);
    let (ta, tb) = (v / a, v / b);
    let t_brake = (DURATION - tb).max(ta);
    let pos = |t: f32| -> f32 {
        if t < ta {
            0.5 * a * t * t
        } else if t < t_brake {
            0.5 * a * ta * ta + v * (t - ta)
        } else {
            let s0 = 0.5 * a * ta * ta + v * (t_brake - ta);
            let dt = (t - t_brake).min(tb);
            s0 + v * dt - 0.5 * b * dt * dt
        }
    };
    let mut times = vec![];
    let mut values = vec![];
    let mut t = 0.0f32;
    while t <= DURATION + 1e-3 {
        times.push(t);
        values.extend([start.x + pos(t), start.y, start.z]);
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
