//! The snapshot: the particles of the analysed frame as shaded spheres.

use anyhow::{bail, Result};
use talus::glam::DVec3;

use super::run_data::RunData;
use super::Report;
use crate::render::raster::{self, Scene};
use crate::render::{colormap, PALETTE, VIRIDIS};

/// The snapshot picture.
pub(super) fn snapshot(d: &RunData, rep: &mut Report) -> Result<()> {
    let RunData { dir, scn, def, g, .. } = d;
    let (view, t_last) = (d.view, d.t_last);
    let depth_ok = |x: DVec3| def.picture.depth.is_none_or(|[a, b]| (a..=b).contains(&view.depth(x)));
    let keep: Vec<usize> = (0..g.id.len()).filter(|&i| depth_ok(g.x[i])).collect();
    let field: Vec<f64> = match def.picture.color.as_str() {
        "speed" => g.v.iter().map(|v| v.length()).collect(),
        "size" => g.r.iter().map(|r| 2.0 * r).collect(),
        "material" => g.material.iter().map(|&m| m as f64).collect(),
        "force" => g.f.iter().map(|f| f.length()).collect(),
        "height" => g.x.iter().map(|x| x.z).collect(),
        other => bail!("analysis.picture.color: `{other}` is not one of speed, size, material, force, height"),
    };
    let (lo, hi) =
        keep.iter().map(|&i| field[i]).fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v), a.1.max(v)));
    let material = def.picture.color == "material";
    let colors: Vec<[u8; 3]> = keep
        .iter()
        .map(|&i| {
            if material {
                PALETTE[g.material[i] % PALETTE.len()]
            } else {
                colormap(&VIRIDIS, (field[i] - lo) / (hi - lo).max(1e-300))
            }
        })
        .collect();
    let xs: Vec<DVec3> = keep.iter().map(|&i| g.x[i]).collect();
    let rs: Vec<f64> = keep.iter().map(|&i| g.r[i]).collect();
    let unit = match def.picture.color.as_str() {
        "speed" => "speed (m/s)",
        "size" => "diameter (m)",
        "force" => "|force| (N)",
        "height" => "z (m)",
        _ => "material",
    };
    let title = format!("{}  t = {:.3} s, {} grains", scn.title.clone().unwrap_or_default(), t_last, g.id.len());
    let scene = Scene {
        positions: &xs,
        radii: &rs,
        colors: &colors,
        view,
        width: def.picture.width.clamp(200, 8000),
        title,
        colorbar: (!material && lo.is_finite()).then(|| (unit.to_string(), lo, hi, &VIRIDIS[..])),
    };
    let (pix, _) = raster::spheres(&scene);
    raster::save(&pix, &dir.join("snapshot.png"))?;
    rep.files.push("snapshot.png".into());

    Ok(())
}
