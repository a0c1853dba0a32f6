#!/usr/bin/env bash
# The phenomena tables of docs/validation.md, regenerated from the current code:
#
#   bash bench/phenomena.sh [SEEDS] [SCENARIO ...]      (default: 3 seeds; repose force-chains brazil-nut hopper)
#
# Runs each sweep (scenarios/NAME.toml, every variant, two at a time: -j 2) once per seed
# (--seed 1..SEEDS: other random packs and pours, the same physics) into
# target/phenomena/NAME/seed-K, then prints each table in Markdown: every result as the mean
# over the seeds ± their standard deviation, with the seeds' values beside it. Trajectories
# of granular flows are chaotic: a change of seed, like a change of the code that moves
# round-off, moves a result by about that spread.
set -euo pipefail
cd "$(dirname "$0")/.."
SEEDS="${1:-3}"
shift || true
NAMES=("$@")
[ ${#NAMES[@]} -gt 0 ] || NAMES=(repose force-chains brazil-nut hopper)
cargo build --release -q -p talus-cli
for name in "${NAMES[@]}"; do
    for seed in $(seq "$SEEDS"); do
        out="target/phenomena/$name/seed-$seed"
        if [ ! -f "$out/summary.json" ] && [ ! -f "$out/sweep.json" ]; then
            start=$(date +%s)
            ./target/release/talus run "scenarios/$name.toml" -j 2 --seed "$seed" --out "$out" --quiet
            echo "$name seed $seed: $(( $(date +%s) - start )) s" >&2
        fi
    done
done
python3 bench/phenomena.py target/phenomena "${NAMES[@]}"
