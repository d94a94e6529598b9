//! What a generated world holds apart from its kind's layout: traffic density, pedestrians,
//! near-sensor occluders, the ego's speed.
use serde::{Deserialize, Serialize};

/// A near-sensor occluder placed relative to the ego start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Occluder {
    /// A truck in the next lane, `ahead` metres in front, passing the ego slowly.
    PassingTruck { ahead: f32 },
    /// A static pole `ahead` metres in front, `lateral` metres to the right.
    Pole { ahead: f32, lateral: f32 },
    /// A cyclist riding `ahead` metres in front in the ego's lane at about the ego's speed.
    Cyclist { ahead: f32 },
    /// A van parked `ahead` metres in front, `lateral` metres to the right (the curated
    /// urban street's occluder).
    ParkedVan { ahead: f32, lateral: f32 },
}

/// What a generated world holds, apart from its kind's layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldParams {
    /// Moving vehicles per 100 m of lane (each direction).
    pub traffic_density: f32,
    /// Pedestrians crossing or walking along the road.
    pub pedestrians: u32,
    pub occluders: Vec<Occluder>,
    /// Ego cruising speed, m/s (0-15 is a driving log's range).
    pub ego_speed: f32,
}

impl WorldParams {
    pub fn for_kind(kind: &str) -> Self {
        match kind {
            "highway" => WorldParams {
                traffic_density: 1.5,
                pedestrians: 0,
                occluders: vec![Occluder::PassingTruck { ahead: 2.0 }],
                ego_speed: 15.0,
            },
            "parking" => WorldParams {
                traffic_density: 1.0,
                pedestrians: 4,
                occluders: vec![Occluder::Pole {
                    ahead: 4.0,
                    lateral: 2.5,
                }],
                ego_speed: 4.0,
            },
            // What the curated street holds; any other value makes the urban street
            // parameterised (its static street, this traffic, these occluders).
            "urban" => WorldParams {
                traffic_density: 0.7,
                pedestrians: 1,
                occluders: vec![Occluder::ParkedVan {
                    ahead: 7.5,
                    lateral: 3.4,
                }],
                ego_speed: 8.0,
            },
            "intersection" => WorldParams {
                traffic_density: 3.0,
                pedestrians: 8,
                occluders: vec![Occluder::Pole {
                    ahead: 4.0,
                    lateral: 3.0,
                }],
                ego_speed: 10.0,
            },
            _ => WorldParams {
                traffic_density: 1.0,
                pedestrians: 2,
                occluders: vec![Occluder::Cyclist { ahead: 5.0 }],
                ego_speed: 9.0,
            },
        }
    }
}

impl Default for WorldParams {
    fn default() -> Self {
        Self::for_kind("suburban")
    }
}

impl WorldParams {
    /// The most pedestrians a world may hold: each is a moving object with its own channels,
    /// and a typo of a few zeros would otherwise take hours to generate.
    pub const MAX_PEDESTRIANS: u32 = 200;
    /// Vehicles per 100 m of lane at bumper-to-bumper traffic.
    pub const MAX_TRAFFIC_DENSITY: f32 = 20.0;
    /// m/s: twice a motorway's limit.
    pub const MAX_EGO_SPEED: f32 = 70.0;

    /// Values the generator cannot build a sensible world from, named.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=Self::MAX_TRAFFIC_DENSITY).contains(&self.traffic_density) {
            return Err(format!(
                "traffic_density {} must be in [0, {}] vehicles per 100 m of lane",
                self.traffic_density,
                Self::MAX_TRAFFIC_DENSITY
            ));
        }
        if self.pedestrians > Self::MAX_PEDESTRIANS {
            return Err(format!(
                "{} pedestrians, at most {}",
                self.pedestrians,
                Self::MAX_PEDESTRIANS
            ));
        }
        if !(0.0..=Self::MAX_EGO_SPEED).contains(&self.ego_speed) {
            return Err(format!(
                "ego_speed {} must be in [0, {}] m/s",
                self.ego_speed,
                Self::MAX_EGO_SPEED
            ));
        }
        for o in &self.occluders {
            let v: &[f32] = match o {
                Occluder::PassingTruck { ahead } | Occluder::Cyclist { ahead } => &[*ahead],
                Occluder::Pole { ahead, lateral } | Occluder::ParkedVan { ahead, lateral } => {
                    &[*ahead, *lateral]
                }
            };
            if v.iter().any(|x| !x.is_finite() || x.abs() > 1e3) {
                return Err(format!(
                    "occluder {o:?} must lie within 1 km of the ego start"
                ));
            }
        }
        Ok(())
    }
}
