//! `series.csv`: the whole system's figures over time, one row per sample, appended and
//! flushed a row at a time; and `series_units.csv`, the unit and meaning of every column.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use talus::Simulation;

use super::write_atomic;

/// The columns every series has, with their units and meaning (then six of a sheared box's
/// flow, six per wall, one more per servo wall, and two per outlet, see [`columns`]).
const COLUMNS: [(&str, &str, &str); 11] = [
    ("time", "s", "simulated time"),
    ("step", "1", "steps taken"),
    ("particles", "1", "particles in the system"),
    ("kinetic_translational", "J", "translational kinetic energy, sum of m v^2 / 2"),
    ("kinetic_rotational", "J", "rotational kinetic energy, sum of I w^2 / 2"),
    ("potential_gravity", "J", "gravitational potential energy, -sum of m g . x"),
    ("elastic", "J", "elastic energy stored in the contacts"),
    ("contacts", "1", "contacts, particle-particle and particle-wall"),
    ("coordination", "1", "mean particle contacts per free particle, 2 N_pairs / N_free"),
    ("max_overlap_ratio", "1", "largest overlap over the smaller radius"),
    ("lost", "1", "particles removed so far for leaving the domain"),
];

/// The columns of a box sheared by Lees–Edwards images ([`talus::ShearFlow`]).
const SHEAR_COLUMNS: [(&str, &str, &str); 6] = [
    ("shear_stress", "Pa", "shear stress the flow carries on the shear plane, -(s_fg + s_gf)/2 of the box's mean stress for a positive rate"),
    ("normal_stress", "Pa", "normal stress on the shear plane, s_gg of the box's mean stress (compression positive)"),
    ("friction", "1", "effective friction mu = shear_stress / normal_stress"),
    ("inertial_number", "1", "inertial number I = shear rate x mean diameter / sqrt(normal_stress / grain density)"),
    ("solid_fraction", "1", "the grains' volume over the sheared box's"),
    ("gradient_length", "m", "the sheared box's length across the flow (a shear pressure servo changes it)"),
];

/// What a series has columns for beyond [`COLUMNS`]: a sheared box's flow, its walls (a servo
/// wall also its displacement) and its outlets.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Columns {
    /// The box is sheared by Lees–Edwards images.
    pub sheared: bool,
    pub walls: usize,
    /// The walls with a servo.
    pub servos: Vec<usize>,
    pub outlets: usize,
}

impl Columns {
    /// The columns of `sim`'s series.
    pub fn of(sim: &Simulation) -> Columns {
        let servos = (0..sim.walls().len()).filter(|&w| sim.walls()[w].servo.is_some()).collect();
        let sheared = sim.config().shear.is_some();
        Columns { sheared, walls: sim.walls().len(), servos, outlets: sim.outlet_removed().len() }
    }
}

/// How far each servo wall of `sim` has moved along its normal, towards the grains (m).
pub fn servo_offsets(sim: &Simulation) -> Vec<f64> {
    sim.walls().iter().filter_map(|w| w.servo.as_ref().map(|s| s.offset_at(sim.time()))).collect()
}

/// Every column of a series: (name, unit, meaning).
pub fn columns(of: &Columns) -> Vec<(String, &'static str, String)> {
    let mut c: Vec<(String, &'static str, String)> =
        COLUMNS.iter().map(|(n, u, d)| (n.to_string(), *u, d.to_string())).collect();
    if of.sheared {
        c.extend(SHEAR_COLUMNS.iter().map(|(n, u, d)| (n.to_string(), *u, d.to_string())));
    }
    for w in 0..of.walls {
        for axis in ["x", "y", "z"] {
            c.push((format!("wall{w}_f{axis}"), "N", format!("force of the particles on wall[{w}], {axis} component")));
        }
        for axis in ["x", "y", "z"] {
            c.push((
                format!("wall{w}_t{axis}"),
                "N m",
                format!("torque of the particles on wall[{w}] about its motion's centre, {axis} component"),
            ));
        }
        if of.servos.contains(&w) {
            c.push((format!("wall{w}_servo"), "m", format!("how far wall[{w}]'s servo has moved it along its normal")));
        }
    }
    for o in 0..of.outlets {
        c.push((format!("outlet{o}_count"), "1", format!("particles removed so far by outlet[{o}]")));
        c.push((format!("outlet{o}_mass"), "kg", format!("mass removed so far by outlet[{o}]")));
    }
    c
}

/// `series_units.csv`: a row per column of the series, `column,unit,meaning` (pandas:
/// `pd.read_csv("series_units.csv", index_col="column")`).
pub fn units_csv(of: &Columns) -> Vec<u8> {
    let mut s = String::from("column,unit,meaning\n");
    for (name, unit, meaning) in columns(of) {
        s.push_str(&format!("{name},{unit},\"{}\"\n", meaning.replace('"', "\"\"")));
    }
    s.into_bytes()
}

/// The time series CSV, one row per sample.
pub struct Series {
    out: BufWriter<File>,
    columns: Columns,
}

impl Series {
    /// Creates `path` with its header, and `series_units.csv` beside it.
    pub fn create(path: &Path, of: &Columns) -> io::Result<Self> {
        let mut out = BufWriter::new(File::create(path)?);
        let names: Vec<String> = columns(of).into_iter().map(|c| c.0).collect();
        writeln!(out, "{}", names.join(","))?;
        out.flush()?;
        if let Some(dir) = path.parent() {
            write_atomic(&dir.join("series_units.csv"), &units_csv(of))?;
        }
        Ok(Series { out, columns: of.clone() })
    }

    /// The rows of the series at `path` that a resume at time `t` (s) keeps: the header and
    /// every row up to `t`, a torn last line (a run killed while writing it) left out; `None`
    /// when there is no file. Nothing is written. Anything else that is not a row of the
    /// series (bytes that are not text, a line in the middle that is not numbers) is an error:
    /// a resume never drops rows it cannot read.
    pub fn kept_rows(path: &Path, t: f64) -> Result<Option<String>, String> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: cannot read: {e}", path.display())),
        };
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            format!(
                "{}: byte {} is not text (UTF-8); resuming would lose the rows after it: move the file away to \
                 start the series anew",
                path.display(),
                // Counted from 1, as `cmp` does.
                e.valid_up_to() + 1
            )
        })?;
        // Only whole lines: the last one is torn when it has no line end.
        let whole = match text.rfind('\n') {
            Some(k) => &text[..=k],
            None => "",
        };
        let mut kept = String::new();
        for (k, line) in whole.lines().enumerate() {
            if k == 0 {
                kept.push_str(line);
                kept.push('\n');
                continue;
            }
            let time: f64 = line.split(',').next().and_then(|v| v.parse().ok()).ok_or_else(|| {
                format!(
                    "{}:{}: not a row of the series ({line:.40}); resuming would lose it: move the file away to start \
                     the series anew",
                    path.display(),
                    k + 1
                )
            })?;
            if time <= t * (1.0 + 1e-9) {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        Ok((!kept.is_empty()).then_some(kept))
    }

    /// Continues the series at `path` with the rows [`Series::kept_rows`] kept (or anew,
    /// without them).
    pub fn resume(path: &Path, kept: Option<&str>, of: &Columns) -> io::Result<Self> {
        let Some(kept) = kept else { return Series::create(path, of) };
        write_atomic(path, kept.as_bytes())?;
        let out = BufWriter::new(std::fs::OpenOptions::new().append(true).open(path)?);
        Ok(Series { out, columns: of.clone() })
    }

    /// Appends one row.
    pub fn write_row(&mut self, r: &Row) -> io::Result<()> {
        write!(
            self.out,
            "{:.9e},{},{},{:.9e},{:.9e},{:.9e},{:.9e},{},{:.6},{:.6e},{}",
            r.time,
            r.step,
            r.particles,
            r.kinetic.0,
            r.kinetic.1,
            r.potential,
            r.elastic,
            r.contacts,
            r.coordination,
            r.max_overlap_ratio,
            r.lost
        )?;
        if self.columns.sheared {
            let nan = f64::NAN;
            let f = r.shear.map_or([nan; 6], |f| {
                [f.shear_stress, f.normal_stress, f.friction, f.inertial_number, f.solid_fraction, f.gradient_length]
            });
            f.iter().try_for_each(|x| write!(self.out, ",{x:.9e}"))?;
        }
        let mut servo = r.servo_offsets.iter();
        for w in 0..self.columns.walls {
            let (f, t) = (r.wall_forces[w], r.wall_torques[w]);
            write!(self.out, ",{:.9e},{:.9e},{:.9e},{:.9e},{:.9e},{:.9e}", f.x, f.y, f.z, t.x, t.y, t.z)?;
            if self.columns.servos.contains(&w) {
                write!(self.out, ",{:.12e}", servo.next().copied().unwrap_or(f64::NAN))?;
            }
        }
        for o in 0..self.columns.outlets {
            let (n, kg) = r.outlets[o];
            write!(self.out, ",{n},{kg:.9e}")?;
        }
        writeln!(self.out)?;
        self.out.flush()
    }
}

/// One row of the time series: the whole system's figures at one moment (a distributed run
/// sums them over its ranks).
pub struct Row {
    pub time: f64,
    pub step: u64,
    pub particles: u64,
    /// Translational and rotational kinetic energy (J).
    pub kinetic: (f64, f64),
    pub potential: f64,
    pub elastic: f64,
    pub contacts: u64,
    pub coordination: f64,
    pub max_overlap_ratio: f64,
    pub lost: u64,
    /// A sheared box's flow.
    pub shear: Option<talus::ShearFlow>,
    pub wall_forces: Vec<talus::glam::DVec3>,
    pub wall_torques: Vec<talus::glam::DVec3>,
    /// Each servo wall's displacement (m; see [`servo_offsets`]).
    pub servo_offsets: Vec<f64>,
    pub outlets: Vec<(u64, f64)>,
}

impl Row {
    /// The row of a serial simulation.
    pub fn of(sim: &Simulation) -> Row {
        Row {
            time: sim.time(),
            step: sim.step_count(),
            particles: sim.owned_count() as u64,
            kinetic: sim.kinetic_energy(),
            potential: sim.gravitational_energy(),
            elastic: sim.elastic_energy(),
            contacts: sim.contact_count() as u64,
            coordination: sim.coordination_number(),
            max_overlap_ratio: sim.max_overlap_ratio(),
            lost: sim.lost_particles(),
            shear: sim.shear_flow(),
            wall_forces: sim.wall_forces().to_vec(),
            wall_torques: sim.wall_torques().to_vec(),
            servo_offsets: servo_offsets(sim),
            outlets: sim.outlet_removed().to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_resume_keeps_every_row_up_to_its_time_and_refuses_what_it_cannot_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("series.csv");
        std::fs::write(&p, "time,step\n0.0,0\n0.1,10\n0.2,20\n0.3,3").unwrap();
        // The torn last line goes, and the rows after t = 0.15.
        assert_eq!(Series::kept_rows(&p, 0.15).unwrap().as_deref(), Some("time,step\n0.0,0\n0.1,10\n"));
        assert_eq!(Series::kept_rows(&dir.path().join("none.csv"), 1.0).unwrap(), None);
        std::fs::write(&p, b"time,step\n0.0,0\n0.1,\xff0\n0.2,20\n").unwrap();
        let e = Series::kept_rows(&p, 1.0).unwrap_err();
        assert!(e.contains("byte 21 is not text") && e.contains("move the file away"), "{e}");
        std::fs::write(&p, "time,step\n0.0,0\ngarbage\n0.2,20\n").unwrap();
        assert!(Series::kept_rows(&p, 1.0).unwrap_err().contains("series.csv:3: not a row"));
    }
}
