#!/usr/bin/env bash
# Strong and weak scaling of distributed runs on LAMMPS's chute deck, in one run:
#   strong: the deck tiled 4x2 (256,000 spheres) on 1, 2 and 4 processes;
#   weak:   64,000 spheres per process (2x1 on 1, 4x1 on 2, 4x2 on 4);
# plus the serial engine (`talus bench chute`) on the same 256,000 spheres for reference.
# Runs alternate, REPEATS times each; the medians are reported. Beyond the machine's cores
# (2 here) processes are oversubscribed: that figure measures the overhead, not a speed-up.
#   bash bench/mpi-scaling.sh [STEPS] [REPEATS]          (default 500 steps, 3 repeats)
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS="${1:-500}"
REPEATS="${2:-3}"
cargo build --release -q -p talus-cli --features mpi
cargo build --release -q -p talus-mpi --features mpi
# The deck Talus generates (or DATA, any LAMMPS data file), written once for every run.
DATA="${DATA:-target/chute.data}"
[ -f "$DATA" ] || ./target/release/talus bench chute --write-data "$DATA" >/dev/null
B="$PWD/target/release/talus-mpi-bench"
CORES="$(nproc)"
run() { # np replicate -> particle-steps/s
    local np="$1" rep="$2" over=""
    [ "$np" -gt "$CORES" ] && over="--oversubscribe"
    mpirun --allow-run-as-root $over -np "$np" "$B" --replicate "$rep" --steps "$STEPS" --data "$DATA" \
        | grep '^BENCH' | tee -a "$LOG" | sed 's/.*particle_steps_per_s=\([^ ]*\).*/\1/'
}
LOG="$(mktemp)"
declare -A R
cases=("strong 1 4x2" "strong 2 4x2" "strong 4 4x2" "weak 1 2x1" "weak 2 4x1" "weak 4 4x2")
for k in $(seq "$REPEATS"); do
    for c in "${cases[@]}"; do
        set -- $c
        R["$1 $2"]+="$(run "$2" "$3") "
    done
    R["serial"]+="$(./target/release/talus bench chute --replicate 4x2 --steps "$STEPS" --data "$DATA" | sed -n 's/^ *\([0-9.e+]*\) particle-steps\/s.*/\1/p') "
done
median() { tr ' ' '\n' | grep -v '^$' | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); commit $(git rev-parse --short HEAD); $STEPS steps, median of $REPEATS"
s1="$(echo "${R[serial]}" | median)"
echo "serial talus bench chute 4x2: $s1 particle-steps/s"
for kind in strong weak; do
    base="$(echo "${R[$kind 1]}" | median)"
    for np in 1 2 4; do
        m="$(echo "${R[$kind $np]}" | median)"
        note=""; [ "$np" -gt "$CORES" ] && note=" (oversubscribed: $np processes on $CORES cores)"
        awk -v k="$kind" -v n="$np" -v m="$m" -v b="$base" -v s="$s1" -v note="$note" 'BEGIN {
            vs = (k == "strong") ? sprintf(", %.2fx the serial engine", m / s) : ""
            printf "%-6s %d ranks: %.3e particle-steps/s, %.2fx one rank, efficiency %.0f %%%s%s\n",
                   k, n, m, m / b, m / b / n * 100, vs, note }'
    done
done
echo "raw lines: $LOG"
