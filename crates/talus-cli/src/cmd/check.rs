//! `talus check`: what a scenario would do, without running it.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use talus::glam::DVec3;
use talus::{MaterialId, Simulation};

use super::read_scenario;
use crate::scenario::{self, Built, Placement, BYTES_PER_PARTICLE};
use crate::sweep;

/// The arguments of `talus check`.
#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML); omit it to check the built-in default
    scenario: Option<PathBuf>,
}

/// Above this many particles to place, `check` counts them from the regions instead of
/// placing them (a placement of 10⁷ would take minutes and gigabytes).
const PLACE_AT_MOST: f64 = 2e5;

/// Wall-clock time of the trial that times the scenario's own steps.
const TRIAL: Duration = Duration::from_millis(1500);

/// Runs `talus check`.
pub fn main(args: Args) -> ExitCode {
    let path = args.scenario.as_deref();
    match check(path) {
        Ok(()) => {
            println!("OK");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// Builds the scenario (and every variant of a sweep, so that a bad `set` is found before any
/// run) and prints what it would do.
fn check(path: Option<&Path>) -> Result<(), String> {
    let (name, text) = read_scenario(path)?;
    let base = path.and_then(|p| p.parent()).unwrap_or(Path::new(""));
    let placement = placement_for(&name, &text)?;
    let mut built = scenario::build_with(&name, base, &text, placement).map_err(|e| e.to_string())?;
    let vars = sweep::variants(&name, &text).map_err(|e| e.to_string())?;
    for x in &vars {
        let label = format!("{name} (variant {}, as rewritten)", x.name);
        let p = placement_for(&label, &x.text)?;
        scenario::build_with(&label, base, &x.text, p).map_err(|e| e.to_string())?;
    }
    println!("Scenario {name}{}", built.scenario.title.as_ref().map_or(String::new(), |t| format!(": {t}")));
    print_particles(&built);
    if !vars.is_empty() {
        let names: Vec<&str> = vars.iter().map(|x| x.name.as_str()).collect();
        println!("Sweep: {} variants, each checked: {}", vars.len(), names.join(", "));
    }
    print_clumps(&built);
    print_materials(&mut built.sim)?;
    print_walls(&mut built.sim)?;
    print_shear(&built.sim);
    print_schedule(&built);
    print_cost(&built, vars.len());
    #[cfg(feature = "gpu")]
    print_gpu(&mut built)?;
    for n in &built.notes {
        println!("{n}");
    }
    for w in &built.warnings {
        println!("Warning: {w}");
    }
    Ok(())
}

/// Whether `check` places the scenario's particles or counts them: counted when they would be
/// many ([`PLACE_AT_MOST`]).
fn placement_for(name: &str, text: &str) -> Result<Placement, String> {
    let scn = scenario::parse(name, text).map_err(|e| e.to_string())?;
    let to_place: f64 = scn
        .inserts
        .iter()
        .filter(|i| !matches!(i, scenario::InsertDef::Pour { .. }))
        .map(|i| scenario::expected_count(&scn, i).1)
        .sum();
    Ok(if to_place > PLACE_AT_MOST { Placement::Estimate } else { Placement::Place })
}

/// The shapes: each template's spheres, volume and principal moments per unit density (the
/// mass and inertia of each clump are these times its material's density, its size scaled),
/// and the clumps placed.
fn print_clumps(built: &Built) {
    let shapes = &built.scenario.shapes;
    if shapes.is_empty() {
        return;
    }
    let clumps = built.sim.clumps();
    println!(
        "Clumps: {} placed, {} templates (one per insert of a shape)",
        clumps.bodies().len(),
        clumps.templates().len()
    );
    for def in shapes {
        let name = def.name();
        let Some(t) = built.shapes.iter().find(|(n, _)| n == name).map(|(_, t)| t) else { continue };
        let i = t.principal;
        println!(
            "  shape {name}: {} spheres, bounding radius {:.4e} m, volume {:.4e} m3, principal moments / density {:.4e} {:.4e} {:.4e} m5 ({})",
            t.components.len(),
            t.bounding_radius(),
            t.volume,
            i.x,
            i.y,
            i.z,
            match t.integration {
                talus::clump::template::Integration::Exact => "exact".to_string(),
                talus::clump::template::Integration::Lines(n) => format!("by {n}x{n} lines"),
            }
        );
    }
}

fn print_particles(built: &Built) {
    let pour = built.pending_pour;
    match built.estimated {
        Some(n) => println!(
            "Particles: about {n} to place at the start (an estimate from the regions' volumes, spacings and solid \
             fractions: so many are not placed by check; talus run places them and checks their placement), {pour} \
             to pour"
        ),
        None => {
            let n0 = built.sim.particles().len() as u64;
            println!("Particles: {n0} placed at the start, {pour} to pour, {} in all", n0 + pour);
        }
    }
}

fn print_materials(sim: &mut Simulation) -> Result<(), String> {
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
            let p = sim.pair_props(MaterialId(a as u32), MaterialId(b as u32)).map_err(|e| e.to_string())?;
            println!(
                "  {}-{}: {}; e = {:.3}, mu = {:.3}, mu_r = {:.3}, E* = {:.3e} Pa, G* = {:.3e} Pa",
                sim.materials()[a].name,
                sim.materials()[b].name,
                p.law,
                p.restitution,
                p.friction,
                p.rolling_friction,
                p.e_star,
                p.g_star
            );
        }
    }
    Ok(())
}

/// A box sheared by Lees–Edwards images: its rate and axes, and the pressure it holds.
fn print_shear(sim: &Simulation) {
    let Some(s) = sim.config().shear else { return };
    let axis = |k: usize| ["x", "y", "z"][k];
    let held = sim.box_servo().map_or(" at constant volume".to_string(), |servo| {
        format!(
            ", its top face a servo holding {:.4e} N (gain {:.3e} m/(N s), at most {} m/s)",
            servo.target,
            servo.gain_now(),
            servo.max_speed
        )
    });
    println!(
        "Lees-Edwards shear: rate {} 1/s, flow along {} varying across {}{held}",
        s.rate,
        axis(s.flow),
        axis(s.gradient)
    );
}

/// What a wall is, in words.
fn wall_kind(w: &talus::Wall) -> String {
    match &w.shape {
        talus::WallShape::Plane { .. } => "plane".to_string(),
        talus::WallShape::Rect { .. } => "rectangle".to_string(),
        talus::WallShape::Revolution { r0, r1, inside, .. } => format!(
            "{} {}",
            if r0 == r1 { "cylinder" } else { "cone" },
            if *inside { "(grains inside)" } else { "(grains outside)" }
        ),
        talus::WallShape::Mesh(m) => format!("mesh of {} triangles", m.triangles.len()),
    }
}

/// Every wall: its shape, material, motion and removal, whether it is rigid, and the
/// stiffness of its contact with each material.
fn print_walls(sim: &mut Simulation) -> Result<(), String> {
    println!("Walls: {}", sim.walls().len());
    for k in 0..sim.walls().len() {
        let w = &sim.walls()[k];
        let moving = if w.motion.is_static() { "" } else { ", moving" };
        let until = w.until.map_or(String::new(), |t| format!(", removed at t = {t} s"));
        let c = w.conveyor;
        let belt = if c == DVec3::ZERO {
            String::new()
        } else {
            format!(", a conveyor sliding at ({}, {}, {}) m/s", c.x, c.y, c.z)
        };
        let servo = w.servo.as_ref().map_or(String::new(), |s| {
            let ramp = if s.ramp > 0.0 { format!(" reached over {} s", s.ramp) } else { String::new() };
            let face = s.face.map_or(String::new(), |(p, [[a, b], [c, d]])| {
                format!(" ({p} Pa over the face between wall[{a}]-wall[{b}] and wall[{c}]-wall[{d}], as it changes)")
            });
            let drive =
                s.drive.map_or(String::new(), |(from, v)| format!(", then driven at {v} m/s from t = {from} s"));
            format!(
                ", a servo holding {:.4e} N{face}{ramp} (gain {:.3e} m/(N s), at most {} m/s){drive}",
                s.target,
                s.gain_now(),
                s.max_speed
            )
        });
        let rigid = if w.rigid {
            "rigid (contacts take E* and G* from the grain alone)"
        } else {
            "not rigid (its own modulus enters E*)"
        };
        println!(
            "  wall[{k}]: {}, material '{}'{moving}{belt}{servo}{until}; {rigid}",
            wall_kind(w),
            sim.materials()[w.material.0 as usize].name
        );
        for m in 0..sim.materials().len() {
            let p = sim.wall_props(k, MaterialId(m as u32)).map_err(|e| e.to_string())?;
            let stiffness = match p.law.normal.linear_stiffness() {
                Some(stiffness) => format!("kn = {stiffness:.3e} N/m"),
                None => format!("{}, E* = {:.3e} Pa (kn = 2 E* sqrt(R delta))", p.law.normal.name(), p.e_star),
            };
            println!(
                "    with '{}': {stiffness}, G* = {:.3e} Pa, e = {:.3}, mu = {:.3}",
                sim.materials()[m].name,
                p.g_star,
                p.restitution,
                p.friction
            );
        }
    }
    if !sim.outlet_removed().is_empty() {
        println!("Outlets: {}", sim.outlet_removed().len());
    }
    Ok(())
}

fn print_schedule(built: &Built) {
    let dt = built.sim.config().dt;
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
        "Steps: {} ({:.4} s simulated); a VTK frame every {:.0} steps ({} frames), a series row every {} steps",
        built.steps,
        built.steps as f64 * dt,
        built.frame_every.mean_steps(),
        built.frame_every.count(built.steps),
        built.series_every
    );
    let end = built.steps as f64 * dt;
    for p in &built.coarse_grain {
        println!("{}", coarse_grain_line(p, end, dt));
    }
}

/// What a `[[coarse_grain]]` table will sample, in a line.
fn coarse_grain_line(p: &crate::coarse_grain::Plan, end: f64, dt: f64) -> String {
    let g = &p.grid;
    let axes = ['x', 'y', 'z'];
    let resolved: Vec<char> = g.resolved().iter().map(|&d| axes[d]).collect();
    let what = match resolved.len() {
        0 => "one bulk value".to_string(),
        1 => format!("a profile along {} of {} cells", resolved[0], g.len()),
        _ => format!("a grid of {} cells ({})", g.len(), g.cells.map(|c| c.to_string()).join(" x ")),
    };
    let until = p.until.min(end);
    let span = (until - p.from).max(0.0);
    // The last step may pass the duration by a fraction of a step: no window of its own.
    let windows = if p.window.is_finite() { ((span - dt) / p.window).ceil().max(1.0) as u64 } else { 1 };
    let every = match p.every {
        crate::scenario::Every::Seconds { every, .. } => format!("every {every} s"),
        crate::scenario::Every::Steps(n) => format!("every {n} steps"),
    };
    format!(
        "Coarse-graining cg_{}: {what}, {} kernel of width {:.3e} m, sampled {every} from {} to {until:.4} s, {windows} window{}",
        p.name,
        p.kernel.shape.name(),
        p.kernel.width,
        p.from,
        if windows == 1 { "" } else { "s" }
    )
}

/// Memory and run time.
fn print_cost(built: &Built, variants: usize) {
    let placed = built.estimated.unwrap_or(built.sim.particles().len() as u64);
    let total = placed + built.pending_pour;
    let mem = total as f64 * BYTES_PER_PARTICLE;
    println!("Estimated memory: {:.1} MB ({BYTES_PER_PARTICLE:.0} B per particle)", mem / 1e6);
    if built.estimated.is_some() {
        println!(
            "Run time: not estimated for a scenario whose particles were not placed; `talus run --steps 200` measures \
             its speed"
        );
        return;
    }
    let Some(e) = trial(built) else {
        println!("Run time: not estimated (the trial steps failed; talus run will say why)");
        return;
    };
    let (secs, dense) = (e.predict(built), e.predict_dense(built));
    let each = if variants > 0 { " for each variant" } else { "" };
    // A range when the trial's particles were sparser than a settled bed.
    let time = if dense > 1.3 * secs { format!("{} to {}", human(secs), human(dense)) } else { human(secs) };
    println!("Estimated run time: {time}{each} on 1 thread (particles added as the pours schedule them, none lost)");
    println!(
        "  from a {:.1} s trial of its first {} steps: {:.2} us per step + {:.1} ns per particle-step, {:.2} listed \
         pairs per particle",
        e.spent.as_secs_f64(),
        e.steps,
        e.per_step * 1e6,
        e.per_particle_step * 1e9,
        e.listed_per_particle
    );
    if dense > 1.3 * secs {
        println!(
            "  the longer time if the particles are as crowded as a settled bed ({DENSE_LISTED} listed pairs each) \
             from the start: the dearest that crowding makes each step"
        );
    }
    if variants > 0 {
        println!(
            "  {} for the {variants} variants one after the other; -j N runs N at once",
            if dense > 1.3 * secs {
                format!("{} to {}", human(secs * variants as f64), human(dense * variants as f64))
            } else {
                human(secs * variants as f64)
            }
        );
    }
    if !built.sim.outlets().is_empty() {
        println!("  (particles that leave through the outlets make the run shorter)");
    }
}

fn human(secs: f64) -> String {
    if secs < 120.0 {
        format!("{secs:.0} s")
    } else if secs < 7200.0 {
        format!("{:.0} min", secs / 60.0)
    } else {
        format!("{:.1} h", secs / 3600.0)
    }
}

/// What a trial of the scenario's own steps measured: time per step = a + b N for N
/// particles, fitted by least squares to runs of steps; and how crowded its particles were
/// (listed neighbour pairs per particle, at the end of the trial).
#[derive(Clone, Copy)]
struct Trial {
    steps: u64,
    spent: Duration,
    per_step: f64,
    per_particle_step: f64,
    listed_per_particle: f64,
}

/// Listed neighbour pairs per particle in a settled bed (half the neighbours within the
/// cut-off): `talus bench bed` lists 3.7 per grain (coordination 4.3), LAMMPS's chute flow
/// 3.4; walls and cohesion add to it.
const DENSE_LISTED: f64 = 4.0;

/// The cost of a particle-step besides its listed pairs (integration, neighbour builds), in
/// units of the cost of one listed pair: of the same order in `talus bench bed` (Hertz–Mindlin
/// with history) and `talus bench chute` (linear), where the stage timers give both.
const PARTICLE_COST_IN_PAIRS: f64 = 1.0;

impl Trial {
    /// The whole run's time if its particles were, all along, as crowded as a settled bed
    /// ([`DENSE_LISTED`] pairs each): each particle-step's cost scaled by the pairs it lists.
    fn predict_dense(&self, built: &Built) -> f64 {
        let listed = self.listed_per_particle.max(0.0);
        if listed >= DENSE_LISTED {
            return self.predict(built);
        }
        let scale = (PARTICLE_COST_IN_PAIRS + DENSE_LISTED) / (PARTICLE_COST_IN_PAIRS + listed);
        Trial { per_particle_step: self.per_particle_step * scale, ..*self }.predict(built)
    }

    /// The whole run's time: the fitted cost of each remaining step, with the particles the
    /// pours will have added by then.
    fn predict(&self, built: &Built) -> f64 {
        let (sim, dt) = (&built.sim, built.sim.config().dt);
        let n0 = sim.particles().len() as f64;
        let chunks = 1000u64.min(built.steps.max(1));
        let per = built.steps as f64 / chunks as f64;
        (0..chunks)
            .map(|k| {
                let t = (k as f64 + 0.5) * per * dt;
                let poured: f64 = sim
                    .pours()
                    .iter()
                    .map(|p| {
                        let f = if p.end > p.start { ((t - p.start) / (p.end - p.start)).clamp(0.0, 1.0) } else { 1.0 };
                        p.total() as f64 * if t >= p.start { f } else { 0.0 }
                    })
                    .sum();
                per * (self.per_step + self.per_particle_step * (n0 + poured))
            })
            .sum()
    }
}

/// Times the scenario's own first steps on a copy of it, on one thread, for up to [`TRIAL`].
fn trial(built: &Built) -> Option<Trial> {
    let mut sim = built.sim.clone();
    sim.set_threads(1).ok()?;
    let start = Instant::now();
    let mut samples: Vec<(f64, f64)> = Vec::new();
    let mut steps = 0;
    while start.elapsed() < TRIAL && steps < built.steps {
        let n = 32.min(built.steps - steps);
        let before = sim.particles().len() as f64;
        let t0 = Instant::now();
        sim.run(n).ok()?;
        let secs = t0.elapsed().as_secs_f64() / n as f64;
        samples.push((0.5 * (before + sim.particles().len() as f64), secs));
        steps += n;
    }
    // Least squares of t = a + b N; with N (nearly) constant, b from the mean alone.
    let k = samples.len() as f64;
    let (mn, mt) = samples.iter().fold((0.0, 0.0), |a, s| (a.0 + s.0 / k, a.1 + s.1 / k));
    let (snn, snt) = samples.iter().fold((0.0, 0.0), |a, s| (a.0 + (s.0 - mn).powi(2), a.1 + (s.0 - mn) * (s.1 - mt)));
    let (a, b) = if snn > 1e-9 * mn.max(1.0).powi(2) * k && snt > 0.0 {
        let b = snt / snn;
        ((mt - b * mn).max(0.0), b)
    } else {
        (0.0, mt / mn.max(1.0))
    };
    let listed_per_particle = sim.listed_pair_count() as f64 / (sim.particles().len() as f64).max(1.0);
    Some(Trial { steps, spent: start.elapsed(), per_step: a, per_particle_step: b, listed_per_particle })
}

/// Whether `particles` fit the adapter a GPU run would take here: its storage bindings (the
/// arrays split into pieces, the force kernel's bindings against the adapter's), and the
/// memory needed beside the largest buffer it allows (wgpu reports no total memory).
#[cfg(feature = "gpu")]
fn print_device_fit(particles: u64, bytes: u64, opts: &talus_gpu::GpuOptions, meshes: bool) {
    let gpu = match talus_gpu::Gpu::new() {
        Ok(g) => g,
        Err(e) => {
            println!("  no device here to check it against: {e}");
            return;
        }
    };
    let b = talus_gpu::bindings_for(&gpu, opts, particles, meshes);
    let verdict = if b.needed <= b.allowed { "fits" } else { "does NOT fit (fewer particles, or another device)" };
    println!(
        "  on {}: {verdict} its binding limits ({} piece(s) of up to {} particles per array, {} storage bindings of its {}); \
         it needs about {:.1} MB of device memory, which wgpu cannot compare with the device's total",
        gpu.describe(),
        b.pieces,
        b.per_piece,
        b.needed,
        b.allowed,
        bytes as f64 / 1e6
    );
}

/// Whether the GPU backend can run the scenario, and the device memory it would take.
#[cfg(feature = "gpu")]
fn print_gpu(built: &mut Built) -> Result<(), String> {
    if built.estimated.is_some() {
        println!("GPU backend: not checked for a scenario whose particles were not placed");
        return Ok(());
    }
    let total = built.sim.particles().len() as u64 + built.pending_pour;
    let g = &built.scenario.gpu;
    let opts = talus_gpu::GpuOptions { slots: g.slots, max_neighbors: g.max_neighbors, ..Default::default() };
    let chosen = built.scenario.run.backend == scenario::Backend::Gpu;
    let setup = built.sim.device_setup().map_err(talus_gpu::GpuError::from);
    match setup.and_then(|s| talus_gpu::check_supported(&s).map(|()| s)) {
        Ok(setup) => {
            // The grid has at most about four cells per particle (or 10^5).
            let cells = (4 * total).max(100_000);
            let clumps = built.sim.clumps().bodies().len() as u64;
            let (per_clump, per_member) = talus_gpu::CLUMP_BYTES;
            let members: u64 = built.sim.clumps().bodies().iter().map(|b| b.members.len() as u64).sum();
            let (triangles, mesh_bytes) = talus_gpu::mesh_memory(&setup);
            let bytes =
                talus_gpu::device_memory(total, cells, &opts) + clumps * per_clump + members * per_member + mesh_bytes;
            let mut with_clumps = if clumps > 0 {
                format!(", and {per_clump} B per clump and {per_member} B per member")
            } else {
                String::new()
            };
            if triangles > 0 {
                let kb = mesh_bytes as f64 / 1e3;
                with_clumps += &format!(", and {kb:.1} kB for the mesh walls, {triangles} triangles on the device");
            }
            println!(
                "GPU backend{}: supported; about {:.1} MB of device memory ({} B per particle with {} history slots and {} neighbours{with_clumps})",
                if chosen { " (chosen in [run])" } else { "" },
                bytes as f64 / 1e6,
                talus_gpu::layout::bytes_per_particle(opts.slots, opts.max_neighbors),
                opts.slots,
                opts.max_neighbors
            );
            if chosen {
                print_device_fit(total, bytes, &opts, triangles > 0);
            }
            Ok(())
        }
        Err(e) if chosen => Err(format!("run.backend = \"gpu\": {e}")),
        Err(e) => {
            println!("GPU backend: not available for this scenario: {e}");
            Ok(())
        }
    }
}
