//! `[[material]]`: the materials, and finding them by name.

use talus::{Material, MaterialId, Simulation};

use super::error::{ScenarioError, Source};
use super::schema::Scenario;

/// The materials' names, in the order of their ids.
pub struct Materials<'a> {
    names: Vec<&'a str>,
    src: &'a Source<'a>,
}

impl Materials<'_> {
    /// The material named `name`, or an error at `path` that lists the names defined.
    pub fn id(&self, path: &str, name: &str) -> Result<MaterialId, ScenarioError> {
        self.names.iter().position(|n| *n == name).map(|i| MaterialId(i as u32)).ok_or_else(|| {
            self.src.error(path, format!("unknown material '{name}'; defined: {}", self.names.join(", ")))
        })
    }
}

/// Adds every material to `sim`.
pub fn add<'a>(src: &'a Source<'a>, scn: &'a Scenario, sim: &mut Simulation) -> Result<Materials<'a>, ScenarioError> {
    if scn.materials.is_empty() {
        return Err(src.error("material", "at least one [[material]] is needed"));
    }
    let mut names: Vec<&str> = Vec::new();
    for (i, m) in scn.materials.iter().enumerate() {
        if m.name.trim().is_empty() {
            return Err(src.error(&format!("material[{i}].name"), "a material needs a name"));
        }
        if names.contains(&m.name.as_str()) {
            return Err(src.error(&format!("material[{i}].name"), format!("material '{}' is defined twice", m.name)));
        }
        names.push(&m.name);
        let mat = Material::new(&m.name, m.youngs_modulus, m.poisson, m.density, m.restitution, m.friction)
            .with_rolling_friction(m.rolling_friction);
        sim.add_material(mat).map_err(|e| src.engine(&format!("material[{i}]"), e))?;
    }

    Ok(Materials { names, src })
}
