//! The loop between the host's [`talus::Simulation`] and the device: uploads, stretches of
//! device steps, the state's return to the host for what only the host does (pours, outlets,
//! outputs written from its state), and stretches that keep the state on the device instead
//! of a return: ended in an observation for a series row, a record of the contacts for a
//! frame's network ([`DeviceRun::advance_ahead`]), shown by a snapshot for a VTK frame
//! ([`DeviceRun::snapshot`]).

use crate::{ContactRecord, Gpu, GpuError, GpuOptions, GpuSim, Observation};

/// What a [`drive`] or a [`DeviceRun`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DriveStats {
    /// Steps advanced on the device.
    pub steps: u64,
    /// Particle-steps advanced on the device: each stretch's steps times its particles.
    pub particle_steps: u64,
    /// Uploads of the state (first one, and after every host change).
    pub uploads: u64,
    /// Returns of the state to the host.
    pub returns: u64,
    /// Steps whose end was observed on the device for a series row, without a return.
    pub observed: u64,
    /// Steps whose contacts were recorded on the device for a frame's contact network.
    pub recorded: u64,
    /// Neighbour-list builds on the device.
    pub rebuilds: u64,
    /// Most neighbours one body had.
    pub max_neighbors: u32,
    /// Most history slots one body used.
    pub max_slots: u32,
    /// Seconds spent on device steps (including submission and the flag read-backs, and the
    /// observations' sums and downloads).
    pub device_seconds: f64,
    /// Seconds spent moving the state between host and device and on host events.
    pub host_seconds: f64,
}

/// Advances `sim` by `steps` steps on the GPU: uploads its state, runs on the device until
/// the next host event (a pour batch, or every `sync_every` steps for outlets and domain
/// losses), brings the state back, runs the host's events, and uploads again if they changed
/// the particles. The state is in `sim` when it returns.
pub fn drive(
    gpu: &Gpu,
    dev: &mut Option<GpuSim>,
    sim: &mut talus::Simulation,
    steps: u64,
    opts: &GpuOptions,
    stats: &mut DriveStats,
) -> Result<(), GpuError> {
    advance(gpu, dev, sim, (0, sim.time()), steps, opts, stats)
}

/// A run on the device for a host simulation: the device's copy of the state, the steps the
/// device has taken beyond the host's state (stretches that ended in an observation), and
/// what it did.
pub struct DeviceRun {
    dev: Option<GpuSim>,
    ahead: u64,
    /// An observation counted particles out of the domain: the next stretch returns the state
    /// so that the host removes them (kept, they would crowd the grid's border cells, where
    /// every body out of the grid is binned).
    removal_due: bool,
    /// The time after the steps ahead, summed step by step as the host's clock is (s).
    ahead_time: f64,
    opts: GpuOptions,
    /// What it did so far.
    pub stats: DriveStats,
}

impl DeviceRun {
    /// A run with the device's settings `opts`; nothing is uploaded yet.
    pub fn new(opts: GpuOptions) -> DeviceRun {
        DeviceRun { dev: None, ahead: 0, removal_due: false, ahead_time: 0.0, opts, stats: DriveStats::default() }
    }

    /// The settings it runs with.
    pub fn opts(&self) -> &GpuOptions {
        &self.opts
    }

    /// Steps the device's state is ahead of the host's.
    pub fn ahead(&self) -> u64 {
        self.ahead
    }

    /// The time (s) of the device's state, summed step by step as the host's clock is.
    fn device_time(&self, sim: &talus::Simulation) -> f64 {
        if self.ahead == 0 {
            sim.time()
        } else {
            self.ahead_time
        }
    }

    /// The time (s) at `step` (at or after the device's), counted as the host counts it.
    pub fn time_at(&self, sim: &talus::Simulation, step: u64) -> f64 {
        let from = sim.step_count() + self.ahead;
        time_after(self.device_time(sim), sim.config().dt, step.saturating_sub(from))
    }

    /// Advances `steps` steps as [`drive`] does; the state is in `sim` when it returns (with
    /// the steps the device was ahead).
    pub fn advance(&mut self, gpu: &Gpu, sim: &mut talus::Simulation, steps: u64) -> Result<(), GpuError> {
        let ahead = std::mem::take(&mut self.ahead);
        self.removal_due = false;
        advance(gpu, &mut self.dev, sim, (ahead, self.ahead_time), steps, &self.opts, &mut self.stats)
    }

    /// The host's state brought up to the device's.
    pub fn catch_up(&mut self, gpu: &Gpu, sim: &mut talus::Simulation) -> Result<(), GpuError> {
        self.advance(gpu, sim, 0)
    }

    /// Advances `steps` steps (at least one) and observes the last one's end on the device,
    /// when nothing the host does falls due within them (no pour batch, no outlets): the
    /// figures of that step come back, the state stays on the device, and the host's falls
    /// `steps` further behind. Otherwise the steps run as [`DeviceRun::advance`] runs them
    /// and None comes back, the state in `sim`.
    pub fn advance_observed(
        &mut self,
        gpu: &Gpu,
        sim: &mut talus::Simulation,
        steps: u64,
    ) -> Result<Option<Observation>, GpuError> {
        let look = Look { row: true, contacts: false };
        Ok(self.advance_ahead(gpu, sim, steps, look)?.and_then(|a| a.seen))
    }

    /// Advances `steps` steps (at least one) keeping the state on the device, when nothing
    /// the host does falls due within them, with what `look` asks of the last step: its
    /// observation for a series row, its contacts for a frame's network (the device's
    /// particles then as [`DeviceRun::snapshot`] shows them). None when the steps ran as
    /// [`DeviceRun::advance`] runs them, the state in `sim`: with a pour batch or outlets
    /// due, after an observation that counted particles out of the domain, and where the
    /// contacts asked could not be recorded (a device that cannot bind the recording kernel,
    /// or more contacts than its buffer held, which the next recording's holds): the host
    /// then lists them from its state.
    pub fn advance_ahead(
        &mut self,
        gpu: &Gpu,
        sim: &mut talus::Simulation,
        steps: u64,
        look: Look,
    ) -> Result<Option<Ahead>, GpuError> {
        // Nothing of the setup is cloned here (a mesh's triangles would be, at every row).
        let pour_due = steps_to_pour(sim, self.device_time(sim), steps).is_some();
        if steps == 0 || pour_due || !sim.outlets().is_empty() || self.removal_due {
            self.advance(gpu, sim, steps)?;
            return Ok(None);
        }
        let end_time = time_after(self.device_time(sim), sim.config().dt, steps);
        let recordable = upload(gpu, &mut self.dev, sim, &self.opts, &mut self.stats)?.can_record(gpu);
        if look.contacts && !recordable {
            self.advance(gpu, sim, steps)?;
            return Ok(None);
        }
        let g = self.dev.as_mut().expect("uploaded above");
        let t0 = std::time::Instant::now();
        let host_step = sim.step_count() + self.ahead;
        let ahead = match look {
            Look { contacts: true, .. } => {
                let (seen, contacts) = g.run_recorded(gpu, steps, host_step)?;
                Ahead { seen: Some(seen), contacts }
            }
            Look { row: true, .. } => Ahead { seen: Some(g.run_observed(gpu, steps, host_step)?), contacts: None },
            _ => g.run(steps, host_step).map(|()| Ahead { seen: None, contacts: None })?,
        };
        self.ahead += steps;
        self.ahead_time = end_time;
        self.stats.steps += steps;
        self.stats.particle_steps += steps * g.len() as u64;
        self.stats.observed += look.row as u64;
        self.removal_due = ahead.seen.as_ref().is_some_and(|seen| seen.left > 0);
        self.stats.recorded += ahead.contacts.is_some() as u64;
        take_counters(g, &mut self.stats);
        g.restart_clock(end_time)?;
        self.stats.device_seconds += t0.elapsed().as_secs_f64();
        if look.contacts && ahead.contacts.is_none() {
            self.catch_up(gpu, sim)?;
            return Ok(None);
        }
        Ok(Some(ahead))
    }

    /// The particles, clumps and servos on the device now, without the contacts' histories
    /// ([`GpuSim::snapshot`]), in the device's order; None before the first upload.
    pub fn snapshot(&self) -> Result<Option<talus::backend::DeviceState>, GpuError> {
        self.dev.as_ref().map(GpuSim::snapshot).transpose()
    }
}

/// What a stretch that keeps the state on the device gives of its last step
/// ([`DeviceRun::advance_ahead`]): its observation for a series row, its contacts for a
/// frame's network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Look {
    pub row: bool,
    pub contacts: bool,
}

/// What a stretch kept on the device gave: the last step's observation (with a row or the
/// contacts asked), and its contacts (when asked).
#[derive(Debug, Clone, PartialEq)]
pub struct Ahead {
    pub seen: Option<Observation>,
    pub contacts: Option<Vec<ContactRecord>>,
}

/// The time `steps` steps of `dt` after `t`, summed step by step as the host's clock is.
fn time_after(t: f64, dt: f64, steps: u64) -> f64 {
    (0..steps).fold(t, |t, _| t + dt)
}

/// Within `most` steps after the device's state (at `time`), the step at whose end the next
/// pour batch is due (the CPU engine inserts at the end of the step whose time first reaches
/// it); None if none is.
fn steps_to_pour(sim: &talus::Simulation, mut time: f64, most: u64) -> Option<u64> {
    let t = sim.next_pour_time()?;
    let dt = sim.config().dt;
    for k in 1..=most {
        time += dt;
        if time + 1e-12 >= t {
            return Some(k);
        }
    }
    None
}

/// The device's state, uploaded from `sim` if there is none.
fn upload<'a>(
    gpu: &Gpu,
    dev: &'a mut Option<GpuSim>,
    sim: &mut talus::Simulation,
    opts: &GpuOptions,
    stats: &mut DriveStats,
) -> Result<&'a mut GpuSim, GpuError> {
    if dev.is_none() {
        let t0 = std::time::Instant::now();
        *dev = Some(GpuSim::new(gpu, sim, opts)?);
        stats.uploads += 1;
        stats.host_seconds += t0.elapsed().as_secs_f64();
    }
    Ok(dev.as_mut().expect("uploaded"))
}

/// The device's counters since its clock's last restart, into `stats`.
fn take_counters(g: &GpuSim, stats: &mut DriveStats) {
    let (rebuilds, nmax, smax) = g.counters();
    stats.rebuilds += rebuilds;
    stats.max_neighbors = stats.max_neighbors.max(nmax);
    stats.max_slots = stats.max_slots.max(smax);
}

/// [`drive`] for a device `ahead` steps beyond the host's state, at `time`: `steps` more,
/// then the state in `sim` (with none, only the return).
fn advance(
    gpu: &Gpu,
    dev: &mut Option<GpuSim>,
    sim: &mut talus::Simulation,
    (mut ahead, time): (u64, f64),
    steps: u64,
    opts: &GpuOptions,
    stats: &mut DriveStats,
) -> Result<(), GpuError> {
    let setup = sim.device_setup()?;
    // Outlets remove particles on the host: every 100 steps. Particles that leave the domain
    // are removed at the next return to the host (an output, a pour batch or an outlet check).
    let sync_every: u64 = if setup.outlets.is_empty() { u64::MAX } else { 100 };
    let mut done = 0;
    while done < steps || ahead > 0 {
        let g = upload(gpu, dev, sim, opts, stats)?;
        let most = (steps - done).min(sync_every);
        let now = if ahead > 0 { time } else { sim.time() };
        let n = steps_to_pour(sim, now, most).unwrap_or(most);
        let t0 = std::time::Instant::now();
        g.run(n, sim.step_count() + ahead)?;
        stats.device_seconds += t0.elapsed().as_secs_f64();
        done += n;
        stats.steps += n;
        stats.particle_steps += n * g.len() as u64;
        let t0 = std::time::Instant::now();
        take_counters(g, stats);
        let state = g.download()?;
        sim.set_device_state(state, std::mem::take(&mut ahead) + n)?;
        stats.returns += 1;
        if sim.host_events()? {
            *dev = None;
        } else {
            g.reset_counters(sim)?;
        }
        stats.host_seconds += t0.elapsed().as_secs_f64();
    }
    Ok(())
}
