//! Scene geometry as triangles: walls, boxes and cylinders extruded from
//! their footprints, tree crowns, landmarks, floor regions, floor and ceiling,
//! with per-vertex surface coordinates (metres) for the procedural patterns.

use std::collections::BTreeMap;
use std::ops::Range;

use bytemuck::{Pod, Zeroable};
use wmnav_scenes::{Colour, Material, Pattern, Scene, SceneKind};

/// One vertex: position (m), normal, surface coordinates (m), material index.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// World position.
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Pattern coordinates in metres along the surface.
    pub uv: [f32; 2],
    /// Index into the material table.
    pub material: u32,
}

/// A material as the shader reads it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct GpuMaterial {
    /// Base colour, 0..1.
    pub colour: [f32; 4],
    /// Second colour, 0..1.
    pub secondary: [f32; 4],
    /// x: pattern id, y: scale (m).
    pub params: [f32; 4],
}

impl GpuMaterial {
    fn from_material(m: &Material) -> Self {
        let c = |c: Colour| {
            let [r, g, b] = c.to_f32();
            [r, g, b, 1.0]
        };
        let pattern = match m.pattern {
            Pattern::Solid => 0.0,
            Pattern::Checker => 1.0,
            Pattern::Stripes => 2.0,
            Pattern::Bricks => 3.0,
            Pattern::Noise => 4.0,
        };
        GpuMaterial {
            colour: c(m.colour),
            secondary: c(m.secondary_colour()),
            params: [pattern, m.scale as f32, 0.0, 0.0],
        }
    }
}

/// Triangles of a whole scene.
#[derive(Clone, Debug, Default)]
pub struct SceneMesh {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Triangle list indices.
    pub indices: Vec<u32>,
    /// The index range of the ceiling (left out of top-down maps); always at the end.
    pub ceiling: Range<u32>,
    /// Material table, indexed by `Vertex::material`.
    pub materials: Vec<GpuMaterial>,
    /// Height of the tallest element, m.
    pub top: f32,
}

/// Wall ends are extended by half the thickness so corners close (as in
/// physics), less this inset: an end cap flush with the face of the wall it
/// meets would z-fight with it and flicker between frames.
const END_INSET: f64 = 0.003;

/// Segments of cylinder sides and crown rings.
const CYLINDER_SEGMENTS: usize = 12;
const CROWN_RINGS: usize = 5;

impl SceneMesh {
    /// Triangulates a validated scene. Unknown material names (impossible
    /// after validation) fall back to the first material.
    pub fn build(scene: &Scene) -> Self {
        let names: BTreeMap<&str, u32> = scene
            .materials
            .keys()
            .enumerate()
            .map(|(i, k)| (k.as_str(), i as u32))
            .collect();
        let mat = |name: &str| names.get(name).copied().unwrap_or(0);
        let mut m = SceneMesh {
            materials: scene
                .materials
                .values()
                .map(GpuMaterial::from_material)
                .collect(),
            ..Default::default()
        };
        let b = scene.bounds;
        // Outdoors the ground runs on past the fence to the horizon.
        let pad = if scene.kind == SceneKind::Outdoor {
            150.0
        } else {
            0.0
        };
        let (x0, y0, x1, y1) = (
            b.min[0] - pad,
            b.min[1] - pad,
            b.max[0] + pad,
            b.max[1] + pad,
        );
        m.horizontal_quad([x0, y0], [x1, y1], 0.0, mat(&scene.floor), true);
        for (i, f) in scene.floors.iter().enumerate() {
            // Later regions sit a little higher so they draw over earlier ones.
            let z = 0.004 * (i as f32 + 1.0);
            m.polygon(&f.polygon, z, mat(&f.material));
        }
        let mut top: f64 = 0.0;
        for w in &scene.walls {
            let d = [w.to[0] - w.from[0], w.to[1] - w.from[1]];
            let len = d[0].hypot(d[1]);
            let yaw = d[1].atan2(d[0]);
            let center = [(w.from[0] + w.to[0]) / 2.0, (w.from[1] + w.to[1]) / 2.0];
            let front = mat(&w.material);
            let back = w.back_material.as_deref().map_or(front, mat);
            // Edges in order: right face (-y local), end, left face (+y local), end.
            m.prism(
                obb_corners(
                    center,
                    [len / 2.0 + w.thickness / 2.0 - END_INSET, w.thickness / 2.0],
                    yaw,
                ),
                0.0,
                w.height,
                [back, front, front, front],
                front,
            );
            top = top.max(w.height);
        }
        for bx in &scene.boxes {
            let k = mat(&bx.material);
            m.prism(
                obb_corners(
                    bx.center,
                    [bx.size[0] / 2.0, bx.size[1] / 2.0],
                    bx.yaw_deg.to_radians(),
                ),
                0.0,
                bx.height,
                [k; 4],
                k,
            );
            top = top.max(bx.height);
        }
        for c in &scene.cylinders {
            let k = mat(&c.material);
            m.cylinder(c.center, c.radius, 0.0, c.height, k);
            top = top.max(c.height);
            if let Some(crown) = &c.crown {
                let zc = c.height + crown.height * 0.4;
                m.ellipsoid(
                    [c.center[0], c.center[1], zc],
                    crown.radius,
                    crown.height / 2.0,
                    mat(&crown.material),
                );
                top = top.max(zc + crown.height / 2.0);
            }
        }
        for l in &scene.landmarks {
            let (s, co) = l.yaw_deg.to_radians().sin_cos();
            let n = [co, s];
            let t = [-s, co];
            let c = [l.center[0] + 0.005 * n[0], l.center[1] + 0.005 * n[1]];
            let a = [c[0] - t[0] * l.width / 2.0, c[1] - t[1] * l.width / 2.0];
            let bb = [c[0] + t[0] * l.width / 2.0, c[1] + t[1] * l.width / 2.0];
            m.vertical_quad(
                a,
                bb,
                l.elevation,
                l.elevation + l.height,
                [n[0] as f32, n[1] as f32, 0.0],
                0.0,
                mat(&l.material),
            );
        }
        m.top = top as f32;
        let start = m.indices.len() as u32;
        if let (SceneKind::Indoor, Some(ceiling)) = (scene.kind, &scene.ceiling) {
            let h = if top > 0.0 { top } else { 2.5 };
            m.horizontal_quad([x0, y0], [x1, y1], h as f32, mat(ceiling), false);
        }
        m.ceiling = start..m.indices.len() as u32;
        m
    }

    /// Triangle count.
    pub fn triangles(&self) -> usize {
        self.indices.len() / 3
    }

    fn push(&mut self, position: [f64; 3], normal: [f32; 3], uv: [f64; 2], material: u32) -> u32 {
        self.vertices.push(Vertex {
            position: [position[0] as f32, position[1] as f32, position[2] as f32],
            normal,
            uv: [uv[0] as f32, uv[1] as f32],
            material,
        });
        self.vertices.len() as u32 - 1
    }

    fn tri(&mut self, a: u32, b: u32, c: u32) {
        self.indices.extend_from_slice(&[a, b, c]);
    }

    fn horizontal_quad(&mut self, min: [f64; 2], max: [f64; 2], z: f32, material: u32, up: bool) {
        let n = if up {
            [0.0, 0.0, 1.0]
        } else {
            [0.0, 0.0, -1.0]
        };
        let z = z as f64;
        let corners = [
            [min[0], min[1]],
            [max[0], min[1]],
            [max[0], max[1]],
            [min[0], max[1]],
        ];
        let v: Vec<u32> = corners
            .iter()
            .map(|c| self.push([c[0], c[1], z], n, *c, material))
            .collect();
        self.tri(v[0], v[1], v[2]);
        self.tri(v[0], v[2], v[3]);
    }

    /// A vertical rectangle over the floor segment `a -> b` between heights `z0..z1`.
    #[allow(clippy::too_many_arguments)]
    fn vertical_quad(
        &mut self,
        a: [f64; 2],
        b: [f64; 2],
        z0: f64,
        z1: f64,
        normal: [f32; 3],
        u0: f64,
        material: u32,
    ) {
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let v0 = self.push([a[0], a[1], z0], normal, [u0, z0], material);
        let v1 = self.push([b[0], b[1], z0], normal, [u0 + len, z0], material);
        let v2 = self.push([b[0], b[1], z1], normal, [u0 + len, z1], material);
        let v3 = self.push([a[0], a[1], z1], normal, [u0, z1], material);
        self.tri(v0, v1, v2);
        self.tri(v0, v2, v3);
    }

    /// A counter-clockwise quadrilateral footprint extruded from `z0` to `z1`,
    /// one material per side (edge i runs from corner i to corner i + 1) and one on top.
    fn prism(&mut self, corners: [[f64; 2]; 4], z0: f64, z1: f64, sides: [u32; 4], top: u32) {
        for i in 0..4 {
            let a = corners[i];
            let b = corners[(i + 1) % 4];
            let d = [b[0] - a[0], b[1] - a[1]];
            let len = d[0].hypot(d[1]).max(1e-9);
            let n = [(d[1] / len) as f32, (-d[0] / len) as f32, 0.0];
            // Continue the pattern along the perimeter so bricks meet at corners.
            self.vertical_quad(a, b, z0, z1, n, a[0] + a[1], sides[i]);
        }
        let v: Vec<u32> = corners
            .iter()
            .map(|c| self.push([c[0], c[1], z1], [0.0, 0.0, 1.0], *c, top))
            .collect();
        self.tri(v[0], v[1], v[2]);
        self.tri(v[0], v[2], v[3]);
    }

    fn cylinder(&mut self, c: [f64; 2], r: f64, z0: f64, z1: f64, material: u32) {
        let n = CYLINDER_SEGMENTS;
        let ring: Vec<[f64; 2]> = (0..=n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                [a.cos(), a.sin()]
            })
            .collect();
        for i in 0..n {
            let (p, q) = (ring[i], ring[i + 1]);
            let u0 = i as f64 / n as f64 * std::f64::consts::TAU * r;
            let u1 = (i + 1) as f64 / n as f64 * std::f64::consts::TAU * r;
            let np = [p[0] as f32, p[1] as f32, 0.0];
            let nq = [q[0] as f32, q[1] as f32, 0.0];
            let a = self.push(
                [c[0] + r * p[0], c[1] + r * p[1], z0],
                np,
                [u0, z0],
                material,
            );
            let b = self.push(
                [c[0] + r * q[0], c[1] + r * q[1], z0],
                nq,
                [u1, z0],
                material,
            );
            let d = self.push(
                [c[0] + r * q[0], c[1] + r * q[1], z1],
                nq,
                [u1, z1],
                material,
            );
            let e = self.push(
                [c[0] + r * p[0], c[1] + r * p[1], z1],
                np,
                [u0, z1],
                material,
            );
            self.tri(a, b, d);
            self.tri(a, d, e);
        }
        let centre = self.push([c[0], c[1], z1], [0.0, 0.0, 1.0], c, material);
        for i in 0..n {
            let (p, q) = (ring[i], ring[i + 1]);
            let a = self.push(
                [c[0] + r * p[0], c[1] + r * p[1], z1],
                [0.0, 0.0, 1.0],
                [c[0] + r * p[0], c[1] + r * p[1]],
                material,
            );
            let b = self.push(
                [c[0] + r * q[0], c[1] + r * q[1], z1],
                [0.0, 0.0, 1.0],
                [c[0] + r * q[0], c[1] + r * q[1]],
                material,
            );
            self.tri(centre, a, b);
        }
    }

    fn ellipsoid(&mut self, c: [f64; 3], r: f64, hz: f64, material: u32) {
        let (n, rings) = (CYLINDER_SEGMENTS, CROWN_RINGS);
        let mut grid = Vec::with_capacity((rings + 1) * (n + 1));
        for j in 0..=rings {
            let phi = std::f64::consts::PI * (j as f64 / rings as f64 - 0.5);
            for i in 0..=n {
                let th = std::f64::consts::TAU * i as f64 / n as f64;
                let dir = [phi.cos() * th.cos(), phi.cos() * th.sin(), phi.sin()];
                let p = [c[0] + r * dir[0], c[1] + r * dir[1], c[2] + hz * dir[2]];
                // Normal of an ellipsoid: the gradient of its implicit function.
                let g = [dir[0] / r, dir[1] / r, dir[2] / hz];
                let gl = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt().max(1e-9);
                let nrm = [(g[0] / gl) as f32, (g[1] / gl) as f32, (g[2] / gl) as f32];
                grid.push(self.push(p, nrm, [th * r, p[2]], material));
            }
        }
        for j in 0..rings {
            for i in 0..n {
                let a = grid[j * (n + 1) + i];
                let b = grid[j * (n + 1) + i + 1];
                let d = grid[(j + 1) * (n + 1) + i + 1];
                let e = grid[(j + 1) * (n + 1) + i];
                self.tri(a, b, d);
                self.tri(a, d, e);
            }
        }
    }

    /// A simple polygon on the floor at height `z`, triangulated by ear clipping.
    fn polygon(&mut self, poly: &[[f64; 2]], z: f32, material: u32) {
        let tris = ear_clip(poly);
        let base = self.vertices.len() as u32;
        for p in poly {
            self.push([p[0], p[1], z as f64], [0.0, 0.0, 1.0], *p, material);
        }
        for [a, b, c] in tris {
            self.tri(base + a as u32, base + b as u32, base + c as u32);
        }
    }
}

/// Corners of an oriented rectangle, counter-clockwise from (-x, -y) local.
pub fn obb_corners(center: [f64; 2], half: [f64; 2], yaw: f64) -> [[f64; 2]; 4] {
    let (s, c) = yaw.sin_cos();
    let at = |u: f64, v: f64| [center[0] + c * u - s * v, center[1] + s * u + c * v];
    [
        at(-half[0], -half[1]),
        at(half[0], -half[1]),
        at(half[0], half[1]),
        at(-half[0], half[1]),
    ]
}

/// Ear-clipping triangulation of a simple polygon of either winding.
pub fn ear_clip(poly: &[[f64; 2]]) -> Vec<[usize; 3]> {
    let n = poly.len();
    if n < 3 {
        return Vec::new();
    }
    let area: f64 = (0..n)
        .map(|i| poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1])
        .sum();
    let mut idx: Vec<usize> = if area >= 0.0 {
        (0..n).collect()
    } else {
        (0..n).rev().collect()
    };
    let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| {
        (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    };
    let mut out = Vec::with_capacity(n - 2);
    let mut guard = 0;
    while idx.len() > 3 && guard < n * n {
        guard += 1;
        let m = idx.len();
        let mut clipped = false;
        for k in 0..m {
            let (ia, ib, ic) = (idx[(k + m - 1) % m], idx[k], idx[(k + 1) % m]);
            let (a, b, c) = (poly[ia], poly[ib], poly[ic]);
            if cross(a, b, c) <= 1e-12 {
                continue;
            }
            let inside = idx.iter().any(|&j| {
                j != ia && j != ib && j != ic && {
                    let p = poly[j];
                    cross(a, b, p) >= 0.0 && cross(b, c, p) >= 0.0 && cross(c, a, p) >= 0.0
                }
            });
            if !inside {
                out.push([ia, ib, ic]);
                idx.remove(k);
                clipped = true;
                break;
            }
        }
        if !clipped {
            break;
        }
    }
    if idx.len() == 3 {
        out.push([idx[0], idx[1], idx[2]]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ear_clip_covers_the_area() {
        // An L shape of area 3, clockwise.
        let l = [
            [0.0, 0.0],
            [0.0, 2.0],
            [1.0, 2.0],
            [1.0, 1.0],
            [2.0, 1.0],
            [2.0, 0.0],
        ];
        let tris = ear_clip(&l);
        assert_eq!(tris.len(), 4);
        let area: f64 = tris
            .iter()
            .map(|t| {
                let (a, b, c) = (l[t[0]], l[t[1]], l[t[2]]);
                ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs() / 2.0
            })
            .sum();
        assert!((area - 3.0).abs() < 1e-9);
    }
}
