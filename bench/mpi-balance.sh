#!/usr/bin/env bash
# Load balance before and after, on the silo discharge (scenarios/hopper.toml, variant
# D-14mm): the beads fall from a column 0.25 m tall into a 60 mm bed, then drain through the
# orifice, so equal cuts leave most ranks empty. Runs the same scenario on NP processes with
# fixed cuts, then with `[run] balance = true`, and prints time and particles per rank.
#   bash bench/mpi-balance.sh [STEPS] [NP]        (default 34000 steps, 0.79 s; 2 processes)
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS="${1:-34000}"
NP="${2:-2}"
cargo build --release -q -p talus-cli --features mpi
T="$PWD/target/release/talus"
W="$(mktemp -d)"
cp scenarios/hopper.toml "$W/fixed.toml"
sed 's/^dt_fraction = 0.2$/dt_fraction = 0.2\nbalance = true/' scenarios/hopper.toml > "$W/balanced.toml"
grep -q '^balance = true' "$W/balanced.toml"
OVER=""; [ "$NP" -gt "$(nproc)" ] && OVER="--oversubscribe"
for kind in fixed balanced; do
    mpirun --allow-run-as-root $OVER -np "$NP" "$T" run "$W/$kind.toml" --variant D-14mm --steps "$STEPS" -q --out "$W/$kind"
    python3 - "$W/$kind/D-14mm/summary.json" "$kind" <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); m = s["mpi"]
counts = m["particles_per_rank"]; mean = sum(counts) / len(counts)
print(f"{sys.argv[2]:9s} ranks {m['ranks']}  wall {s['wall_time_s']:7.1f} s  {s['particle_steps_per_second']:.3e} particle-steps/s  "
      f"particles per rank at the end {counts} (max/mean {max(counts)/mean:.2f})  balances {m['balances']}  "
      f"exchange s per rank {[round(x, 1) for x in m['exchange_seconds_per_rank']]}  series rows {sum(1 for _ in open(sys.argv[1].replace('summary.json', 'series.csv'))) - 1}")
PY
done
# The particles that drained through the outlet, both ways (the same physics).
for kind in fixed balanced; do echo "$kind: $(tail -1 "$W/$kind/D-14mm/series.csv" | awk -F, '{print "t =", $1, "particles", $3, "outlet", $(NF-1)}')"; done
rm -rf "$W"
