#!/usr/bin/env bash
# Uncertainty studies at scale (figures in BENCHMARKS.md, "Uncertainty studies"):
#   1. 10 000 samples of twin case 2 (each a 201-speed Campbell diagram with thresholds and
#      margins), run in one process on every core: wall time, CPU time and peak memory;
#   2. the collect step at 10^5 point files: a folder of 100 000 points is made from two computed
#      ones (the base design and sample 1, copied under every index with the study's signature),
#      then `freerotor report` finds every point done and only reads, assembles and writes the
#      report: its time and peak memory.
#   bash benches/uncertainty_scale.sh [WORK_DIR]    # default target/uncertainty-bench
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=$PWD/target/release/freerotor
work=${1:-target/uncertainty-bench}
rm -rf "$work"
mkdir -p "$work"
cp config/twin_case2.toml "$work/"
measure() { # label, then the command: prints wall, CPU and peak memory
  local label=$1
  shift
  /usr/bin/time -f "%e %U %S %M" -o "$work/time" "$@" >"$work/log" 2>&1 || true
  read -r wall user sys rss < <(tail -n 1 "$work/time")
  printf '%-44s wall %7.2f s  CPU %7.2f s  peak %6.0f MiB\n' "$label" "$wall" \
    "$(echo "$user + $sys" | bc)" "$(echo "$rss / 1024" | bc)"
}
sed 's/^samples = 1000$/samples = 10000/' config/twin_case2_uncertainty.study.toml >"$work/u10k.study.toml"
measure "10 000 samples, 201 speeds each" "$bin" report "$work/u10k.study.toml" --out "$work/u10k"
measure "  again: every point done (collect, write)" "$bin" report "$work/u10k.study.toml" --out "$work/u10k"
echo "  report.json $(du -h "$work/u10k/report.json" | cut -f1), points/ $(du -sh "$work/u10k/points" | cut -f1)"
sed 's/^samples = 1000$/samples = 99999/' config/twin_case2_uncertainty.study.toml >"$work/u100k.study.toml"
"$bin" report "$work/u100k.study.toml" --out "$work/u100k" --shard 1/100000 >/dev/null 2>&1
"$bin" report "$work/u100k.study.toml" --out "$work/u100k" --shard 2/100000 >/dev/null 2>&1
python3 - "$work/u100k/points" <<'PY'
import json, sys, os
d = sys.argv[1]
t = json.load(open(os.path.join(d, "p00001.json")))
for i in range(2, 100000):
    t["index"] = i
    t["result"]["index"] = i
    t["result"]["label"] = f"sample {i}"
    with open(os.path.join(d, f"p{i:05}.json"), "w") as f:
        json.dump(t, f)
PY
echo "  $(ls "$work/u100k/points" | wc -l) point files, $(du -sh "$work/u100k/points" | cut -f1)"
measure "10^5 point files: collect and write" "$bin" report "$work/u100k.study.toml" --out "$work/u100k"
echo "  report.json $(du -h "$work/u100k/report.json" | cut -f1)"
