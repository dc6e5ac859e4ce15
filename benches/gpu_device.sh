#!/usr/bin/env bash
# The GPU backend on a machine with a real GPU, in one table: the adapter, the kernel's memory,
# `ffsweep bench` on 101 instances (CPU one thread, CPU all threads, GPU, GPU with a model per
# instance), a larger GPU-only batch, and `ffsweep check` on 101 instances of
# sweeps/approach_vs_mass.toml against the CPU.
#
# Two steps, so that the device machine needs neither a Rust toolchain nor root:
#
#   bash benches/gpu_device.sh prepare [DIR]   # here: the release binary and the Vulkan loader
#                                              # (Debian's libvulkan1, unpacked) into DIR
#                                              # (default target/gpu-device)
#   bash benches/gpu_device.sh run [DIR]       # there, from the repository root (the sweeps/
#                                              # folder is read): prints the table
#
# DIR must travel with the repository to the device machine (it is under target/, which git
# ignores). The GPU's own driver provides its Vulkan ICD (NVIDIA: libGLX_nvidia.so.0); where
# the machine has no ICD manifest for it, `run` writes one. INSTANCES (default 16384) sizes the
# GPU-only batch.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-}
dir=$(realpath -m "${2:-target/gpu-device}")

prepare() {
    cargo build --release
    rm -rf "$dir" && mkdir -p "$dir/root"
    cp target/release/ffsweep "$dir/"
    (cd "$dir" && apt-get download libvulkan1 >/dev/null 2>&1)
    dpkg-deb -x "$dir"/libvulkan1_*.deb "$dir/root"
    rm -f "$dir"/libvulkan1_*.deb
    echo "prepared $dir: $(du -sh "$dir" | cut -f1) (binary and Vulkan loader)"
}

run() {
    local bin="$dir/ffsweep"
    [ -x "$bin" ] || { echo "no $bin: run '$0 prepare' first" >&2; exit 2; }
    export LD_LIBRARY_PATH="$dir/root/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
    # The NVIDIA driver's Vulkan ICD, where the machine has no manifest for it.
    if ! ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json >/dev/null 2>&1; then
        if ldconfig -p 2>/dev/null | grep -q libGLX_nvidia.so.0; then
            mkdir -p "$dir/icd"
            printf '{"file_format_version":"1.0.0","ICD":{"library_path":"libGLX_nvidia.so.0","api_version":"1.3"}}\n' \
                >"$dir/icd/nvidia_icd.json"
            export VK_DRIVER_FILES="$dir/icd/nvidia_icd.json"
        fi
    fi
    local out
    out=$(mktemp -d)
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >"$out/smi" 2>/dev/null || true
    "$bin" devices >"$out/devices" 2>&1 || true
    "$bin" bench --steps 20000 --instances 101 >"$out/bench" 2>&1 || true
    "$bin" bench --gpu-only --instances "${INSTANCES:-16384}" >"$out/bench_large" 2>&1 || true
    "$bin" check sweeps/approach_vs_mass.toml --instances 101 >"$out/check" 2>&1 || true

    # One step per line: "label | figure".
    rate() { grep -F "$2" "$1" | head -1 | sed -E 's/.*: +([0-9]+) instance-steps\/s.*/\1/'; }
    local adapter gpu_line
    adapter=$(grep -v '^ ' "$out/devices" | grep -v 'kernel memory' | head -1)
    echo
    echo "| ffsweep on $(hostname) | |"
    echo "|---|---|"
    echo "| GPU (nvidia-smi) | $( [ -s "$out/smi" ] && cat "$out/smi" || echo - ) |"
    echo "| adapter (first listed) | ${adapter:--} |"
    echo "| kernel memory, 7 revolute joints | $(grep -E '^ +7 revolute' "$out/devices" | sed -E 's/ +7 revolute joints: +//') |"
    for step in model_based prismatic passive; do
        echo "| CPU $step, one step, one thread | $(grep -E "^  $step " "$out/bench" | awk '{print $2, $3}') |"
    done
    echo "| CPU 1 thread, 101 instances [instance-steps/s] | $(rate "$out/bench" 'cpu (1 thread)') |"
    echo "| CPU all threads, 101 instances | $(rate "$out/bench" 'threads)') |"
    gpu_line=$(grep -E '^  gpu ' "$out/bench" | head -1 || true)
    echo "| GPU, 101 instances | $(echo "$gpu_line" | sed -E 's/.*: +([0-9]+) instance-steps\/s.*/\1/') |"
    echo "| GPU kernel compile | $(echo "$gpu_line" | grep -oE 'kernel compile before: [0-9.]+ s' || echo -) |"
    echo "| GPU, 101 instances, one shared model | $(rate "$out/bench" 'one shared model') |"
    echo "| GPU, 101 instances, a model per instance | $(rate "$out/bench" 'a model per instance ') |"
    echo "| GPU only, ${INSTANCES:-16384} instances | $(grep -E '^  gpu ' "$out/bench_large" | head -1 | sed -E 's/.*: +([0-9]+) instance-steps\/s.*/\1/') |"
    echo "| check, 101 instances of approach_vs_mass | $(grep -E '^(PASSED|FAILED)' "$out/check" || echo 'did not run') |"
    grep -E '^\| (peak joint torque|peak slider force|peak contact force|contact time|final base rate|final base velocity) ' "$out/check" \
        | awk -F'|' '{printf "| check: %s, worst | %s (budget %s) |\n", $2, $5, $3}' | sed 's/  */ /g'
    echo
    echo "(raw outputs in $out)"
}

case "$mode" in
    prepare) prepare ;;
    run) run ;;
    *) echo "usage: $0 prepare|run [DIR]" >&2; exit 2 ;;
esac
