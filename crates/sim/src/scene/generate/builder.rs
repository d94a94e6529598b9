//! Triangle-mesh builder for procedural scenes, in unicalib's Z-up world frame. Faces get their
//! own vertices (flat normals), so any glTF viewer shades boxes correctly.
use glam::{Vec2, Vec3};

#[derive(Clone, Debug, Default)]
pub struct MeshBuilder {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub indices: Vec<u32>,
}

impl MeshBuilder {
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }

    /// A planar quad p0 p1 p2 p3 (counter-clockwise seen from the front) with UVs per corner.
    pub fn quad(&mut self, p: [Vec3; 4], uv: [Vec2; 4]) {
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        let base = self.positions.len() as u32;
        for i in 0..4 {
            self.positions.push(p[i]);
            self.normals.push(n);
            self.uvs.push(uv[i]);
        }
        self.indices
            .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }

    /// An axis-aligned-in-its-own-frame box: centre of its bottom face, size (x, y, z), yaw
    /// about z. UVs are in metres divided by `uv_scale` (textures tile per `uv_scale` metres).
    pub fn box_(&mut self, bottom: Vec3, size: Vec3, yaw: f32, uv_scale: f32, with_bottom: bool) {
        let (s, c) = yaw.sin_cos();
        let rot = |v: Vec3| Vec3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z);
        let h = size * 0.5;
        let corner = |x: f32, y: f32, z: f32| bottom + rot(Vec3::new(x * h.x, y * h.y, z * size.z));
        let uv = |a: f32, b: f32| Vec2::new(a / uv_scale, b / uv_scale);
        // Sides: (+x, +y, -x, -y), each with u along the face, v from the top down.
        let sides = [
            ([(1.0, -1.0), (1.0, 1.0)], size.y),
            ([(1.0, 1.0), (-1.0, 1.0)], size.x),
            ([(-1.0, 1.0), (-1.0, -1.0)], size.y),
            ([(-1.0, -1.0), (1.0, -1.0)], size.x),
        ];
        for ([(ax, ay), (bx, by)], len) in sides {
            self.quad(
                [
                    corner(ax, ay, 0.0),
                    corner(bx, by, 0.0),
                    corner(bx, by, 1.0),
                    corner(ax, ay, 1.0),
                ],
                [uv(0.0, size.z), uv(len, size.z), uv(len, 0.0), uv(0.0, 0.0)],
            );
        }
        self.quad(
            [
                corner(-1.0, -1.0, 1.0),
                corner(1.0, -1.0, 1.0),
                corner(1.0, 1.0, 1.0),
                corner(-1.0, 1.0, 1.0),
            ],
            [
                uv(0.0, 0.0),
                uv(size.x, 0.0),
                uv(size.x, size.y),
                uv(0.0, size.y),
            ],
        );
        if with_bottom {
            self.quad(
                [
                    corner(-1.0, -1.0, 0.0),
                    corner(-1.0, 1.0, 0.0),
                    corner(1.0, 1.0, 0.0),
                    corner(1.0, -1.0, 0.0),
                ],
                [
                    uv(0.0, 0.0),
                    uv(0.0, size.y),
                    uv(size.x, size.y),
                    uv(size.x, 0.0),
                ],
            );
        }
    }

    /// A street-long kerb, sidewalk or barrier along x from `x0`, cut into `count` boxes of
    /// `piece` metres (one long box would be a sliver whose bounds span the whole scene).
    #[allow(clippy::too_many_arguments)]
    pub fn boxes_along_x(
        &mut self,
        x0: f32,
        piece: f32,
        count: u32,
        y: f32,
        width: f32,
        height: f32,
        uv_scale: f32,
    ) {
        for i in 0..count {
            let xc = x0 + (i as f32 + 0.5) * piece;
            self.box_(
                Vec3::new(xc, y, 0.0),
                Vec3::new(piece, width, height),
                0.0,
                uv_scale,
                false,
            );
        }
    }

    /// A vertical cylinder (with a top cap) standing on `bottom`.
    pub fn cylinder(&mut self, bottom: Vec3, radius: f32, height: f32, segments: u32) {
        let ring = |i: u32| {
            let a = std::f32::consts::TAU * i as f32 / segments as f32;
            Vec3::new(a.cos() * radius, a.sin() * radius, 0.0)
        };
        for i in 0..segments {
            let (a, b) = (ring(i), ring(i + 1));
            let up = Vec3::Z * height;
            let u0 = i as f32 / segments as f32;
            let u1 = (i + 1) as f32 / segments as f32;
            self.quad(
                [bottom + a, bottom + b, bottom + b + up, bottom + a + up],
                [
                    Vec2::new(u0, 1.0),
                    Vec2::new(u1, 1.0),
                    Vec2::new(u1, 0.0),
                    Vec2::new(u0, 0.0),
                ],
            );
            let base = self.positions.len() as u32;
            let top = bottom + up;
            for p in [top, top + a, top + b] {
                self.positions.push(p);
                self.normals.push(Vec3::Z);
                self.uvs.push(Vec2::ZERO);
            }
            self.indices.extend_from_slice(&[base, base + 1, base + 2]);
        }
    }

    /// A UV sphere (flat-shaded facets).
    pub fn sphere(&mut self, centre: Vec3, radius: Vec3, rings: u32, segments: u32) {
        let point = |r: u32, s: u32| {
            let th = std::f32::consts::PI * r as f32 / rings as f32;
            let ph = std::f32::consts::TAU * s as f32 / segments as f32;
            centre + radius * Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos())
        };
        for r in 0..rings {
            for s in 0..segments {
                let (a, b, c, d) = (
                    point(r, s),
                    point(r + 1, s),
                    point(r + 1, s + 1),
                    point(r, s + 1),
                );
                let uv =
                    |r: u32, s: u32| Vec2::new(s as f32 / segments as f32, r as f32 / rings as f32);
                if r == 0 {
                    self.tri([a, b, c], [uv(r, s), uv(r + 1, s), uv(r + 1, s + 1)]);
                } else if r == rings - 1 {
                    self.tri([a, b, d], [uv(r, s), uv(r + 1, s), uv(r, s + 1)]);
                } else {
                    self.quad(
                        [a, b, c, d],
                        [uv(r, s), uv(r + 1, s), uv(r + 1, s + 1), uv(r, s + 1)],
                    );
                }
            }
        }
    }

    pub fn tri(&mut self, p: [Vec3; 3], uv: [Vec2; 3]) {
        let n = (p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero();
        let base = self.positions.len() as u32;
        for i in 0..3 {
            self.positions.push(p[i]);
            self.normals.push(n);
            self.uvs.push(uv[i]);
        }
        self.indices.extend_from_slice(&[base, base + 1, base + 2]);
    }

    /// A horizontal rectangle at height z, tiled with a texture every `uv_scale` metres and
    /// split into an nx x ny grid (so long surfaces are not a few huge triangles).
    pub fn ground(&mut self, min: Vec2, max: Vec2, z: f32, uv_scale: f32, nx: u32, ny: u32) {
        for i in 0..nx {
            for j in 0..ny {
                let x0 = min.x + (max.x - min.x) * i as f32 / nx as f32;
                let x1 = min.x + (max.x - min.x) * (i + 1) as f32 / nx as f32;
                let y0 = min.y + (max.y - min.y) * j as f32 / ny as f32;
                let y1 = min.y + (max.y - min.y) * (j + 1) as f32 / ny as f32;
                let uv = |x: f32, y: f32| Vec2::new(x / uv_scale, y / uv_scale);
                self.quad(
                    [
                        Vec3::new(x0, y0, z),
                        Vec3::new(x1, y0, z),
                        Vec3::new(x1, y1, z),
                        Vec3::new(x0, y1, z),
                    ],
                    [uv(x0, y0), uv(x1, y0), uv(x1, y1), uv(x0, y1)],
                );
            }
        }
    }
}

impl MeshBuilder {
    /// The builder's triangles as ray-tracing input, all with one material.
    pub fn to_mesh_data(&self, material: u32) -> crate::scene::MeshData {
        let mut out = crate::scene::MeshData::default();
        for c in self.indices.chunks_exact(3) {
            let p = |i: u32| glam::Vec3A::from(self.positions[i as usize]);
            out.tris.push(obvhs::triangle::Triangle {
                v0: p(c[0]),
                v1: p(c[1]),
                v2: p(c[2]),
            });
            out.attrs.push(crate::scene::mesh::TriAttr {
                uv: [
                    self.uvs[c[0] as usize],
                    self.uvs[c[1] as usize],
                    self.uvs[c[2] as usize],
                ],
                material,
            });
        }
        out
    }
}
