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

use crate::state::{f3, Grid};

/// One triangle as the kernels read it (`Tri` of `shaders/common.wgsl`): its first vertex as
/// the grid cell `c` and the offset `o` in it (so that a sphere's position relative to it is
/// as exact as the position relative to another sphere), its edges b − a and c − a, its unit
/// face normal (nx, ny, nz).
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
    pad: u32,
}

/// Where one mesh lies in [`DeviceMeshes`] and in its own grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MeshPlace {
    /// The mesh's reference point (the centre of its bounding box; m).
    pub reference: DVec3,
    /// The edge of its hash grid's cells (m), relative to the reference point.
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

/// The mean edge length of a mesh (m).
fn mean_edge(mesh: &TriMesh) -> f64 {
    let sum: f64 =
        mesh.triangles.iter().map(|t| (t[1] - t[0]).length() + (t[2] - t[1]).length() + (t[0] - t[2]).length()).sum();
    sum / (3.0 * mesh.triangles.len() as f64)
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
    /// Adds `mesh` (in space at the device clock's zero), its triangles anchored in `grid`,
    /// with hash cells of at least the mean edge and twice `reach` (the farthest a sphere's
    /// centre acts: its radius and any reach beyond contact), so that a sphere's box of cells
    /// is at most two cells wide along each axis.
    pub fn add(&mut self, mesh: &TriMesh, grid: &Grid, reach: f64) -> MeshPlace {
        let (reference, _) = bounds_of(mesh);
        let cell = mean_edge(mesh).max(2.0 * reach).max(1e-9);
        let first = self.tris.len() as u32;
        let mut cells: HashMap<[i32; 3], Vec<u32>> = HashMap::new();
        let mut crossed = Vec::new();
        for (k, (t, n)) in mesh.triangles.iter().zip(&mesh.normals).enumerate() {
            let (c, o) = grid.split(t[0]);
            let [ab, ac] = [f3(t[1] - t[0]), f3(t[2] - t[0])];
            self.tris.push(TriG { c, nx: n.x as f32, o, ny: n.y as f32, ab, nz: n.z as f32, ac, pad: 0 });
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
        MeshPlace { reference, cell, first_bucket, mask: n_buckets as u32 - 1 }
    }

    /// Device bytes of the three arrays.
    pub fn bytes(&self) -> [u64; 3] {
        [64 * self.tris.len() as u64, 8 * self.buckets.len() as u64, 4 * self.entries.len() as u64]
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
            let xb = x - place.reference;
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
