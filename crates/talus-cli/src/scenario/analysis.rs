//! Checks of the `[analysis]` table.

use super::error::{ScenarioError, Source};
use super::schema::{AnalysisDef, RegionDef};

/// Checks the `[analysis]` table before anything runs, so that a typo does not surface only
/// after a long run.
pub fn check(src: &Source, a: &AnalysisDef, outlets: usize) -> Result<(), ScenarioError> {
    if a.at.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
        return Err(src.error("analysis.at", "must be a simulated time >= 0 (s)"));
    }
    let pic = &a.picture;
    if !["speed", "size", "material", "force", "height"].contains(&pic.color.as_str()) {
        return Err(src.error(
            "analysis.picture.color",
            format!("`{}` is not one of speed, size, material, force, height", pic.color),
        ));
    }
    if crate::render::Scale::parse(&pic.scale).is_none() {
        return Err(src.error("analysis.picture.scale", format!("`{}` is not one of clipped, linear, log", pic.scale)));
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
    if let Some(i) = &a.intruder {
        if i.period.is_some_and(|p| !(p.is_finite() && p > 0.0)) {
            return Err(src.error("analysis.intruder.period", "must be > 0 (s)"));
        }
        match (i.every_periods, i.period) {
            (Some(0), _) => return Err(src.error("analysis.intruder.every_periods", "must be at least 1")),
            (Some(_), None) => {
                return Err(src.error("analysis.intruder.every_periods", "needs the shaking's `period` (s)"));
            }
            _ => {}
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
