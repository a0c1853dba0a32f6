//! Shader modules and the split of large arrays across bindings.
//!
//! One WGSL module per kernel: constants, the common code (`shaders/common.wgsl`), the
//! declarations of exactly the buffers the kernel uses (listed in its `//! kernel NAME uses …`
//! line of `shaders/kernels.wgsl`), accessor functions, and the kernel.
//!
//! Per-particle arrays can be larger than one binding may be (`max_storage_buffer_binding_size`:
//! 128 MiB on lavapipe, at most 2³¹ − 1 bytes on any Vulkan device, where wgpu caps it), so
//! each is cut into pieces of `ppp` particles (the same for every array), each piece its own
//! binding; the accessors pick the piece with one division by a constant. The widest array
//! sets `ppp`: the histories, 32 B × 16 slots = 512 B per sphere, so 4.2×10⁶ spheres per piece
//! under a 2 GiB limit, and 10⁸ spheres take 24 pieces of each array: 7 × 24 + 4 = 172
//! bindings for the observing force kernel (three more with mesh walls). A device with fewer
//! (Metal allows 31) refuses such a system before the run ([`crate::GpuError::TooLarge`]).

/// Threads per workgroup of the per-particle and per-cell kernels.
pub const WG: u32 = 128;
/// Threads per workgroup of the prefix sum (each scans four elements).
pub const WG_SCAN: u32 = 256;
/// Elements one prefix-sum workgroup scans.
pub const SCAN_BLOCK: u32 = 4 * WG_SCAN;
/// New contacts one body can open in one step before they wait for a freed slot.
pub const PENDING: u32 = 4;
/// Workgroups along x of every dispatch; larger dispatches use y too.
pub const GROUPS_X: u32 = 65535;

use std::collections::HashMap;

const COMMON: &str = include_str!("shaders/common.wgsl");
const KERNELS: &str = include_str!("shaders/kernels.wgsl");

/// A per-particle array cut into pieces.
#[derive(Debug, Clone, Copy)]
pub struct SplitArray {
    /// Name in the shaders.
    pub name: &'static str,
    /// WGSL element type.
    pub ty: &'static str,
    /// Bytes per element.
    pub elem: u64,
}

/// Elements per particle of a split array, given the slot and neighbour capacities.
pub fn stride(name: &str, slots: u32, max_nbr: u32) -> u32 {
    match name {
        "nbr" => max_nbr,
        "skey" | "shist" => slots,
        _ => 1,
    }
}

/// Every per-particle array.
pub const SPLIT: [SplitArray; 11] = [
    SplitArray { name: "body", ty: "Body", elem: 80 },
    SplitArray { name: "frc", ty: "vec4<f32>", elem: 16 },
    SplitArray { name: "trq", ty: "vec4<f32>", elem: 16 },
    SplitArray { name: "disp", ty: "vec4<f32>", elem: 16 },
    // Orientations apart from the bodies: only the drift reads and writes them.
    SplitArray { name: "quat", ty: "vec4<f32>", elem: 16 },
    SplitArray { name: "rank", ty: "u32", elem: 4 },
    SplitArray { name: "sorted", ty: "u32", elem: 4 },
    SplitArray { name: "nbr", ty: "u32", elem: 4 },
    SplitArray { name: "nbrn", ty: "u32", elem: 4 },
    SplitArray { name: "skey", ty: "u32", elem: 4 },
    SplitArray { name: "shist", ty: "SlotH", elem: 32 },
];

/// Bytes per particle of all per-particle arrays.
pub fn bytes_per_particle(slots: u32, max_nbr: u32) -> u64 {
    SPLIT.iter().map(|a| a.elem * stride(a.name, slots, max_nbr) as u64).sum()
}

/// Particles per piece so that no piece of any array exceeds `max_binding` bytes.
pub fn particles_per_piece(max_binding: u64, slots: u32, max_nbr: u32) -> u32 {
    let widest = SPLIT.iter().map(|a| a.elem * stride(a.name, slots, max_nbr) as u64).max().unwrap_or(1);
    (max_binding / widest).clamp(1, u32::MAX as u64) as u32
}

/// A binding of a kernel, in binding order.
#[derive(Debug, Clone, PartialEq)]
pub enum Binding {
    /// A whole buffer.
    Whole(&'static str),
    /// Piece `k` of a split array.
    Piece(&'static str, u32),
}

/// A kernel's source and bindings.
pub struct Kernel {
    /// Kernel name.
    pub name: &'static str,
    /// Generated WGSL.
    pub source: String,
    /// Bindings of group 0, in order.
    pub bindings: Vec<Binding>,
}

/// The constants a module is generated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shape {
    /// History slots per body.
    pub slots: u32,
    /// Neighbours per body.
    pub max_nbr: u32,
    /// Particles per piece.
    pub ppp: u32,
    /// Pieces of every split array.
    pub pieces: u32,
    /// Whether mesh walls are bound (without, the kernels see empty stand-ins and the force
    /// kernel binds three buffers fewer).
    pub meshes: bool,
}

/// Contacts one body may have with one mesh wall (the CPU's `MAX_WALL_CONTACTS`).
pub const MESH_CONTACTS: u32 = talus::neighbor::MAX_WALL_CONTACTS as u32;

/// The arrays of mesh walls, bound only where some wall is a mesh.
const MESH_ARRAYS: [&str; 3] = ["mtri", "mbucket", "midx"];

/// The WGSL element type of a mesh array.
fn mesh_element(name: &str) -> &'static str {
    match name {
        "mtri" => "Tri",
        "mbucket" => "vec2<u32>",
        _ => "u32",
    }
}

/// Storage bindings of the force kernel besides the split arrays, in its observing twin
/// (`forces_observed`, the most of any kernel): ctrl, laws, walls and the workgroups'
/// records, and the mesh arrays with `meshes`.
pub fn whole_bindings(meshes: bool) -> u32 {
    4 + if meshes { MESH_ARRAYS.len() as u32 } else { 0 }
}

fn split(name: &str) -> Option<&'static SplitArray> {
    SPLIT.iter().find(|a| a.name == name)
}

fn whole_decl(kernel: &str, name: &str) -> String {
    let atomic_count = kernel == "grid_clear" || kernel == "grid_count";
    match name {
        "params" => "var<uniform> params: Params;".into(),
        "scan" => "var<uniform> scan: ScanP;".into(),
        "oparams" => "var<uniform> oparams: OParams;".into(),
        "obs" | "obs_sum" => format!("var<storage, read_write> {name}: array<f32>;"),
        "crec" => "var<storage, read_write> crec: array<CRec>;".into(),
        "ctrl" => "var<storage, read_write> ctrl: array<atomic<u32>, 32>;".into(),
        "gcount" if atomic_count => "var<storage, read_write> gcount: array<atomic<u32>>;".into(),
        "laws" => "var<storage, read> laws: array<Law>;".into(),
        "walls" if kernel == "servo_steer" => "var<storage, read_write> walls: array<Wall>;".into(),
        "walls" => "var<storage, read> walls: array<Wall>;".into(),
        "servo" => "var<storage, read_write> servo: array<Servo>;".into(),
        "cbody" => "var<storage, read_write> cbody: array<CBody>;".into(),
        "cmem" => "var<storage, read> cmem: array<CMem>;".into(),
        mesh if MESH_ARRAYS.contains(&mesh) => format!("var<storage, read> {mesh}: array<{}>;", mesh_element(mesh)),
        other => format!("var<storage, read_write> {other}: array<u32>;"),
    }
}

fn accessors(a: &SplitArray, stride: u32, shape: &Shape) -> String {
    let (args, index) = if stride == 1 { ("i: u32", "o") } else { ("i: u32, e: u32", "o") };
    let offset = if stride == 1 { "(i - p * PPP)".to_string() } else { format!("(i - p * PPP) * {stride}u + e") };
    let mut get = String::new();
    let mut set = String::new();
    for k in 0..shape.pieces {
        get.push_str(&format!("        case {k}u: {{ return {n}_{k}[{index}]; }}\n", n = a.name));
        set.push_str(&format!("        case {k}u: {{ {n}_{k}[{index}] = v; }}\n", n = a.name));
    }
    format!(
        "fn {n}_get({args}) -> {ty} {{\n    let p = i / PPP;\n    let o = {offset};\n    switch p {{\n{get}        default: {{ return {n}_0[{index}]; }}\n    }}\n}}\n\
         fn {n}_set({args}, v: {ty}) {{\n    let p = i / PPP;\n    let o = {offset};\n    switch p {{\n{set}        default: {{ {n}_0[{index}] = v; }}\n    }}\n}}\n",
        n = a.name,
        ty = a.ty,
    )
}

/// The kernels of a step whose end is observed for a series row (compiled on the first
/// observation): `forces_observed` in place of `forces`, then the sums; with servo walls
/// every step observes its walls' loads and steers them.
pub const OBSERVING: [&str; 4] = ["forces_observed", "observe_bodies", "observe_sum", "servo_steer"];

/// The kernel of a step whose end a frame with the contact network shows (compiled at the
/// first such frame): `forces_observed` with each contact recorded.
pub const RECORDING: [&str; 1] = ["forces_recorded"];

/// Workgroup records that one thread of `observe_sum` adds up.
pub const OBS_BLOCK: u32 = 1024;

/// The sections of `shaders/kernels.wgsl`: each kernel's header line and text, with the texts
/// of the parts its `with …` names put first, in that order; the parts themselves are no
/// kernels.
fn sections() -> Vec<(&'static str, String)> {
    let mut parts: HashMap<&str, &str> = HashMap::new();
    let mut kernels = Vec::new();
    let text = KERNELS.strip_prefix("//! ").expect("kernels.wgsl opens with a section");
    for chunk in text.split("\n//! ") {
        let (first, body) = chunk.split_once('\n').expect("a section's header line");
        match first.strip_prefix("part ") {
            Some(name) => {
                parts.insert(name.trim(), body);
            }
            None => kernels.push((first.strip_prefix("kernel ").expect("'kernel …' or 'part …'"), body)),
        }
    }
    kernels
        .into_iter()
        .map(|(first, body)| match first.split_once(" with ") {
            Some((head, names)) => {
                let shared: Vec<&str> = names.split_whitespace().map(|name| parts[name]).collect();
                (head, format!("{}\n{body}", shared.join("\n")))
            }
            None => (first, body.to_string()),
        })
        .collect()
}

/// Every kernel of the step, generated for `shape`.
pub fn kernels(shape: &Shape) -> Vec<Kernel> {
    // Without meshes the force kernel's mesh branch folds away and a body holds one wall
    // contact's arrays instead of four (fewer registers in the hottest kernel).
    let wall_hits = if shape.meshes { MESH_CONTACTS } else { 1 };
    let header = format!(
        "const WG: u32 = {WG}u;\nconst WG_SCAN: u32 = {WG_SCAN}u;\nconst MAX_NBR: u32 = {}u;\nconst SLOTS: u32 = {}u;\n\
         const PENDING: u32 = {PENDING}u;\nconst PPP: u32 = {}u;\nconst MESHES: bool = {};\nconst WALL_HITS: u32 = {wall_hits}u;\n\
         const OBS_BLOCK: u32 = {OBS_BLOCK}u;\n\
         struct ScanP {{ m: u32, blocks: u32, groups_x: u32, pad: u32 }}\n",
        shape.max_nbr, shape.slots, shape.ppp, shape.meshes
    );
    let mut out = Vec::new();
    for (first, body) in sections() {
        let (name, uses) = first.split_once(" uses ").expect("'NAME uses A B C'");
        let name = name.trim();
        let mut src = header.clone();
        src.push_str(COMMON);
        let mut bindings = Vec::new();
        let mut acc = String::new();
        for u in uses.split_whitespace() {
            match split(u) {
                Some(a) => {
                    for k in 0..shape.pieces {
                        src.push_str(&format!(
                            "@group(0) @binding({}) var<storage, read_write> {}_{k}: array<{}>;\n",
                            bindings.len(),
                            a.name,
                            a.ty
                        ));
                        bindings.push(Binding::Piece(a.name, k));
                    }
                    acc.push_str(&accessors(a, stride(u, shape.slots, shape.max_nbr), shape));
                }
                None if MESH_ARRAYS.contains(&u) && !shape.meshes => {
                    // Never read without a mesh wall: a one-element stand-in, no binding.
                    src.push_str(&format!("var<private> {u}: array<{}, 1>;\n", mesh_element(u)));
                }
                None => {
                    src.push_str(&format!("@group(0) @binding({}) {}\n", bindings.len(), whole_decl(name, u)));
                    bindings.push(Binding::Whole(u));
                }
            }
        }
        src.push_str(&acc);
        src.push_str(&body);
        out.push(Kernel { name, source: src, bindings });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_respect_the_binding_limit() {
        let ppp = particles_per_piece(128 << 20, 16, 48);
        for a in &SPLIT {
            assert!(a.elem * stride(a.name, 16, 48) as u64 * ppp as u64 <= 128 << 20, "{}", a.name);
        }
        // 16 slots of 32 bytes are the widest: 512 B per particle.
        assert_eq!(ppp, (128 << 20) / 512);
    }

    /// Validation is not all: naga's SPIR-V writer (the path to Vulkan, lavapipe's and every
    /// Linux driver's) has rejected valid WGSL (vector components written through a function
    /// pointer): every kernel must also translate.
    #[test]
    fn every_kernel_translates_to_spir_v() {
        use wgpu::naga::valid::{Capabilities, ValidationFlags, Validator};
        for pieces in [1, 3] {
            let shape = Shape { slots: 16, max_nbr: 48, ppp: 1000, pieces, meshes: pieces > 1 };
            for k in kernels(&shape) {
                let module = wgpu::naga::front::wgsl::parse_str(&k.source).expect("parses");
                let info = Validator::new(ValidationFlags::all(), Capabilities::default()).validate(&module).unwrap();
                let spv = wgpu::naga::back::spv::write_vec(&module, &info, &Default::default(), None);
                assert!(spv.is_ok_and(|words| !words.is_empty()), "kernel {} ({pieces} pieces)", k.name);
            }
        }
    }

    #[test]
    fn every_kernel_parses_and_validates_with_naga() {
        for pieces in [1, 3] {
            let shape = Shape { slots: 16, max_nbr: 48, ppp: 1000, pieces, meshes: pieces > 1 };
            for k in kernels(&shape) {
                let module = match wgpu::naga::front::wgsl::parse_str(&k.source) {
                    Ok(m) => m,
                    Err(e) => panic!("kernel {} ({} pieces): {}", k.name, pieces, e.emit_to_string(&k.source)),
                };
                // Validated as a device would (types, uniformity, bindings), without one.
                use wgpu::naga::valid::{Capabilities, ValidationFlags, Validator};
                if let Err(e) = Validator::new(ValidationFlags::all(), Capabilities::default()).validate(&module) {
                    panic!("kernel {} ({} pieces) does not validate: {}", k.name, pieces, e.emit_to_string(&k.source));
                }
            }
        }
    }
}
