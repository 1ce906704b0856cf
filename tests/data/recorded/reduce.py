#!/usr/bin/env python3
"""Shrinks a recorded output (used by record.sh; tests/it/recorded_outputs.rs applies the same
reduction to the current output).

csv FILE: the header and every k-th row (k = ceil(rows / 100)) plus the last row; columns named
*_solve_s (wall-clock times) are dropped.
check-table1 TABLE SAME: see check_table1.
report FILE: the JSON with every array longer than 50 reduced to every k-th element
(k = ceil(len / 40)) plus the last one.
"""
import json, math, sys

def csv(path):
    lines = open(path).read().splitlines()
    head = lines[0].split(",")
    keep = [i for i, h in enumerate(head) if not h.endswith("_solve_s")]
    rows = lines[1:]
    k = max(1, math.ceil(len(rows) / 100))
    idx = list(range(0, len(rows), k))
    if idx[-1] != len(rows) - 1:
        idx.append(len(rows) - 1)
    for line in [lines[0]] + [rows[i] for i in idx]:
        cells = line.split(",")
        print(",".join(cells[i] for i in keep))

def reduce(v):
    if isinstance(v, list):
        if len(v) > 50:
            k = math.ceil(len(v) / 40)
            idx = list(range(0, len(v), k))
            if idx[-1] != len(v) - 1:
                idx.append(len(v) - 1)
            v = [v[i] for i in idx]
        return [reduce(x) for x in v]
    if isinstance(v, dict):
        return {key: reduce(x) for key, x in v.items()}
    return v

def check_table1(table, same):
    """Exits non-zero unless the `simulate` runs at Table 1's tolerances give Table 1's values."""
    rows = {(r["case"], r["quantity"], r["model"]): r["value"] for r in json.load(open(table))}
    keys = {"orbit_radius_um": ("orbit_radius_max_m", 1e6), "dw_over_w_1s": ("dw_over_w", 1.0),
            "z_max_um": ("z_max_m", 1e6)}
    n, bad = 0, []
    for run in json.load(open(same)):
        model = "linear" if run["model"] == "linear-drag" else run["model"]
        for q, (key, scale) in keys.items():
            v, want = run["summary"][key] * scale, rows[(run["case"], q, model)]
            # the test's resolution: 1e-12 relative, for the speed loss 1e-12 absolute
            res = 1e-12 * (1.0 if q == "dw_over_w_1s" else abs(want))
            print(f"{run['case']} {q} {model}: simulate - table1 = {v - want:.3e}", file=sys.stderr)
            if abs(v - want) > res:
                bad.append(f"table1 {run['case']} {q} {model}: simulate {v} != table1 {want}")
            n += 1
    if bad:
        sys.exit("\n".join(bad))
    print(f"table1: {n} values reproduced by simulate", file=sys.stderr)

if sys.argv[1] == "check-table1":
    check_table1(sys.argv[2], sys.argv[3])
elif sys.argv[1] == "csv":
    csv(sys.argv[2])
else:
    print(json.dumps(reduce(json.load(open(sys.argv[2]))), indent=0))
