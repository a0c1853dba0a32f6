//! What a fresh clone needs: a plain `cargo build`, `cargo build --workspace` or `cargo test`
//! needs no MPI library (only `--features mpi` or `--all-features` build against it), and
//! nothing in the project reads a file from outside the repository.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

/// The packages of the workspace's dependency tree (normal, build and dev dependencies),
/// one `name vX.Y.Z` a line, with cargo's `extra` arguments.
fn tree(extra: &[&str]) -> String {
    let out = Command::new(env!("CARGO"))
        .args(["tree", "--workspace", "--locked", "-e", "all", "--prefix", "none", "--format", "{p}"])
        .args(extra)
        .current_dir(repo())
        .output()
        .expect("cargo runs");
    assert!(out.status.success(), "cargo tree failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap()
}

fn has_mpi(tree: &str) -> bool {
    tree.lines().any(|l| l.starts_with("mpi-sys ") || l.starts_with("mpi "))
}

#[test]
fn default_builds_need_no_mpi_library() {
    let plain = tree(&[]);
    assert!(plain.lines().any(|l| l.starts_with("talus-mpi ")), "the tree lists the workspace:\n{plain}");
    assert!(!has_mpi(&plain), "a build without features depends on MPI:\n{plain}");
    // The check sees MPI where it is asked for.
    assert!(has_mpi(&tree(&["--all-features"])), "--all-features builds the MPI parts");
}

/// Files of the project that could name a path: sources, scripts, docs, scenarios.
fn project_files(dir: &Path, found: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if path.is_dir() {
            let hidden = name.starts_with('.') && name != ".ci";
            if !hidden && name != "target" && name != "out" {
                project_files(&path, found);
            }
        } else if ["rs", "sh", "md", "toml", "wgsl", "chute", "hertz", "py"].iter().any(|e| name.ends_with(e))
            || name == "run"
        {
            found.push(path);
        }
    }
}

#[test]
fn nothing_names_a_path_outside_the_repository() {
    let mut files = Vec::new();
    project_files(&repo(), &mut files);
    assert!(files.len() > 50, "found the project's files: {}", files.len());
    // The project's inputs beside the repository (a folder `shared` that a clone does not
    // have); written in two pieces so that this file does not name it either.
    let outside = concat!("shared", "/");
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap_or_default();
        if let Some(line) = text.lines().find(|l| l.contains(outside)) {
            panic!("{} names a path outside the repository: {line}", f.display());
        }
    }
}
