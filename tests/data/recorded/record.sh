#!/usr/bin/env bash
# Records the outputs that tests/it/recorded_outputs.rs compares against, with the binary at
# $1 (built from commit 34f7862, before the integrator was replaced), from the configurations
# of the repository at $2, into this folder. Needs python3 (subsampling only).
set -euo pipefail
BIN=$(realpath "$1"); REPO=$(realpath "$2"); HERE=$(cd "$(dirname "$0")" && pwd)
TMP=$(mktemp -d); trap 'rm -rf "$TMP"' EXIT
cd "$REPO"
# a copy of a configuration with [simulation] rtol and atol divided by 1000
tight() { python3 -c 'import re, sys
for l in sys.stdin:
    print(re.sub(r"^(rtol|atol) = (\S+)$", lambda m: f"{m.group(1)} = {float(m.group(2)) / 1000:g}", l), end="")' \
    < "config/$1.toml" > "$TMP/$1.tight.toml"; }
mkdir -p "$HERE/sim"
for t in table1 table3 table4; do "$BIN" reproduce $t --format json > "$HERE/$t.json"; done
"$BIN" report --out "$TMP/report" --format json > /dev/null 2>&1
python3 "$HERE/reduce.py" report "$TMP/report/report.json" > "$HERE/report.reduced.json"
# simulate: open loop and closed loop, the configurations' full length
runs="fixed_rotor:nonlinear: fixed_rotor:linear: fixed_rotor:linear-drag:"
for c in 1 2 3 4; do for m in nonlinear semi-linear linear; do runs="$runs twin_case$c:$m:"; done; done
runs="$runs closed_loop_case2:nonlinear: closed_loop_case4:nonlinear:"
for r in $runs; do
  IFS=: read -r cfg m dur <<< "$r"
  extra=(); name=${cfg}_$m; [ -n "$dur" ] && { extra=(--duration "$dur"); name=${name}_${dur}s; }
  "$BIN" simulate "config/$cfg.toml" --model "$m" "${extra[@]}" --out "$TMP/$name" --format json > /dev/null
  python3 "$HERE/reduce.py" csv "$TMP/$name"/*.csv > "$HERE/sim/$name.csv"
  case $cfg in closed_loop_*) continue;; esac
  tight "$cfg"
  "$BIN" simulate "$TMP/$cfg.tight.toml" --model "$m" "${extra[@]}" --out "$TMP/$name.tight" --format json > /dev/null
  python3 "$HERE/reduce.py" csv "$TMP/$name.tight"/*.csv > "$HERE/sim/$name.tight.csv"
done
# Table 1 at tight tolerances: `simulate` of each case with Table 1's settings (1 s sampled every
# 10 us, rtol 1e-11, atol 1e-14) and rtol, atol divided by 1000; its summary has the three
# Table 1 metrics. The same runs at Table 1's own tolerances must reproduce table1.json to the
# test's resolution (checked below), which shows that `simulate` computes what `reproduce table1` does.
for which in tight same; do
  if [ $which = tight ]; then r=1e-14; a=1e-17; out="$HERE/table1.tight.json"; else r=1e-11; a=1e-14; out="$TMP/table1.same.json"; fi
  sed -E "s/^rtol = .*/rtol = $r/; s/^atol = .*/atol = $a/" config/fixed_rotor.toml > "$TMP/t1.toml"
  echo "[" > "$out"; sep=""
  for eps_um in 1 100 1000; do for rpm in 9000 9200; do for m in nonlinear linear-drag; do
    eps=${eps_um}e-6
    s=$("$BIN" simulate "$TMP/t1.toml" --model "$m" --eccentricity "$eps" --speed-rpm "$rpm" \
        --duration 1 --sample-dt 1e-5 --out "$TMP/t1_$which" --format json)
    printf '%s{"case": "eps=%sum,%srpm", "model": "%s", "summary": %s}\n' "$sep" "$eps_um" "$rpm" "$m" "$s" >> "$out"; sep=","
  done; done; done
  echo "]" >> "$out"
done
python3 "$HERE/reduce.py" check-table1 "$HERE/table1.json" "$TMP/table1.same.json"
