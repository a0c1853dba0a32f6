//! Triangle-mesh walls: STL input, a uniform grid of triangles, closest points, and one
//! contact per touching surface patch (no duplicates at shared edges and vertices).

use std::collections::HashMap;
use std::path::Path;

use glam::DVec3;

use crate::error::{Result, TalusError};

/// Closest point of triangle (a, b, c) to p (Ericson, Real-Time Collision Detection, 2005,
/// §5.1.5: by the Voronoi region of p among the vertices, edges and face).
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return a + v * ab;
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return a + w * ac;
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return b + w * (c - b);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    a + ab * v + ac * w
}

/// A triangle mesh in its own (body) frame, with a uniform grid of triangles.
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    /// Triangles (m).
    pub triangles: Vec<[DVec3; 3]>,
    /// Unit face normals (from the vertex order, right-handed).
    pub normals: Vec<DVec3>,
    cell: f64,
    grid: HashMap<[i64; 3], Vec<u32>>,
    /// Largest distance of a vertex from the origin of the body frame (m).
    pub bounding_radius: f64,
}

/// The largest STL file read (bytes): 40 million triangles of a binary STL, 2 GiB.
pub const MAX_STL_BYTES: u64 = 2 << 30;

/// One contact of a sphere with a mesh, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshContact {
    /// Closest point on the mesh.
    pub point: DVec3,
    /// Unit normal from the mesh towards the sphere centre.
    pub normal: DVec3,
    /// Distance from the sphere centre to `point`.
    pub distance: f64,
}

impl TriMesh {
    /// A mesh from triangles; degenerate (zero-area) triangles are dropped.
    pub fn new(triangles: Vec<[DVec3; 3]>) -> Result<Self> {
        let mut tris = Vec::with_capacity(triangles.len());
        let mut normals = Vec::with_capacity(triangles.len());
        for t in triangles {
            if !t.iter().all(|v| v.is_finite()) {
                return Err(TalusError::Setup("a mesh vertex is not finite".into()));
            }
            let n = (t[1] - t[0]).cross(t[2] - t[0]);
            let l = n.length();
            if l > 0.0 {
                tris.push(t);
                normals.push(n / l);
            }
        }
        if tris.is_empty() {
            return Err(TalusError::Setup("the mesh has no triangle of non-zero area".into()));
        }
        let bounding_radius = tris.iter().flatten().map(|v| v.length()).fold(0.0, f64::max);
        let mut mesh = TriMesh { triangles: tris, normals, cell: 0.0, grid: HashMap::new(), bounding_radius };
        mesh.build_grid(mesh.mean_edge());
        Ok(mesh)
    }

    /// A flat square of side `side` in the plane z = `center.z`, centred on `center`, made of
    /// n × n squares cut into 2n² triangles with normals +z.
    pub fn flat_square(center: DVec3, side: f64, n: usize) -> Result<Self> {
        let h = side / n as f64;
        let o = center - DVec3::new(0.5 * side, 0.5 * side, 0.0);
        let p = |a: usize, b: usize| o + DVec3::new(a as f64 * h, b as f64 * h, 0.0);
        let mut tris = Vec::with_capacity(2 * n * n);
        for i in 0..n {
            for j in 0..n {
                tris.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                tris.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        TriMesh::new(tris)
    }

    /// Reads an ASCII or binary STL file (vertices are f32 there), scaling every coordinate
    /// by `scale` and then adding `offset` (m). Errors name the file.
    pub fn from_stl(path: &Path, scale: f64, offset: DVec3) -> Result<Self> {
        let show = path.display();
        let meta =
            std::fs::metadata(path).map_err(|e| TalusError::Setup(format!("{show}: cannot open the mesh: {e}")))?;
        if !meta.is_file() {
            return Err(TalusError::Setup(format!("{show}: not a regular file")));
        }
        if meta.len() > MAX_STL_BYTES {
            return Err(TalusError::Setup(format!(
                "{show}: {} bytes, more than the {MAX_STL_BYTES} an STL file may have here",
                meta.len()
            )));
        }
        let bytes = std::fs::read(path).map_err(|e| TalusError::Setup(format!("{show}: cannot read the mesh: {e}")))?;
        TriMesh::from_stl_bytes(&bytes, &show.to_string(), scale, offset)
    }

    /// A mesh from the bytes of an STL file (ASCII or binary) called `name` in messages.
    pub fn from_stl_bytes(bytes: &[u8], name: &str, scale: f64, offset: DVec3) -> Result<Self> {
        let stl = stl_io::read_stl(&mut std::io::Cursor::new(bytes))
            .map_err(|e| TalusError::Setup(format!("{name}: not a readable STL file: {e}")))?;
        let v = |i: usize| {
            let p = stl.vertices[i].0;
            DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64) * scale + offset
        };
        let tris = stl.faces.iter().map(|f| [v(f.vertices[0]), v(f.vertices[1]), v(f.vertices[2])]).collect();
        TriMesh::new(tris).map_err(|e| TalusError::Setup(format!("{name}: {e}")))
    }

    fn mean_edge(&self) -> f64 {
        let s: f64 = self
            .triangles
            .iter()
            .map(|t| (t[1] - t[0]).length() + (t[2] - t[1]).length() + (t[0] - t[2]).length())
            .sum();
        s / (3.0 * self.triangles.len() as f64)
    }

    /// The same mesh moved by `d` (m), its grid rebuilt with the same cells.
    pub fn translated(&self, d: DVec3) -> TriMesh {
        let triangles: Vec<[DVec3; 3]> = self.triangles.iter().map(|t| t.map(|v| v + d)).collect();
        let bounding_radius = triangles.iter().flatten().map(|v| v.length()).fold(0.0, f64::max);
        let mut mesh =
            TriMesh { triangles, normals: self.normals.clone(), cell: 0.0, grid: HashMap::new(), bounding_radius };
        mesh.build_grid(self.cell);
        mesh
    }

    /// Rebuilds the triangle grid with cells of size `cell` (m).
    pub fn build_grid(&mut self, cell: f64) {
        self.cell = cell.max(1e-12);
        self.grid.clear();
        for (k, t) in self.triangles.iter().enumerate() {
            let lo = t[0].min(t[1]).min(t[2]);
            let hi = t[0].max(t[1]).max(t[2]);
            let (a, b) = (self.key(lo), self.key(hi));
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        self.grid.entry([x, y, z]).or_default().push(k as u32);
                    }
                }
            }
        }
    }

    fn key(&self, x: DVec3) -> [i64; 3] {
        let c = (x / self.cell).floor();
        [c.x as i64, c.y as i64, c.z as i64]
    }

    /// Triangles whose grid cells meet the box of half-size `reach` around `x`, each once, in
    /// increasing order.
    pub fn candidates(&self, x: DVec3, reach: f64, out: &mut Vec<u32>) {
        let start = out.len();
        let (a, b) = (self.key(x - DVec3::splat(reach)), self.key(x + DVec3::splat(reach)));
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for xk in a[0]..=b[0] {
                    if let Some(v) = self.grid.get(&[xk, y, z]) {
                        out.extend_from_slice(v);
                    }
                }
            }
        }
        crate::util::sort_dedup_tail(out, start);
    }

    /// The contacts of a sphere centred at `x` with the triangles `cands`, closer than
    /// `reach`: at most one per touching surface patch. The candidate closest points (one per
    /// triangle) are taken nearest first; one is kept unless it lies in the tangent plane of a
    /// contact already kept. On a flat or gently folded surface the other triangles' closest
    /// points lie on edges in that plane (they are not local minima of the distance to the
    /// union of triangles), so a sphere over a shared edge or vertex gets one contact, while
    /// the two faces of a concave corner, or a face and a step's convex edge, keep one each.
    pub fn contacts(&self, x: DVec3, reach: f64, cands: &[u32], out: &mut Vec<MeshContact>) {
        // Candidates are appended after `start`, sorted nearest first, then filtered in place.
        let start = out.len();
        for &k in cands {
            let t = &self.triangles[k as usize];
            let p = closest_point_on_triangle(x, t[0], t[1], t[2]);
            let d = (x - p).length();
            if d >= reach {
                continue;
            }
            let face_n = self.normals[k as usize];
            let normal = if d > 1e-15 {
                (x - p) / d
            } else if face_n.dot(x - t[0]) >= 0.0 {
                face_n
            } else {
                -face_n
            };
            out.push(MeshContact { point: p, normal, distance: d });
        }
        out[start..].sort_by(|a, b| a.distance.total_cmp(&b.distance));
        let tol = 1e-9 * reach;
        let mut kept = start;
        for i in start..out.len() {
            let c = out[i];
            if !out[start..kept].iter().any(|k| (c.point - k.point).dot(k.normal).abs() <= tol) {
                out[kept] = c;
                kept += 1;
            }
        }
        out.truncate(kept);
    }

    /// Drops from `cands[from..]` the triangles farther than `reach` from `x`.
    pub fn prune(&self, x: DVec3, reach: f64, cands: &mut Vec<u32>, from: usize) {
        let mut k = from;
        for i in from..cands.len() {
            let t = &self.triangles[cands[i] as usize];
            let p = closest_point_on_triangle(x, t[0], t[1], t[2]);
            if (x - p).length_squared() < reach * reach {
                cands[k] = cands[i];
                k += 1;
            }
        }
        cands.truncate(k);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat square [0, n·h]² at z = 0 made of 2n² triangles.
    pub(crate) fn floor(n: usize, h: f64) -> TriMesh {
        let side = n as f64 * h;
        TriMesh::flat_square(DVec3::new(0.5 * side, 0.5 * side, 0.0), side, n).unwrap()
    }

    #[test]
    fn one_contact_on_faces_edges_and_vertices_of_a_flat_floor() {
        let m = floor(4, 1.0);
        let mut cands = Vec::new();
        let mut out = Vec::new();
        for x in
            [DVec3::new(1.3, 1.6, 0.4), DVec3::new(1.5, 1.5, 0.4), DVec3::new(2.0, 2.0, 0.4), DVec3::new(2.0, 1.3, 0.4)]
        {
            cands.clear();
            out.clear();
            m.candidates(x, 0.5, &mut cands);
            m.contacts(x, 0.5, &cands, &mut out);
            assert_eq!(out.len(), 1, "at {x}: {out:?}");
            assert!((out[0].distance - 0.4).abs() < 1e-12 && (out[0].normal - DVec3::Z).length() < 1e-12);
        }
    }

    #[test]
    fn two_contacts_in_a_concave_corner_one_on_a_convex_edge() {
        let h = 1.0;
        let mut tris = floor(2, h).triangles;
        // A vertical wall x = 0 facing +x.
        tris.push([DVec3::new(0.0, 0.0, 0.0), DVec3::new(0.0, 2.0, 2.0), DVec3::new(0.0, 2.0, 0.0)]);
        tris.push([DVec3::new(0.0, 0.0, 0.0), DVec3::new(0.0, 0.0, 2.0), DVec3::new(0.0, 2.0, 2.0)]);
        let m = TriMesh::new(tris).unwrap();
        let (mut c, mut out) = (Vec::new(), Vec::new());
        let x = DVec3::new(0.3, 1.0, 0.3);
        m.candidates(x, 0.5, &mut c);
        m.contacts(x, 0.5, &c, &mut out);
        assert_eq!(out.len(), 2, "{out:?}");
        // Over the outer edge of the floor (y = 2, open beyond): a single edge contact.
        let x = DVec3::new(1.0, 2.2, 0.2);
        c.clear();
        out.clear();
        m.candidates(x, 0.5, &mut c);
        m.contacts(x, 0.5, &c, &mut out);
        assert_eq!(out.len(), 1, "{out:?}");
        assert!((out[0].distance - (0.2f64.hypot(0.2))).abs() < 1e-12);
    }

    #[test]
    fn stl_round_trip_ascii_and_errors() {
        let dir = std::env::temp_dir().join(format!("talus-stl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.stl");
        std::fs::write(&p, "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n").unwrap();
        let m = TriMesh::from_stl(&p, 2.0, DVec3::Z).unwrap();
        assert_eq!(m.triangles.len(), 1);
        assert_eq!(m.triangles[0][1], DVec3::new(2.0, 0.0, 1.0));
        std::fs::write(&p, "this is not an stl").unwrap();
        assert!(TriMesh::from_stl(&p, 1.0, DVec3::ZERO).unwrap_err().to_string().contains("t.stl"));
        assert!(TriMesh::from_stl(&dir.join("missing.stl"), 1.0, DVec3::ZERO)
            .unwrap_err()
            .to_string()
            .contains("cannot open"));
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[cfg(test)]
mod binary_tests {
    use super::*;

    #[test]
    fn binary_stl_is_read() {
        // 80-byte header, triangle count, then per triangle: normal, three vertices (f32 × 12)
        // and a 2-byte attribute.
        let mut b = vec![0u8; 80];
        b.extend_from_slice(&1u32.to_le_bytes());
        for v in [0.0f32, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&[0, 0]);
        let dir = std::env::temp_dir().join(format!("talus-bstl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("b.stl");
        std::fs::write(&p, &b).unwrap();
        let m = TriMesh::from_stl(&p, 0.5, DVec3::ZERO).unwrap();
        assert_eq!(m.triangles.len(), 1);
        assert_eq!(m.triangles[0][2], DVec3::new(0.0, 0.5, 0.0));
        assert_eq!(m.normals[0], DVec3::Z);
        std::fs::remove_dir_all(&dir).ok();
    }
}
