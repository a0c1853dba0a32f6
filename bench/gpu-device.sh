#!/usr/bin/env bash
# GPU figures for docs/benchmarks.md, prepared for a lent device machine (16 cores, one
# NVIDIA H100 or H200): one run, well inside the 10-minute limit of one command.
#
#   run (device tool): bash bench/gpu-device.sh        with carry = ["target/release/talus"]
#
# Builds nothing when a release binary is there (carry it); otherwise builds one (about
# 3 minutes on 16 cores, if cargo is installed there). Writes every figure to $OUT (or
# /tmp/gpu-bench) and prints it.
set -u
cd "$(dirname "$0")/.."
OUT="${OUT:-/tmp/gpu-bench}"
mkdir -p "$OUT"
BIN="${TALUS_BIN:-target/release/talus}"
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

# The LAMMPS chute deck (32,000 spheres, as Talus generates it) and its 256,000-sphere tiling.
step chute 60 "$BIN" bench chute --backend gpu --steps 20000
step chute-4x2 90 "$BIN" bench chute --backend gpu --steps 5000 --replicate 4x2
# Hertz-Mindlin beds settling from a loose lattice: 10^6 and 10^7 spheres.
step bed-1e6 120 "$BIN" bench bed --backend gpu --particles 1000000 --settle 5000 --steps 2000
step bed-1e7 240 "$BIN" bench bed --backend gpu --particles 10000000 --settle 2000 --steps 500
# 10^8 only where the memory is (an H200: about 91 GB of device memory at 908 B per sphere).
if [ "$mem_mib" -gt 120000 ]; then
    step bed-1e8 240 "$BIN" bench bed --backend gpu --particles 100000000 --settle 100 --steps 100
fi
# The CPU engine on the same machine, for the ratio (one thread: the bitwise-deterministic path).
step cpu-bed-1e6 60 "$BIN" bench bed --particles 1000000 --steps 100
