#!/usr/bin/env bash
# Thread scaling of the CPU engine on one deck, alternating thread counts, with the machine's
# own ceiling beside it (independent one-thread runs side by side).
#
#   bash bench/threads.sh [STEPS] [REPEATS] [THREADS...]     e.g. bash bench/threads.sh 1000 5 1 2
#
# DECK="chute --model hertz" (or "bed --particles 20000", ...) picks the deck (default: the
# LAMMPS chute, hooke). Prints the median particle-steps per second for every thread count and
# its ratio to one thread, the same for the best run of each (the run the host disturbed least),
# then the median rate of N one-thread runs started together, for the largest N: on a shared
# virtual machine that, not N, is what N threads can reach.
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS="${1:-1000}"
REPEATS="${2:-5}"
shift $(( $# >= 2 ? 2 : $# ))
COUNTS=("${@:-1 2}")
[ ${#COUNTS[@]} -eq 1 ] && read -r -a COUNTS <<< "${COUNTS[0]}"
read -r -a DECK <<< "${DECK:-chute}"
cargo build --release -q -p talus-cli
rate() { ./target/release/talus bench "${DECK[@]}" --steps "$STEPS" --threads "$1" | awk '/particle-steps\/s/ {print $1}'; }
median() { sort -g | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}'; }
tmp=$(mktemp -d)
for _ in $(seq "$REPEATS"); do
    for t in "${COUNTS[@]}"; do rate "$t" >> "$tmp/$t"; done
done
best() { sort -g | tail -1; }
one=$(median < "$tmp/${COUNTS[0]}")
one_best=$(best < "$tmp/${COUNTS[0]}")
for t in "${COUNTS[@]}"; do
    m=$(median < "$tmp/$t")
    b=$(best < "$tmp/$t")
    awk -v t="$t" -v m="$m" -v o="$one" -v b="$b" -v ob="$one_best" -v c="${COUNTS[0]}" 'BEGIN {
        printf "%s %s threads: %.3e particle-steps/s, %.2fx %s thread(s); best run %.3e, %.2fx\n",
            "'"${DECK[*]}"'", t, m, m / o, c, b, b / ob }'
done
max="${COUNTS[-1]}"
if [ "$max" -gt 1 ]; then
    for _ in $(seq "$REPEATS"); do
        for k in $(seq "$max"); do rate 1 > "$tmp/side.$k" & done
        wait
        cat "$tmp"/side.* | median >> "$tmp/side"
    done
    awk -v m="$(median < "$tmp/side")" -v o="$one" -v n="$max" 'BEGIN {
        printf "%d one-thread runs side by side: %.3e particle-steps/s each, ceiling %.2fx\n", n, m, n * m / o }'
fi
rm -rf "$tmp"
