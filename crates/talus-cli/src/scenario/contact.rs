//! `[contact]` and `[[contact.pair]]`: the default contact law and the laws, restitutions and
//! frictions of material pairs: their schema (the names of the sub-models, the fields) and
//! how they become the engine's laws.

use serde::Deserialize;
use talus::contact::{CohesionModel, RollingModel, TwistingModel};
use talus::{ContactLaw, Damping, NormalModel, PairOverride, Simulation, TangentialModel};

use super::error::{ScenarioError, Source};
use super::materials::Materials;
use super::schema::Scenario;

/// Normal law names.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
pub enum NormalKind {
    /// Hertz.
    Hertz,
    /// Linear spring.
    Linear,
    /// JKR adhesion on the Hertz law.
    Jkr,
    /// DMT adhesion on the Hertz law.
    Dmt,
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
    /// JKR: the same law as `normal = "jkr"`.
    Jkr,
    /// DMT: the same law as `normal = "dmt"`.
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
    pub materials: Vec<String>,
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

/// The default law of `[contact]`.
pub fn default_law(src: &Source, c: &ContactDef) -> Result<ContactLaw, ScenarioError> {
    law(
        src,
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
    )
}

/// Gives every `[[contact.pair]]` its law, restitution and friction.
pub fn add_pairs(
    src: &Source,
    scn: &Scenario,
    materials: &Materials,
    sim: &mut Simulation,
) -> Result<(), ScenarioError> {
    let c = &scn.contact;
    let mut seen: Vec<(u32, u32)> = Vec::new();
    for (k, p) in c.pairs.iter().enumerate() {
        let path = format!("contact.pair[{k}]");
        let [a, b] = p.materials.as_slice() else {
            return Err(src.error(
                &format!("{path}.materials"),
                format!("must name exactly two materials ({} given)", p.materials.len()),
            ));
        };
        let (a, b) = (materials.id(&format!("{path}.materials"), a)?, materials.id(&format!("{path}.materials"), b)?);
        let key = (a.0.min(b.0), a.0.max(b.0));
        if let Some(first) = seen.iter().position(|k| *k == key) {
            return Err(src.error(
                &format!("{path}.materials"),
                format!("this pair is also contact.pair[{first}]: give each pair once"),
            ));
        }
        seen.push(key);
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
                src,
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

    Ok(())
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
    let LawFields { kn, nd, tangential, kt, td, clip, .. } = f;
    let (normal, cohesion) = adhesion_as_normal(src, path, f.normal, f.cohesion)?;
    let work_of_adhesion = || {
        f.work_of_adhesion.ok_or_else(|| {
            src.error(&format!("{path}.normal"), "an adhesive normal law needs `work_of_adhesion` (J/m2)")
        })
    };
    if kn.is_some() && normal != NormalKind::Linear {
        return Err(src.error(
            &format!("{path}.normal_stiffness"),
            "only the linear normal law takes a stiffness (Hertz, JKR and DMT use the materials' moduli)",
        ));
    }
    let normal = match normal {
        NormalKind::Hertz => NormalModel::Hertz { damping: damping(nd) },
        NormalKind::Jkr => NormalModel::Jkr { damping: damping(nd), work_of_adhesion: work_of_adhesion()? },
        NormalKind::Dmt => NormalModel::Dmt { damping: damping(nd), work_of_adhesion: work_of_adhesion()? },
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
    let cohesion = match cohesion {
        CohesionKind::None => CohesionModel::None,
        CohesionKind::Sjkr => {
            CohesionModel::Sjkr { energy_density: need("cohesion_energy_density", f.cohesion_energy_density, "J/m3")? }
        }
        // Read as the normal law by `adhesion_as_normal`.
        CohesionKind::Jkr | CohesionKind::Dmt => CohesionModel::None,
        CohesionKind::Capillary => CohesionModel::Capillary {
            surface_tension: need("surface_tension", f.surface_tension, "N/m")?,
            contact_angle: need("contact_angle_deg", f.contact_angle_deg, "degrees")?.to_radians(),
            volume: need("liquid_volume", f.liquid_volume, "m3")?,
        },
    };
    let law =
        ContactLaw { normal, tangential, rolling, twisting: TwistingModel::None, cohesion, clip_attractive: clip }
            .with_twisting(f.twisting);
    law.validate(path).map_err(|e| src.engine(path, e))?;
    Ok(law)
}

/// JKR and DMT adhesion change the elastic law: `cohesion = "jkr"` (or `"dmt"`) on the Hertz
/// law is read as `normal = "jkr"` (or `"dmt"`) without cohesion.
fn adhesion_as_normal(
    src: &Source,
    path: &str,
    normal: NormalKind,
    cohesion: CohesionKind,
) -> Result<(NormalKind, CohesionKind), ScenarioError> {
    let as_normal = match cohesion {
        CohesionKind::Jkr => NormalKind::Jkr,
        CohesionKind::Dmt => NormalKind::Dmt,
        _ => return Ok((normal, cohesion)),
    };
    match normal {
        NormalKind::Hertz => Ok((as_normal, CohesionKind::None)),
        NormalKind::Linear => Err(src.error(
            &format!("{path}.cohesion"),
            "JKR and DMT adhesion are built on the Hertz law: they need normal = \"hertz\" (or normal = \"jkr\" / \"dmt\")",
        )),
        NormalKind::Jkr | NormalKind::Dmt => Err(src.error(
            &format!("{path}.cohesion"),
            "the normal law is adhesive already: name the adhesion once (normal = \"jkr\" or \"dmt\", no cohesion)",
        )),
    }
}
