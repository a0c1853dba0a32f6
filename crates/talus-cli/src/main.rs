//! `talus`: run, check and validate discrete element simulations of granular materials.

use std::process::ExitCode;

/// Large arrays in transparent huge pages (see `talus::pages`).
#[global_allocator]
static ALLOC: talus::pages::HugePages = talus::pages::HugePages;

fn main() -> ExitCode {
    talus_cli::main()
}
