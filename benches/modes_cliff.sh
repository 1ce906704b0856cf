#!/usr/bin/env bash
# The cost of the modes of interest against that of every mode, in one session: a Campbell
# diagram of free_chain(N) (`campbell_scaling --bodies N --speeds S --threads T`), for each K
# one run of `--modes all` and one of `--modes lowest:K`, back to back; the ratio is
# lowest:K / all of the process CPU time (`cpu_s`), each K against the median of all the
# session's `all` runs (`ratio`) and against the `all` run just before it (`ratio_pair`, and
# `wall_ratio_pair` of the wall-clock times), which shares its moment's load.
#
#   cargo build --release --example campbell_scaling
#   bash benches/modes_cliff.sh [--bin PATH]... [--bodies 56] [--speeds 100] [--threads 1]
#                               [--ks 1-60 | --ks 1,20,28,32,44,60]
#
# Several `--bin` (e.g. the build of the previous commit and this one) run interleaved, K by K,
# so that their figures share the session's load. Output: one TSV line per binary and K, then
# per binary the largest ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
bins=()
bodies=56
speeds=100
threads=1
ks=1-60
while [ $# -gt 0 ]; do
    case "$1" in
        --bin) bins+=("$2"); shift 2 ;;
        --bodies) bodies=$2; shift 2 ;;
        --speeds) speeds=$2; shift 2 ;;
        --threads) threads=$2; shift 2 ;;
        --ks) ks=$2; shift 2 ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        *) echo "unknown argument $1 (--help)" >&2; exit 2 ;;
    esac
done
[ ${#bins[@]} -gt 0 ] || bins=(target/release/examples/campbell_scaling)
if [[ $ks =~ ^([0-9]+)-([0-9]+)$ ]]; then
    ks=$(seq -s, "${BASH_REMATCH[1]}" "${BASH_REMATCH[2]}")
fi
IFS=, read -r -a klist <<<"$ks"
out=$(mktemp)
trap 'rm -f "$out"' EXIT
run() { # bin modes -> "cpu_s wall_s"
    "$1" --bodies "$bodies" --speeds "$speeds" --threads "$threads" --modes "$2" |
        jq -r '"\(.cpu_s) \(.wall_s)"'
}
for k in "${klist[@]}"; do
    for b in "${!bins[@]}"; do
        read -r acpu awall < <(run "${bins[$b]}" all)
        read -r kcpu kwall < <(run "${bins[$b]}" "lowest:$k")
        echo "$b $k $acpu $awall $kcpu $kwall" >>"$out"
    done
done
printf 'bin\tK\tall_cpu_s\tall_wall_s\tlowest_cpu_s\tlowest_wall_s\tratio\tratio_pair\twall_ratio_pair\n'
for b in "${!bins[@]}"; do
    median=$(awk -v b="$b" '$1 == b { print $3 }' "$out" | sort -g |
        awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }')
    awk -v b="$b" -v m="$median" -v name="${bins[$b]}" '$1 == b {
        r = $5 / m; if (r > worst) { worst = r; wk = $2 }
        if ($5 / $3 > worstn) { worstn = $5 / $3; wkn = $2 }
        printf "%s\t%d\t%.3f\t%.3f\t%.3f\t%.3f\t%.2f\t%.2f\t%.2f\n", name, $2, $3, $4, $5, $6, r, $5 / $3, $6 / $4
    } END {
        printf "# %s: median all %.3f s CPU, largest ratio %.2f (K = %d), largest ratio_pair %.2f (K = %d)\n",
            name, m, worst, wk, worstn, wkn
    }' "$out"
done
