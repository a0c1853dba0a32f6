//! Triangle-mesh walls in device memory: every mesh's triangles, each anchored at its first
//! vertex in the particles' cell grid, and a spatial hash of the cells each triangle crosses,
//! built once on the host (a mesh moves as a whole: the kernels take a position into its
//! frame at the step's time, as for any wall that moves).
//!
//! The hash (Teschner, Heidelberger, Müller, Pomeranets & Gross, "Optimized Spatial Hashing
//! for Collision Detection of Deformable Objects", VMV 2003, §4) maps a cell of the mesh's
//! grid to one of a power-of-two number of buckets, twice as many as there are occupied
//! cells, so that its size follows the surface's area, not the volume of its bounding box (a
//! dense grid of a 10⁶-triangle surface would take about 10⁹ cells). Two cells that share a
//! bucket only add candidates: every candidate's distance is computed exactly.

use std::collections::HashMap;

use bytemuck::{Pod, Zeroable};
use glam::DVec3;
use talus::wall::mesh::closest_point_on_triangle;
use talus::wall::TriMesh;

use crate::grid::Grid;
use crate::state::f3;

/// One triangle as the kernels read it (`Tri` of `shaders/common.wgsl`): its first vertex as
/// the grid cell `c` and the offset `o` in it (so that a sphere's position relative to it is
/// as exact as the position relative to another sphere), its edges b − a and c − a, its unit
/// face normal (nx, ny, nz), and |b − a| + |c − a| (the scale of its round-off).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable, Debug, Default)]
pub(crate) struct TriG {
    c: [i32; 3],
    nx: f32,
    o: [f32; 3],
    ny: f32,
    ab: [f32; 3],
    nz: f32,
    ac: [f32; 3],
    span: f32,
}

/// Where one mesh lies in [`DeviceMeshes`] and in its own grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeshPlace {
    /// The edge of its hash grid's cells (m), from its reference point (`bounds_of`).
    pub cell: f64,
    /// Its first bucket.
    pub first_bucket: u32,
    /// Its buckets less one (their count is a power of two).
    pub mask: u32,
}

/// The triangles, buckets and bucket contents of every mesh wall.
#[derive(Debug, Clone, Default)]
pub(crate) struct DeviceMeshes {
    /// Every mesh's triangles, one mesh after another.
    pub tris: Vec<TriG>,
    /// Each bucket's first entry in `entries` and its count.
    pub buckets: Vec<[u32; 2]>,
    /// The triangles of each bucket (indices into `tris`), increasing.
    pub entries: Vec<u32>,
}

/// The bucket of grid cell `k` among `mask + 1` (`cell_hash` of `common.wgsl`: the same
/// wrapping products of the cell's coordinates by three large primes, exclusive-ored).
pub(crate) fn cell_hash(k: [i32; 3]) -> u32 {
    (k[0] as u32).wrapping_mul(73_856_093)
        ^ (k[1] as u32).wrapping_mul(19_349_663)
        ^ (k[2] as u32).wrapping_mul(83_492_791)
}

/// A mesh's reference point on the device, the centre of its bounding box (so that positions
/// relative to it stay as small as the mesh), and the box's half-extent.
pub(crate) fn bounds_of(mesh: &TriMesh) -> (DVec3, DVec3) {
    let lo = mesh.triangles.iter().flatten().fold(DVec3::INFINITY, |a, v| a.min(*v));
    let hi = mesh.triangles.iter().flatten().fold(DVec3::NEG_INFINITY, |a, v| a.max(*v));
    (0.5 * (lo + hi), 0.5 * (hi - lo))
}

/// The mean edge length of triangles (m).
fn mean_edge(tris: &[([DVec3; 3], DVec3)]) -> f64 {
    let sum: f64 =
        tris.iter().map(|(t, _)| (t[1] - t[0]).length() + (t[2] - t[1]).length() + (t[0] - t[2]).length()).sum();
    sum / (3.0 * tris.len().max(1) as f64)
}

/// Pieces no edge of which is longer than this many reaches: a sphere's offset from a
/// triangle is taken from the triangle's first vertex, in f32, so its round-off is ε₃₂ times
/// their distance apart, at most about the longest edge. Halving the long triangles of an STL
/// wall (a hopper's metre-wide faces) keeps that near ε₃₂ × 16 reaches (2×10⁻⁹ m for 1 mm
/// grains) instead of ε₃₂ × a metre, a few per cent of a stiff grain's overlap.
const LONGEST_EDGE_IN_REACHES: f64 = 16.0;

/// The most pieces the cut may make of a mesh (beyond its own triangles): a surface huge
/// against its grains (a metre of mesh, micrometre grains) gets longer pieces instead.
const MOST_PIECES: f64 = 1e6;

/// The longest edge the pieces of `mesh` may have: 16 reaches, or longer where that would
/// cut it into more than [`MOST_PIECES`] (a piece halved until its longest edge is at most L
/// keeps an area of at least about L²/8).
fn longest_piece_edge(mesh: &TriMesh, reach: f64) -> f64 {
    let area: f64 = mesh.triangles.iter().map(|t| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length()).sum();
    let budget = MOST_PIECES.max(2.0 * mesh.triangles.len() as f64);
    (LONGEST_EDGE_IN_REACHES * reach).max((8.0 * area / budget).sqrt()).max(1e-9)
}

/// Triangle `t` with normal `n` in pieces of the same surface no edge of which is longer than
/// `longest`: each halved across its longest edge until none is (their orientation, and so
/// their normals, those of `t`). Pieces of one plane share edges, and a sphere over one gets
/// one contact as over any flat part of a mesh.
fn pieces(t: [DVec3; 3], n: DVec3, longest: f64, out: &mut Vec<([DVec3; 3], DVec3)>) {
    let mut todo = vec![t];
    while let Some(t) = todo.pop() {
        let edge = |k: usize| (t[(k + 1) % 3] - t[k]).length();
        let k = (0..3).max_by(|&a, &b| edge(a).total_cmp(&edge(b))).unwrap_or(0);
        if edge(k) <= longest {
            out.push((t, n));
            continue;
        }
        let (i, j, l) = (k, (k + 1) % 3, (k + 2) % 3);
        let m = 0.5 * (t[i] + t[j]);
        todo.push([m, t[j], t[l]]);
        todo.push([t[i], m, t[l]]);
    }
}

/// The cells of edge `cell` that triangle `t` (relative to the grid's origin) may cross: those
/// of its bounding box whose centre lies within half a cell's diagonal of it.
fn cells_crossed(t: &[DVec3; 3], cell: f64, out: &mut Vec<[i32; 3]>) {
    let key = |x: DVec3| (x / cell).floor().as_ivec3().to_array();
    let (lo, hi) = (key(t[0].min(t[1]).min(t[2])), key(t[0].max(t[1]).max(t[2])));
    let half_diagonal = 0.5 * 3f64.sqrt() * cell * (1.0 + 1e-9);
    for z in lo[2]..=hi[2] {
        for y in lo[1]..=hi[1] {
            for x in lo[0]..=hi[0] {
                let centre = (DVec3::new(x as f64, y as f64, z as f64) + 0.5) * cell;
                if (closest_point_on_triangle(centre, t[0], t[1], t[2]) - centre).length() <= half_diagonal {
                    out.push([x, y, z]);
                }
            }
        }
    }
}

impl DeviceMeshes {
    /// Adds `mesh` (in space at the device clock's zero), its triangles cut into pieces of at
    /// most [`LONGEST_EDGE_IN_REACHES`] × `reach` (the farthest a sphere's centre acts: its
    /// radius and any reach beyond contact; see [`longest_piece_edge`]) and anchored in `grid`, with hash cells of at least
    /// their mean edge and twice `reach`, so that a sphere's box of cells is at most two cells
    /// wide along each axis.
    pub fn add(&mut self, mesh: &TriMesh, grid: &Grid, reach: f64) -> MeshPlace {
        let (reference, _) = bounds_of(mesh);
        let mut tris = Vec::with_capacity(mesh.triangles.len());
        let longest = longest_piece_edge(mesh, reach);
        for (t, n) in mesh.triangles.iter().zip(&mesh.normals) {
            pieces(*t, *n, longest, &mut tris);
        }
        let cell = mean_edge(&tris).max(2.0 * reach).max(1e-9);
        let first = self.tris.len() as u32;
        let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        let mut crossed = Vec::new();
        for (k, (t, n)) in tris.iter().enumerate() {
            let (c, o) = grid.split(t[0]);
            let [ab, ac] = [f3(t[1] - t[0]), f3(t[2] - t[0])];
            let span = ((t[1] - t[0]).length() + (t[2] - t[0]).length()) as f32;
            self.tris.push(TriG { c, nx: n.x as f32, o, ny: n.y as f32, ab, nz: n.z as f32, ac, span });
            crossed.clear();
            cells_crossed(&t.map(|v| v - reference), cell, &mut crossed);
            for key in &crossed {
                cells.entry(*key).or_default().push(first + k as u32);
            }
        }
        let n_buckets = (2 * cells.len()).next_power_of_two().max(1);
        let mut in_bucket: Vec<Vec<u32>> = vec![Vec::new(); n_buckets];
        for (key, tris) in &cells {
            in_bucket[(cell_hash(*key) as usize) & (n_buckets - 1)].extend_from_slice(tris);
        }
        let first_bucket = self.buckets.len() as u32;
        for mut tris in in_bucket {
            tris.sort_unstable();
            tris.dedup();
            self.buckets.push([self.entries.len() as u32, tris.len() as u32]);
            self.entries.extend_from_slice(&tris);
        }
        MeshPlace { cell, first_bucket, mask: n_buckets as u32 - 1 }
    }

    /// Device bytes of the three arrays.
    pub fn bytes(&self) -> [u64; 3] {
        let bytes = |n: usize, each: usize| (n * each) as u64;
        [
            bytes(self.tris.len(), size_of::<TriG>()),
            bytes(self.buckets.len(), size_of::<[u32; 2]>()),
            bytes(self.entries.len(), size_of::<u32>()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_triangle_near_a_point_is_in_the_buckets_of_its_cells() {
        // A folded sheet of 2·24² triangles; a point's box of cells must reach every triangle
        // within `reach` of it, as the kernels look them up.
        let mut mesh = TriMesh::flat_square(DVec3::new(0.5, 0.5, 0.0), 1.0, 24).unwrap();
        mesh = TriMesh::new(
            mesh.triangles.iter().map(|t| t.map(|v| DVec3::new(v.x, v.y, 0.3 * (3.0 * v.x).sin()))).collect(),
        )
        .unwrap();
        let grid = Grid { origin: DVec3::splat(-1.0), h: DVec3::splat(0.05), dims: [60; 3] };
        let mut m = DeviceMeshes::default();
        let reach = 0.02;
        let place = m.add(&mesh, &grid, reach);
        assert!(place.cell >= 2.0 * reach);
        for k in 0..500 {
            // Points spread over the sheet's box by an additive recurrence (Roberts' R3).
            let u = (DVec3::new(0.8191725134, 0.6710436067, 0.5497004779) * k as f64).fract();
            let x = DVec3::new(1.2 * u.x - 0.1, 1.2 * u.y - 0.1, 0.8 * u.z - 0.4);
            let xb = x - bounds_of(&mesh).0;
            let (lo, hi) = ((xb - reach) / place.cell, (xb + reach) / place.cell);
            let mut found = Vec::new();
            for z in lo.z.floor() as i32..=hi.z.floor() as i32 {
                for y in lo.y.floor() as i32..=hi.y.floor() as i32 {
                    for xk in lo.x.floor() as i32..=hi.x.floor() as i32 {
                        let [s, n] = m.buckets[(place.first_bucket + (cell_hash([xk, y, z]) & place.mask)) as usize];
                        found.extend_from_slice(&m.entries[s as usize..(s + n) as usize]);
                    }
                }
            }
            for (k, t) in mesh.triangles.iter().enumerate() {
                if (closest_point_on_triangle(x, t[0], t[1], t[2]) - x).length() < reach {
                    assert!(found.contains(&(k as u32)), "triangle {k} near {x} not in its cells' buckets");
                }
            }
        }
        // Buckets follow the surface: a few per triangle, not the bounding box's volume.
        assert!(m.buckets.len() <= 8 * mesh.triangles.len(), "{} buckets", m.buckets.len());
    }

    #[test]
    fn a_long_triangle_is_cut_into_pieces_of_the_same_surface() {
        let t = [DVec3::ZERO, DVec3::new(1.0, 0.1, 0.3), DVec3::new(0.2, 0.9, -0.4)];
        let n = (t[1] - t[0]).cross(t[2] - t[0]);
        let area = |t: &[DVec3; 3]| 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length();
        let mut out = Vec::new();
        pieces(t, n.normalize(), 0.05, &mut out);
        assert!(out.len() > 400, "{} pieces", out.len());
        let total: f64 = out.iter().map(|(p, _)| area(p)).sum();
        assert!((total / area(&t) - 1.0).abs() < 1e-12, "area {total} against {}", area(&t));
        for (p, pn) in &out {
            assert!((0..3).all(|k| (p[(k + 1) % 3] - p[k]).length() <= 0.05));
            // Each piece turns the same way as the whole, in its plane.
            let own = (p[1] - p[0]).cross(p[2] - p[0]);
            assert!(own.normalize().dot(n.normalize()) > 1.0 - 1e-9 && *pn == n.normalize());
            assert!(p.iter().all(|v| (*v - t[0]).dot(n).abs() < 1e-12));
        }
    }

    #[test]
    fn a_mesh_huge_against_its_grains_is_cut_into_at_most_a_million_pieces() {
        let plate = TriMesh::flat_square(DVec3::ZERO, 1.0, 1).unwrap();
        let grid = Grid { origin: DVec3::splat(-1.0), h: DVec3::splat(1e-2), dims: [200; 3] };
        let mut m = DeviceMeshes::default();
        // 1 µm grains would ask for pieces of 16 µm: 10¹⁰ of them.
        m.add(&plate, &grid, 1e-6);
        assert!((1e5..=MOST_PIECES).contains(&(m.tris.len() as f64)), "{} pieces", m.tris.len());
    }

    #[test]
    fn a_floor_of_a_million_triangles_takes_under_100_bytes_a_triangle() {
        // The GPU test's floor (0.28 mm triangles under 1 mm spheres): 64 B of triangle, the
        // rest hash.
        let n = 708;
        let mesh = TriMesh::flat_square(DVec3::ZERO, 0.2, n).unwrap();
        let grid = Grid { origin: DVec3::splat(-0.11), h: DVec3::splat(2.2e-3), dims: [100; 3] };
        let mut m = DeviceMeshes::default();
        m.add(&mesh, &grid, 1e-3);
        let bytes: u64 = m.bytes().iter().sum();
        let per = bytes as f64 / mesh.triangles.len() as f64;
        eprintln!("{} triangles: {bytes} bytes, {per:.1} B per triangle", mesh.triangles.len());
        assert!(per < 100.0, "{per} B per triangle");
    }
}
