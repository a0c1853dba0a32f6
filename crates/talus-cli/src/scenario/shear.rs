//! `[domain.shear]`: Lees–Edwards simple shear of the periodic box, optionally at a held
//! normal stress.

use talus::boundary::Shear;
use talus::Simulation;

use super::error::{ScenarioError, Source};
use super::schema::{DomainDef, ShearAnalysisDef};

/// The shear of the domain, checked: a finite rate, two different axes named x, y or z, both
/// periodic.
pub(super) fn of(src: &Source, domain: &DomainDef) -> Result<Option<Shear>, ScenarioError> {
    let Some(def) = &domain.shear else {
        return Ok(None);
    };
    let axis = |field: &str, name: &str| match name {
        "x" => Ok(0),
        "y" => Ok(1),
        "z" => Ok(2),
        other => {
            Err(src
                .error(&format!("domain.shear.{field}"), format!("\"{other}\" is invalid: one of \"x\", \"y\", \"z\"")))
        }
    };
    let (flow, gradient) = (axis("flow", &def.flow)?, axis("gradient", &def.gradient)?);
    if flow == gradient {
        return Err(src.error("domain.shear.gradient", "the gradient axis must differ from the flow axis"));
    }
    for (field, k, name) in [("flow", flow, &def.flow), ("gradient", gradient, &def.gradient)] {
        if !domain.periodic[k] {
            return Err(src.error(
                &format!("domain.shear.{field}"),
                format!("Lees-Edwards shear needs the {field} axis ({name}) periodic: set domain.periodic"),
            ));
        }
    }
    if !def.rate.is_finite() {
        return Err(src.error("domain.shear.rate", format!("{} is invalid: must be a finite rate (1/s)", def.rate)));
    }
    Ok(Some(Shear { flow, gradient, rate: def.rate }))
}

/// Holds the shear plane's normal stress when `[domain.shear]` gives a pressure: a servo on
/// the gradient length, with its speed limit, gain and ramp checked.
pub(super) fn hold_pressure(src: &Source, domain: &DomainDef, sim: &mut Simulation) -> Result<(), ScenarioError> {
    let Some(def) = &domain.shear else {
        return Ok(());
    };
    let Some(pressure) = def.pressure else {
        for (field, given) in
            [("max_speed", def.max_speed.is_some()), ("gain", def.gain.is_some()), ("ramp", def.ramp != 0.0)]
        {
            if given {
                return Err(
                    src.error(&format!("domain.shear.{field}"), "only a shear with a `pressure` has a servo to set")
                );
            }
        }
        return Ok(());
    };
    let Some(max_speed) = def.max_speed else {
        return Err(
            src.error("domain.shear.pressure", "a shear pressure needs `max_speed` (m/s), the servo's speed limit")
        );
    };
    if !(pressure.is_finite() && pressure > 0.0) {
        return Err(
            src.error("domain.shear.pressure", format!("{pressure} is invalid: must be a finite pressure > 0 (Pa)"))
        );
    }
    sim.hold_shear_pressure(pressure, max_speed, def.gain, def.ramp).map_err(|e| src.engine("domain.shear", e))
}

/// `[analysis] shear` needs a sheared domain and a finite start time ≥ 0.
pub(super) fn check_analysis(src: &Source, domain: &DomainDef, def: &ShearAnalysisDef) -> Result<(), ScenarioError> {
    if domain.shear.is_none() {
        return Err(src.error("analysis.shear", "the shear analysis needs a sheared domain ([domain.shear])"));
    }
    if !(def.from.is_finite() && def.from >= 0.0) {
        return Err(
            src.error("analysis.shear.from", format!("{} is invalid: must be a finite time >= 0 (s)", def.from))
        );
    }
    Ok(())
}
