//! The `intersection` world: a four-way crossing of two streets lined with buildings, run by a
//! traffic light. Vehicles approach from all four arms, go straight or turn left or right
//! along arcs, queue behind each other and stop at red; pedestrians wait at the kerb and cross
//! on the zebras when their light is green; the ego drives in from the west and stops at the
//! light when it is red. This is the kind of scene the other kinds lack (turns, crossing
//! traffic, stop-and-go), and it is kept out of the training recipes, so it can serve as a
//! held-out scene kind for a generalisation row.
//!
//! Frame: the crossing's centre at the origin, the main street along x, the cross street
//! along y, right-hand traffic (lanes 2 m right of each centre line), z up.
use super::actors::{at_keys, meets_ego, occluders, DURATION};
use super::builder::MeshBuilder;
use super::params::WorldParams;
use super::props::{
    car_meshes, car_per_paint, cyclist_parts, materials, person_mesh, tree, Mats, X0, X1,
};
use super::writer::{ChannelSpec, GltfWriter};
use glam::{Quat, Vec2, Vec3};
use std::f32::consts::FRAC_PI_2;
use unicalib_core::hash::Rng;

/// Half width of both roads, metres (two 4 m lanes).
const ROAD: f32 = 4.0;
/// Outer edge of the sidewalks, metres from a road's centre line.
const WALK: f32 = 8.5;
/// Where vehicles stop at red: their centre, metres before the crossing's centre.
const STOP_AT: f32 = 11.5;
/// Keyframe spacing of the animations, seconds.
const KEY_DT: f32 = 0.25;
/// Simulation step of the drivers, seconds.
const SIM_DT: f32 = 0.05;

/// The four arms, as the approach's forward and left directions.
const ARMS: [(Vec2, Vec2); 4] = [
    (Vec2::new(1.0, 0.0), Vec2::new(0.0, 1.0)), // from the west, heading +x
    (Vec2::new(-1.0, 0.0), Vec2::new(0.0, -1.0)), // from the east
    (Vec2::new(0.0, 1.0), Vec2::new(-1.0, 0.0)), // from the south, heading +y
    (Vec2::new(0.0, -1.0), Vec2::new(1.0, 0.0)), // from the north
];

/// The light: the main street (arms 0, 1) is green in [0, 7) and [16, 20) s, the cross
/// street (arms 2, 3) in [8, 15); one second of amber, treated as red, in between.
fn green(arm: usize, t: f32) -> bool {
    let t = t.rem_euclid(20.0);
    if arm < 2 {
        !(7.0..16.0).contains(&t)
    } else {
        (8.0..15.0).contains(&t)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Turn {
    Straight,
    Left,
    Right,
}

/// A vehicle's path: along its arm's lane to the crossing, then straight on or along a
/// quarter circle into the lane of the street it turns into. `s` is arc length from `a0`.
#[derive(Clone, Copy, Debug)]
struct Route {
    arm: usize,
    turn: Turn,
    /// Start position along the arm (negative: before the crossing's centre).
    a0: f32,
}

impl Route {
    /// (radius, arc centre in arm coordinates (a, b)) of the turn.
    fn arc(&self) -> (f32, Vec2) {
        match self.turn {
            Turn::Right => (2.0, Vec2::new(-ROAD, -ROAD)),
            Turn::Left => (6.0, Vec2::new(-ROAD, ROAD)),
            Turn::Straight => (0.0, Vec2::ZERO),
        }
    }

    /// Arc length from the start to the turn's beginning (the crossing's near edge).
    fn s_turn(&self) -> f32 {
        -ROAD - self.a0
    }

    fn s_stop(&self) -> f32 {
        -STOP_AT - self.a0
    }

    fn turn_length(&self) -> f32 {
        self.arc().0 * FRAC_PI_2
    }

    /// Position (world xy) and heading (yaw) at arc length s.
    fn pose(&self, s: f32) -> (Vec2, f32) {
        let (f, l) = ARMS[self.arm];
        let yaw0 = f.y.atan2(f.x);
        let world = |a: f32, b: f32| f * a + l * b;
        let st = self.s_turn();
        if self.turn == Turn::Straight || s <= st {
            return (world(self.a0 + s, -2.0), yaw0);
        }
        let (r, c) = self.arc();
        let len = self.turn_length();
        let u = (s - st).min(len);
        let (phi, yaw) = match self.turn {
            // Clockwise from 90 deg (seen in the arm's (a, b) plane) to 0.
            Turn::Right => (FRAC_PI_2 - u / r, yaw0 - u / r),
            _ => (-FRAC_PI_2 + u / r, yaw0 + u / r),
        };
        let p = c + Vec2::new(phi.cos(), phi.sin()) * r;
        let beyond = s - st - u;
        // After the arc: straight along the new heading.
        let dir = Vec2::new(yaw.cos(), yaw.sin());
        (world(p.x, p.y) + dir * beyond, yaw)
    }
}

/// One driver: route, wished speed, vehicle length.
#[derive(Clone, Copy, Debug)]
struct Driver {
    route: Route,
    v_wish: f32,
    length: f32,
}

/// Drives every vehicle of one arm's lane (front first) through the light, each keeping its
/// distance to the one ahead; returns arc length at every keyframe time.
fn simulate_lane(drivers: &[Driver]) -> Vec<Vec<f32>> {
    let (a_max, b_comf, b_max) = (1.8f32, 2.5f32, 6.0f32);
    let steps = (DURATION / SIM_DT).round() as usize;
    let per_key = (KEY_DT / SIM_DT).round() as usize;
    let mut s = vec![0.0f32; drivers.len()];
    let mut v: Vec<f32> = drivers.iter().map(|d| d.v_wish * 0.8).collect();
    let mut committed = vec![false; drivers.len()];
    let mut keys = vec![vec![0.0f32]; drivers.len()];
    for step in 0..steps {
        let t = step as f32 * SIM_DT;
        for i in 0..drivers.len() {
            let d = &drivers[i];
            let r = &d.route;
            // Free distance ahead: the leader's tail (same arm, until it has turned away) ...
            let mut gap = f32::INFINITY;
            if i > 0 {
                let lead = &drivers[i - 1];
                let lead_pos = lead.route.a0 + s[i - 1];
                let my_pos = r.a0 + s[i];
                if lead_pos < -ROAD || lead.route.turn == r.turn {
                    gap = lead_pos - my_pos - 0.5 * (lead.length + d.length) - 2.0;
                }
            }
            // ... and the stop line at red, unless too close to stop comfortably.
            let to_stop = r.s_stop() - s[i];
            if to_stop > -0.5 && !green(r.arm, t) && !committed[i] {
                if v[i] * v[i] / (2.0 * b_max) > to_stop + 0.5 {
                    committed[i] = true; // too close to stop: runs the amber
                } else {
                    gap = gap.min(to_stop.max(0.0));
                }
            }
            if green(r.arm, t) {
                committed[i] = false;
            }
            let mut v_target = d.v_wish;
            if gap.is_finite() {
                v_target = v_target.min((2.0 * b_comf * gap.max(0.0)).sqrt());
            }
            if r.turn != Turn::Straight {
                let v_turn = if r.turn == Turn::Right { 4.0f32 } else { 6.0 };
                let to_turn = r.s_turn() - s[i];
                if to_turn > -r.turn_length() {
                    v_target =
                        v_target.min((v_turn * v_turn + 2.0 * b_comf * to_turn.max(0.0)).sqrt());
                }
            }
            let mut acc = ((v_target - v[i]) / 0.6).min(a_max);
            if gap.is_finite() && gap < v[i] * v[i] / (2.0 * b_comf) + 2.0 {
                // The deceleration that stops exactly at the gap.
                acc = acc.min(-v[i] * v[i] / (2.0 * gap.max(0.01)));
            }
            let acc = acc.max(-b_max);
            v[i] = (v[i] + acc * SIM_DT).max(0.0);
            s[i] += v[i] * SIM_DT;
            if (step + 1) % per_key == 0 {
                keys[i].push(s[i]);
            }
        }
    }
    keys
}

/// Axis-aligned flat rectangle on the ground, facing up.
fn rect(b: &mut MeshBuilder, min: Vec2, max: Vec2, z: f32) {
    b.quad(
        [
            Vec3::new(min.x, min.y, z),
            Vec3::new(max.x, min.y, z),
            Vec3::new(max.x, max.y, z),
            Vec3::new(min.x, max.y, z),
        ],
        [Vec2::ZERO; 4],
    );
}

/// The point (a, b) of arm `arm`'s frame in world xy.
fn arm_point(arm: usize, a: f32, b: f32) -> Vec2 {
    let (f, l) = ARMS[arm];
    f * a + l * b
}

/// Builds the `intersection` world.
pub fn intersection(seed: u64, stem: &str, p: &WorldParams) -> GltfWriter {
    let mut rng = Rng::new(unicalib_core::hash::hash4(seed, 0x5C3E_0003, 12, 0x1A));
    let mut w = GltfWriter::new(stem);
    let m = materials(&mut w, &mut rng);
    static_geometry(&mut w, &m, &mut rng);
    let mut ch = vec![];
    // Far enough out that the ego meets the red at about 8 s, stops and goes again at 16 s.
    let ego_start = Vec3::new(-90.0, -2.0, 0.0);
    let ego_keys = traffic(&mut w, &m, &mut rng, p, ego_start, &mut ch);
    crossing_pedestrians(&mut w, &m, &mut rng, p.pedestrians, &ego_keys, &mut ch);
    occluders(&mut w, &m, ego_start, p.ego_speed, &p.occluders, &mut ch);
    w.animation("traffic_and_ego", ch);
    w
}

fn static_geometry(w: &mut GltfWriter, m: &Mats, rng: &mut Rng) {
    // Roads: the main street whole, the cross street in two halves (no overlap).
    let mut road = MeshBuilder::default();
    let pieces = ((X1 - X0) / 10.0) as u32;
    road.ground(
        Vec2::new(X0, -ROAD),
        Vec2::new(X1, ROAD),
        0.0,
        4.0,
        pieces,
        2,
    );
    road.ground(
        Vec2::new(-ROAD, X0),
        Vec2::new(ROAD, -ROAD),
        0.0,
        4.0,
        2,
        pieces / 2,
    );
    road.ground(
        Vec2::new(-ROAD, ROAD),
        Vec2::new(ROAD, X1),
        0.0,
        4.0,
        2,
        pieces / 2,
    );
    let mut marks = MeshBuilder::default();
    for arm in 0..4 {
        // Centre dashes from beyond the zebra outwards.
        let mut a = -WALK - 4.0;
        while a > X0 {
            let (p, q) = (arm_point(arm, a, -0.07), arm_point(arm, a - 3.0, 0.07));
            rect(&mut marks, p.min(q), p.max(q), 0.01);
            a -= 9.0;
        }
        // Stop line across the approach lane, and the zebra across the whole road.
        let (p, q) = (arm_point(arm, -9.0, 0.0), arm_point(arm, -9.4, -ROAD));
        rect(&mut marks, p.min(q), p.max(q), 0.01);
        let mut b = -ROAD + 0.25;
        while b < ROAD {
            let (p, q) = (arm_point(arm, -WALK, b), arm_point(arm, -5.0, b + 0.5));
            rect(&mut marks, p.min(q), p.max(q), 0.01);
            b += 1.0;
        }
    }
    let mesh = w
        .mesh("road", &[(&road, m.asphalt), (&marks, m.marking)])
        .unwrap();
    w.node("road", Some(mesh), Vec3::ZERO, Quat::IDENTITY, None);

    let mut ground = MeshBuilder::default();
    let mut paving = MeshBuilder::default();
    let mut walls = vec![MeshBuilder::default(); m.walls.len()];
    let (mut trunks, mut crowns, mut poles) = (
        MeshBuilder::default(),
        MeshBuilder::default(),
        MeshBuilder::default(),
    );
    for (sx, sy) in [(1.0f32, 1.0f32), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        // The block behind the sidewalks, as ground at the kerb's height.
        let lo = Vec2::new(sx * ROAD, sy * ROAD);
        let hi = Vec2::new(sx * X1, sy * X1);
        ground.ground(lo.min(hi), lo.max(hi), -0.02, 4.0, 15, 15);
        // Sidewalks along both streets, in 10 m pieces (long slivers slow every ray).
        let mut d = ROAD;
        while d < X1 {
            let c = Vec3::new(sx * (d + 5.0), sy * (ROAD + WALK) * 0.5, 0.0);
            paving.box_(c, Vec3::new(10.0, WALK - ROAD, 0.12), 0.0, 2.0, false);
            let c = Vec3::new(sx * (ROAD + WALK) * 0.5, sy * (d + WALK - ROAD + 5.0), 0.0);
            paving.box_(c, Vec3::new(WALK - ROAD, 10.0, 0.12), 0.0, 2.0, false);
            d += 10.0;
        }
        // Buildings: a row along the main street and one along the cross street.
        let mut row = |start: f32, along_x: bool| {
            let mut a = start + rng.range(0.0, 3.0) as f32;
            while a < X1 - 10.0 {
                let (len, depth, h) = (
                    rng.range(8.0, 20.0) as f32,
                    rng.range(10.0, 16.0) as f32,
                    rng.range(8.0, 24.0) as f32,
                );
                let k = rng.below(walls.len() as u64) as usize;
                let (along, across) = (a + len / 2.0, WALK + 0.5 + depth / 2.0);
                let (centre, size) = if along_x {
                    (
                        Vec3::new(sx * along, sy * across, 0.0),
                        Vec3::new(len, depth, h),
                    )
                } else {
                    (
                        Vec3::new(sx * across, sy * along, 0.0),
                        Vec3::new(depth, len, h),
                    )
                };
                walls[k].box_(centre, size, 0.0, 3.0, false);
                a += len + rng.range(0.0, 3.0) as f32;
            }
        };
        row(WALK + 1.5, true);
        row(WALK + 20.0, false);
        // The light's pole and head at the corner, lamps and trees along the sidewalks.
        let corner = Vec3::new(sx * (ROAD + 1.0), sy * (ROAD + 1.0), 0.12);
        poles.cylinder(corner, 0.1, 4.8, 8);
        poles.box_(
            corner + Vec3::Z * 3.6,
            Vec3::new(0.35, 0.35, 1.0),
            0.0,
            1.0,
            true,
        );
        let mut d = WALK + 8.0 + rng.range(0.0, 6.0) as f32;
        while d < X1 - 5.0 {
            let along_x = Vec3::new(sx * d, sy * (WALK - 0.7), 0.12);
            let along_y = Vec3::new(sx * (WALK - 0.7), sy * d, 0.12);
            for at in [along_x, along_y] {
                if rng.uniform() < 0.5 {
                    tree(&mut trunks, &mut crowns, rng, at);
                } else {
                    poles.cylinder(at, 0.09, 7.0, 8);
                }
            }
            d += rng.range(14.0, 24.0) as f32;
        }
    }
    let mut parts = vec![
        (&ground, m.paving),
        (&paving, m.paving),
        (&trunks, m.trunk),
        (&crowns, m.leaves),
        (&poles, m.pole),
    ];
    parts.extend(walls.iter().zip(m.walls.iter().copied()));
    let mesh = w.mesh("static", &parts).unwrap();
    w.node("static", Some(mesh), Vec3::ZERO, Quat::IDENTITY, None);
}

/// Vehicles on all four arms (density: vehicles per 100 m of approach lane) and the ego,
/// which drives in from the west in the same traffic; returns the ego's positions, one per
/// `KEY_DT` from 0.
fn traffic(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    p: &WorldParams,
    ego_start: Vec3,
    ch: &mut Vec<ChannelSpec>,
) -> Vec<Vec2> {
    let mut ego_keys = vec![];
    let (car_b, car_g, car_w) = car_meshes(4.3, 1.8, 1.5);
    let (van_b, van_g, van_w) = car_meshes(5.5, 2.1, 2.6);
    let (bike, rider) = cyclist_parts();
    let cyclist = w
        .mesh("cyclist", &[(&bike, m.pole), (&rider, m.cloth)])
        .unwrap();
    let cars = car_per_paint(w, m, "car", (&car_b, &car_g, &car_w));
    let van = w
        .mesh(
            "van",
            &[(&van_b, m.paints[1]), (&van_g, m.glass), (&van_w, m.tyre)],
        )
        .unwrap();
    let ego_v = p.ego_speed.clamp(0.0, 15.0);
    // Per lane: vehicles on the 120 m before the crossing, and some already through it.
    let approaching = (1.2 * p.traffic_density).round().max(0.0) as usize;
    let departing = (0.5 * p.traffic_density).round().max(0.0) as usize;
    let mut n = 0;
    for arm in 0..4 {
        // (route, wished speed, length, mesh; None = the ego), front first.
        let mut lane: Vec<(Driver, Option<usize>)> = vec![];
        let mut a = 100.0 - rng.range(0.0, 20.0) as f32;
        for k in 0..approaching + departing {
            if k == departing {
                // The first approaching vehicle far enough out to stop for a red at the start.
                a = a.min(-STOP_AT - 8.0 - rng.range(0.0, 10.0) as f32);
            }
            if a < -120.0 {
                break;
            }
            let kind = rng.below(10);
            let (mesh, v_wish, length) = match kind {
                0 => (cyclist, rng.range(4.0, 6.5) as f32, 1.8),
                1 => (van, rng.range(8.0, 12.0) as f32, 5.5),
                _ => (
                    cars[rng.below(cars.len() as u64) as usize],
                    rng.range(8.0, 13.0) as f32,
                    4.3,
                ),
            };
            let turn = match rng.below(10) {
                _ if a > -ROAD => Turn::Straight,
                0..=1 => Turn::Left,
                2..=3 => Turn::Right,
                _ => Turn::Straight,
            };
            // Keep the ego's start and a few metres around it free.
            if arm == 0 && (a - ego_start.x).abs() < 9.0 {
                a = ego_start.x - 9.0;
            }
            lane.push((
                Driver {
                    route: Route { arm, turn, a0: a },
                    v_wish,
                    length,
                },
                Some(mesh),
            ));
            a -= length + 4.0 + rng.range(0.0, 30.0) as f32;
        }
        if arm == 0 {
            lane.push((
                Driver {
                    route: Route {
                        arm: 0,
                        turn: Turn::Straight,
                        a0: ego_start.x,
                    },
                    v_wish: ego_v,
                    length: 4.5,
                },
                None,
            ));
            lane.sort_by(|x, y| y.0.route.a0.total_cmp(&x.0.route.a0));
        }
        let drivers: Vec<Driver> = lane.iter().map(|x| x.0).collect();
        let keys = simulate_lane(&drivers);
        for ((d, mesh), ss) in lane.iter().zip(keys) {
            let times: Vec<f32> = (0..ss.len()).map(|k| k as f32 * KEY_DT).collect();
            let poses: Vec<(Vec2, f32)> = ss.iter().map(|&s| d.route.pose(s)).collect();
            let start = Vec3::new(poses[0].0.x, poses[0].0.y, 0.0);
            let node = match mesh {
                Some(mesh) => {
                    let id = w.node(
                        &format!("moving_{n}"),
                        Some(*mesh),
                        start,
                        Quat::from_rotation_z(poses[0].1),
                        None,
                    );
                    n += 1;
                    id
                }
                // The ego node carries no mesh (the sensors ride on it).
                None => {
                    ego_keys = poses.iter().map(|(q, _)| *q).collect();
                    w.node("ego", None, start, Quat::IDENTITY, None)
                }
            };
            ch.push(ChannelSpec {
                node,
                path: "translation",
                interpolation: "LINEAR",
                times: times.clone(),
                values: poses.iter().flat_map(|(q, _)| [q.x, q.y, 0.0]).collect(),
            });
            if d.route.turn != Turn::Straight {
                ch.push(ChannelSpec {
                    node,
                    path: "rotation",
                    interpolation: "LINEAR",
                    times,
                    values: poses
                        .iter()
                        .flat_map(|(_, yaw)| Quat::from_rotation_z(*yaw).to_array())
                        .collect(),
                });
            }
        }
    }
    ego_keys
}

/// Pedestrians who walk along a sidewalk to a zebra, wait for their green (the zebras across
/// the main street are green with the cross street, and the other way round), cross, and walk
/// on along the far sidewalk.
fn crossing_pedestrians(
    w: &mut GltfWriter,
    m: &Mats,
    rng: &mut Rng,
    n: u32,
    ego_keys: &[Vec2],
    ch: &mut Vec<ChannelSpec>,
) {
    let ego_times: Vec<f32> = (0..ego_keys.len()).map(|k| k as f32 * KEY_DT).collect();
    let mesh = person_mesh(w, m);
    let kerb = ROAD + 1.0;
    for i in 0..n {
        let arm = rng.below(4) as usize;
        let a = -(ROAD + WALK) * 0.5; // the zebra's middle
        let side = if rng.uniform() < 0.5 { -1.0f32 } else { 1.0 };
        let from = arm_point(arm, a, side * kerb);
        let to = arm_point(arm, a, -side * kerb);
        let v = rng.range(1.1, 1.6) as f32;
        let arrive = rng.range(0.0, 14.0) as f32;
        // Walks to the kerb along the sidewalk, from further out on this arm.
        let out = arm_point(arm, -1.0, 0.0);
        let start = from + out * (v * arrive).min(25.0);
        let walk_in = (start - from).length() / v;
        let t_arrive = arrive.max(walk_in).min(DURATION);
        let t0 = t_arrive - walk_in;
        // Its green: the light of the streets it does not cross.
        let cross_arm = if arm < 2 { 2 } else { 0 };
        let mut t_go = t_arrive;
        while t_go < DURATION && !green(cross_arm, t_go) {
            t_go += 0.25;
        }
        let t_cross = (to - from).length() / v;
        let t_over = t_go + t_cross;
        let end = to + out * v * (DURATION - t_over).max(0.0);
        let mut times = vec![0.0, t0.max(0.0) + 1e-3, t_arrive + 2e-3, t_go + 3e-3];
        let mut pts = vec![start, start, from, from];
        if t_over < DURATION {
            times.extend([t_over + 4e-3, DURATION + 5e-3]);
            pts.extend([to, end]);
        } else {
            times.push(DURATION + 5e-3);
            pts.push(from);
        }
        // A walker whose crossing meets the ego (one that ran the amber over the zebra) is
        // left out: the ego drives straight along +x.
        if !ego_keys.is_empty()
            && meets_ego(
                |t| at_keys(&ego_times, ego_keys, t),
                Vec2::splat(0.3),
                |t| at_keys(&times, &pts, t),
            )
        {
            continue;
        }
        let node = w.node(
            &format!("pedestrian_{i}"),
            Some(mesh),
            Vec3::new(start.x, start.y, 0.12),
            Quat::IDENTITY,
            None,
        );
        let walk_dir = from - start;
        let cross_dir = to - from;
        let face = |d: Vec2| Quat::from_rotation_z(d.y.atan2(d.x)).to_array();
        ch.push(ChannelSpec {
            node,
            path: "translation",
            interpolation: "LINEAR",
            times,
            values: pts.iter().flat_map(|q| [q.x, q.y, 0.12]).collect(),
        });
        let (mut times, mut values) = (vec![0.0], face(walk_dir).to_vec());
        if t_go < DURATION {
            times.push(t_go + 3e-3);
            values.extend(face(cross_dir));
            if t_over < DURATION {
                times.push(t_over + 4e-3);
                values.extend(face(-walk_dir));
            }
        }
        ch.push(ChannelSpec {
            node,
            path: "rotation",
            interpolation: "STEP",
            times,
            values,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn turns_end_in_the_lane_of_the_street_turned_into() {
        for (arm, &(f, l)) in ARMS.iter().enumerate() {
            for turn in [Turn::Left, Turn::Right, Turn::Straight] {
                let r = Route {
                    arm,
                    turn,
                    a0: -30.0,
                };
                let (p, yaw) = r.pose(r.s_turn() + r.turn_length() + 10.0);
                let dir = match turn {
                    Turn::Straight => f,
                    Turn::Left => l,
                    Turn::Right => -l,
                };
                let heading = Vec2::new(yaw.cos(), yaw.sin());
                assert!((heading - dir).length() < 1e-4, "{arm} {turn:?} heading");
                // The right-hand lane of the new heading: 2 m right of the centre line.
                let right = Vec2::new(dir.y, -dir.x);
                let offset = p.dot(right);
                assert!((offset - 2.0).abs() < 1e-3, "{arm} {turn:?} lane {offset}");
                // Continuous at the turn's start.
                let (a, _) = r.pose(r.s_turn() - 1e-4);
                let (b, _) = r.pose(r.s_turn() + 1e-4);
                assert!((a - b).length() < 1e-3);
            }
        }
    }

    #[test]
    fn vehicles_stop_at_red_and_keep_their_distance() {
        // Arm 2 is red in [0, 8): a car 20 m before the crossing stops at the line.
        let d = |a0: f32| Driver {
            route: Route {
                arm: 2,
                turn: Turn::Straight,
                a0,
            },
            v_wish: 10.0,
            length: 4.3,
        };
        let keys = simulate_lane(&[d(-20.0), d(-30.0)]);
        let at = |i: usize, t: f32| keys[i][(t / KEY_DT) as usize];
        let stop = d(-20.0).route.s_stop();
        assert!(
            at(0, 7.0) <= stop + 0.1 && at(0, 7.0) > stop - 1.0,
            "{}",
            at(0, 7.0)
        );
        let gap = (-20.0 + at(0, 7.0)) - (-30.0 + at(1, 7.0));
        assert!(gap > 4.3 + 1.5, "gap {gap}");
        // Green from 8 s: both are through the crossing by the end.
        assert!(-20.0 + at(0, 19.9) > ROAD && -30.0 + at(1, 19.9) > ROAD);
    }
}
