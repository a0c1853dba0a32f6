//! The chute deck's data file for tests: `shared/bench/chute/data.chute` beside the
//! repository (or beside one of its parent folders), or where `TALUS_CHUTE_DATA` says.
//! Without it the tests say so and skip. Shared by the engine's and the GPU crate's tests
//! (`#[path]`-included: both crates sit two levels below the repository root).

use std::path::PathBuf;

/// The parsed deck, or `None` (with a message) when the file is not there.
pub fn data() -> Option<talus::lammps::DataFile> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let root = root.canonicalize().unwrap_or(root);
    let mut candidates: Vec<PathBuf> = std::env::var_os("TALUS_CHUTE_DATA").map(PathBuf::from).into_iter().collect();
    let mut dir = Some(root.as_path());
    while let Some(d) = dir {
        candidates.push(d.join("shared/bench/chute/data.chute"));
        candidates.push(d.join("../shared/bench/chute/data.chute"));
        dir = d.parent();
    }
    match candidates.iter().find(|p| p.is_file()) {
        Some(path) => {
            Some(talus::lammps::parse(&std::fs::read_to_string(path).unwrap()).expect("the chute data file parses"))
        }
        None => {
            eprintln!("SKIPPED: shared/bench/chute/data.chute not found beside the repository (set TALUS_CHUTE_DATA)");
            None
        }
    }
}
