#!/usr/bin/env bash
# GPU figures for docs/benchmarks.md and docs/gpu.md, prepared for a lent device machine (16
# cores, one NVIDIA H100 or H200): one run inside the 10-minute limit of one command (every
# step has its own time limit; on an H100 they add up to 9.5 minutes; the H200's 10^8 bed adds 4;
# --small allows more, as it shares a CPU with the rest of the suite).
#
#   bash bench/gpu-device.sh --prepare     here: builds the release binary and the GPU crate's
#                                          tests into target/gpu-device/, stripped (about 20 MB)
#   bash bench/gpu-device.sh               there (device tool, carry = ["target/gpu-device"]):
#                                          the GPU tests on the real device, then the benches
#   bash bench/gpu-device.sh --small       the same at small sizes, on any adapter (lavapipe:
#                                          the suite runs it so that the script stays ready)
#
# Without target/gpu-device it uses target/release/talus, building it if cargo is there.
# Writes every figure to $OUT (or /tmp/gpu-bench) and prints it.
set -u
cd "$(dirname "$0")/.."
OUT="${OUT:-/tmp/gpu-bench}"
mkdir -p "$OUT"
KIT=target/gpu-device
if [ "${1:-}" = "--prepare" ]; then
    set -e
    mkdir -p "$KIT"
    cargo build --release -p talus-cli
    cp target/release/talus "$KIT/talus"
    cargo test --release -p talus-gpu --no-run --message-format=json 2>/dev/null \
        | python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["profile"]["test"]:
        print(m["executable"])' \
        | while read -r t; do cp "$t" "$KIT/test-$(basename "$t")"; done
    strip "$KIT"/*
    du -sh "$KIT"
    exit 0
fi
SMALL=0
[ "${1:-}" = "--small" ] && SMALL=1
size() { # full, small
    if [ "$SMALL" = 1 ]; then echo "$2"; else echo "$1"; fi
}
BIN="${TALUS_BIN:-$KIT/talus}"
[ -x "$BIN" ] || BIN=target/release/talus
if [ ! -x "$BIN" ]; then
    cargo build --release -p talus-cli >"$OUT/build.log" 2>&1 || { tail -20 "$OUT/build.log"; exit 1; }
fi
{
    date -u
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv 2>&1
    (vulkaninfo --summary 2>&1 || echo "vulkaninfo not installed") | grep -E "deviceName|driverName|apiVersion" | head -6
} | tee "$OUT/device.txt"
mem_mib=$(nvidia-smi --query-gpu=memory.total --format=csv,noheader,nounits 2>/dev/null | head -1)
mem_mib=${mem_mib:-0}

step() { # name, timeout (s), command...
    local name=$1 limit=$2
    shift 2
    echo "== $name: $*" | tee -a "$OUT/all.txt"
    timeout "$limit" "$@" 2>&1 | grep -v XDG_RUNTIME | tee "$OUT/$name.txt" | tee -a "$OUT/all.txt"
}

# The GPU crate's tests (GPU against CPU on the shipped cases), on the real device.
for t in "$KIT"/test-*; do
    [ -x "$t" ] && [ "$SMALL" = 0 ] && step "tests-$(basename "$t")" 60 "$t" --test-threads 4
done
# The LAMMPS chute deck (32,000 spheres, as Talus generates it) and its 256,000-sphere tiling.
step chute "$(size 40 120)" "$BIN" bench chute --backend gpu --steps "$(size 20000 50)"
step chute-4x2 "$(size 60 180)" "$BIN" bench chute --backend gpu --steps "$(size 5000 10)" --replicate 4x2
# Settled Hertz-Mindlin beds (about 4.3 contacts per sphere): copies of a bed of at most
# 28,000 spheres settled on the host (16 threads), relaxed together on the device (--settle
# steps; 15 ms by default), then timed; 10^6 and 10^7 spheres.
step bed-1e6 "$(size 100 240)" "$BIN" bench bed --backend gpu --threads "$(size 16 2)" --particles "$(size 1000000 30000)" \
    --settle "$(size 3500 100)" --steps "$(size 2000 20)"
step bed-1e7 "$(size 180 120)" "$BIN" bench bed --backend gpu --threads "$(size 16 2)" --particles "$(size 10000000 2000)" \
    --settle "$(size 1000 100)" --steps "$(size 500 20)"
# 10^8 only where the memory is (an H200: about 91 GB of device memory at 908 B per sphere).
if [ "$mem_mib" -gt 120000 ]; then
    step bed-1e8 240 "$BIN" bench bed --backend gpu --threads 16 --particles 100000000 --settle 100 --steps 100
fi
# The shipped STL box on the device (a mesh wall; pours, so the host inserts each batch and the
# state goes back up): a scenario file as a user runs it, its rate from the run's summary.
scenario_rate() { # binary, scenario, steps, run folder
    "$1" run --quiet --backend gpu --steps "$3" -o "$4" "$2" || return 1
    python3 - "$4/summary.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
b = s["backend"]
print(f'{s["particle_steps_per_second"]:.3e} particle-steps/s over {s["steps"]} steps, {s["particles"]} grains '
      f'at the end; {b["uploads"]} uploads, {b["device_seconds"]:.1f} s on the device')
PY
}
export -f scenario_rate
step mesh-box "$(size 30 120)" bash -c 'scenario_rate "$@"' _ "$BIN" scenarios/mesh-box.toml "$(size 20000 6000)" "$OUT/mesh-box"
# The CPU engine on the same machine, for the ratio (one thread: the bitwise-deterministic path).
step cpu-bed-1e6 "$(size 40 120)" "$BIN" bench bed --particles "$(size 1000000 2000)" --steps "$(size 100 20)"
