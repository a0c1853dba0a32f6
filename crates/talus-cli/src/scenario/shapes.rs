//! `[[shape]]`: clump templates, listed, read from a CSV file or generated, each checked and
//! its mass properties computed once ([`talus::clump::ClumpTemplate`]).

use std::path::Path;

use talus::checkpoint::Provenance;
use talus::clump::{shapes, ClumpTemplate, Component};
use talus::glam::DVec3;

use super::error::{ScenarioError, Source};
use super::schema::{Scenario, ShapeDef};

/// The largest CSV file of spheres read (bytes).
const MAX_SHAPE_FILE: u64 = 16 << 20;

/// The scenario's shapes by name, in their order.
#[derive(Debug, Default)]
pub struct Shapes(pub Vec<(String, ClumpTemplate)>);

impl Shapes {
    /// The template named `name`, or an error at `field` naming the shapes there are.
    pub fn get(&self, src: &Source, field: &str, name: &str) -> Result<&ClumpTemplate, ScenarioError> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, t)| t).ok_or_else(|| {
            let known: Vec<&str> = self.0.iter().map(|(n, _)| n.as_str()).collect();
            let list = if known.is_empty() { "none is defined".to_string() } else { known.join(", ") };
            src.error(field, format!("no [[shape]] named '{name}' (shapes: {list})"))
        })
    }
}

/// Every `[[shape]]`'s template (files read from `base_dir`, each listed in `inputs`).
pub fn templates(
    src: &Source,
    scn: &Scenario,
    base_dir: &Path,
    inputs: &mut Provenance,
) -> Result<Shapes, ScenarioError> {
    let mut out = Shapes::default();
    for (k, def) in scn.shapes.iter().enumerate() {
        let p = |f: &str| format!("shape[{k}].{f}");
        if out.0.iter().any(|(n, _)| n == def.name()) {
            return Err(src.error(&p("name"), format!("a second shape named '{}'", def.name())));
        }
        let spheres = match def {
            ShapeDef::Spheres { spheres, .. } => {
                Ok(spheres.iter().map(|s| Component::new(DVec3::new(s[0], s[1], s[2]), s[3])).collect())
            }
            ShapeDef::File { path, .. } => {
                let file = base_dir.join(path);
                let bytes =
                    crate::input::read(&file, "shape file", MAX_SHAPE_FILE).map_err(|e| src.error(&p("path"), e))?;
                *inputs = std::mem::take(inputs).with(format!("the shape file {path}"), &bytes);
                spheres_csv(&String::from_utf8_lossy(&bytes)).map_err(|e| format!("{}: {e}", file.display()))
            }
            ShapeDef::Rod { spheres, radius, aspect_ratio, .. } => shapes::rod(*spheres, *radius, *aspect_ratio),
            ShapeDef::Tetrahedron { radius, edge, .. } => shapes::tetrahedron(*radius, *edge),
            ShapeDef::Cube { radius, edge, .. } => shapes::cube(*radius, *edge),
        };
        let field = |e: &str| match def {
            ShapeDef::Spheres { .. } => p("spheres"),
            ShapeDef::File { .. } => p("path"),
            // A generator's refusal starts with the parameter it refuses.
            _ => {
                let word = e.split(' ').next().unwrap_or("");
                p(if ["spheres", "radius", "aspect_ratio", "edge"].contains(&word) { word } else { "kind" })
            }
        };
        let template = spheres
            .and_then(|s: Vec<Component>| ClumpTemplate::new(&s))
            .map_err(|e| src.error(&field(&e), e.clone()))?;
        out.0.push((def.name().to_string(), template));
    }
    Ok(out)
}

/// Spheres from CSV text: `x,y,z,r` a line (m); blank lines, `#` comments and a first line
/// that is not numbers (a header) are skipped.
fn spheres_csv(text: &str) -> Result<Vec<Component>, String> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let values: Result<Vec<f64>, _> = line.split(',').map(|v| v.trim().parse::<f64>()).collect();
        match values {
            Ok(v) if v.len() == 4 => out.push(Component::new(DVec3::new(v[0], v[1], v[2]), v[3])),
            Err(_) if n == 0 => continue,
            _ => return Err(format!("line {}: write x,y,z,r (four numbers, metres)", n + 1)),
        }
    }
    if out.is_empty() {
        return Err("no spheres in the file".into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_spheres_skip_headers_and_comments() {
        let s = spheres_csv("x,y,z,r\n# a dimer\n0,0,0,1e-3\n1.5e-3, 0, 0, 1e-3 # second\n\n").unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s[1].centre.x, 1.5e-3);
        let e = spheres_csv("0,0,0,1e-3\n1,2,3\n").unwrap_err();
        assert!(e.contains("line 2"), "{e}");
    }
}
