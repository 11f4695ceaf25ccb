#!/usr/bin/env bash
# The device check in one script: the GPU tests against the CPU reference
# with LPVSID_REQUIRE_GPU=1, then the kernel and primal-Gram routes timed on
# CPU and GPU at sizes that fill a data-centre GPU, all written to one JSON
# file with the adapter's name.
#
#   bash scripts/gpu-bench.sh [OUT_DIR]        (default: ./gpu-bench-out)
#
# On a machine with cargo and the crates.io registry it builds first. A
# device machine without network can run prebuilt binaries instead: build
# them here with `bash scripts/gpu-bench.sh --prepare` (release binary and
# the GPU test binary copied to .gpu-bench/), carry .gpu-bench (and the
# Vulkan loader packages in .gl/, if the machine lacks libvulkan1), and run
# the script there. SIZES and PASTS override the benchmark's sample counts
# and windows (comma separated), e.g. SIZES=2000 for a quick local check.
set -euo pipefail
cd "$(dirname "$0")/.."

prebuilt=.gpu-bench
if [ "${1:-}" = "--prepare" ]; then
  cargo build --release --locked
  test_bin=$(cargo test --release --locked --test gpu --no-run --message-format=json 2>/dev/null \
    | grep '"name":"gpu"' | grep '"test":true' | sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -1)
  mkdir -p "$prebuilt"
  cp target/release/lpvsid "$prebuilt/lpvsid"
  cp "$test_bin" "$prebuilt/gpu-tests"
  echo "prepared $prebuilt/ (lpvsid, gpu-tests)"
  exit 0
fi

out=${1:-gpu-bench-out}
mkdir -p "$out"

# The Vulkan loader, from carried packages, where the machine has none.
if ! ldconfig -p > /tmp/lpvsid-ldconfig.txt 2>/dev/null || ! grep -q 'libvulkan.so.1' /tmp/lpvsid-ldconfig.txt; then
  if ls .gl/*.deb > /dev/null 2>&1; then
    for f in .gl/*.deb; do dpkg -x "$f" /; done
    ldconfig
  fi
fi
if [ -z "${VK_DRIVER_FILES:-}" ] && [ -f /usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json ]; then
  export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
fi
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$(mktemp -d)}"
chmod 700 "$XDG_RUNTIME_DIR"

if [ -x "$prebuilt/lpvsid" ] && [ -x "$prebuilt/gpu-tests" ]; then
  bin="$prebuilt/lpvsid"
  tests="$prebuilt/gpu-tests"
else
  cargo build --release --locked
  bin=target/release/lpvsid
  tests=$(cargo test --release --locked --test gpu --no-run --message-format=json 2>/dev/null \
    | grep '"name":"gpu"' | grep '"test":true' | sed -n 's/.*"executable":"\([^"]*\)".*/\1/p' | tail -1)
fi

echo "== GPU tests (LPVSID_REQUIRE_GPU=1)"
set +e
LPVSID_REQUIRE_GPU=1 "$tests" --test-threads 1 --nocapture 2>&1 | tee "$out/gpu-tests.log"
tests_rc=${PIPESTATUS[0]}
set -e
adapter=$(sed -n 's/.*adapter: \(.*\) (software.*/\1/p' "$out/gpu-tests.log" | head -1)

echo "== routes on CPU and GPU"
sizes=${SIZES:-20000,100000,400000}
pasts=${PASTS:-3,5}
set +e
"$bin" bench --samples "$sizes" --past "$pasts" --routes primal,low-rank --backends cpu,gpu \
  --max-seconds 300 --json "$out/bench.jsonl" 2>&1 | tee "$out/bench.log"
bench_rc=${PIPESTATUS[0]}
set -e

{
  printf '{"adapter": "%s", "tests_exit_code": %d, "bench_exit_code": %d, "rows": [' "${adapter:-unknown}" "$tests_rc" "$bench_rc"
  if [ -s "$out/bench.jsonl" ]; then paste -sd, "$out/bench.jsonl"; fi
  printf ']}\n'
} > "$out/gpu-bench.json"
echo "wrote $out/gpu-bench.json (adapter: ${adapter:-unknown})"
[ "$tests_rc" -eq 0 ] && [ "$bench_rc" -eq 0 ]
