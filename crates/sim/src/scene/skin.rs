//! Skinned meshes: linear-blend skinning of glTF skins.
//!
//! A skinned vertex is placed by its joints, not by the node that holds the mesh (glTF 2.0,
//! section "Skins"): `world = sum_i w_i * world_from_joint[j_i] * inverse_bind[j_i] * bind`.
//! A skin whose joints never move is posed once and joins the static geometry; one with a
//! moving joint is posed anew for each time a ray asks about, on a grid of
//! [`POSE_RATE_HZ`] (a LiDAR sweep fires thousands of columns, each at its own time: they share
//! the pose of their grid tick, built once and cached).
use super::mesh::{TriAttr, TriangleMesh};
use glam::{Affine3A, Vec3A};
use obvhs::{triangle::Triangle, BvhBuildParams};
use std::sync::{Arc, Mutex};

/// Skinned poses per second of scene time. At 500 Hz a limb swinging at 3 m/s is at most
/// 3 mm from where it would be at the ray's exact time, well under LiDAR range noise.
pub const POSE_RATE_HZ: f64 = 500.0;

/// Posed skins kept for reuse (ticks; a sweep at 10 Hz spans 50).
const CACHE_TICKS: usize = 128;

/// Joint influences per vertex in one JOINTS_n / WEIGHTS_n set.
pub const INFLUENCES_PER_SET: usize = 4;

/// A mesh deformed by a skin, in its bind pose.
#[derive(Clone, Debug, Default)]
pub struct SkinnedMeshData {
    /// Bind-pose vertex positions in the mesh's own space.
    pub positions: Vec<Vec3A>,
    /// `influences_per_vertex` (joint slot, weight) pairs per vertex; the weights of a vertex
    /// sum to one, a slot indexes [`Self::joints`].
    pub influences: Vec<(u16, f32)>,
    pub influences_per_vertex: usize,
    /// Vertex indices of each triangle.
    pub corners: Vec<[u32; 3]>,
    /// Shading attributes of each triangle.
    pub attrs: Vec<TriAttr>,
    /// The scene nodes that are the skin's joints.
    pub joints: Vec<usize>,
    /// Mesh space to each joint's space at bind time.
    pub inverse_bind: Vec<Affine3A>,
}

impl SkinnedMeshData {
    /// Checks the parts agree: one influence row per vertex, slots within the joints, finite
    /// non-negative weights summing to one, corners within the vertices.
    pub fn validate(&self) -> Result<(), String> {
        let n = self.positions.len();
        let k = self.influences_per_vertex;
        if k == 0 || self.influences.len() != n * k {
            return Err(format!(
                "{} influences for {n} vertices ({k} per vertex)",
                self.influences.len()
            ));
        }
        if self.inverse_bind.len() != self.joints.len() {
            return Err(format!(
                "{} inverse bind matrices for {} joints",
                self.inverse_bind.len(),
                self.joints.len()
            ));
        }
        for (v, row) in self.influences.chunks_exact(k).enumerate() {
            let mut sum = 0.0f32;
            for &(slot, w) in row {
                if !w.is_finite() || w < 0.0 {
                    return Err(format!("vertex {v}: weight {w}"));
                }
                if w > 0.0 && slot as usize >= self.joints.len() {
                    return Err(format!(
                        "vertex {v}: joint {slot} of a skin with {} joints",
                        self.joints.len()
                    ));
                }
                sum += w;
            }
            if (sum - 1.0).abs() > 1e-3 {
                return Err(format!("vertex {v}: weights sum to {sum}, not 1"));
            }
        }
        if let Some(c) = self.corners.iter().flatten().find(|&&c| c as usize >= n) {
            return Err(format!("corner {c} past the {n} vertices"));
        }
        if self.attrs.len() != self.corners.len() {
            return Err("one attribute per triangle".into());
        }
        Ok(())
    }

    /// The triangles posed by the joints' world transforms (`joint_world[i]` for `joints[i]`).
    pub fn posed_triangles(&self, joint_world: &[Affine3A]) -> Vec<Triangle> {
        let skin: Vec<Affine3A> = joint_world
            .iter()
            .zip(&self.inverse_bind)
            .map(|(w, ib)| *w * *ib)
            .collect();
        let k = self.influences_per_vertex;
        let posed: Vec<Vec3A> = self
            .positions
            .iter()
            .zip(self.influences.chunks_exact(k))
            .map(|(&p, row)| {
                row.iter()
                    .filter(|(_, w)| *w > 0.0)
                    .map(|&(slot, w)| skin[slot as usize].transform_point3a(p) * w)
                    .sum()
            })
            .collect();
        self.corners
            .iter()
            .map(|c| Triangle {
                v0: posed[c[0] as usize],
                v1: posed[c[1] as usize],
                v2: posed[c[2] as usize],
            })
            .collect()
    }
}

/// A skinned mesh with a moving joint.
pub struct SkinnedMesh {
    pub data: SkinnedMeshData,
    pub instance_id: u16,
}

/// Skinned meshes posed at one grid tick, in world space (`None` where no triangle is usable).
pub type PosedSkins = Arc<Vec<Option<TriangleMesh>>>;

/// The grid tick of time `t` (seconds) and the time it stands for.
pub fn pose_tick(t: f64) -> (i64, f64) {
    let tick = (t * POSE_RATE_HZ).round();
    // Times far outside any animation clamp to its ends anyway.
    let tick = tick.clamp(-1e15, 1e15) as i64;
    (tick, tick as f64 / POSE_RATE_HZ)
}

/// Posed skins by tick, most recent last. Only a cache: a tick's pose is a function of the
/// tick, so output does not depend on which thread built it first.
#[derive(Default)]
pub struct PoseCache {
    entries: Mutex<Vec<(i64, PosedSkins)>>,
}

impl PoseCache {
    pub fn get_or_build(&self, tick: i64, build: impl FnOnce() -> PosedSkins) -> PosedSkins {
        if let Some(hit) = self.lock().iter().find(|(t, _)| *t == tick) {
            return hit.1.clone();
        }
        let posed = build();
        let mut entries = self.lock();
        if !entries.iter().any(|(t, _)| *t == tick) {
            if entries.len() >= CACHE_TICKS {
                entries.remove(0);
            }
            entries.push((tick, posed.clone()));
        }
        posed
    }

    pub fn clear(&self) {
        self.lock().clear();
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<(i64, PosedSkins)>> {
        // A panic elsewhere cannot leave a half-written entry: entries are pushed whole.
        self.entries.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Builds the world-space mesh of one posed skin.
pub fn posed_mesh(data: &SkinnedMeshData, joint_world: &[Affine3A]) -> Option<TriangleMesh> {
    // Rebuilt per tick: the quick builder, not the slow spatial-split one used once per scene.
    TriangleMesh::build(
        data.posed_triangles(joint_world),
        data.attrs.clone(),
        BvhBuildParams::fast_build(),
    )
}
