#!/usr/bin/env bash
# The GPU backend on a machine with a real GPU, written to ONE file: the adapter and driver, the
# kernel's memory per invocation, the equivalence set against the CPU path (`ffsweep check`: the
# worst difference of each family as a fraction of its allowance) and the GPU's throughput at
# 1e3, 1e4, 1e5 and 1e6 instances and how it grows (`ffsweep bench --sizes`). It needs no
# network and no Rust toolchain on the device machine: two steps.
#
#   bash benches/gpu_device.sh prepare [DIR]          # here (network, cargo): the release binary
#                                                     # and Debian's Vulkan loader (libvulkan1,
#                                                     # unpacked) into DIR (default target/gpu-device)
#   bash benches/gpu_device.sh run [DIR] [FILE]       # there, from the repository root (sweeps/
#                                                     # is read): writes FILE (default
#                                                     # ${OUT:-target}/gpu_device.txt)
#
# DIR (about 16 MB: the binary stripped and gzipped, unpacked by `run`) must travel with the
# repository to the device machine (it is under target/, which git ignores: name it in the
# device tool's `carry`). The GPU's own driver provides its Vulkan ICD
# (NVIDIA: libGLX_nvidia.so.0); where the machine has no ICD manifest for it, `run` writes one.
# `run` exits non-zero, saying why, when no real GPU adapter is found (a software adapter such as
# lavapipe's "llvmpipe" counts only with GPU_DEVICE_ALLOW_SOFTWARE=1), or when a step fails.
# GPU_DEVICE_QUICK=1 runs small sizes (a test of the script on lavapipe); STEP_TIMEOUT (default
# 120 s) bounds each step, so that the whole run stays under 5 minutes on a data-centre GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
mode=${1:-}
dir=$(realpath -m "${2:-target/gpu-device}")

prepare() {
    cargo build --release
    rm -rf "$dir" && mkdir -p "$dir/root"
    # Stripped and compressed (about 15 MB), so that DIR fits the device tool's 64 MiB carry.
    strip -o "$dir/ffsweep" target/release/ffsweep
    gzip -9 "$dir/ffsweep"
    (cd "$dir" && apt-get download libvulkan1 >/dev/null 2>&1)
    dpkg-deb -x "$dir"/libvulkan1_*.deb "$dir/root"
    rm -f "$dir"/libvulkan1_*.deb
    echo "prepared $dir: $(du -sh "$dir" | cut -f1) (binary and Vulkan loader)"
}

# The check's table rows "| metric | budget | floor | worst | at | gpu | cpu | verdict |" as
# "family, worst / allowance" lines (families without a budget are information only).
fractions() {
    awk -F'|' '
        /^\| metric / || /^\|---/ { next }
        /^\|/ {
            name = $2; budget = $3; worst = $5; verdict = $9
            gsub(/^ +| +$/, "", name); gsub(/^ +| +$/, "", budget)
            gsub(/^ +| +$/, "", worst); gsub(/^ +| +$/, "", verdict)
            if (budget ~ /%$/) {
                b = substr(budget, 1, length(budget) - 1) / 100
                printf "  %-44s worst %-10s allowance %-5s fraction %.3f  %s\n", name, worst, budget, worst / b, verdict
            } else {
                printf "  %-44s worst %-10s (no allowance: information)\n", name, worst
            }
        }'
}

run() {
    local bin="$dir/ffsweep" file
    file=${3:-${OUT:-target}/gpu_device.txt}
    if [ ! -x "$bin" ] && [ -f "$bin.gz" ]; then
        gunzip -c "$bin.gz" >"$bin" && chmod +x "$bin"
    fi
    [ -x "$bin" ] || { echo "no $bin: run '$0 prepare' first" >&2; exit 2; }
    mkdir -p "$(dirname "$file")"
    export LD_LIBRARY_PATH="$dir/root/usr/lib/x86_64-linux-gnu${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
    export XDG_RUNTIME_DIR
    # The NVIDIA driver's Vulkan ICD, where the machine has no manifest for it.
    if [ -z "${VK_DRIVER_FILES:-}" ] && ! ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json >/dev/null 2>&1; then
        if [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
            export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
        elif ldconfig -p 2>/dev/null | grep -q libGLX_nvidia.so.0; then
            mkdir -p "$dir/icd"
            printf '{"file_format_version":"1.0.0","ICD":{"library_path":"libGLX_nvidia.so.0","api_version":"1.3"}}\n' \
                >"$dir/icd/nvidia_icd.json"
            export VK_DRIVER_FILES="$dir/icd/nvidia_icd.json"
        fi
    fi
    local sizes="1000,10000,100000,1000000" sim_seconds=0.2 check_instances=101
    if [ "${GPU_DEVICE_QUICK:-0}" = 1 ]; then
        sizes="16,64,256,1024" sim_seconds=0.02 check_instances=11
    fi
    local limit=${STEP_TIMEOUT:-120} start raw
    start=$(date +%s)
    raw=$(mktemp -d)
    : >"$file"
    say() { printf '%s\n' "$*" >>"$file"; }
    fail() { say "FAILED: $*"; echo "gpu_device.sh: $* (see $file)" >&2; exit 1; }

    say "# ffsweep on a GPU: $(hostname), $(date -u '+%Y-%m-%d %H:%M:%S UTC')"
    say "binary: $bin ($("$bin" --version 2>/dev/null || echo 'version unknown'))"
    say "GPU_DEVICE_QUICK=${GPU_DEVICE_QUICK:-0}, sizes $sizes, $sim_seconds s simulated per instance"
    say ""
    say "## Adapter and driver"
    if command -v nvidia-smi >/dev/null 2>&1; then
        say "nvidia-smi: $(nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader 2>&1 | head -1)"
    fi
    timeout "$limit" "$bin" devices >"$raw/devices" 2>&1 || fail "ffsweep devices failed: $(tail -3 "$raw/devices")"
    grep -v '^ ' "$raw/devices" | grep -v '^kernel memory\|^floating-point' >>"$file" || true
    if ! grep -q ' instances per chunk' "$raw/devices"; then
        fail "no GPU adapter found (ffsweep devices: $(head -1 "$raw/devices"))"
    fi
    if ! grep ' instances per chunk' "$raw/devices" | grep -qv 'not a real GPU'; then
        if [ "${GPU_DEVICE_ALLOW_SOFTWARE:-0}" = 1 ]; then
            say "note: no real GPU adapter, only a software one (GPU_DEVICE_ALLOW_SOFTWARE=1)"
        else
            fail "no real GPU adapter found, only software ones (set GPU_DEVICE_ALLOW_SOFTWARE=1 to measure them)"
        fi
    fi
    say ""
    say "## Private memory per invocation (ffsweep devices: naga's IR, an upper bound)"
    grep -A 20 '^kernel memory' "$raw/devices" | grep -E '^ |^floating' >>"$file" || true
    say ""

    say "## Equivalence against the CPU path (ffsweep check, $check_instances instances per config)"
    say "fraction = worst relative difference / the family's allowance (SPEC section 9); <= 1 passes"
    local config verdicts=()
    for config in sweeps/approach_vs_mass.toml sweeps/capture_paper.toml; do
        [ -f "$config" ] || continue
        local rc=0
        timeout "$limit" "$bin" check "$config" --instances "$check_instances" >"$raw/check" 2>"$raw/check.err" || rc=$?
        say "$config: $(grep -E '^GPU check:' "$raw/check" || echo "no report (exit $rc): $(tail -2 "$raw/check.err")")"
        grep -E '^statuses:|^note:' "$raw/check" | sed 's/^/  /' >>"$file" || true
        fractions <"$raw/check" >>"$file"
        verdicts+=("$config: $(grep -E '^(PASSED|FAILED)$' "$raw/check" || echo "did not finish (exit $rc)")")
    done
    say "verdicts: ${verdicts[*]:-none}"
    say ""

    say "## Throughput by batch size (ffsweep bench --sizes $sizes --sim-seconds $sim_seconds)"
    local rc=0
    timeout "$((limit * 2))" "$bin" bench --sizes "$sizes" --sim-seconds "$sim_seconds" >"$raw/bench" 2>&1 || rc=$?
    cat "$raw/bench" >>"$file"
    [ "$rc" = 0 ] || say "(bench exited $rc: 124 is the step's timeout, ${limit} s x 2)"
    say ""
    say "total: $(($(date +%s) - start)) s"
    echo "wrote $file ($(($(date +%s) - start)) s)"
    local failed=0
    for v in "${verdicts[@]}"; do
        case "$v" in *PASSED) ;; *) failed=1 ;; esac
    done
    if [ "$rc" != 0 ] || [ "$failed" != 0 ]; then
        echo "gpu_device.sh: a step failed (see $file)" >&2
        exit 1
    fi
}

case "$mode" in
    prepare) prepare ;;
    run) run "$@" ;;
    *) echo "usage: $0 prepare [DIR] | run [DIR] [FILE]" >&2; exit 2 ;;
esac
