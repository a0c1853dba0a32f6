//! Scenario files: TOML, every field documented in `docs/scenario.md`, SI units.
//!
//! Loading happens in two passes. Serde with `deny_unknown_fields` catches misspelt keys,
//! wrong types and missing fields (toml's errors carry the byte span); then every value is
//! checked for physical sense, and an error is reported at the line of the offending field,
//! found through `toml_edit`'s spans.

use std::fmt;

use serde::Deserialize;
use talus::contact::{CohesionModel, RollingModel};
use talus::glam::DVec3;
use talus::insert::{self, PackTarget, Pour, Region, SizeDistribution};
use talus::{
    ContactLaw, Damping, Material, MaterialId, NormalModel, PairOverride, ParticleSpec, SimConfig, Simulation,
    TalusError, TangentialModel, Wall,
};

/// The scenario built into the binary, run by `talus run` without a file.
pub const DEFAULT_SCENARIO: &str = include_str!("../../../scenarios/default.toml");

/// An error in a scenario file, located at a line where possible.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// The file.
    pub file: String,
    /// 1-based line and column, when known.
    pub location: Option<(usize, usize)>,
    /// Dotted path of the field, e.g. `material[0].poisson`, when known.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
    /// The source line, for display.
    pub source_line: Option<String>,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some((l, c)) = self.location {
            write!(f, ":{l}:{c}")?;
        }
        write!(f, ": ")?;
        if let Some(field) = &self.field {
            write!(f, "field `{field}`: ")?;
        }
        write!(f, "{}", self.message)?;
        if let (Some(src), Some((l, c))) = (&self.source_line, self.location) {
            write!(f, "\n  {l:>4} | {src}\n       | {}^", " ".repeat(c.saturating_sub(1)))?;
        }
        Ok(())
    }
}

impl std::error::Error for ScenarioError {}

/// 1-based line and column of byte offset `at` in `text`.
fn line_col(text: &str, at: usize) -> (usize, usize) {
    let at = at.min(text.len());
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(at, |nl| at - nl - 1) + 1;
    (line, col)
}

/// Byte offset of the key `name` written as `name =` in the table that starts at `span` of
/// `text` (up to the next table header).
fn find_key(text: &str, span: std::ops::Range<usize>, name: &str) -> Option<usize> {
    let end = span.end.min(text.len());
    let stop = text[end..].find("\n[").map_or(text.len(), |i| end + i);
    let region = text.get(span.start..stop)?;
    let mut from = 0;
    while let Some(i) = region[from..].find(name) {
        let k = from + i;
        let before_ok = k == 0 || !region.as_bytes()[k - 1].is_ascii_alphanumeric() && region.as_bytes()[k - 1] != b'_';
        let after = region[k + name.len()..].trim_start();
        if before_ok && after.starts_with('=') {
            return Some(span.start + k);
        }
        from = k + name.len();
    }
    None
}

fn source_line(text: &str, line: usize) -> Option<String> {
    text.lines().nth(line - 1).map(str::to_string)
}

/// Finds the span of a dotted path such as `insert[1].radius.min` in the document: the
/// deepest key that exists along the path.
fn find_span(text: &str, path: &str) -> Option<std::ops::Range<usize>> {
    use toml_edit::{Item, Value};
    let doc = toml_edit::Document::parse(text).ok()?;
    let mut table_like: Option<&dyn toml_edit::TableLike> = doc.as_item().as_table_like();
    let mut best = None;
    for part in path.split('.') {
        let (key, index) = match part.find('[') {
            Some(b) => (&part[..b], part[b + 1..part.len().saturating_sub(1)].parse::<usize>().ok()),
            None => (part, None),
        };
        let Some((k, item)) = table_like.and_then(|t| t.get_key_value(key)) else {
            return best;
        };
        best = k.span().or(best);
        table_like = match (index, item) {
            (Some(i), Item::ArrayOfTables(a)) => match a.get(i) {
                Some(t) => {
                    best = t.span().or(best);
                    Some(t as &dyn toml_edit::TableLike)
                }
                None => return best,
            },
            (Some(i), Item::Value(Value::Array(a))) => {
                a.get(i).and_then(|v| v.as_inline_table()).map(|t| t as &dyn toml_edit::TableLike)
            }
            (_, item) => item.as_table_like(),
        };
    }
    best
}

/// Context for turning problems into located errors.
pub struct Source<'a> {
    /// File name as shown to the user.
    pub file: &'a str,
    /// Its text.
    pub text: &'a str,
}

impl Source<'_> {
    /// An error at the field `path`.
    pub fn error(&self, path: &str, message: impl Into<String>) -> ScenarioError {
        let location = find_span(self.text, path).map(|s| line_col(self.text, s.start));
        ScenarioError {
            file: self.file.to_string(),
            location,
            field: Some(path.to_string()),
            message: message.into(),
            source_line: location.and_then(|(l, _)| source_line(self.text, l)),
        }
    }

    /// Turns an engine error about the object at `prefix` into a located error.
    fn engine(&self, prefix: &str, e: TalusError) -> ScenarioError {
        match e {
            TalusError::InvalidParameter { field, value, problem, .. } => {
                self.error(&format!("{prefix}.{field}"), format!("{value} is invalid: {problem}"))
            }
            other => self.error(prefix, other.to_string()),
        }
    }
}

// ---------------------------------------------------------------------------------------
// The file format.

/// A scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Free text shown in summaries.
    #[serde(default)]
    pub title: Option<String>,
    /// Seed of every random choice (insertion).
    #[serde(default)]
    pub seed: u64,
    /// The simulated box.
    pub domain: DomainDef,
    /// Materials.
    #[serde(rename = "material")]
    pub materials: Vec<MaterialDef>,
    /// The default contact law and per-pair laws.
    #[serde(default)]
    pub contact: ContactDef,
    /// Walls.
    #[serde(default, rename = "wall")]
    pub walls: Vec<WallDef>,
    /// Insertion commands, applied in order.
    #[serde(default, rename = "insert")]
    pub inserts: Vec<InsertDef>,
    /// Time stepping.
    pub run: RunDef,
    /// Outlets.
    #[serde(default, rename = "outlet")]
    pub outlets: Vec<OutletDef>,
    /// Outputs.
    #[serde(default)]
    pub output: OutputDef,
    /// Settings of the GPU backend (`docs/gpu.md`).
    #[serde(default)]
    pub gpu: GpuDef,
    /// Analyses and pictures made at the end of the run (`docs/analysis.md`).
    #[serde(default)]
    pub analysis: Option<crate::report::AnalysisDef>,
    /// A sweep: each variant is the scenario with some fields replaced, run in its own folder.
    #[serde(default, rename = "variant")]
    #[allow(dead_code)]
    pub variants: Vec<crate::report::VariantDef>,
}

/// `[domain]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DomainDef {
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
    /// Periodic along x, y, z.
    #[serde(default)]
    pub periodic: [bool; 3],
}

/// `[[material]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialDef {
    /// Name, referred to by walls, insertions and pairs.
    pub name: String,
    /// Young's modulus (Pa).
    pub youngs_modulus: f64,
    /// Poisson ratio.
    pub poisson: f64,
    /// Density (kg/m³).
    pub density: f64,
    /// Coefficient of restitution.
    pub restitution: f64,
    /// Sliding friction coefficient.
    pub friction: f64,
    /// Rolling friction coefficient μ_r (default 0).
    #[serde(default)]
    pub rolling_friction: f64,
}

/// Normal law names.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum NormalKind {
    /// Hertz.
    Hertz,
    /// Linear spring.
    Linear,
}

/// Tangential law names.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum TangentialKind {
    /// Mindlin spring.
    Mindlin,
    /// Linear spring.
    Linear,
    /// No tangential force.
    None,
}

/// Rolling resistance names.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum RollingKind {
    /// None.
    #[default]
    None,
    /// Constant directional torque.
    ConstantTorque,
    /// Elastic–plastic spring–dashpot.
    Epsd,
}

/// Cohesion names.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum CohesionKind {
    /// None.
    #[default]
    None,
    /// Simplified JKR.
    Sjkr,
    /// JKR.
    Jkr,
    /// DMT.
    Dmt,
    /// Capillary bridge.
    Capillary,
}

/// A damping choice: `"restitution"`, `"none"`, or a number γ (1/s, force m*γv).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(untagged, expecting = "\"restitution\", \"none\", or a damping rate in 1/s")]
pub enum DampingDef {
    /// By name.
    Named(DampingName),
    /// Per unit effective mass (1/s).
    PerMass(f64),
}

/// Damping names.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum DampingName {
    /// From the restitution.
    Restitution,
    /// None.
    None,
}

/// `[contact]`: the default law.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactDef {
    /// Normal law.
    #[serde(default = "default_normal")]
    pub normal: NormalKind,
    /// kₙ for the linear law (N/m).
    #[serde(default)]
    pub normal_stiffness: Option<f64>,
    /// Normal damping.
    #[serde(default = "default_damping")]
    pub normal_damping: DampingDef,
    /// Tangential law.
    #[serde(default = "default_tangential")]
    pub tangential: TangentialKind,
    /// kₜ for the linear tangential law (N/m).
    #[serde(default)]
    pub tangential_stiffness: Option<f64>,
    /// Tangential damping.
    #[serde(default = "default_damping")]
    pub tangential_damping: DampingDef,
    /// Clip attractive normal forces.
    #[serde(default)]
    pub clip_attractive: bool,
    /// Rolling resistance model.
    #[serde(default)]
    pub rolling: RollingKind,
    /// EPSD rolling damping ratio η_r (default 0.3).
    #[serde(default)]
    pub rolling_damping: Option<f64>,
    /// Twisting resistance (Marshall 2009).
    #[serde(default)]
    pub twisting: bool,
    /// Cohesion model.
    #[serde(default)]
    pub cohesion: CohesionKind,
    /// SJKR cohesion energy density (J/m³).
    #[serde(default)]
    pub cohesion_energy_density: Option<f64>,
    /// JKR / DMT work of adhesion (J/m²).
    #[serde(default)]
    pub work_of_adhesion: Option<f64>,
    /// Capillary surface tension (N/m).
    #[serde(default)]
    pub surface_tension: Option<f64>,
    /// Capillary contact angle (degrees).
    #[serde(default)]
    pub contact_angle_deg: Option<f64>,
    /// Capillary liquid volume per bridge (m³).
    #[serde(default)]
    pub liquid_volume: Option<f64>,
    /// Per-pair overrides.
    #[serde(default, rename = "pair")]
    pub pairs: Vec<PairDef>,
}

impl Default for ContactDef {
    fn default() -> Self {
        ContactDef {
            normal: default_normal(),
            normal_stiffness: None,
            normal_damping: default_damping(),
            tangential: default_tangential(),
            tangential_stiffness: None,
            tangential_damping: default_damping(),
            clip_attractive: false,
            rolling: RollingKind::None,
            rolling_damping: None,
            twisting: false,
            cohesion: CohesionKind::None,
            cohesion_energy_density: None,
            work_of_adhesion: None,
            surface_tension: None,
            contact_angle_deg: None,
            liquid_volume: None,
            pairs: Vec::new(),
        }
    }
}

fn default_normal() -> NormalKind {
    NormalKind::Hertz
}
fn default_tangential() -> TangentialKind {
    TangentialKind::Mindlin
}
fn default_damping() -> DampingDef {
    DampingDef::Named(DampingName::Restitution)
}

/// `[[contact.pair]]`: values for one material pair.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairDef {
    /// The two material names.
    pub materials: [String; 2],
    /// Restitution of the pair.
    #[serde(default)]
    pub restitution: Option<f64>,
    /// Friction of the pair.
    #[serde(default)]
    pub friction: Option<f64>,
    /// Rolling friction of the pair.
    #[serde(default)]
    pub rolling_friction: Option<f64>,
    /// Rolling model of the pair.
    #[serde(default)]
    pub rolling: Option<RollingKind>,
    /// EPSD damping ratio.
    #[serde(default)]
    pub rolling_damping: Option<f64>,
    /// Twisting resistance.
    #[serde(default)]
    pub twisting: Option<bool>,
    /// Cohesion model of the pair.
    #[serde(default)]
    pub cohesion: Option<CohesionKind>,
    /// SJKR cohesion energy density (J/m³).
    #[serde(default)]
    pub cohesion_energy_density: Option<f64>,
    /// Work of adhesion (J/m²).
    #[serde(default)]
    pub work_of_adhesion: Option<f64>,
    /// Surface tension (N/m).
    #[serde(default)]
    pub surface_tension: Option<f64>,
    /// Contact angle (degrees).
    #[serde(default)]
    pub contact_angle_deg: Option<f64>,
    /// Liquid volume per bridge (m³).
    #[serde(default)]
    pub liquid_volume: Option<f64>,
    /// Normal law of the pair (the other law fields then default as in `[contact]`).
    #[serde(default)]
    pub normal: Option<NormalKind>,
    /// kₙ (N/m).
    #[serde(default)]
    pub normal_stiffness: Option<f64>,
    /// Normal damping.
    #[serde(default)]
    pub normal_damping: Option<DampingDef>,
    /// Tangential law.
    #[serde(default)]
    pub tangential: Option<TangentialKind>,
    /// kₜ (N/m).
    #[serde(default)]
    pub tangential_stiffness: Option<f64>,
    /// Tangential damping.
    #[serde(default)]
    pub tangential_damping: Option<DampingDef>,
    /// Clip attractive normal forces.
    #[serde(default)]
    pub clip_attractive: Option<bool>,
}

/// `[[wall]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum WallDef {
    /// An infinite plane.
    Plane {
        /// A point on it (m).
        point: [f64; 3],
        /// Normal towards the particles.
        normal: [f64; 3],
        /// Material name.
        material: String,
        /// Rigid wall.
        #[serde(default)]
        rigid: bool,
        /// Motion.
        #[serde(default)]
        motion: Option<MotionDef>,
        /// Time (s) at which the wall is removed (a gate or orifice opening).
        #[serde(default)]
        until: Option<f64>,
    },
    /// A rectangle.
    Rect {
        /// Centre (m).
        center: [f64; 3],
        /// Normal.
        normal: [f64; 3],
        /// In-plane axis.
        u: [f64; 3],
        /// Half-lengths along u and normal × u (m).
        half_size: [f64; 2],
        /// Material name.
        material: String,
        /// Rigid wall.
        #[serde(default)]
        rigid: bool,
        /// Motion.
        #[serde(default)]
        motion: Option<MotionDef>,
        /// Time (s) at which the wall is removed (a gate or orifice opening).
        #[serde(default)]
        until: Option<f64>,
    },
    /// A cylinder.
    Cylinder {
        /// A point on the axis (m).
        axis_point: [f64; 3],
        /// Axis direction.
        axis: [f64; 3],
        /// Radius (m).
        radius: f64,
        /// Axial extent [h0, h1] from `axis_point` (m); infinite when absent.
        #[serde(default)]
        height: Option<[f64; 2]>,
        /// Particles inside (default true).
        #[serde(default = "yes")]
        inside: bool,
        /// Material name.
        material: String,
        /// Rigid wall.
        #[serde(default)]
        rigid: bool,
        /// Motion.
        #[serde(default)]
        motion: Option<MotionDef>,
        /// Time (s) at which the wall is removed (a gate or orifice opening).
        #[serde(default)]
        until: Option<f64>,
    },
    /// A cone section.
    Cone {
        /// A point on the axis (m).
        axis_point: [f64; 3],
        /// Axis direction.
        axis: [f64; 3],
        /// Radii at the two ends (m).
        radius: [f64; 2],
        /// Axial coordinates of the two ends (m).
        height: [f64; 2],
        /// Particles inside (default true).
        #[serde(default = "yes")]
        inside: bool,
        /// Material name.
        material: String,
        /// Rigid wall.
        #[serde(default)]
        rigid: bool,
        /// Motion.
        #[serde(default)]
        motion: Option<MotionDef>,
        /// Time (s) at which the wall is removed (a gate or orifice opening).
        #[serde(default)]
        until: Option<f64>,
    },
    /// A triangle mesh from an STL file.
    Mesh {
        /// STL file, relative to the scenario file.
        file: String,
        /// Factor applied to the file's coordinates (e.g. 0.001 for millimetres).
        #[serde(default = "one")]
        scale: f64,
        /// Offset added after scaling (m).
        #[serde(default)]
        offset: Option<[f64; 3]>,
        /// Material name.
        material: String,
        /// Rigid wall.
        #[serde(default)]
        rigid: bool,
        /// Motion.
        #[serde(default)]
        motion: Option<MotionDef>,
        /// Time (s) at which the wall is removed (a gate or orifice opening).
        #[serde(default)]
        until: Option<f64>,
    },
}

fn one() -> f64 {
    1.0
}

/// `motion = { ... }` of a wall.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionDef {
    /// Translation velocity (m/s).
    #[serde(default)]
    pub velocity: Option<[f64; 3]>,
    /// Angular velocity (rad/s), about `center`.
    #[serde(default)]
    pub angular_velocity: Option<[f64; 3]>,
    /// Centre of rotation (m).
    #[serde(default)]
    pub center: Option<[f64; 3]>,
    /// Vibration amplitude (m).
    #[serde(default)]
    pub amplitude: Option<f64>,
    /// Vibration frequency (Hz).
    #[serde(default)]
    pub frequency: Option<f64>,
    /// Vibration direction.
    #[serde(default)]
    pub direction: Option<[f64; 3]>,
}

/// `[[outlet]]`: a region that removes particles.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutletDef {
    /// The region.
    pub region: RegionDef,
}

/// An axis-aligned box, `{ min = [...], max = [...] }`.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionDef {
    /// Lower corner (m).
    pub min: [f64; 3],
    /// Upper corner (m).
    pub max: [f64; 3],
}

impl RegionDef {
    fn region(&self) -> Region {
        Region { min: DVec3::from_array(self.min), max: DVec3::from_array(self.max) }
    }
}

/// A radius: a number (m) or a distribution table.
#[derive(Debug, Clone)]
pub enum RadiusDef {
    /// One radius (m).
    Value(f64),
    /// A distribution.
    Dist(DistDef),
}

impl<'de> Deserialize<'de> for RadiusDef {
    /// A number, or a table deserialised as [`DistDef`] so that its own errors (a misspelt
    /// field inside the table) reach the user instead of a vague "no variant matched".
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = RadiusDef;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a radius in metres, or a table such as { dist = \"uniform\", min = 1e-3, max = 2e-3 }")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<RadiusDef, E> {
                Ok(RadiusDef::Value(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<RadiusDef, E> {
                Ok(RadiusDef::Value(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<RadiusDef, E> {
                Ok(RadiusDef::Value(v as f64))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<RadiusDef, A::Error> {
                DistDef::deserialize(serde::de::value::MapAccessDeserializer::new(map)).map(RadiusDef::Dist)
            }
        }
        d.deserialize_any(V)
    }
}

/// Radius distributions, `{ dist = "...", ... }`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "dist", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DistDef {
    /// Uniform in [min, max].
    Uniform {
        /// m.
        min: f64,
        /// m.
        max: f64,
    },
    /// Truncated normal.
    Normal {
        /// m.
        mean: f64,
        /// m.
        std: f64,
        /// m, default mean − 3 std (at least mean/100).
        min: Option<f64>,
        /// m, default mean + 3 std.
        max: Option<f64>,
    },
    /// Truncated log-normal.
    Lognormal {
        /// m.
        median: f64,
        /// Standard deviation of ln r.
        sigma: f64,
        /// m, default median·e^(−3σ).
        min: Option<f64>,
        /// m, default median·e^(3σ).
        max: Option<f64>,
    },
    /// A discrete mixture.
    Discrete {
        /// Radii (m).
        values: Vec<f64>,
        /// Fractions summing to 1.
        fractions: Vec<f64>,
        /// `"number"` (default) or `"mass"` fractions.
        #[serde(default)]
        by: FractionBasis,
    },
}

/// What discrete fractions count.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum FractionBasis {
    /// Number fractions.
    #[default]
    Number,
    /// Mass fractions.
    Mass,
}

impl RadiusDef {
    fn distribution(&self) -> SizeDistribution {
        match self {
            RadiusDef::Value(r) => SizeDistribution::Constant(*r),
            RadiusDef::Dist(DistDef::Uniform { min, max }) => SizeDistribution::Uniform { min: *min, max: *max },
            RadiusDef::Dist(DistDef::Normal { mean, std, min, max }) => SizeDistribution::Normal {
                mean: *mean,
                std: *std,
                min: min.unwrap_or((mean - 3.0 * std).max(0.01 * mean)),
                max: max.unwrap_or(mean + 3.0 * std),
            },
            RadiusDef::Dist(DistDef::Lognormal { median, sigma, min, max }) => SizeDistribution::LogNormal {
                median: *median,
                sigma: *sigma,
                min: min.unwrap_or(median * (-3.0 * sigma).exp()),
                max: max.unwrap_or(median * (3.0 * sigma).exp()),
            },
            RadiusDef::Dist(DistDef::Discrete { values, fractions, by }) => match by {
                FractionBasis::Number => {
                    SizeDistribution::Discrete { radii: values.clone(), fractions: fractions.clone() }
                }
                FractionBasis::Mass => SizeDistribution::discrete_by_mass(values.clone(), fractions),
            },
        }
    }
}

/// `[[insert]]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum InsertDef {
    /// A simple cubic lattice.
    Lattice {
        /// Material name.
        material: String,
        /// Radius or distribution.
        radius: RadiusDef,
        /// Where.
        region: RegionDef,
        /// Lattice spacing (m); default 2.02 × the largest radius.
        #[serde(default)]
        spacing: Option<f64>,
        /// How many; default all sites.
        #[serde(default)]
        count: Option<usize>,
        /// Frozen grains (a rough base): never moved, forces on them ignored.
        #[serde(default)]
        fixed: bool,
        /// Initial velocity (m/s).
        #[serde(default)]
        velocity: Option<[f64; 3]>,
    },
    /// A random non-overlapping pack.
    Random {
        /// Material name.
        material: String,
        /// Radius or distribution.
        radius: RadiusDef,
        /// Where.
        region: RegionDef,
        /// How many (this or `solid_fraction`).
        #[serde(default)]
        count: Option<usize>,
        /// Target solid fraction (this or `count`).
        #[serde(default)]
        solid_fraction: Option<f64>,
        /// Frozen grains (a rough base): never moved, forces on them ignored.
        #[serde(default)]
        fixed: bool,
        /// Initial velocity (m/s).
        #[serde(default)]
        velocity: Option<[f64; 3]>,
    },
    /// Pouring over a time window.
    Pour {
        /// Material name.
        material: String,
        /// Radius or distribution.
        radius: RadiusDef,
        /// Where particles appear.
        region: RegionDef,
        /// Particles per second (this or `mass_rate`).
        #[serde(default)]
        rate: Option<f64>,
        /// Kilograms per second (this or `rate`).
        #[serde(default)]
        mass_rate: Option<f64>,
        /// Start (s).
        #[serde(default)]
        start: f64,
        /// End (s).
        end: f64,
        /// Initial velocity (m/s).
        #[serde(default)]
        velocity: Option<[f64; 3]>,
        /// Time between batches (s).
        #[serde(default)]
        interval: Option<f64>,
    },
}

/// `dt = "auto"` or a number of seconds.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(untagged, expecting = "a time step in seconds, or \"auto\"")]
pub enum DtDef {
    /// Seconds.
    Seconds(f64),
    /// `"auto"`.
    Auto(AutoWord),
}

/// The word `auto`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum AutoWord {
    /// auto.
    Auto,
}

/// `[run]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunDef {
    /// Time step.
    #[serde(default = "default_dt")]
    pub dt: DtDef,
    /// With `dt = "auto"`: Δt as a fraction of the critical step (default 0.1).
    #[serde(default)]
    pub dt_fraction: Option<f64>,
    /// Simulated time (s) (this or `steps`).
    #[serde(default)]
    pub duration: Option<f64>,
    /// Number of steps (this or `duration`).
    #[serde(default)]
    pub steps: Option<u64>,
    /// Gravity (m/s²).
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// Verlet skin (m).
    #[serde(default)]
    pub skin: Option<f64>,
    /// Run above the safety fraction of the critical step.
    #[serde(default)]
    pub allow_unstable_dt: bool,
    /// Overlap fraction that counts as a blow-up.
    #[serde(default)]
    pub max_overlap_fraction: Option<f64>,
    /// Where the steps run: `"cpu"` (default) or `"gpu"` (`talus run --backend` overrides).
    #[serde(default)]
    pub backend: Backend,
    /// Advance the grains' orientations (default true; false saves a rotation per grain and
    /// step, and orientations then stay as inserted).
    #[serde(default = "default_true")]
    pub orientation: bool,
    /// Distributed runs (`mpirun`): move the sub-domain cuts to balance particle counts when
    /// they diverge (default false; docs/distributed.md). Ignored by a run on one process.
    #[serde(default)]
    #[cfg_attr(not(feature = "mpi"), allow(dead_code))]
    pub balance: bool,
}

fn default_true() -> bool {
    true
}

/// Where the steps of a run are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The f64 engine on the CPU.
    #[default]
    Cpu,
    /// The f32 wgpu backend (`talus-gpu`).
    Gpu,
}

/// `[gpu]`: capacities of the GPU backend.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpuDef {
    /// Contact-history slots per particle (1 to 32; default 16).
    #[serde(default = "default_slots")]
    pub slots: u32,
    /// Verlet-list capacity per particle (default 48).
    #[serde(default = "default_max_neighbors")]
    pub max_neighbors: u32,
}

impl Default for GpuDef {
    fn default() -> Self {
        GpuDef { slots: default_slots(), max_neighbors: default_max_neighbors() }
    }
}

fn default_slots() -> u32 {
    16
}
fn default_max_neighbors() -> u32 {
    48
}

fn default_dt() -> DtDef {
    DtDef::Auto(AutoWord::Auto)
}
fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -9.81]
}

/// `[output]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputDef {
    /// Seconds between VTK frames (default: 50 frames per run).
    #[serde(default)]
    pub every: Option<f64>,
    /// Write VTK frames.
    #[serde(default = "yes")]
    pub vtk: bool,
    /// Write the contact network with each frame.
    #[serde(default = "yes")]
    pub contacts: bool,
    /// Steps between VTK frames (instead of `every`).
    #[serde(default)]
    pub every_steps: Option<u64>,
    /// Seconds between time-series rows (default: a tenth of `every`).
    #[serde(default)]
    pub series_every: Option<f64>,
    /// Steps between time-series rows (instead of `series_every`).
    #[serde(default)]
    pub series_every_steps: Option<u64>,
    /// Write the final state of every particle.
    #[serde(default = "yes")]
    pub final_state: bool,
    /// Simulated seconds between checkpoints.
    #[serde(default)]
    pub checkpoint_every: Option<f64>,
    /// Steps between checkpoints (instead of `checkpoint_every`).
    #[serde(default)]
    pub checkpoint_every_steps: Option<u64>,
    /// Wall-clock seconds between checkpoints (default 600).
    #[serde(default)]
    pub checkpoint_wall_seconds: Option<f64>,
}

impl Default for OutputDef {
    fn default() -> Self {
        OutputDef {
            every: None,
            every_steps: None,
            vtk: true,
            contacts: true,
            series_every: None,
            series_every_steps: None,
            final_state: true,
            checkpoint_every: None,
            checkpoint_every_steps: None,
            checkpoint_wall_seconds: None,
        }
    }
}

fn yes() -> bool {
    true
}

// ---------------------------------------------------------------------------------------
// Building a simulation.

/// A scenario turned into a ready simulation and its schedule.
pub struct Built {
    /// The parsed file.
    pub scenario: Scenario,
    /// The simulation, with every initial particle added.
    pub sim: Simulation,
    /// Steps to run.
    pub steps: u64,
    /// Steps between VTK frames.
    pub frame_every: u64,
    /// Steps between time-series rows.
    pub series_every: u64,
    /// The critical step and its cause.
    pub critical: Option<talus::CriticalStep>,
    /// Whether dt was chosen automatically.
    pub dt_auto: bool,
    /// Particles still to come from pours.
    pub pending_pour: u64,
    /// Steps between checkpoints (`u64::MAX`: only at the start, the end and on a stop).
    pub checkpoint_every: u64,
    /// Wall-clock seconds between checkpoints.
    pub checkpoint_wall_seconds: f64,
    /// Hash of the scenario text, stored in checkpoints.
    pub scenario_hash: u64,
}

/// Bytes per particle: the particle arrays (197 B), the neighbour list at about 8 partners
/// per particle with their history (8 × 68 B), the reference positions and the cell arrays.
pub const BYTES_PER_PARTICLE: f64 = 197.0 + 8.0 * 68.0 + 24.0 + 48.0;

/// Memory this machine has available (bytes), from /proc/meminfo; 8 GiB where unknown.
fn available_memory() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(8.0 * 1024.0 * 1024.0 * 1024.0, |kb| kb * 1024.0)
}

/// Checks the `[analysis]` table before anything runs, so that a typo does not surface only
/// after a long run.
fn check_analysis(src: &Source, a: &crate::report::AnalysisDef, outlets: usize) -> Result<(), ScenarioError> {
    let pic = &a.picture;
    if !["speed", "size", "material", "force", "height"].contains(&pic.color.as_str()) {
        return Err(src.error(
            "analysis.picture.color",
            format!("`{}` is not one of speed, size, material, force, height", pic.color),
        ));
    }
    if crate::render::raster::View::parse(&pic.view).is_none() {
        return Err(src.error("analysis.picture.view", format!("`{}` is not one of xz, yz, xy", pic.view)));
    }
    if !(200..=8000).contains(&pic.width) {
        return Err(
            src.error("analysis.picture.width", format!("{} is invalid: must be 200 to 8000 pixels", pic.width))
        );
    }
    if let Some([lo, hi]) = pic.depth {
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return Err(src.error("analysis.picture.depth", "must be [min, max] with max > min (m)"));
        }
    }
    let region = |path: &str, r: &RegionDef| -> Result<(), ScenarioError> {
        if r.region().validate(path).is_err() {
            return Err(src.error(path, "the region must be finite with max > min along every axis"));
        }
        Ok(())
    };
    if let Some(r) = &a.repose {
        if let Some([lo, hi]) = r.flank {
            if !(0.0 <= lo && lo < hi && hi <= 1.0) {
                return Err(src.error(
                    "analysis.repose.flank",
                    "must be [lo, hi] with 0 <= lo < hi <= 1 (fractions of the heap height)",
                ));
            }
        }
        if r.sectors == Some(0) {
            return Err(src.error("analysis.repose.sectors", "must be at least 1"));
        }
        if r.max_speed.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
            return Err(src.error("analysis.repose.max_speed", "must be > 0 (m/s)"));
        }
    }
    if let Some(f) = &a.forces {
        if let Some(r) = &f.region {
            region("analysis.forces.region", r)?;
        }
        if f.layers == Some(0) {
            return Err(src.error("analysis.forces.layers", "must be at least 1"));
        }
        if f.slab.is_some_and(|s| !(s.is_finite() && s > 0.0)) {
            return Err(src.error("analysis.forces.slab", "must be a thickness > 0 (m)"));
        }
    }
    if let Some(d) = &a.discharge {
        if d.outlet >= outlets {
            return Err(src.error(
                "analysis.discharge.outlet",
                format!("there is no outlet {} (the scenario has {outlets} [[outlet]] tables)", d.outlet),
            ));
        }
        if let Some(r) = &d.bulk_region {
            region("analysis.discharge.bulk_region", r)?;
        }
        if d.orifice_diameter.is_some_and(|o| !(o.is_finite() && o > 0.0)) {
            return Err(src.error("analysis.discharge.orifice_diameter", "must be > 0 (m)"));
        }
        if d.tolerance.is_some_and(|t| !(t.is_finite() && t > 0.0)) {
            return Err(src.error("analysis.discharge.tolerance", "must be > 0 (a relative band, e.g. 0.15)"));
        }
    }
    if let Some(b) = &a.bulk {
        region("analysis.bulk.region", &b.region)?;
    }
    Ok(())
}

/// Parses `text` (the file `file`) and checks every field.
pub fn parse(file: &str, text: &str) -> Result<Scenario, ScenarioError> {
    toml::from_str::<Scenario>(text).map_err(|e| {
        let mut at = e.span().map(|s| s.start);
        // Inside an internally tagged table serde reports the table's span; point at the
        // misspelt key itself when it can be found there.
        if let (Some(span), Some(name)) =
            (e.span(), e.message().strip_prefix("unknown field `").and_then(|m| m.split('`').next()))
        {
            at = find_key(text, span, name).or(at);
        }
        let location = at.map(|s| line_col(text, s));
        ScenarioError {
            file: file.to_string(),
            location,
            field: None,
            message: e.message().trim().to_string(),
            source_line: location.and_then(|(l, _)| source_line(text, l)),
        }
    })
}

fn vec3(a: [f64; 3]) -> DVec3 {
    DVec3::from_array(a)
}

fn finite3(src: &Source, path: &str, a: [f64; 3]) -> Result<DVec3, ScenarioError> {
    if a.iter().all(|x| x.is_finite()) {
        Ok(vec3(a))
    } else {
        Err(src.error(path, "every component must be a finite number"))
    }
}

fn damping(d: DampingDef) -> Damping {
    match d {
        DampingDef::Named(DampingName::Restitution) => Damping::Restitution,
        DampingDef::Named(DampingName::None) => Damping::None,
        DampingDef::PerMass(g) => Damping::PerMass(g),
    }
}

/// The law fields of `[contact]` or of one `[[contact.pair]]`, defaults filled in.
struct LawFields {
    normal: NormalKind,
    kn: Option<f64>,
    nd: DampingDef,
    tangential: TangentialKind,
    kt: Option<f64>,
    td: DampingDef,
    clip: bool,
    rolling: RollingKind,
    rolling_damping: Option<f64>,
    twisting: bool,
    cohesion: CohesionKind,
    cohesion_energy_density: Option<f64>,
    work_of_adhesion: Option<f64>,
    surface_tension: Option<f64>,
    contact_angle_deg: Option<f64>,
    liquid_volume: Option<f64>,
}

/// The contact law described by `f`, found at `path` in the file.
fn law(src: &Source, path: &str, f: LawFields) -> Result<ContactLaw, ScenarioError> {
    let LawFields { normal, kn, nd, tangential, kt, td, clip, .. } = f;
    let normal = match normal {
        NormalKind::Hertz => {
            if kn.is_some() {
                return Err(src.error(
                    &format!("{path}.normal_stiffness"),
                    "only the linear normal law takes a stiffness (Hertz uses the materials' moduli)",
                ));
            }
            NormalModel::Hertz { damping: damping(nd) }
        }
        NormalKind::Linear => {
            let k = kn.ok_or_else(|| {
                src.error(&format!("{path}.normal"), "the linear normal law needs `normal_stiffness` (N/m)")
            })?;
            NormalModel::Linear { stiffness: k, damping: damping(nd) }
        }
    };
    let tangential = match tangential {
        TangentialKind::None => TangentialModel::Frictionless,
        TangentialKind::Mindlin => {
            if kt.is_some() {
                return Err(src.error(
                    &format!("{path}.tangential_stiffness"),
                    "only the linear tangential law takes a stiffness (Mindlin uses the shear moduli)",
                ));
            }
            TangentialModel::Mindlin { damping: damping(td) }
        }
        TangentialKind::Linear => {
            let k = match (kt, normal) {
                (Some(k), _) => k,
                // The usual choice kₜ = 2/7 kₙ (equal normal and tangential oscillation
                // periods for a sphere; LAMMPS gran/hooke default).
                (None, NormalModel::Linear { stiffness, .. }) => 2.0 / 7.0 * stiffness,
                (None, _) => {
                    return Err(src.error(
                        &format!("{path}.tangential"),
                        "the linear tangential law needs `tangential_stiffness` (N/m)",
                    ))
                }
            };
            TangentialModel::Linear { stiffness: k, damping: damping(td) }
        }
    };
    let rolling = match f.rolling {
        RollingKind::None => {
            if f.rolling_damping.is_some() {
                return Err(src.error(&format!("{path}.rolling_damping"), "only used with rolling = \"epsd\""));
            }
            RollingModel::None
        }
        RollingKind::ConstantTorque => RollingModel::ConstantTorque,
        RollingKind::Epsd => RollingModel::Epsd { damping_ratio: f.rolling_damping.unwrap_or(0.3) },
    };
    let need = |field: &str, v: Option<f64>, unit: &str| {
        v.ok_or_else(|| src.error(&format!("{path}.cohesion"), format!("this cohesion model needs `{field}` ({unit})")))
    };
    let cohesion = match f.cohesion {
        CohesionKind::None => CohesionModel::None,
        CohesionKind::Sjkr => {
            CohesionModel::Sjkr { energy_density: need("cohesion_energy_density", f.cohesion_energy_density, "J/m3")? }
        }
        CohesionKind::Jkr => {
            CohesionModel::Jkr { work_of_adhesion: need("work_of_adhesion", f.work_of_adhesion, "J/m2")? }
        }
        CohesionKind::Dmt => {
            CohesionModel::Dmt { work_of_adhesion: need("work_of_adhesion", f.work_of_adhesion, "J/m2")? }
        }
        CohesionKind::Capillary => CohesionModel::Capillary {
            surface_tension: need("surface_tension", f.surface_tension, "N/m")?,
            contact_angle: need("contact_angle_deg", f.contact_angle_deg, "degrees")?.to_radians(),
            volume: need("liquid_volume", f.liquid_volume, "m3")?,
        },
    };
    let law = ContactLaw { normal, tangential, rolling, twisting: f.twisting, cohesion, clip_attractive: clip };
    law.validate(path).map_err(|e| src.engine(path, e))?;
    Ok(law)
}

/// Builds the simulation of a scenario text.
pub fn build(file: &str, text: &str) -> Result<Built, ScenarioError> {
    let base_dir = std::path::Path::new(file).parent().map(|p| p.to_path_buf()).unwrap_or_default();
    build_in(file, &base_dir, text)
}

/// [`build`] with mesh files resolved against `base_dir` (for generated texts such as sweep
/// variants, whose `file` label is not a path).
pub fn build_in(file: &str, base_dir: &std::path::Path, text: &str) -> Result<Built, ScenarioError> {
    let scn = parse(file, text)?;
    let src = Source { file, text };

    let domain = Region { min: vec3(scn.domain.min), max: vec3(scn.domain.max) };
    domain
        .validate("domain")
        .map_err(|_| src.error("domain.max", "the domain must be finite with max > min along every axis"))?;

    let c = &scn.contact;
    let default_law = law(
        &src,
        "contact",
        LawFields {
            normal: c.normal,
            kn: c.normal_stiffness,
            nd: c.normal_damping,
            tangential: c.tangential,
            kt: c.tangential_stiffness,
            td: c.tangential_damping,
            clip: c.clip_attractive,
            rolling: c.rolling,
            rolling_damping: c.rolling_damping,
            twisting: c.twisting,
            cohesion: c.cohesion,
            cohesion_energy_density: c.cohesion_energy_density,
            work_of_adhesion: c.work_of_adhesion,
            surface_tension: c.surface_tension,
            contact_angle_deg: c.contact_angle_deg,
            liquid_volume: c.liquid_volume,
        },
    )?;

    let gravity = finite3(&src, "run.gravity", scn.run.gravity)?;
    let mut cfg = SimConfig::new(1.0).gravity(gravity).contact_law(default_law);
    cfg.domain = Some(domain);
    cfg.periodic = scn.domain.periodic;
    cfg.allow_unstable_dt = scn.run.allow_unstable_dt;
    cfg.orientation = scn.run.orientation;
    if let Some(s) = scn.run.skin {
        if !(s.is_finite() && s >= 0.0) {
            return Err(src.error("run.skin", format!("{s} is invalid: must be a finite length >= 0 (m)")));
        }
        cfg.skin = Some(s);
    }
    if let Some(f) = scn.run.max_overlap_fraction {
        if f.is_nan() || f <= 0.0 {
            return Err(src.error("run.max_overlap_fraction", format!("{f} is invalid: must be > 0")));
        }
        cfg.max_overlap_fraction = f;
    }
    let mut sim = Simulation::new(cfg).map_err(|e| src.engine("run", e))?;
    if !(1..=32).contains(&scn.gpu.slots) {
        return Err(src
            .error("gpu.slots", format!("{} is invalid: between 1 and 32 history slots per particle", scn.gpu.slots)));
    }
    if !(1..=1024).contains(&scn.gpu.max_neighbors) {
        return Err(src.error(
            "gpu.max_neighbors",
            format!("{} is invalid: between 1 and 1024 neighbours per particle", scn.gpu.max_neighbors),
        ));
    }

    if scn.materials.is_empty() {
        return Err(src.error("material", "at least one [[material]] is needed"));
    }
    let mut names: Vec<&str> = Vec::new();
    for (i, m) in scn.materials.iter().enumerate() {
        if names.contains(&m.name.as_str()) {
            return Err(src.error(&format!("material[{i}].name"), format!("material '{}' is defined twice", m.name)));
        }
        names.push(&m.name);
        let mat = Material::new(&m.name, m.youngs_modulus, m.poisson, m.density, m.restitution, m.friction)
            .with_rolling_friction(m.rolling_friction);
        sim.add_material(mat).map_err(|e| src.engine(&format!("material[{i}]"), e))?;
    }
    let material = |path: &str, name: &str| -> Result<MaterialId, ScenarioError> {
        names
            .iter()
            .position(|n| *n == name)
            .map(|i| MaterialId(i as u32))
            .ok_or_else(|| src.error(path, format!("unknown material '{name}'; defined: {}", names.join(", "))))
    };

    for (k, p) in c.pairs.iter().enumerate() {
        let path = format!("contact.pair[{k}]");
        let a = material(&format!("{path}.materials"), &p.materials[0])?;
        let b = material(&format!("{path}.materials"), &p.materials[1])?;
        let any_law = p.normal.is_some()
            || p.normal_stiffness.is_some()
            || p.normal_damping.is_some()
            || p.tangential.is_some()
            || p.tangential_stiffness.is_some()
            || p.tangential_damping.is_some()
            || p.clip_attractive.is_some()
            || p.rolling.is_some()
            || p.rolling_damping.is_some()
            || p.twisting.is_some()
            || p.cohesion.is_some()
            || p.cohesion_energy_density.is_some()
            || p.work_of_adhesion.is_some()
            || p.surface_tension.is_some()
            || p.contact_angle_deg.is_some()
            || p.liquid_volume.is_some();
        let pair_law = if any_law {
            Some(law(
                &src,
                &path,
                LawFields {
                    normal: p.normal.unwrap_or(c.normal),
                    // A pair that names its own law does not inherit the default's stiffness.
                    kn: p.normal_stiffness.or(if p.normal.is_none() { c.normal_stiffness } else { None }),
                    nd: p.normal_damping.unwrap_or(c.normal_damping),
                    tangential: p.tangential.unwrap_or(c.tangential),
                    kt: p.tangential_stiffness.or(if p.tangential.is_none() { c.tangential_stiffness } else { None }),
                    td: p.tangential_damping.unwrap_or(c.tangential_damping),
                    clip: p.clip_attractive.unwrap_or(c.clip_attractive),
                    rolling: p.rolling.unwrap_or(c.rolling),
                    rolling_damping: p.rolling_damping.or(c.rolling_damping),
                    twisting: p.twisting.unwrap_or(c.twisting),
                    cohesion: p.cohesion.unwrap_or(c.cohesion),
                    cohesion_energy_density: p.cohesion_energy_density.or(c.cohesion_energy_density),
                    work_of_adhesion: p.work_of_adhesion.or(c.work_of_adhesion),
                    surface_tension: p.surface_tension.or(c.surface_tension),
                    contact_angle_deg: p.contact_angle_deg.or(c.contact_angle_deg),
                    liquid_volume: p.liquid_volume.or(c.liquid_volume),
                },
            )?)
        } else {
            None
        };
        for (field, v, hi) in [
            ("restitution", p.restitution, 1.0),
            ("friction", p.friction, f64::MAX),
            ("rolling_friction", p.rolling_friction, f64::MAX),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0 && v <= hi) {
                    return Err(src.error(&format!("{path}.{field}"), format!("{v} is invalid: must be in [0, {hi}]")));
                }
            }
        }
        let ov = PairOverride {
            law: pair_law,
            restitution: p.restitution,
            friction: p.friction,
            rolling_friction: p.rolling_friction,
        };
        sim.set_pair(a, b, ov).map_err(|e| src.engine(&path, e))?;
    }

    for (k, w) in scn.walls.iter().enumerate() {
        let path = format!("wall[{k}]");
        let p = |f: &str| format!("{path}.{f}");
        let (m, rigid, motion, until) = match w {
            WallDef::Plane { material, rigid, motion, until, .. }
            | WallDef::Rect { material, rigid, motion, until, .. }
            | WallDef::Cylinder { material, rigid, motion, until, .. }
            | WallDef::Cone { material, rigid, motion, until, .. }
            | WallDef::Mesh { material, rigid, motion, until, .. } => (material, *rigid, motion, *until),
        };
        let mid = material(&p("material"), m)?;
        let mut wall = match w {
            WallDef::Plane { point, normal, .. } => {
                Wall::plane(finite3(&src, &p("point"), *point)?, finite3(&src, &p("normal"), *normal)?, mid)
            }
            WallDef::Rect { center, normal, u, half_size, .. } => Wall::rect(
                finite3(&src, &p("center"), *center)?,
                finite3(&src, &p("normal"), *normal)?,
                finite3(&src, &p("u"), *u)?,
                *half_size,
                mid,
            ),
            WallDef::Cylinder { axis_point, axis, radius, height, inside, .. } => Wall::cylinder(
                finite3(&src, &p("axis_point"), *axis_point)?,
                finite3(&src, &p("axis"), *axis)?,
                *radius,
                height.unwrap_or([f64::NEG_INFINITY, f64::INFINITY]),
                *inside,
                mid,
            ),
            WallDef::Cone { axis_point, axis, radius, height, inside, .. } => Wall::cone(
                finite3(&src, &p("axis_point"), *axis_point)?,
                finite3(&src, &p("axis"), *axis)?,
                *radius,
                *height,
                *inside,
                mid,
            ),
            WallDef::Mesh { file: mesh_file, scale, offset, .. } => {
                if !(scale.is_finite() && *scale > 0.0) {
                    return Err(src.error(&p("scale"), format!("{scale} is invalid: must be > 0")));
                }
                let offset = finite3(&src, &p("offset"), offset.unwrap_or([0.0; 3]))?;
                let mesh = talus::wall::TriMesh::from_stl(&base_dir.join(mesh_file), *scale, offset)
                    .map_err(|e| src.error(&p("file"), e.to_string()))?;
                Ok(Wall::mesh(mesh, mid))
            }
        }
        .map_err(|e| src.engine(&path, e))?;
        wall.rigid = rigid;
        if let Some(t) = until {
            wall = wall.until(t).map_err(|e| src.engine(&format!("{path}.until"), e))?;
        }
        if let Some(mo) = motion {
            let v = |f: &str, a: Option<[f64; 3]>| finite3(&src, &format!("{path}.motion.{f}"), a.unwrap_or([0.0; 3]));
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

    // Refuse, before allocating anything, a scenario that would not fit in memory.
    let mut expected = 0.0_f64;
    for (k, ins) in scn.inserts.iter().enumerate() {
        let (field, n) = match ins {
            InsertDef::Lattice { radius, region, spacing, count, .. } => {
                let rmax = radius.distribution().max_radius();
                let a = spacing.unwrap_or(2.02 * rmax);
                let span = region.region().max - region.region().min - DVec3::splat(2.0 * rmax);
                let sites = if a > 0.0 && span.min_element() >= 0.0 {
                    ((span / a).floor() + DVec3::ONE).element_product()
                } else {
                    0.0
                };
                ("count", count.map_or(sites, |c| c as f64))
            }
            InsertDef::Random { radius, region, count, solid_fraction, .. } => {
                let v = radius.distribution().mean_volume();
                (
                    "count",
                    count.map_or_else(|| solid_fraction.unwrap_or(0.0) * region.region().volume() / v, |c| c as f64),
                )
            }
            InsertDef::Pour { rate, mass_rate, radius, material: m, start, end, .. } => {
                let density = scn.materials.iter().find(|x| &x.name == m).map_or(1.0, |x| x.density);
                let r = rate.or(mass_rate.map(|q| q / (density * radius.distribution().mean_volume()))).unwrap_or(0.0);
                ("rate", r * (end - start))
            }
        };
        let n = if n.is_finite() { n.max(0.0) } else { f64::INFINITY };
        expected += n;
        let need = expected * BYTES_PER_PARTICLE;
        let have = available_memory();
        if need > 0.8 * have {
            return Err(src.error(
                &format!("insert[{k}].{field}"),
                format!(
                    "the scenario would hold about {expected:.3e} particles, needing {:.1} GB; this machine has {:.1} GB available",
                    need / 1e9,
                    have / 1e9
                ),
            ));
        }
    }

    let mut placed: Vec<insert::NewParticle> = Vec::new();
    let mut pending_pour = 0;
    for (k, ins) in scn.inserts.iter().enumerate() {
        let path = format!("insert[{k}]");
        let object = path.as_str();
        let (m, radius, region, velocity) = match ins {
            InsertDef::Lattice { material: m, radius, region, velocity, .. }
            | InsertDef::Random { material: m, radius, region, velocity, .. }
            | InsertDef::Pour { material: m, radius, region, velocity, .. } => (m, radius, region, velocity),
        };
        let mid = material(&format!("{path}.material"), m)?;
        let sizes = radius.distribution();
        sizes.validate(object).map_err(|e| src.engine(&path, e))?;
        let region = region.region();
        region.validate(object).map_err(|_| {
            src.error(&format!("{path}.region"), "the region must be finite with max > min along every axis")
        })?;
        if region.min.cmplt(domain.min).any() || region.max.cmpgt(domain.max).any() {
            return Err(src.error(&format!("{path}.region"), "the region must lie inside the domain"));
        }
        let v = finite3(&src, &format!("{path}.velocity"), velocity.unwrap_or([0.0; 3]))?;
        let seed = scn.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(k as u64);
        let mut rng = insert::rng(seed);
        let new = match ins {
            InsertDef::Lattice { spacing, count, .. } => {
                insert::lattice(&region, &sizes, *spacing, *count, &mut rng, object)
            }
            InsertDef::Random { count, solid_fraction, .. } => {
                let target = match (count, solid_fraction) {
                    (Some(n), None) => PackTarget::Count(*n),
                    (None, Some(f)) => PackTarget::SolidFraction(*f),
                    _ => {
                        return Err(
                            src.error(&format!("{path}.count"), "give exactly one of `count` and `solid_fraction`")
                        )
                    }
                };
                insert::random_pack(&region, &sizes, target, &placed, &mut rng, object)
            }
            InsertDef::Pour { rate, mass_rate, start, end, interval, .. } => {
                let density = scn.materials[mid.0 as usize].density;
                let rate = match (rate, mass_rate) {
                    (Some(r), None) => *r,
                    (None, Some(q)) => {
                        if !(q.is_finite() && *q > 0.0) {
                            return Err(
                                src.error(&format!("{path}.mass_rate"), format!("{q} is invalid: must be > 0 (kg/s)"))
                            );
                        }
                        q / (density * sizes.mean_volume())
                    }
                    _ => {
                        return Err(src.error(
                            &format!("{path}.rate"),
                            "give exactly one of `rate` (particles/s) and `mass_rate` (kg/s)",
                        ))
                    }
                };
                let pour = Pour::new(region, sizes, mid, rate, *start, *end, v, *interval, seed, object)
                    .map_err(|e| src.engine(&path, e))?;
                pending_pour += pour.total();
                sim.add_pour(pour).map_err(|e| src.engine(&path, e))?;
                continue;
            }
        }
        .map_err(|e| src.engine(&path, e))?;
        let fixed = matches!(ins, InsertDef::Lattice { fixed: true, .. } | InsertDef::Random { fixed: true, .. });
        for p in &new {
            let spec = ParticleSpec::new(p.position, p.radius, mid).velocity(v);
            sim.add_particle(if fixed { spec.fixed() } else { spec }).map_err(|e| src.engine(&path, e))?;
        }
        placed.extend(new);
    }

    if let Some(a) = &scn.analysis {
        check_analysis(&src, a, scn.outlets.len())?;
    }

    // Time step.
    let critical = sim.critical_step().map_err(|e| src.engine("contact", e))?;
    let (dt, dt_auto) = match scn.run.dt {
        DtDef::Seconds(dt) => {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(src.error("run.dt", format!("{dt} is invalid: must be > 0 (s) or \"auto\"")));
            }
            if scn.run.dt_fraction.is_some() {
                return Err(src.error("run.dt_fraction", "only used with dt = \"auto\""));
            }
            (dt, false)
        }
        DtDef::Auto(_) => {
            let f = scn.run.dt_fraction.unwrap_or(0.1);
            if !(f > 0.0 && f <= talus::timestep::SAFETY_FRACTION) {
                return Err(src.error(
                    "run.dt_fraction",
                    format!("{f} is invalid: must be in (0, {}]", talus::timestep::SAFETY_FRACTION),
                ));
            }
            let c = critical
                .as_ref()
                .ok_or_else(|| src.error("insert", "dt = \"auto\" needs particles to size the step"))?;
            (f * c.dt, true)
        }
    };
    if let Some(c) = &critical {
        let max = talus::timestep::SAFETY_FRACTION * c.dt;
        if dt > max && !scn.run.allow_unstable_dt {
            return Err(src.error(
                "run.dt",
                format!(
                    "{dt:.4e} s exceeds {} x the critical step {:.4e} s set by {}; use at most {max:.4e} s, \"auto\", or allow_unstable_dt = true",
                    talus::timestep::SAFETY_FRACTION,
                    c.dt,
                    c.limiter
                ),
            ));
        }
    }
    sim.set_dt(dt).map_err(|e| src.engine("run", e))?;
    // Everything the engine checks at start (periodic lengths, cohesion calibration, the
    // first neighbour list and forces) fails here, before any output is written.
    sim.setup().map_err(|e| match &e {
        TalusError::InvalidParameter { object, .. } if object == "domain" => src.engine("domain", e),
        // The first force evaluation found overlaps beyond the blow-up limit: an input error.
        TalusError::BlowUp { particle_id, reason, .. } => src.error(
            "insert",
            format!(
                "particles overlap at the start: particle id {particle_id}: {reason}; initial overlaps above \
                 run.max_overlap_fraction are refused (place the insertions apart)"
            ),
        ),
        _ => src.error("run", e.to_string()),
    })?;

    let steps = match (scn.run.duration, scn.run.steps) {
        (Some(d), None) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(src.error("run.duration", format!("{d} is invalid: must be > 0 (s)")));
            }
            (d / dt).ceil() as u64
        }
        (None, Some(n)) => {
            if n == 0 {
                return Err(src.error("run.steps", "must be at least 1"));
            }
            n
        }
        _ => return Err(src.error("run", "give exactly one of `duration` (s) and `steps`")),
    };
    if steps > 1_000_000_000_000 {
        return Err(src.error(
            "run.duration",
            format!("the run would need {steps} steps of {dt:.3e} s; more than 10^12 steps is refused (check the particle sizes)"),
        ));
    }
    let total_time = steps as f64 * dt;
    let to_steps = |path: &str, secs: Option<f64>, default: f64| -> Result<u64, ScenarioError> {
        let s = secs.unwrap_or(default);
        if !(s.is_finite() && s > 0.0) {
            return Err(src.error(path, format!("{s} is invalid: must be > 0 (s)")));
        }
        Ok(((s / dt).round() as u64).max(1))
    };
    let o = &scn.output;
    let interval =
        |secs_path: &str, secs: Option<f64>, steps_path: &str, steps: Option<u64>, default: f64| match (secs, steps) {
            (Some(_), Some(_)) => {
                Err(src.error(steps_path, format!("give either `{secs_path}` (s) or `{steps_path}`, not both")))
            }
            (None, Some(0)) => Err(src.error(steps_path, "must be at least 1")),
            (None, Some(n)) => Ok(n),
            (secs, None) => to_steps(secs_path, secs, default),
        };
    let frame_every = interval("output.every", o.every, "output.every_steps", o.every_steps, total_time / 50.0)?;
    let series_every = interval(
        "output.series_every",
        o.series_every,
        "output.series_every_steps",
        o.series_every_steps,
        frame_every as f64 * dt / 10.0,
    )?;
    let checkpoint_every = match (o.checkpoint_every, o.checkpoint_every_steps) {
        (None, None) => u64::MAX,
        _ => interval(
            "output.checkpoint_every",
            o.checkpoint_every,
            "output.checkpoint_every_steps",
            o.checkpoint_every_steps,
            1.0,
        )?,
    };
    let checkpoint_wall_seconds = o.checkpoint_wall_seconds.unwrap_or(600.0);
    if checkpoint_wall_seconds.is_nan() || checkpoint_wall_seconds <= 0.0 {
        return Err(src.error(
            "output.checkpoint_wall_seconds",
            format!("{checkpoint_wall_seconds} is invalid: must be > 0 (s)"),
        ));
    }
    Ok(Built {
        scenario: scn,
        sim,
        steps,
        frame_every,
        series_every,
        critical,
        dt_auto,
        pending_pour,
        checkpoint_every,
        checkpoint_wall_seconds,
        scenario_hash: talus::checkpoint::fnv1a(text.as_bytes()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scenario_builds() {
        let b = build("default.toml", DEFAULT_SCENARIO).unwrap();
        assert!(b.steps > 0 && b.pending_pour > 1000);
    }

    #[test]
    fn misspelt_key_names_line_and_key() {
        let text = DEFAULT_SCENARIO.replacen("youngs_modulus", "youngs_modulis", 1);
        let e = build("s.toml", &text).err().unwrap();
        let line = text.lines().position(|l| l.contains("youngs_modulis")).unwrap() + 1;
        assert_eq!(e.location.map(|l| l.0), Some(line), "{e}");
        assert!(e.to_string().contains("youngs_modulis"), "{e}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 256, failure_persistence: None, ..Default::default() })]

        /// Any value swapped into any `key = value` line of the default scenario, or any
        /// line dropped, gives a scenario or an error; never a panic.
        #[test]
        fn mutated_scenarios_never_panic(line in 0usize..200, pick in 0usize..12, drop in proptest::bool::ANY) {
            let values = ["-1.0", "0", "nan", "inf", "-inf", "1e308", "\"x\"", "[]", "[1, 2]", "{ }", "true", "1e-300"];
            let lines: Vec<&str> = DEFAULT_SCENARIO.lines().collect();
            let k = line % lines.len();
            let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
            if drop {
                out.remove(k);
            } else if let Some(eq) = lines[k].find('=') {
                out[k] = format!("{}= {}", &lines[k][..eq], values[pick]);
            }
            let text = out.join("\n");
            if let Err(e) = build("m.toml", &text) {
                proptest::prop_assert!(e.to_string().starts_with("m.toml"), "{}", e);
            }
        }
    }

    #[test]
    fn bad_value_names_line_and_field() {
        let text = DEFAULT_SCENARIO.replacen("poisson = 0.24", "poisson = 0.7", 1);
        let e = build("s.toml", &text).err().unwrap();
        let line = text.lines().position(|l| l.contains("poisson = 0.7")).unwrap() + 1;
        assert_eq!(e.location.map(|l| l.0), Some(line), "{e}");
        assert_eq!(e.field.as_deref(), Some("material[0].poisson"));
    }
}
