//! `talus render RUN_DIR` and the report at the end of `talus run`: reads a finished run's
//! frames, contacts and time series back from disk, applies the analyses the scenario's
//! `[analysis]` table asks for (`docs/analysis.md`), and writes `analysis.json`, `report.md`
//! and PNG pictures and plots into the run folder.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::Serialize;
use talus::analysis::{bulk, discharge, forces, repose, segregation};
use talus::glam::DVec3;

use crate::render::plot::{Plot, Series, Style};
use crate::render::raster::{self, Chain, Scene, View};
use crate::render::{colormap, FORCE, PALETTE, VIRIDIS};
use crate::scenario::{AnalysisDef, BulkDef, DischargeDef, ForcesDef, ReposeDef};
use crate::vtk::read as vtu;

// ---------------------------------------------------------------------------------------
// Results.

/// Everything measured on one run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Report {
    /// Simulated time of the analysed frame (s).
    pub time: f64,
    /// Particles in it.
    pub particles: usize,
    /// Angle of repose.
    pub repose: Option<repose::HeapFit>,
    /// Force statistics.
    pub forces: Option<ForcesOut>,
    /// Intruder.
    pub intruder: Option<IntruderOut>,
    /// Segregation.
    pub segregation: Option<SegregationOut>,
    /// Discharge.
    pub discharge: Option<DischargeOut>,
    /// Bulk.
    pub bulk: Option<bulk::Bulk>,
    /// Pictures and other files written into the run folder.
    pub files: Vec<String>,
}

/// Force statistics, with the layer normalisation used.
#[derive(Debug, Clone, Serialize)]
pub struct ForcesOut {
    /// Layers whose mean each force was divided by.
    pub layers: usize,
    /// The statistics.
    #[serde(flatten)]
    pub stats: forces::ForceStats,
}

/// Intruder track.
#[derive(Debug, Clone, Serialize)]
pub struct IntruderOut {
    /// Id.
    pub id: u64,
    /// Radius (m).
    pub radius: f64,
    /// Times (s).
    pub time: Vec<f64>,
    /// Centre heights (m).
    pub height: Vec<f64>,
    /// Bed surface (m).
    pub surface: Vec<f64>,
    /// Height gained (m).
    pub gain: f64,
    /// Rise speed (m/s).
    pub speed: f64,
    /// First time at the surface (s).
    pub surfaced_at: Option<f64>,
}

/// Segregation index over time.
#[derive(Debug, Clone, Serialize)]
pub struct SegregationOut {
    /// Split radius (m).
    pub split_radius: f64,
    /// (t, S) samples.
    pub index: Vec<(f64, f64)>,
}

/// Discharge.
#[derive(Debug, Clone, Serialize)]
pub struct DischargeOut {
    /// Outlet.
    pub outlet: usize,
    /// (t, kg) samples.
    pub mass: Vec<(f64, f64)>,
    /// Steady rate (kg/s).
    pub rate: Option<f64>,
    /// Its standard error.
    pub rate_stderr: Option<f64>,
    /// Steady window (s).
    pub window: Option<(f64, f64)>,
    /// Mass at the window's ends (kg).
    pub mass_window: Option<(f64, f64)>,
    /// Largest relative deviation of a local rate in the window.
    pub max_deviation: Option<f64>,
    /// Relative std of the local rates in the window.
    pub relative_std: Option<f64>,
    /// Local rates (t, kg/s).
    pub local: Vec<(f64, f64)>,
    /// Orifice diameter (m), if given.
    pub orifice_diameter: Option<f64>,
    /// Bulk density of the fill (kg/m³), if a region was given.
    pub bulk_density: Option<f64>,
    /// Mean grain diameter (m) of the analysed frame.
    pub grain_diameter: f64,
}

// ---------------------------------------------------------------------------------------
// Reading a run back.

/// Particles of one frame.
struct Grains {
    id: Vec<u64>,
    x: Vec<DVec3>,
    r: Vec<f64>,
    material: Vec<usize>,
    v: Vec<DVec3>,
    f: Vec<DVec3>,
}

fn grains(file: &Path) -> Result<Grains> {
    let fr = vtu::read(file)?;
    let v3 =
        |name: &str| -> Result<Vec<DVec3>> { Ok(fr.vector(name, file)?.into_iter().map(DVec3::from_array).collect()) };
    Ok(Grains {
        id: fr.scalar("id", file)?.iter().map(|&v| v as u64).collect(),
        x: fr.points.iter().map(|&p| DVec3::from_array(p)).collect(),
        r: fr.scalar("radius", file)?.to_vec(),
        material: fr.scalar("material", file)?.iter().map(|&v| v as usize).collect(),
        v: v3("velocity")?,
        f: v3("force")?,
    })
}

/// Contacts of one frame.
struct Contacts {
    a: Vec<u64>,
    b: Vec<i64>,
    ends: Vec<(DVec3, DVec3)>,
    fn_: Vec<f64>,
}

fn contacts(file: &Path) -> Result<Contacts> {
    let fr = vtu::read(file)?;
    let p = &fr.points;
    if p.is_empty() {
        // A frame without contacts has no cells, hence no cell data.
        return Ok(Contacts { a: Vec::new(), b: Vec::new(), ends: Vec::new(), fn_: Vec::new() });
    }
    // The signed magnitude; frames written before it existed held it as `normal_force`.
    let fn_ = fr.scalar("normal_force_magnitude", file).or_else(|_| fr.scalar("normal_force", file))?.to_vec();
    Ok(Contacts {
        a: fr.scalar("a", file)?.iter().map(|&v| v as u64).collect(),
        b: fr.scalar("b", file)?.iter().map(|&v| v as i64).collect(),
        ends: p.chunks_exact(2).map(|c| (DVec3::from_array(c[0]), DVec3::from_array(c[1]))).collect(),
        fn_,
    })
}

fn frames(dir: &Path, pvd: &str) -> Result<Vec<(f64, PathBuf)>> {
    let path = dir.join(pvd);
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let f: Vec<(f64, PathBuf)> = crate::vtk::read_pvd(&text).into_iter().map(|e| (e.time, dir.join(e.file))).collect();
    if f.is_empty() {
        bail!("{}: no frames", path.display());
    }
    Ok(f)
}

/// Columns of series.csv by header name.
fn series(dir: &Path) -> Result<HashMap<String, Vec<f64>>> {
    let path = dir.join("series.csv");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(str::to_string).collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); header.len()];
    for l in lines {
        let vals: Vec<f64> = l.split(',').map(|v| v.trim().parse().unwrap_or(f64::NAN)).collect();
        if vals.len() == header.len() {
            for (c, v) in cols.iter_mut().zip(vals) {
                c.push(v);
            }
        }
    }
    Ok(header.into_iter().zip(cols).collect())
}

/// The scenario stored in a run folder, parsed, with its analysis table (default if absent).
fn scenario_of(dir: &Path) -> Result<crate::scenario::Scenario> {
    let path = dir.join("scenario.toml");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: not a run folder (no scenario.toml)", dir.display()))?;
    crate::scenario::parse(&path.display().to_string(), &text).map_err(|e| anyhow::anyhow!("{e}"))
}

// ---------------------------------------------------------------------------------------
// The analysis.

fn region_box(r: &crate::scenario::RegionDef) -> bulk::Sample {
    bulk::Sample { min: DVec3::from_array(r.min), max: DVec3::from_array(r.max) }
}

fn inside(x: DVec3, r: &crate::scenario::RegionDef) -> bool {
    x.cmpge(DVec3::from_array(r.min)).all() && x.cmple(DVec3::from_array(r.max)).all()
}

/// What every section of a report reads: the run folder, its scenario and analysis table, the
/// particle frames and the last of them.
struct RunData {
    dir: PathBuf,
    scn: crate::scenario::Scenario,
    def: AnalysisDef,
    pframes: Vec<(f64, PathBuf)>,
    g: Grains,
    view: View,
    mean_d: f64,
    t_last: f64,
}

/// Analyses the run in `dir` and writes `analysis.json`, `report.md` and the pictures there.
pub fn render(dir: &Path) -> Result<Report> {
    let scn = scenario_of(dir)?;
    let def = scn.analysis.clone().unwrap_or_default();
    let pframes = frames(dir, "particles.pvd").context("talus render needs the VTK frames (output.vtk = true)")?;
    let (t_last, last_file) = pframes.last().cloned().expect("non-empty");
    let g = grains(&last_file)?;
    let mut rep = Report { time: t_last, particles: g.id.len(), ..Default::default() };
    let mean_d = if g.r.is_empty() { 0.0 } else { 2.0 * g.r.iter().sum::<f64>() / g.r.len() as f64 };
    let view = View::parse(&def.picture.view)
        .with_context(|| format!("analysis.picture.view: `{}` is not one of xz, yz, xy", def.picture.view))?;
    let d = RunData { dir: dir.to_path_buf(), scn, def, pframes, g, view, mean_d, t_last };
    snapshot(&d, &mut rep)?;
    // The last contacts frame, if the run wrote them.
    let cont = match frames(dir, "contacts.pvd").ok() {
        Some(cf) => Some(contacts(&cf.last().expect("non-empty").1)?),
        None => None,
    };
    if let (Some(fdef), Some(c)) = (&d.def.forces, &cont) {
        forces_section(&d, fdef, c, &mut rep)?;
    }
    if let Some(rd) = &d.def.repose {
        repose_section(&d, rd, &mut rep)?;
    }
    if d.def.intruder.is_some() || d.def.segregation.is_some() {
        tracks_section(&d, &mut rep)?;
    }
    if let Some(dd) = &d.def.discharge {
        discharge_section(&d, dd, &mut rep)?;
    }
    if let Some(bd) = &d.def.bulk {
        bulk_section(&d, bd, cont.as_ref(), &mut rep)?;
    }
    crate::output::write_atomic(&dir.join("analysis.json"), serde_json::to_string_pretty(&rep)?.as_bytes())
        .with_context(|| format!("cannot write {}", dir.join("analysis.json").display()))?;
    crate::output::write_atomic(&dir.join("report.md"), text(&rep, d.scn.title.as_deref()).as_bytes())
        .with_context(|| format!("cannot write {}", dir.join("report.md").display()))?;
    Ok(rep)
}

/// The snapshot picture.
fn snapshot(d: &RunData, rep: &mut Report) -> Result<()> {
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

/// Contact-force statistics, the network picture and the strong network.
fn forces_section(d: &RunData, fdef: &ForcesDef, c: &Contacts, rep: &mut Report) -> Result<()> {
    let RunData { dir, def, g, .. } = d;
    let (view, mean_d) = (d.view, d.mean_d);
    let sel: Vec<usize> = (0..c.a.len())
        .filter(|&k| c.b[k] >= 0 && fdef.region.as_ref().is_none_or(|r| inside(0.5 * (c.ends[k].0 + c.ends[k].1), r)))
        .collect();
    let f: Vec<f64> = sel.iter().map(|&k| c.fn_[k]).collect();
    let z: Vec<f64> = sel.iter().map(|&k| 0.5 * (c.ends[k].0.z + c.ends[k].1.z)).collect();
    let layers = fdef.layers.unwrap_or(1).max(1);
    let x = forces::normalise_by_layer(&f, &z, layers);
    if let Some(s) = forces::force_statistics(&f, Some(&x), &forces::ForceOptions::default()) {
        let mut p = Plot::new("Normal contact forces", "f / <f>", "P(f / <f>)");
        p.log_y = true;
        p.notes_low = true;
        p.series.push(Series::new("measured", s.pdf.iter().map(|q| (q.0, q.1)).collect(), Style::Points));
        let fit: Vec<(f64, f64)> = (0..=40)
            .map(|k| s.fit_range.0 + (s.fit_range.1 - s.fit_range.0) * k as f64 / 40.0)
            .map(|x| (x, s.tail_prefactor * (-s.beta * x).exp()))
            .collect();
        p.series.push(Series::new(format!("exp(-{:.2} f/<f>)", s.beta), fit, Style::Dashed));
        p.notes.push(format!("{} contacts, <f> = {:.3e} N", s.contacts, s.mean));
        p.notes.push(format!("beta = {:.2} +/- {:.2}", s.beta, s.beta_stderr));
        p.notes.push(format!("{:.1} % above the mean", 100.0 * s.fraction_above_mean));
        p.save(&dir.join("force_pdf.png"))?;
        rep.files.push("force_pdf.png".into());
        // Network: a slab through the middle of the view depth.
        let depths: Vec<f64> = g.x.iter().map(|&x| view.depth(x)).collect();
        let (dlo, dhi) = depths.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &d| (a.0.min(d), a.1.max(d)));
        let mid = 0.5 * (dlo + dhi);
        let half = 0.5 * fdef.slab.unwrap_or(4.0 * mean_d);
        let in_slab = |x: DVec3| (view.depth(x) - mid).abs() <= half;
        let slab: Vec<usize> = (0..g.id.len()).filter(|&i| in_slab(g.x[i])).collect();
        let sx: Vec<DVec3> = slab.iter().map(|&i| g.x[i]).collect();
        let sr: Vec<f64> = slab.iter().map(|&i| g.r[i]).collect();
        let grey = vec![[225, 225, 225]; sx.len()];
        let scene = Scene {
            positions: &sx,
            radii: &sr,
            colors: &grey,
            view,
            width: def.picture.width.clamp(200, 8000),
            title: format!("Force network, slab {:.1} mm thick: width and colour follow f/<f>", 2e3 * half),
            colorbar: Some(("f / <f>".into(), 0.0, 3.0, &FORCE[..])),
        };
        let (mut pix, frame) = raster::spheres(&scene);
        let mut lines: Vec<Chain> = sel
            .iter()
            .zip(&x)
            .filter(|(&k, _)| in_slab(0.5 * (c.ends[k].0 + c.ends[k].1)))
            .map(|(&k, &xk)| Chain { a: c.ends[k].0, b: c.ends[k].1, x: xk })
            .collect();
        raster::chains(&mut pix, &frame, view, &mut lines, 3.0);
        raster::save(&pix, &dir.join("force_network.png"))?;
        rep.files.push("force_network.png".into());
        // The strong network (contacts above the mean), whole sample, for ParaView.
        let strong: Vec<usize> = (0..sel.len()).filter(|&q| x[q] > 1.0).collect();
        let segs: Vec<([f64; 3], [f64; 3])> =
            strong.iter().map(|&q| (c.ends[sel[q]].0.to_array(), c.ends[sel[q]].1.to_array())).collect();
        let xs_strong: Vec<f64> = strong.iter().map(|&q| x[q]).collect();
        crate::output::write_atomic(
            &dir.join("strong_network.vtu"),
            &crate::output::frames::lines_vtu(&segs, "f_over_mean", &xs_strong),
        )
        .with_context(|| format!("cannot write {}", dir.join("strong_network.vtu").display()))?;
        rep.files.push("strong_network.vtu".into());
        rep.forces = Some(ForcesOut { layers, stats: s });
    }
    Ok(())
}

/// The angle of repose and the heap profile.
fn repose_section(d: &RunData, rd: &ReposeDef, rep: &mut Report) -> Result<()> {
    let RunData { dir, g, .. } = d;
    let sel: Vec<usize> = (0..g.id.len())
        .filter(|&i| rd.above.is_none_or(|z| g.x[i].z > z) && rd.max_speed.is_none_or(|v| g.v[i].length() < v))
        .collect();
    let xs: Vec<DVec3> = sel.iter().map(|&i| g.x[i]).collect();
    let rs: Vec<f64> = sel.iter().map(|&i| g.r[i]).collect();
    let opts = repose::HeapOptions {
        center: rd.center,
        base: rd.base,
        sectors: rd.sectors.unwrap_or(8),
        flank: rd.flank.map_or((0.2, 0.8), |f| (f[0], f[1])),
        bin: None,
    };
    if let Some(h) = repose::heap_angle(&xs, &rs, &opts) {
        // The wedge-averaged profile drawn on both sides of the axis, with the fitted flanks.
        let mut p = Plot::new("Heap profile (mean over wedges, both sides of the axis)", "r (mm)", "h (mm)");
        let mut both: Vec<(f64, f64)> = h.profile.iter().rev().map(|&(r, z)| (-r * 1e3, z * 1e3)).collect();
        both.extend(h.profile.iter().map(|&(r, z)| (r * 1e3, z * 1e3)));
        p.series.push(Series::new("free surface", both, Style::LinePoints));
        let (a, b) = h.line;
        let flank = |sign: f64| {
            vec![
                (sign * h.flank_r.0 * 1e3, (a + b * h.flank_r.0) * 1e3),
                (sign * h.flank_r.1 * 1e3, (a + b * h.flank_r.1) * 1e3),
            ]
        };
        let c_fit = [214, 39, 40];
        p.series.push(Series {
            color: Some(c_fit),
            ..Series::new(format!("flank fit, {:.1} deg", (-b).atan().to_degrees()), flank(1.0), Style::Dashed)
        });
        p.series.push(Series { color: Some(c_fit), ..Series::new("", flank(-1.0), Style::Dashed) });
        p.notes.push(format!(
            "angle of repose {:.1} +/- {:.1} deg ({} wedges)",
            h.angle_deg,
            h.uncertainty_deg,
            h.sector_angles_deg.len()
        ));
        p.notes.push(format!("height {:.1} mm", h.height * 1e3));
        p.save(&dir.join("heap_profile.png"))?;
        rep.files.push("heap_profile.png".into());
        rep.repose = Some(h);
    }
    Ok(())
}

/// The intruder's track and the segregation index, over every frame.
fn tracks_section(d: &RunData, rep: &mut Report) -> Result<()> {
    let RunData { dir, def, pframes, g, .. } = d;
    let split = def.segregation.as_ref().and_then(|s| s.split_radius).unwrap_or_else(|| {
        let (a, b) = g.r.iter().fold((f64::INFINITY, 0.0_f64), |a, &r| (a.0.min(r), a.1.max(r)));
        (a * b).sqrt()
    });
    let mut track = segregation::IntruderTrack::default();
    let mut radius = f64::NAN;
    let mut seg = Vec::new();
    for (t, file) in pframes {
        let fr = grains(file)?;
        if fr.id.is_empty() {
            continue;
        }
        if let Some(idef) = def.intruder.as_ref().filter(|d| *t >= d.from - 1e-12) {
            if let Some(k) = fr.id.iter().position(|&id| id == idef.id) {
                // Heights from the bottom of the bed, which moves with a shaken container.
                let bottoms: Vec<f64> = (0..fr.x.len()).map(|i| fr.x[i].z - fr.r[i]).collect();
                let bottom = talus::analysis::quantile(&bottoms, 0.02);
                let others: (Vec<DVec3>, Vec<f64>) =
                    (0..fr.id.len()).filter(|&i| i != k).map(|i| (fr.x[i], fr.r[i])).unzip();
                let surface = segregation::bed_surface(&others.0, &others.1, 0.95) - bottom;
                track.push(*t, fr.x[k] - DVec3::Z * bottom, surface);
                radius = fr.r[k];
            }
        }
        if def.segregation.as_ref().is_some_and(|d| *t >= d.from - 1e-12) {
            let z: Vec<f64> = fr.x.iter().map(|x| x.z).collect();
            let large: Vec<bool> = fr.r.iter().map(|&r| r > split).collect();
            let floor = (0..fr.x.len()).map(|i| fr.x[i].z - fr.r[i]).fold(f64::INFINITY, f64::min);
            if let Some(s) = segregation::segregation_index(&z, &large, floor) {
                seg.push((*t, s));
            }
        }
    }
    if let (Some(idef), Some(rise)) = (&def.intruder, track.rise(radius)) {
        let mut p =
            Plot::new(&format!("Intruder {} (diameter {:.1} mm)", idef.id, 2e3 * radius), "t (s)", "height (mm)");
        p.ylabel = "height above the bed bottom (mm)".into();
        p.series.push(Series::new("intruder centre", zip(&track.time, &track.height, 1e3), Style::Line));
        p.series.push(Series::new("bed surface", zip(&track.time, &track.surface, 1e3), Style::Dashed));
        p.notes.push(format!("rose {:.1} mm, {:.2} mm/s", rise.gain * 1e3, rise.speed * 1e3));
        p.save(&dir.join("intruder.png"))?;
        rep.files.push("intruder.png".into());
        rep.intruder = Some(IntruderOut {
            id: idef.id,
            radius,
            time: track.time.clone(),
            height: track.height.clone(),
            surface: track.surface.clone(),
            gain: rise.gain,
            speed: rise.speed,
            surfaced_at: rise.surfaced_at,
        });
    }
    if def.segregation.is_some() && !seg.is_empty() {
        let mut p = Plot::new("Segregation index", "t (s)", "S");
        p.series.push(Series::new("S = (<z>_L - <z>_S) / mean height", seg.clone(), Style::Line));
        p.save(&dir.join("segregation.png"))?;
        rep.files.push("segregation.png".into());
        rep.segregation = Some(SegregationOut { split_radius: split, index: seg });
    }
    Ok(())
}

/// The discharge rate from the time series.
fn discharge_section(d: &RunData, dd: &DischargeDef, rep: &mut Report) -> Result<()> {
    let RunData { dir, scn, pframes, .. } = d;
    let mean_d = d.mean_d;
    let s = series(dir)?;
    let col = format!("outlet{}_mass", dd.outlet);
    let (Some(t), Some(m)) = (s.get("time"), s.get(&col)) else {
        bail!("analysis.discharge.outlet: series.csv has no column `{col}` (is there an [[outlet]] {}?)", dd.outlet);
    };
    let fit = discharge::steady_rate(t, m, dd.tolerance.unwrap_or(0.15));
    let bulk_density = match (&dd.bulk_region, dd.opens) {
        (Some(region), opens) => {
            let at = opens.unwrap_or(0.0);
            let (_, file) = pframes.iter().find(|(t, _)| *t >= at - 1e-12).unwrap_or(pframes.last().expect("frames"));
            let fr = grains(file)?;
            let b = bulk::bulk(&fr.x, &fr.r, &[], &region_box(region), 60);
            let rho: Vec<f64> = scn.materials.iter().map(|m| m.density).collect();
            let (mut vs, mut ms) = (0.0, 0.0);
            for i in 0..fr.id.len() {
                if inside(fr.x[i], region) {
                    let v = 4.0 / 3.0 * std::f64::consts::PI * fr.r[i].powi(3);
                    vs += v;
                    ms += v * rho.get(fr.material[i]).copied().unwrap_or(f64::NAN);
                }
            }
            (vs > 0.0).then(|| b.solid_fraction * ms / vs)
        }
        _ => None,
    };
    let mut p = Plot::new("Discharge", "t (s)", "discharged mass (g)");
    p.series.push(Series::new("outlet", zip(t, m, 1e3), Style::Line));
    if let Some(f) = &fit {
        let m0 = f.mass_window.0;
        p.series.push(Series::new(
            format!("steady {:.2} g/s", f.rate * 1e3),
            vec![(f.window.0, m0 * 1e3), (f.window.1, (m0 + f.rate * (f.window.1 - f.window.0)) * 1e3)],
            Style::Dashed,
        ));
        p.notes.push(format!("W = {:.3} g/s, local rates within {:.1} %", f.rate * 1e3, 100.0 * f.max_deviation));
        // Beverloo's rate with the published constants, from the same start.
        if let (Some(d_o), Some(rho_b)) = (dd.orifice_diameter, bulk_density) {
            let w_b = discharge::beverloo_rate(0.58, 1.5, d_o, mean_d, rho_b, 9.81);
            p.series.push(Series::new(
                format!("Beverloo, C = 0.58, k = 1.5: {:.2} g/s", w_b * 1e3),
                vec![(f.window.0, m0 * 1e3), (f.window.1, (m0 + w_b * (f.window.1 - f.window.0)) * 1e3)],
                Style::Dashed,
            ));
        }
    }
    p.save(&dir.join("discharge.png"))?;
    rep.files.push("discharge.png".into());
    rep.discharge = Some(DischargeOut {
        outlet: dd.outlet,
        mass: t.iter().copied().zip(m.iter().copied()).collect(),
        rate: fit.as_ref().map(|f| f.rate),
        rate_stderr: fit.as_ref().map(|f| f.rate_stderr),
        window: fit.as_ref().map(|f| f.window),
        mass_window: fit.as_ref().map(|f| f.mass_window),
        max_deviation: fit.as_ref().map(|f| f.max_deviation),
        relative_std: fit.as_ref().map(|f| f.relative_std),
        local: fit.map(|f| f.local).unwrap_or_default(),
        orifice_diameter: dd.orifice_diameter,
        bulk_density,
        grain_diameter: mean_d,
    });
    Ok(())
}

/// Solid fraction and coordination in the last frame.
fn bulk_section(d: &RunData, bd: &BulkDef, cont: Option<&Contacts>, rep: &mut Report) -> Result<()> {
    let RunData { g, .. } = d;
    let index: HashMap<u64, usize> = g.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let pairs: Vec<(usize, usize)> = match cont {
        Some(c) => (0..c.a.len())
            .filter(|&k| c.b[k] >= 0)
            .filter_map(|k| Some((*index.get(&c.a[k])?, *index.get(&(c.b[k] as u64))?)))
            .collect(),
        None => Vec::new(),
    };
    let b = bulk::bulk(&g.x, &g.r, &pairs, &region_box(&bd.region), 80);
    rep.bulk = Some(b);
    Ok(())
}

fn zip(t: &[f64], v: &[f64], s: f64) -> Vec<(f64, f64)> {
    t.iter().zip(v).map(|(&a, &b)| (a, b * s)).collect()
}

/// The report as Markdown text (also printed at the end of `talus run`).
pub fn text(r: &Report, title: Option<&str>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Report: {}\n", title.unwrap_or("run"));
    let _ = writeln!(s, "Analysed frame: t = {:.4} s, {} particles.\n", r.time, r.particles);
    if let Some(h) = &r.repose {
        let (lo, hi) =
            h.sector_angles_deg.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |a, &v| (a.0.min(v), a.1.max(v)));
        let _ = writeln!(
            s,
            "- Angle of repose: {:.1}° ± {:.1}° ({} wedges, {:.1}–{:.1}°), heap height {:.1} mm.",
            h.angle_deg,
            h.uncertainty_deg,
            h.sector_angles_deg.len(),
            lo,
            hi,
            h.height * 1e3
        );
    }
    if let Some(f) = &r.forces {
        let _ = writeln!(
            s,
            "- Contact forces: {} contacts, ⟨f⟩ = {:.3e} N{}; {:.1} % above the mean carry {:.1} % of the force; \
             tail P ∝ exp(−β f/⟨f⟩) with β = {:.2} ± {:.2} over f/⟨f⟩ = {:.1}–{:.1}; below the mean P is {:.2}× its value at the mean.",
            f.stats.contacts,
            f.stats.mean,
            if f.layers > 1 { format!(" (normalised by the mean of {} layers)", f.layers) } else { String::new() },
            100.0 * f.stats.fraction_above_mean,
            100.0 * f.stats.strong_force_share,
            f.stats.beta,
            f.stats.beta_stderr,
            f.stats.fit_range.0,
            f.stats.fit_range.1,
            f.stats.head_ratio
        );
    }
    if let Some(i) = &r.intruder {
        let _ = writeln!(
            s,
            "- Intruder {}: rose {:.1} mm at {:.2} mm/s{}.",
            i.id,
            i.gain * 1e3,
            i.speed * 1e3,
            i.surfaced_at
                .map_or(", did not reach the surface".into(), |t| format!(", reached the surface at t = {t:.2} s"))
        );
    }
    if let Some(g) = &r.segregation {
        let (first, last) = (g.index.first().map_or(f64::NAN, |p| p.1), g.index.last().map_or(f64::NAN, |p| p.1));
        let _ = writeln!(s, "- Segregation index: {first:.3} at the start, {last:.3} at the end.");
    }
    if let Some(d) = &r.discharge {
        match (d.rate, d.window, d.max_deviation) {
            (Some(w), Some(win), Some(dev)) => {
                let _ = writeln!(
                    s,
                    "- Discharge: steady W = {:.3} g/s (± {:.3}) from t = {:.3} to {:.3} s, local rates within {:.1} % of it{}{}.",
                    w * 1e3,
                    d.rate_stderr.unwrap_or(f64::NAN) * 1e3,
                    win.0,
                    win.1,
                    100.0 * dev,
                    d.orifice_diameter.map_or(String::new(), |o| format!("; orifice {:.1} mm", o * 1e3)),
                    d.bulk_density.map_or(String::new(), |rb| format!("; bulk density {rb:.0} kg/m³"))
                );
            }
            _ => {
                let _ = writeln!(s, "- Discharge: no steady flow found.");
            }
        }
    }
    if let Some(b) = &r.bulk {
        let _ = writeln!(
            s,
            "- Bulk: solid fraction {:.3} ± {:.3}, coordination {:.2} ({:.2} without the {:.0} % rattlers), {} grains in the region.",
            b.solid_fraction,
            b.solid_fraction_stderr,
            b.coordination,
            b.coordination_no_rattlers,
            100.0 * b.rattlers,
            b.grains
        );
    }
    if !r.files.is_empty() {
        let _ = writeln!(s, "\nWritten: {}.", r.files.join(", "));
    }
    s
}
