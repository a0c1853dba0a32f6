//! `[[wall]]` and `[[outlet]]`: the walls with their motions, and the outlets.

use std::path::Path;

use talus::checkpoint::Provenance;
use talus::{Simulation, Wall};

use super::error::{ScenarioError, Source};
use super::finite3;
use super::materials::Materials;
use super::schema::{Scenario, WallDef};

/// Adds every wall (mesh files read from `base_dir`, each listed in `inputs`) and every outlet
/// to `sim`.
pub fn add(
    src: &Source,
    scn: &Scenario,
    base_dir: &Path,
    materials: &Materials,
    sim: &mut Simulation,
    inputs: &mut Provenance,
) -> Result<(), ScenarioError> {
    for (k, w) in scn.walls.iter().enumerate() {
        let path = format!("wall[{k}]");
        let p = |f: &str| format!("{path}.{f}");
        let (m, rigid, motion, until, belt) = match w {
            WallDef::Plane { material, rigid, motion, until, surface_velocity, .. }
            | WallDef::Rect { material, rigid, motion, until, surface_velocity, .. }
            | WallDef::Cylinder { material, rigid, motion, until, surface_velocity, .. }
            | WallDef::Cone { material, rigid, motion, until, surface_velocity, .. }
            | WallDef::Mesh { material, rigid, motion, until, surface_velocity, .. } => {
                (material, *rigid, motion, *until, *surface_velocity)
            }
        };
        let mid = materials.id(&p("material"), m)?;
        let mut wall = match w {
            WallDef::Plane { point, normal, .. } => {
                Wall::plane(finite3(src, &p("point"), *point)?, finite3(src, &p("normal"), *normal)?, mid)
            }
            WallDef::Rect { center, normal, u, half_size, .. } => Wall::rect(
                finite3(src, &p("center"), *center)?,
                finite3(src, &p("normal"), *normal)?,
                finite3(src, &p("u"), *u)?,
                *half_size,
                mid,
            ),
            WallDef::Cylinder { axis_point, axis, radius, height, inside, .. } => Wall::cylinder(
                finite3(src, &p("axis_point"), *axis_point)?,
                finite3(src, &p("axis"), *axis)?,
                *radius,
                height.unwrap_or([f64::NEG_INFINITY, f64::INFINITY]),
                *inside,
                mid,
            ),
            WallDef::Cone { axis_point, axis, radius, height, inside, .. } => Wall::cone(
                finite3(src, &p("axis_point"), *axis_point)?,
                finite3(src, &p("axis"), *axis)?,
                *radius,
                *height,
                *inside,
                mid,
            ),
            WallDef::Mesh { file: mesh_file, scale, offset, .. } => {
                if !(scale.is_finite() && *scale > 0.0) {
                    return Err(src.error(&p("scale"), format!("{scale} is invalid: must be > 0")));
                }
                let offset = finite3(src, &p("offset"), offset.unwrap_or([0.0; 3]))?;
                let path = base_dir.join(mesh_file);
                let bytes = crate::input::read(&path, "mesh file", talus::wall::mesh::MAX_STL_BYTES)
                    .map_err(|e| src.error(&p("file"), e))?;
                *inputs = std::mem::take(inputs).with(format!("the mesh file {mesh_file}"), &bytes);
                let mesh = talus::wall::TriMesh::from_stl_bytes(&bytes, &path.display().to_string(), *scale, offset)
                    .map_err(|e| src.error(&p("file"), e.to_string()))?;
                Ok(Wall::mesh(mesh, mid))
            }
        }
        .map_err(|e| src.engine(&path, e))?;
        wall.rigid = rigid;
        if let Some(v) = belt {
            let v = finite3(src, &p("surface_velocity"), v)?;
            wall = wall.with_conveyor(v).map_err(|e| src.engine(&p("surface_velocity"), e))?;
        }
        if let Some(t) = until {
            if t <= 0.0 {
                return Err(src.error(
                    &p("until"),
                    format!("{t} is invalid: a wall removed at t <= 0 never exists (leave the wall out)"),
                ));
            }
            wall = wall.until(t).map_err(|e| src.engine(&path, e))?;
        }
        if let Some(mo) = motion {
            let v = |f: &str, a: Option<[f64; 3]>| finite3(src, &format!("{path}.motion.{f}"), a.unwrap_or([0.0; 3]));
            let wm = talus::wall::WallMotion {
                velocity: v("velocity", mo.velocity)?,
                angular_velocity: v("angular_velocity", mo.angular_velocity)?,
                center: v("center", mo.center)?,
                amplitude: mo.amplitude.unwrap_or(0.0),
                frequency: mo.frequency.unwrap_or(0.0),
                direction: v("direction", mo.direction)?,
            };
            wall = wall.with_motion(wm).map_err(|e| src.engine(&format!("{path}.motion"), e))?;
        }
        sim.add_wall(wall).map_err(|e| src.engine(&path, e))?;
    }
    for (k, o) in scn.outlets.iter().enumerate() {
        let path = format!("outlet[{k}].region");
        sim.add_outlet(o.region.region())
            .map_err(|_| src.error(&path, "the region must be finite with max > min along every axis"))?;
    }

    Ok(())
}
