//! The MPI checks: `talus-mpi-check` (this crate's binary) run under `mpirun -np 1, 2, 4`
//! (oversubscribed on a 2-core machine). Each run compares a distributed run with a serial
//! one and exits non-zero when a bound of the contract (docs/distributed.md) is broken.
//! Needs Open MPI's `mpirun` on the PATH (`./test.sh` installs it).

use std::process::Command;
use std::sync::Mutex;

#[path = "../../talus/tests/support/chute_data.rs"]
mod chute_data;

/// One mpirun at a time: several at once would share two cores among a dozen processes.
static SERIAL: Mutex<()> = Mutex::new(());

fn mpirun(np: usize, args: &[&str]) -> String {
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let exe = env!("CARGO_BIN_EXE_talus-mpi-check");
    let out = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "-np", &np.to_string(), "-x", "TALUS_CHUTE_DATA", exe])
        .args(args)
        .env("TALUS_CHUTE_DATA", chute_data::data_file())
        .output()
        .expect("mpirun runs (install Open MPI: apt-get install openmpi-bin libopenmpi-dev)");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    eprintln!("mpirun -np {np} talus-mpi-check {}:\n{text}{}", args.join(" "), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && text.contains("PASSED"), "mpirun -np {np} {args:?} failed");
    text
}

#[test]
fn chute_agrees_with_the_serial_run_on_1_2_and_4_ranks() {
    for np in [1, 2, 4] {
        let out = mpirun(np, &["compare", "chute", "100,1000"]);
        assert_eq!(out.matches("RESULT").count(), 2);
    }
}

#[test]
fn hertz_chute_agrees_with_the_serial_run() {
    for np in [2, 4] {
        mpirun(np, &["compare", "hertz", "100"]);
    }
}

/// Pour onto a vibrating floor, then settle: bitwise-close until contacts multiply (7000
/// steps), then the same particles and a bed of the same height (within 1 % of the height).
#[test]
fn pour_and_settle_agrees_with_the_serial_run() {
    for np in [1, 2, 4] {
        mpirun(np, &["compare", "pour", "5000,7000", "30000", "0.01"]);
    }
}

/// The same with load balancing: cuts move (sub-domains far from the first ones, particles
/// to ranks that are not neighbours), the contract holds, and at the end no rank holds more
/// than 1.3 times the mean.
#[test]
fn balanced_pour_agrees_and_spreads_the_particles() {
    for np in [2, 4] {
        mpirun(np, &["compare", "pour+balance", "5000,7000", "30000", "0.01"]);
    }
}

/// A gas in a box periodic on every axis: periodic faces between ranks.
#[test]
fn periodic_gas_agrees_and_conserves_momentum() {
    mpirun(4, &["compare", "gas", "1000"]);
    for np in [1, 2, 4] {
        mpirun(np, &["momentum", "gas", "3000"]);
    }
}

/// External forces (a coupled solver's) set by id on the ranks follow their particles across
/// sub-domains: the gas pushed grain by grain agrees with the serial run pushed by index, and
/// the gathered state holds every force as it was set.
#[test]
fn external_forces_follow_their_particles_across_ranks() {
    for np in [2, 4] {
        mpirun(np, &["compare", "gas+external", "1000"]);
    }
}

/// For a given number of ranks, bitwise the same trajectory every time and with 1 or 2
/// threads per rank (hybrid runs): the pour (walls, insertion) and the chute (32,000 spheres,
/// enough for the threaded force blocks and neighbour build to engage).
#[test]
fn distributed_runs_are_bitwise_reproducible_whatever_the_threads() {
    for np in [2, 4] {
        mpirun(np, &["determinism", "pour", "8000"]);
        mpirun(np, &["determinism", "chute", "300"]);
    }
}

/// The shaken pour, of spheres and of dimers: a checkpoint gathered from 2 ranks restarts on 4.
#[test]
fn checkpoint_from_2_ranks_restarts_on_4() {
    for case in ["pour", "clump-pour"] {
        let file = std::env::temp_dir().join(format!("talus-mpi-restart-{case}-{}.bin", std::process::id()));
        let f = file.to_str().unwrap();
        mpirun(2, &["restart-write", case, f, "6000"]);
        mpirun(4, &["restart-read", case, f, "6000", "1000"]);
        let _ = std::fs::remove_file(&file);
    }
}

/// Clumps: bodies migrate whole with their histories and ghosts carry their members; the
/// strict contract while contacts are few (the falling deck, the gas of clumps across
/// periodic faces, the pour of dimers until 7000 steps), then the pour's bed within 1 % of
/// the serial height, on balanced cuts too.
#[test]
fn clumps_agree_with_the_serial_run() {
    for np in [1, 2, 4] {
        mpirun(np, &["compare", "clump-pour", "5000,7000", "30000", "0.01"]);
    }
    mpirun(4, &["compare", "clump-pour+balance", "5000,7000", "30000", "0.01"]);
    mpirun(4, &["compare", "clumps", "100,6000"]);
    mpirun(4, &["compare", "clump-gas", "200,1000"]);
}

/// The gas of clumps conserves momentum across ranks, and a clump run is bitwise the same
/// every time and on 1 or 2 threads per rank.
#[test]
fn clump_runs_conserve_momentum_and_repeat_bitwise() {
    for np in [2, 4] {
        mpirun(np, &["momentum", "clump-gas", "2000"]);
        mpirun(np, &["determinism", "clump-pour", "8000"]);
    }
}
