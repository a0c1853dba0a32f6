//! Reading a user's input files (scenarios, meshes, checkpoints): regular files only, and no
//! larger than a bound, so that `file = "/dev/zero"` or a wrong path to a huge file is an
//! error that names the file, not an exhausted machine.

use std::io::Read;
use std::path::Path;

/// The largest scenario file (bytes).
pub const SCENARIO_BYTES: u64 = 16 << 20;

/// The bytes of `path`, a `what` (for messages), refused when it is not a regular file or
/// holds more than `limit` bytes.
pub fn read(path: &Path, what: &str, limit: u64) -> Result<Vec<u8>, String> {
    let show = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("{show}: cannot read the {what}: {e}"))?;
    if !meta.is_file() {
        return Err(format!("{show}: the {what} is not a regular file"));
    }
    if meta.len() > limit {
        return Err(format!("{show}: the {what} has {} bytes, more than the {limit} it may have", meta.len()));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    let file = std::fs::File::open(path).map_err(|e| format!("{show}: cannot read the {what}: {e}"))?;
    // A file that grows while it is read still stops at the bound.
    file.take(limit + 1).read_to_end(&mut bytes).map_err(|e| format!("{show}: cannot read the {what}: {e}"))?;
    if bytes.len() as u64 > limit {
        return Err(format!("{show}: the {what} has more than the {limit} bytes it may have"));
    }
    Ok(bytes)
}

/// The text of `path` ([`read`]); bytes that are not UTF-8 are an error at their line and
/// column.
pub fn read_text(path: &Path, what: &str, limit: u64) -> Result<String, String> {
    let bytes = read(path, what, limit)?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..at];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let col = at - before.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1) + 1;
        format!("{}:{line}:{col}: the {what} is not UTF-8 text (byte {:#04x})", path.display(), e.as_bytes()[at])
    })
}

/// Memory available to this process (bytes), from /proc/meminfo; 8 GiB where unknown.
pub fn available_memory() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find(|l| l.starts_with("MemAvailable:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(8.0 * 1024.0 * 1024.0 * 1024.0, |kb| kb * 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_large_files_and_bad_text_are_refused_by_name() {
        let e = read(Path::new("/dev/zero"), "mesh file", 1 << 20).unwrap_err();
        assert_eq!(e, "/dev/zero: the mesh file is not a regular file");
        let dir = tempfile::tempdir().unwrap();
        let big = dir.path().join("big.stl");
        std::fs::write(&big, vec![0u8; 2000]).unwrap();
        assert!(read(&big, "mesh file", 1000).unwrap_err().ends_with("has 2000 bytes, more than the 1000 it may have"));
        let bad = dir.path().join("s.toml");
        std::fs::write(&bad, b"seed = 1\ntitle = \"caf\xe9\"\n").unwrap();
        let e = read_text(&bad, "scenario", 1000).unwrap_err();
        assert!(e.ends_with("s.toml:2:13: the scenario is not UTF-8 text (byte 0xe9)"), "{e}");
        assert!(read(&dir.path().join("none"), "scenario", 10).unwrap_err().contains("cannot read the scenario"));
    }
}
