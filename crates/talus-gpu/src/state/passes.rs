//! The step as a fixed list of kernel launches: the kernels compiled (once per shape, cached
//! on the device), their buffers bound, the neighbour build's launches indirect, the prefix
//! sum's levels.

use super::*;

/// The kernels a pipeline set compiles: those of a step, those an observed step adds
/// ([`layout::OBSERVING`]), or the recording force kernel ([`layout::RECORDING`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum KernelSet {
    Step,
    Observing,
    Recording,
}

impl KernelSet {
    fn holds(self, kernel: &str) -> bool {
        let (observing, recording) = (layout::OBSERVING.contains(&kernel), layout::RECORDING.contains(&kernel));
        match self {
            KernelSet::Step => !observing && !recording,
            KernelSet::Observing => observing,
            KernelSet::Recording => recording,
        }
    }
}

/// Compiled kernels of one shape, by name.
pub(crate) type Pipelines = std::sync::Arc<HashMap<&'static str, (wgpu::ComputePipeline, Vec<Binding>)>>;

pub(super) struct Level {
    groups: (u32, u32),
    uniform: wgpu::Buffer,
    /// Block totals of this level (the next level's input).
    sums: wgpu::Buffer,
    /// This level's scanned output (levels ≥ 1; level 0 writes `gstart`).
    dst: Option<wgpu::Buffer>,
}

/// The kernels of the neighbour build, launched with the workgroups `rebuild_args` leaves
/// them: their own in a step that rebuilds, none in one that does not.
const NEIGHBOUR_BUILD: [&str; 6] = ["grid_clear", "grid_count", "scan_block", "scan_add", "grid_scatter", "build_nbrs"];

/// How a kernel is launched: with its workgroups fixed, or with those a kernel wrote into the
/// `nbargs` buffer at this byte offset (the neighbour build's, none in a step that does not
/// rebuild: `rebuild_args`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Launch {
    Direct(u32, u32),
    Indirect(u64),
}

/// Launches `p` with bind group `bg` as `launch` says, in `pass`.
pub(super) fn launch(
    pass: &mut wgpu::ComputePass,
    p: &wgpu::ComputePipeline,
    bg: &wgpu::BindGroup,
    l: Launch,
    args: &wgpu::Buffer,
) {
    pass.set_pipeline(p);
    pass.set_bind_group(0, bg, &[]);
    match l {
        Launch::Direct(x, y) => pass.dispatch_workgroups(x, y, 1),
        Launch::Indirect(offset) => pass.dispatch_workgroups_indirect(args, offset),
    }
}

/// A kernel launch of the step: its pipeline, its bound buffers and how it is launched.
pub(super) type Pass = (wgpu::ComputePipeline, wgpu::BindGroup, Launch);

/// The prefix sum's levels over `cells` counts, until one block holds everything.
pub(super) fn scan_levels(device: &wgpu::Device, cells: u64) -> Vec<Level> {
    let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    let buffer = |label, size| new_buffer(device, label, size, usage);
    let mut levels = Vec::new();
    let mut m = cells;
    loop {
        let blocks = m.div_ceil(SCAN_BLOCK as u64).max(1);
        let g = groups(blocks * WG_SCAN as u64, WG_SCAN);
        let sp = ScanP { m: m as u32, blocks: blocks as u32, groups_x: g.0, pad: 0 };
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("scan"),
            contents: bytemuck::bytes_of(&sp),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let sums = buffer("sums", blocks * 4);
        let dst = (!levels.is_empty()).then(|| buffer("scanned", m * 4));
        levels.push(Level { groups: g, uniform, sums, dst });
        if blocks == 1 {
            break;
        }
        m = blocks;
    }
    levels
}

pub(super) fn groups(count: u64, wg: u32) -> (u32, u32) {
    let g = count.div_ceil(wg as u64).max(1);
    if g <= GROUPS_X as u64 {
        (g as u32, 1)
    } else {
        (GROUPS_X, g.div_ceil(GROUPS_X as u64) as u32)
    }
}

impl GpuSim {
    /// The compiled kernels of `set`, from the device's cache or compiled now.
    pub(super) fn pipelines(&self, gpu: &Gpu, set: KernelSet) -> Result<Pipelines, GpuError> {
        let key = (self.shape, set);
        if let Some(p) = gpu.pipelines.lock().expect("pipeline cache").get(&key) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut map = HashMap::new();
        for k in layout::kernels(&self.shape) {
            if !set.holds(k.name) {
                continue;
            }
            let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(k.name),
                source: wgpu::ShaderSource::Wgsl(k.source.as_str().into()),
            });
            let p = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(k.name),
                layout: None,
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
            map.insert(k.name, (p, k.bindings));
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(e.to_string()));
        }
        let p = std::sync::Arc::new(map);
        gpu.pipelines.lock().expect("pipeline cache").insert(key, p.clone());
        Ok(p)
    }

    /// Kernel `name` of `pipelines` with its buffers bound: each split array's pieces, each
    /// whole buffer by name, or the one `extra` gives in its place.
    pub(super) fn bind(
        &self,
        pipelines: &Pipelines,
        name: &str,
        extra: &[(&str, &wgpu::Buffer)],
    ) -> (wgpu::ComputePipeline, wgpu::BindGroup) {
        let (p, bindings) = &pipelines[name];
        let entries: Vec<wgpu::BindGroupEntry> = bindings
            .iter()
            .enumerate()
            .map(|(b, binding)| {
                let buf = match binding {
                    Binding::Piece(a, piece) => &self.split[a][*piece as usize],
                    Binding::Whole(w) => match extra.iter().find(|(e, _)| e == w) {
                        Some((_, b)) => *b,
                        None => &self.whole[w],
                    },
                };
                wgpu::BindGroupEntry { binding: b as u32, resource: buf.as_entire_binding() }
            })
            .collect();
        let bg = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(name),
            layout: &p.get_bind_group_layout(0),
            entries: &entries,
        });
        (p.clone(), bg)
    }

    pub(super) fn build_passes(&mut self, gpu: &Gpu) -> Result<(), GpuError> {
        let pipelines = self.pipelines(gpu, KernelSet::Step)?;
        // The neighbour build's dispatches: grid_clear, grid_count, a scan_block per level, a
        // scan_add per level but the top, grid_scatter, build_nbrs; launched indirectly.
        let indirect = 2 * self.levels.len() as u64 + 3;
        let buffer = |label: &str, size: u64, usage: wgpu::BufferUsages| new_buffer(&self.device, label, size, usage);
        let (u, nbargs, nbgroups) = (wgpu::BufferUsages::STORAGE, "nbargs", "nbgroups");
        let args = buffer(nbargs, 12 * indirect, u | wgpu::BufferUsages::INDIRECT);
        let counts = buffer(nbgroups, 16 * indirect, u | wgpu::BufferUsages::COPY_DST);
        self.whole.insert(nbargs, args);
        self.whole.insert(nbgroups, counts);
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let n = self.n as u64;
        let cells = self.params.n_cells as u64;
        let one = (1, 1);
        let per_particle = groups(n, WG);
        let per_cell = groups(cells, WG);
        let mut passes = Vec::new();
        let mut names = Vec::new();
        let mut build_groups: Vec<[u32; 4]> = Vec::new();
        let mut add =
            |this: &GpuSim, pipelines: &Pipelines, name: &str, extra: &[(&str, &wgpu::Buffer)], g: (u32, u32)| {
                let (p, bg) = this.bind(pipelines, name, extra);
                let l = if NEIGHBOUR_BUILD.contains(&name) {
                    build_groups.push([g.0, g.1, 1, 0]);
                    Launch::Indirect(12 * (build_groups.len() as u64 - 1))
                } else {
                    Launch::Direct(g.0, g.1)
                };
                passes.push((p, bg, l));
                names.push(name.to_string());
            };
        let clumps = self.params.n_clumps > 0;
        let per_clump = groups(self.params.n_clumps as u64, WG);
        add(self, &pipelines, "clock", &[], one);
        add(self, &pipelines, "first_half", &[], per_particle);
        if clumps {
            add(self, &pipelines, "clump_open", &[], per_clump);
        }
        add(self, &pipelines, "rebuild_args", &[], one);
        add(self, &pipelines, "grid_clear", &[], per_cell);
        add(self, &pipelines, "grid_count", &[], per_particle);
        for (l, level) in self.levels.iter().enumerate() {
            let src = if l == 0 { &self.whole["gcount"] } else { &self.levels[l - 1].sums };
            let dst = level.dst.as_ref().unwrap_or(&self.whole["gstart"]);
            add(
                self,
                &pipelines,
                "scan_block",
                &[("scan", &level.uniform), ("src", src), ("dst", dst), ("sums", &level.sums)],
                level.groups,
            );
        }
        for l in (0..self.levels.len().saturating_sub(1)).rev() {
            let level = &self.levels[l];
            let dst = level.dst.as_ref().unwrap_or(&self.whole["gstart"]);
            let scanned = self.levels[l + 1].dst.as_ref().expect("upper levels have outputs");
            add(
                self,
                &pipelines,
                "scan_add",
                &[("scan", &level.uniform), ("dst", dst), ("sums", scanned)],
                level.groups,
            );
        }
        add(self, &pipelines, "grid_scatter", &[], per_particle);
        add(self, &pipelines, "build_nbrs", &[], per_particle);
        add(self, &pipelines, "rebuild_done", &[], one);
        if self.servo_flips.is_empty() {
            add(self, &pipelines, "forces", &[], per_particle);
        } else {
            // Servo walls steer by the loads of every step's force evaluation.
            let observing = self.pipelines(gpu, KernelSet::Observing)?;
            if self.sums.is_none() {
                self.sums = Some(self.make_sums());
            }
            let sums = self.sums.as_ref().expect("made above");
            let named = sums.named();
            add(self, &observing, "forces_observed", &named, per_particle);
            add(self, &observing, "observe_sum", &named, sums.sum_groups());
            add(self, &observing, "servo_steer", &named, one);
        }
        add(self, &pipelines, "second_half", &[], per_particle);
        if clumps {
            add(self, &pipelines, "clump_close", &[], per_clump);
        }
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device(e.to_string()));
        }
        assert_eq!(build_groups.len() as u64, indirect, "the indirect arguments were sized for every build launch");
        self.queue.write_buffer(&self.whole[nbgroups], 0, bytemuck::cast_slice(&build_groups));
        self.passes = passes;
        self.names = names;
        Ok(())
    }
}
