//! Where the placed particles came from, and what is wrong with a particle that starts
//! behind a wall or pressed into another: errors that name the insertion, the wall or the
//! other particle, instead of an overlap at the first force evaluation.

use talus::glam::DVec3;
use talus::{Simulation, WallShape};

use super::error::{ScenarioError, Source};

/// The particles one insertion placed: ids `first .. first + count`.
#[derive(Debug, Clone, Copy)]
pub struct Origin {
    /// Its index among the `[[insert]]` tables.
    pub insert: usize,
    pub first: u64,
    pub count: u64,
}

/// The insertions of a scenario, in the order they placed their particles.
#[derive(Debug, Default)]
pub struct Origins(pub Vec<Origin>);

impl Origins {
    /// The `[[insert]]` that placed particle `id`.
    pub fn insert_of(&self, id: u64) -> Option<usize> {
        self.0.iter().find(|o| (o.first..o.first + o.count).contains(&id)).map(|o| o.insert)
    }
}

/// What a wall is, for messages: `wall[2] (a plane)`.
fn wall_name(sim: &Simulation, w: usize) -> String {
    let kind = match &sim.walls()[w].shape {
        WallShape::Plane { .. } => "a plane",
        WallShape::Rect { .. } => "a rectangle",
        WallShape::Revolution { r0, r1, .. } if r0 == r1 => "a cylinder",
        WallShape::Revolution { .. } => "a cone",
        WallShape::Mesh(_) => "a mesh",
    };
    format!("wall[{w}] ({kind})")
}

fn at(x: DVec3) -> String {
    format!("({:.4e}, {:.4e}, {:.4e}) m", x.x, x.y, x.z)
}

/// Refuses a placed particle whose centre lies behind a wall present at the start (a plane,
/// cylinder or cone: the shapes with an inside and an outside), or that a wall presses in by
/// more than `run.max_overlap_fraction` of its radius, naming the insertion and the wall.
pub fn check_walls(src: &Source, sim: &Simulation, origins: &Origins) -> Result<(), ScenarioError> {
    let p = sim.particles();
    let limit = sim.config().max_overlap_fraction;
    for (w, wall) in sim.walls().iter().enumerate() {
        let signed = matches!(wall.shape, WallShape::Plane { .. } | WallShape::Revolution { .. });
        if !signed || !wall.present(0.0) {
            continue;
        }
        for i in 0..p.len() {
            let (x, r, id) = (p.positions()[i], p.radii()[i], p.ids()[i]);
            let d = wall.distance(x, 0.0, &[]);
            let problem = if d < 0.0 {
                format!("its centre lies {:.4e} m behind {}", -d, wall_name(sim, w))
            } else if r - d > limit * r {
                format!(
                    "{} presses into it by {:.3} of its radius (run.max_overlap_fraction = {limit})",
                    wall_name(sim, w),
                    (r - d) / r
                )
            } else {
                continue;
            };
            let path = origins.insert_of(id).map_or("insert".to_string(), |k| format!("insert[{k}]"));
            return Err(src.error(
                &format!("{path}.region"),
                format!(
                    "particle id {id} (radius {r:.4e} m) placed at {}: {problem}; keep the region clear of the wall \
                     by a particle radius",
                    at(x)
                ),
            ));
        }
    }
    Ok(())
}

/// For a particle that overlaps another too much at the start: which one, from which
/// insertion, and by how much; the error at the insertion of the first.
pub fn overlap_error(src: &Source, sim: &Simulation, origins: &Origins, id: u64) -> Option<ScenarioError> {
    let p = sim.particles();
    let i = p.ids().iter().position(|&x| x == id)?;
    let (x, r) = (p.positions()[i], p.radii()[i]);
    // The deepest overlap with another particle (the error path: a plain search will do).
    let (j, depth) = (0..p.len())
        .filter(|&j| j != i)
        .map(|j| (j, r + p.radii()[j] - (p.positions()[j] - x).length()))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    if depth <= 0.0 {
        return None;
    }
    let other = p.ids()[j];
    let name = |id: u64| origins.insert_of(id).map_or("a pour".to_string(), |k| format!("insert[{k}]"));
    let hint = if origins.insert_of(id) == origins.insert_of(other) {
        "lower the solid fraction or widen the spacing".to_string()
    } else {
        format!(
            "keep the regions of {} and {} apart (a random pack avoids the particles of earlier insertions, a \
             lattice does not)",
            name(id),
            name(other)
        )
    };
    let path = origins.insert_of(id).map_or("insert".to_string(), |k| format!("insert[{k}].region"));
    Some(src.error(
        &path,
        format!(
            "particles overlap at the start: particle id {id} of {} at {} and particle id {other} of {} overlap by \
             {:.3} of the smaller radius (run.max_overlap_fraction = {}); {hint}",
            name(id),
            at(x),
            name(other),
            depth / r.min(p.radii()[j]),
            sim.config().max_overlap_fraction
        ),
    ))
}
