//! `talus check`: what a scenario would do, without running it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use talus::contact::{CohesionModel, RollingModel};
use talus::{ContactLaw, Damping, MaterialId, NormalModel, TangentialModel};

use super::load;
use crate::scenario::{self, BYTES_PER_PARTICLE};
use crate::sweep;

/// The arguments of `talus check`.
#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML); omit it to check the built-in default
    scenario: Option<PathBuf>,
}

fn damping_name(d: Damping) -> String {
    match d {
        Damping::None => "undamped".into(),
        Damping::Restitution => "damping from restitution".into(),
        Damping::PerMass(g) => format!("damping {g} 1/s per unit mass"),
    }
}

fn describe(law: &ContactLaw) -> String {
    let n = match law.normal {
        NormalModel::Hertz { damping } => format!("Hertz, {}", damping_name(damping)),
        NormalModel::Linear { stiffness, damping } => {
            format!("linear kn = {stiffness:.4e} N/m, {}", damping_name(damping))
        }
    };
    let t = match law.tangential {
        TangentialModel::Frictionless => "frictionless".to_string(),
        TangentialModel::Mindlin { damping } => format!("Mindlin, {}", damping_name(damping)),
        TangentialModel::Linear { stiffness, damping } => {
            format!("linear kt = {stiffness:.4e} N/m, {}", damping_name(damping))
        }
    };
    let r = match law.rolling {
        RollingModel::None => String::new(),
        RollingModel::ConstantTorque => "; rolling: constant torque".into(),
        RollingModel::Epsd { damping_ratio } => format!("; rolling: EPSD (damping ratio {damping_ratio})"),
    };
    let c = match law.cohesion {
        CohesionModel::None => String::new(),
        CohesionModel::Sjkr { energy_density } => format!("; cohesion: SJKR {energy_density:.3e} J/m3"),
        CohesionModel::Jkr { work_of_adhesion } => format!("; cohesion: JKR {work_of_adhesion} J/m2"),
        CohesionModel::Dmt { work_of_adhesion } => format!("; cohesion: DMT {work_of_adhesion} J/m2"),
        CohesionModel::Capillary { surface_tension, contact_angle, volume } => format!(
            "; cohesion: liquid bridge gamma {surface_tension} N/m, angle {:.1} deg, volume {volume:.3e} m3",
            contact_angle.to_degrees()
        ),
    };
    format!(
        "normal {n}; tangential {t}{r}{}{c}{}",
        if law.twisting { "; twisting resistance" } else { "" },
        if law.clip_attractive { "; attractive force clipped" } else { "" }
    )
}

/// Single-thread speed of the default scenario on the 2-core development machine
/// (`talus run`, 7.6e6 particle-steps/s measured).
const PARTICLE_STEPS_PER_SECOND: f64 = 7.5e6;

/// Runs `talus check`.
pub fn main(args: Args) -> ExitCode {
    let path = args.scenario.as_deref();
    let (name, text, mut built) = match load(path) {
        Ok(x) => x,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // Every variant of a sweep is built too: a bad `set` is found before any run.
    let vars = match sweep::variants(&name, &text) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    let base = path.and_then(|p| p.parent()).unwrap_or(Path::new(""));
    for x in &vars {
        if let Err(e) = scenario::build_in(&format!("{name} (variant {}, as rewritten)", x.name), base, &x.text) {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    }
    let sim = &mut built.sim;
    let dt = sim.config().dt;
    let n0 = sim.particles().len() as u64;
    let total = n0 + built.pending_pour;
    println!("Scenario {name}{}", built.scenario.title.as_ref().map_or(String::new(), |t| format!(": {t}")));
    println!("Particles: {n0} placed at the start, {} to pour, {total} in all", built.pending_pour);
    if !vars.is_empty() {
        let names: Vec<&str> = vars.iter().map(|x| x.name.as_str()).collect();
        println!("Sweep: {} variants, each checked: {}", vars.len(), names.join(", "));
    }
    println!("Materials:");
    for m in sim.materials() {
        println!(
            "  {:<12} E = {:.3e} Pa, nu = {}, rho = {} kg/m3, e = {}, mu = {}",
            m.name, m.youngs_modulus, m.poisson, m.density, m.restitution, m.friction
        );
    }
    println!("Contact laws by material pair:");
    let nm = sim.materials().len();
    for a in 0..nm {
        for b in a..nm {
            match sim.pair_props(MaterialId(a as u32), MaterialId(b as u32)) {
                Ok(p) => println!(
                    "  {}-{}: {}; e = {:.3}, mu = {:.3}, mu_r = {:.3}, E* = {:.3e} Pa, G* = {:.3e} Pa",
                    sim.materials()[a].name,
                    sim.materials()[b].name,
                    describe(&p.law),
                    p.restitution,
                    p.friction,
                    p.rolling_friction,
                    p.e_star,
                    p.g_star
                ),
                Err(e) => {
                    eprintln!("error: {e}");
                    return ExitCode::from(2);
                }
            }
        }
    }
    println!("Walls: {}", sim.walls().len());
    for (k, w) in sim.walls().iter().enumerate() {
        let kind = match &w.shape {
            talus::WallShape::Plane { .. } => "plane".to_string(),
            talus::WallShape::Rect { .. } => "rectangle".to_string(),
            talus::WallShape::Revolution { r0, r1, inside, .. } => {
                format!(
                    "{} {}",
                    if r0 == r1 { "cylinder" } else { "cone" },
                    if *inside { "(inside)" } else { "(outside)" }
                )
            }
            talus::WallShape::Mesh(m) => format!("mesh of {} triangles", m.triangles.len()),
        };
        let moving = if w.motion.is_static() { "" } else { ", moving" };
        println!(
            "  wall[{k}]: {kind}, material '{}'{}{moving}",
            sim.materials()[w.material.0 as usize].name,
            if w.rigid { ", rigid" } else { "" }
        );
    }
    if !sim.outlet_removed().is_empty() {
        println!("Outlets: {}", sim.outlet_removed().len());
    }
    match &built.critical {
        Some(c) => println!("Time step: critical {:.4e} s, set by {}", c.dt, c.limiter),
        None => println!("Time step: no particles, no critical step"),
    }
    println!(
        "           chosen {dt:.4e} s ({}; {:.3} of critical)",
        if built.dt_auto { "auto" } else { "from the file" },
        built.critical.as_ref().map_or(f64::NAN, |c| dt / c.dt)
    );
    println!(
        "Steps: {} ({:.4} s simulated); a VTK frame every {} steps ({} frames), a series row every {} steps",
        built.steps,
        built.steps as f64 * dt,
        built.frame_every,
        built.steps / built.frame_every + 1,
        built.series_every
    );
    let mem = total as f64 * BYTES_PER_PARTICLE;
    println!("Estimated memory: {:.1} MB ({BYTES_PER_PARTICLE:.0} B per particle)", mem / 1e6);
    // A poured particle is present, on average, from the middle of its pour window on.
    let t_end = built.steps as f64 * dt;
    let poured: f64 =
        sim.pours().iter().map(|p| p.total() as f64 * (t_end - 0.5 * (p.start + p.end.min(t_end))).max(0.0) / dt).sum();
    let particle_steps = n0 as f64 * built.steps as f64 + poured;
    println!(
        "Estimated run time: {:.0} s on one core (at {PARTICLE_STEPS_PER_SECOND:.1e} particle-steps/s)",
        particle_steps / PARTICLE_STEPS_PER_SECOND
    );
    #[cfg(feature = "gpu")]
    {
        let g = &built.scenario.gpu;
        let opts = talus_gpu::GpuOptions { slots: g.slots, max_neighbors: g.max_neighbors, ..Default::default() };
        let chosen = built.scenario.run.backend == scenario::Backend::Gpu;
        match sim.device_setup().map_err(talus_gpu::GpuError::from).and_then(|s| talus_gpu::check_supported(&s)) {
            Ok(()) => {
                // The grid has at most about four cells per particle (or 10^5).
                let cells = (4 * total).max(100_000);
                let bytes = talus_gpu::device_memory(total, cells, &opts);
                println!(
                    "GPU backend{}: supported; about {:.1} MB of device memory ({} B per particle with {} history slots and {} neighbours)",
                    if chosen { " (chosen in [run])" } else { "" },
                    bytes as f64 / 1e6,
                    talus_gpu::layout::bytes_per_particle(opts.slots, opts.max_neighbors),
                    opts.slots,
                    opts.max_neighbors
                );
            }
            Err(e) if chosen => {
                eprintln!("error: run.backend = \"gpu\": {e}");
                return ExitCode::from(2);
            }
            Err(e) => println!("GPU backend: not available for this scenario: {e}"),
        }
    }
    println!("OK");
    ExitCode::SUCCESS
}
