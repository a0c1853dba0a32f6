//! Reads back the VTK frames that [`crate::output`] writes (raw appended binary, UInt64
//! headers), so that `talus render` can analyse any finished run. Only that layout is
//! understood; other VTK files are refused with a message.

use std::collections::HashMap;
use std::path::Path;

use anyhow::{bail, Context, Result};

/// One data array: its components and values (every numeric type widened to f64; ids up to
/// 2⁵³ are exact).
#[derive(Debug, Clone)]
pub struct Field {
    /// Components per tuple.
    pub components: usize,
    /// Values, tuple after tuple.
    pub values: Vec<f64>,
}

/// A frame: points and the named arrays (point and cell data together).
#[derive(Debug, Clone, Default)]
pub struct Frame {
    /// Point coordinates.
    pub points: Vec<[f64; 3]>,
    /// Arrays by name.
    pub fields: HashMap<String, Field>,
}

impl Frame {
    /// A scalar array, or an error naming the file and the array.
    pub fn scalar(&self, name: &str, file: &Path) -> Result<&[f64]> {
        match self.fields.get(name) {
            Some(f) if f.components == 1 => Ok(&f.values),
            _ => bail!("{}: no scalar array `{name}`", file.display()),
        }
    }

    /// A 3-vector array.
    pub fn vector(&self, name: &str, file: &Path) -> Result<Vec<[f64; 3]>> {
        match self.fields.get(name) {
            Some(f) if f.components == 3 => Ok(f.values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()),
            _ => bail!("{}: no 3-component array `{name}`", file.display()),
        }
    }
}

/// Joins the pieces a `.pvtu` lists (files beside it).
fn read_parallel(path: &Path) -> Result<Frame> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut whole = Frame::default();
    for (k, tag) in text.split("<Piece ").skip(1).enumerate() {
        let source = attr(&format!(" {tag}"), "Source")
            .with_context(|| format!("{}: piece {k} has no Source", path.display()))?
            .to_string();
        let piece = read(&dir.join(&source))?;
        whole.points.extend_from_slice(&piece.points);
        for (name, f) in piece.fields {
            let entry =
                whole.fields.entry(name.clone()).or_insert(Field { components: f.components, values: Vec::new() });
            if entry.components != f.components {
                bail!(
                    "{}: array `{name}` has {} components in {source}, {} before",
                    path.display(),
                    f.components,
                    entry.components
                );
            }
            entry.values.extend_from_slice(&f.values);
        }
    }
    Ok(whole)
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    Some(&tag[at..at + tag[at..].find('"')?])
}

/// Reads a `.vtu` written by Talus, or a `.pvtu` of a distributed run (its pieces joined in
/// piece order).
pub fn read(path: &Path) -> Result<Frame> {
    if path.extension().is_some_and(|e| e == "pvtu") {
        return read_parallel(path);
    }
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let marker = b"<AppendedData encoding=\"raw\">";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .with_context(|| format!("{}: not a VTK file with raw appended data", path.display()))?;
    let header =
        std::str::from_utf8(&bytes[..at]).with_context(|| format!("{}: header is not text", path.display()))?;
    let underscore = bytes[at..].iter().position(|&b| b == b'_').map(|k| at + k + 1);
    let data = &bytes[underscore.with_context(|| format!("{}: appended data has no start mark", path.display()))?..];
    let mut frame = Frame::default();
    for tag in header.split('<').filter(|t| t.starts_with("DataArray ")) {
        let (Some(ty), Some(name), Some(off)) = (attr(tag, "type"), attr(tag, "Name"), attr(tag, "offset")) else {
            bail!("{}: a DataArray lacks type, Name or offset", path.display());
        };
        let comps: usize = attr(tag, "NumberOfComponents").unwrap_or("1").parse().unwrap_or(1);
        let off: usize = off.parse().with_context(|| format!("{}: bad offset of `{name}`", path.display()))?;
        let len_bytes =
            data.get(off..off + 8).with_context(|| format!("{}: `{name}` lies past the end", path.display()))?;
        let len = u64::from_le_bytes(len_bytes.try_into().expect("8 bytes")) as usize;
        let raw =
            data.get(off + 8..off + 8 + len).with_context(|| format!("{}: `{name}` is truncated", path.display()))?;
        let values: Vec<f64> = match ty {
            "Float64" => raw.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect(),
            "Int64" => raw.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().unwrap()) as f64).collect(),
            "UInt64" => raw.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap()) as f64).collect(),
            "Int32" => raw.chunks_exact(4).map(|c| i32::from_le_bytes(c.try_into().unwrap()) as f64).collect(),
            "UInt8" => raw.iter().map(|&b| b as f64).collect(),
            other => bail!("{}: array `{name}` has type {other}, which Talus does not write", path.display()),
        };
        if name == "Points" {
            frame.points = values.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        } else {
            frame.fields.insert(name.to_string(), Field { components: comps, values });
        }
    }
    Ok(frame)
}

#[cfg(test)]
mod tests {
    use super::*;
    use talus::glam::DVec3;
    use talus::{Material, ParticleSpec, SimConfig, Simulation};

    #[test]
    fn reads_back_what_output_writes() {
        let mut sim = Simulation::new(SimConfig::new(1e-6)).unwrap();
        let m = sim.add_material(Material::new("g", 1e7, 0.3, 2500.0, 0.5, 0.5)).unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(0.0, 0.0, 0.0), 1e-3, m).velocity(DVec3::new(1.0, 2.0, 3.0)))
            .unwrap();
        sim.add_particle(ParticleSpec::new(DVec3::new(1.9e-3, 0.0, 0.0), 1e-3, m)).unwrap();
        sim.setup().unwrap();
        let dir = tempfile::tempdir().unwrap();
        let (pf, cf) = (dir.path().join("p.vtu"), dir.path().join("c.vtu"));
        std::fs::write(&pf, crate::output::particles_vtu(&sim)).unwrap();
        std::fs::write(&cf, crate::output::contacts_vtu(&sim)).unwrap();
        let p = read(&pf).unwrap();
        assert_eq!(p.points.len(), 2);
        assert_eq!(p.points[1], [1.9e-3, 0.0, 0.0]);
        assert_eq!(p.scalar("radius", &pf).unwrap(), &[1e-3, 1e-3]);
        assert_eq!(p.vector("velocity", &pf).unwrap()[0], [1.0, 2.0, 3.0]);
        let c = read(&cf).unwrap();
        assert_eq!(c.scalar("a", &cf).unwrap().len(), 1);
        assert_eq!(c.scalar("b", &cf).unwrap()[0], 1.0 - c.scalar("a", &cf).unwrap()[0]);
        assert!(c.scalar("normal_force", &cf).unwrap()[0] > 0.0);
    }
}
