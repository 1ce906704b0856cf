#!/usr/bin/env python3
"""Campbell diagrams side by side: ROSS (ross-rotordynamics 2.3.x) and freerotor, one run.

ROSS side: `rotor.run_campbell(speed_range, frequencies=K)` on `ross.compressor_example()`
(336 DOF) and `ross.rotor_example()` (42 DOF), timed in a worker process under the venv's
Python by process CPU time (`time.process_time`, all threads) and wall clock. Each case gets a
freshly built rotor (ROSS caches `run_modal` per speed) after one untimed warm-up diagram on a
throw-away rotor (imports, first calls); building the rotor is not timed.

freerotor side: the release binary of `examples/campbell_scaling.rs` on the free chain with the
same DOF (56 bodies <-> 336 DOF, 7 bodies <-> 42 DOF) and the same speed grid, one child process
per case; its own JSON line gives the CPU time (getrusage) and wall clock of the diagram alone.

Threads: ROSS's linear algebra runs on numpy/scipy's OpenBLAS, which uses as many threads as
there are cores unless told otherwise; freerotor's diagram runs on all cores unless `--threads`
is given. `--threads default,1` (the default) runs every case twice: each tool as installed
(ROSS: BLAS's own thread count; freerotor: all cores), and both on one thread
(OPENBLAS_NUM_THREADS=1 etc. for ROSS, `--threads 1` for freerotor). The ROSS worker also
counts the threads that did the work (per-thread CPU time from /proc/self/task).

    bash benches/ross_compare.sh --install   # once: venv target/ross-venv with ROSS 2.3.x
    bash benches/ross_compare.sh             # the comparison: markdown table on stdout,
                                             # target/ross_compare.json

Python 3.11, standard library only (the worker mode imports ROSS inside the venv).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROSS_SPEC = "ross-rotordynamics>=2.3,<2.4"
# ROSS 2.3.0 declares `plotly>=4.7.0` with no upper bound, and its theme module names
# `scattermapbox`, which plotly 7 removed: `import ross` fails with plotly 7.
EXTRA_PINS = ["plotly<7"]
# ROSS example <-> free chain of the same DOF (6 per node / body)
SYSTEMS = {
    "compressor": {"ross": "compressor_example", "bodies": 56, "dof": 336},
    "rotor": {"ross": "rotor_example", "bodies": 7, "dof": 42},
}
THREAD_VARS = [
    "OPENBLAS_NUM_THREADS",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "BLIS_NUM_THREADS",
    "NUMBA_NUM_THREADS",
]
# set on some processors for old OpenBLAS builds; they slow a current numpy, so the ROSS
# worker runs without them (and records which BLAS kernel it then uses)
OPENBLAS_CPU_VARS = ["OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"]


def die(msg: str) -> None:
    print(f"ross_compare: {msg}", file=sys.stderr)
    sys.exit(1)


def target_dir() -> Path:
    t = os.environ.get("CARGO_TARGET_DIR")
    return Path(t) if t else ROOT / "target"


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


# ---------------------------------------------------------------------------------------------
# installation


def install(venv: Path) -> None:
    if not venv_python(venv).exists():
        print(f"creating venv {venv}", file=sys.stderr)
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = str(venv_python(venv))
    # pip's report on stderr: stdout is the table
    subprocess.run([py, "-m", "pip", "install", ROSS_SPEC, *EXTRA_PINS], check=True,
                   stdout=sys.stderr)


PROBE = """
import importlib.metadata as m, inspect, json, warnings
warnings.filterwarnings("ignore")
import ross
print(json.dumps({
    "version": m.version("ross-rotordynamics"),
    "default_k": inspect.signature(ross.Rotor.run_campbell).parameters["frequencies"].default,
    "examples": {n: hasattr(ross, n) for n in ("compressor_example", "rotor_example")},
}))
"""


def ross_probe(venv: Path) -> dict:
    """ROSS's version, run_campbell's default number of frequencies, the examples present."""
    py = venv_python(venv)
    if not py.exists():
        die(
            f"no venv at {venv}: run `bash benches/ross_compare.sh --install` first "
            f"(pip-installs {ROSS_SPEC} there)"
        )
    with tempfile.TemporaryDirectory() as d:
        r = subprocess.run([str(py), "-c", PROBE], capture_output=True, text=True, cwd=d)
    if r.returncode != 0:
        die(
            f"ROSS does not import in {venv}: run `bash benches/ross_compare.sh --install`"
            f"\n{r.stderr.strip()[-2000:]}"
        )
    info = json.loads(r.stdout.strip().splitlines()[-1])
    if not info["version"].startswith("2.3."):
        die(f"{venv} has ROSS {info['version']}, not 2.3.x: run `bash benches/ross_compare.sh --install`")
    missing = [n for n, ok in info["examples"].items() if not ok]
    if missing:
        die(f"ROSS {info['version']} has no {', '.join(missing)}")
    return info


# ---------------------------------------------------------------------------------------------
# ROSS worker (runs under the venv's Python)


def thread_cpu_ticks() -> dict[int, int]:
    """utime + stime (clock ticks) of each thread of this process."""
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            # fields after the command: state is [0]; utime, stime are stat fields 14, 15
            out[int(tid)] = int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return out


def vm_hwm_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def ross_worker(spec_path: str, out_path: str) -> None:
    import inspect
    import warnings

    warnings.filterwarnings("ignore")
    t_import = time.perf_counter()
    import numpy as np
    import scipy
    import ross as rs

    t_import = time.perf_counter() - t_import
    spec = json.loads(Path(spec_path).read_text())
    make = getattr(rs, spec["example"])
    sig = inspect.signature(rs.Rotor.run_campbell)
    default_k = sig.parameters["frequencies"].default
    try:
        import threadpoolctl

        pools = [
            {k: d.get(k) for k in ("internal_api", "num_threads", "version", "architecture")}
            for d in threadpoolctl.threadpool_info()
        ]
    except ImportError:
        pools = None
    # untimed warm-up: imports inside ROSS, first calls; a throw-away rotor, speeds off the grid
    warm = make()
    warm.run_campbell(np.array([0.3, 0.7]), frequencies=spec["cases"][0]["k"])
    clk = os.sysconf("SC_CLK_TCK")
    results = []
    for case in spec["cases"]:
        rotor = make()  # fresh: run_modal results are cached per speed on the rotor
        speeds = np.linspace(case["from"], case["to"], case["speeds"])
        runs = []
        for _ in range(spec["repeat"]):
            if hasattr(rotor.run_modal, "cache_clear"):
                rotor.run_modal.cache_clear()
            load0 = os.getloadavg()[0]
            ticks0 = thread_cpu_ticks()
            c0, w0 = time.process_time(), time.perf_counter()
            camp = rotor.run_campbell(speeds, frequencies=case["k"])
            cpu, wall = time.process_time() - c0, time.perf_counter() - w0
            ticks1 = thread_cpu_ticks()
            delta = sorted(
                (ticks1[t] - ticks0.get(t, 0) for t in ticks1), reverse=True
            )
            total = sum(delta) or 1
            runs.append(
                {
                    "cpu_s": cpu,
                    "wall_s": wall,
                    "load_avg_1min": [load0, os.getloadavg()[0]],
                    # threads that did at least 10 % of the run's CPU time
                    "busy_threads": sum(1 for d in delta if d >= 0.1 * total),
                    "thread_cpu_s": [d / clk for d in delta if d > 0],
                }
            )
        wd = np.asarray(camp.wd)
        results.append(
            {
                **case,
                "ndof": int(rotor.ndof),
                "runs": runs,
                "modes_per_speed": int(wd.shape[1]),
                "wd_at_first_speed_rad_s": [float(x) for x in wd[0]],
            }
        )
    info = {
        "ross": rs.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
        "default_frequencies": default_k,
        "threadpools": pools,
        "import_s": t_import,
        "peak_rss_mib": vm_hwm_mib(),  # over all the worker's cases: VmHWM only grows
        "cases": results,
    }
    Path(out_path).write_text(json.dumps(info))


def run_ross(venv: Path, example: str, cases: list[dict], threads: str, repeat: int) -> dict:
    env = dict(os.environ)
    for v in OPENBLAS_CPU_VARS:
        env.pop(v, None)
    for v in THREAD_VARS:
        env.pop(v, None)
    if threads != "default":
        for v in THREAD_VARS:
            env[v] = threads
    with tempfile.TemporaryDirectory() as d:
        spec, out = Path(d) / "spec.json", Path(d) / "out.json"
        spec.write_text(json.dumps({"example": example, "cases": cases, "repeat": repeat}))
        r = subprocess.run(
            [str(venv_python(venv)), str(Path(__file__).resolve()), "--ross-worker", str(spec), str(out)],
            env=env,
            cwd=d,  # ccp looks for REFPROP in the working directory and complains; keep it out
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        if r.returncode != 0 or not out.exists():
            die(f"ROSS worker failed ({example}, threads {threads}):\n{r.stderr[-3000:]}")
        return json.loads(out.read_text())


# ---------------------------------------------------------------------------------------------
# freerotor side


def freerotor_binary(build: bool) -> Path:
    exe = target_dir() / "release" / "examples" / "campbell_scaling"
    if build or not exe.exists():
        print("building the freerotor example (cargo build --release)", file=sys.stderr)
        subprocess.run(
            ["cargo", "build", "--release", "--example", "campbell_scaling"], cwd=ROOT, check=True
        )
    if not exe.exists():
        die(f"{exe} missing after the build")
    return exe


def run_freerotor(exe: Path, bodies: int, case: dict, threads: str, modes: str) -> dict:
    cmd = [
        str(exe),
        "--bodies", str(bodies),
        "--speeds", str(case["speeds"]),
        "--from", repr(float(case["from"])),
        "--to", repr(float(case["to"])),
        "--modes", modes,
    ]
    if threads != "default":
        cmd += ["--threads", threads]
    load0 = os.getloadavg()[0]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        die(f"freerotor failed: {' '.join(cmd)}\n{r.stderr.strip()}")
    line = json.loads(r.stdout.strip().splitlines()[-1])
    line["load_avg_1min"] = [load0, os.getloadavg()[0]]
    line["command"] = " ".join(["target/release/examples/campbell_scaling", *cmd[1:]])
    return line


# ---------------------------------------------------------------------------------------------
# report


def med(xs: list[float]) -> float:
    return statistics.median(xs)


def fmt(x: float) -> str:
    if x >= 100:
        return f"{x:.0f}"
    if x >= 10:
        return f"{x:.1f}"
    if x >= 1:
        return f"{x:.2f}"
    return f"{x:.3f}"


def markdown(rows: list[dict], meta: dict) -> str:
    out = [
        "| ROSS example ↔ freerotor chain | DOF | grid | threads | ROSS K | ROSS CPU s | ROSS wall s "
        "| ROSS busy threads | freerotor modes | freerotor CPU s | freerotor wall s "
        "| freerotor threads | CPU ratio ROSS/freerotor | wall ratio ROSS/freerotor |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['ross_example']} ↔ free_chain({r['bodies']}) | {r['dof']} "
            f"| {r['speeds']} speeds, {r['from']:g}–{r['to']:g} rad/s | {r['threads']} "
            f"| {r['k']} | {fmt(r['ross_cpu_s'])} | {fmt(r['ross_wall_s'])} "
            f"| {r['ross_busy_threads']} | `{r['freerotor_modes']}` | {fmt(r['freerotor_cpu_s'])} "
            f"| {fmt(r['freerotor_wall_s'])} | {r['freerotor_threads']} "
            f"| {r['ratio_cpu']:.1f} | {r['ratio_wall']:.1f} |"
        )
    out.append("")
    out.append(
        "| system | grid | ROSS: modes per speed | freerotor: modes per speed | freerotor branches "
        "| thresholds | critical speeds |"
    )
    out.append("|---|---|---|---|---|---|---|")
    seen = set()
    for r in rows:
        key = (r["dof"], r["from"], r["to"], r["speeds"], r["freerotor_modes"])
        if key in seen:
            continue
        seen.add(key)
        ks = sorted({x["k"] for x in rows
                     if (x["dof"], x["from"], x["to"], x["speeds"], x["freerotor_modes"]) == key})
        out.append(
            f"| {r['dof']} DOF | {r['speeds']} speeds, {r['from']:g}–{r['to']:g} rad/s "
            f"| K = {', '.join(map(str, ks))} "
            f"| {r['freerotor_modes_per_speed']} (`--modes {r['freerotor_modes']}`) "
            f"| {r['freerotor_branches']} | {r['freerotor_thresholds']} "
            f"| {r['freerotor_critical']} |"
        )
    out.append("")
    out.append(
        "ROSS: the K lowest positive damped frequencies at each speed (with log dec, damping "
        "ratio, whirl), from ARPACK shift-invert about σ = 1 for min(4(K+2), 2·DOF−2) "
        "eigenpairs of the 2·DOF state matrix (dense `eig` where ARPACK fails), ordered by MAC "
        "over K+2 modes. freerotor: the modes of `--modes` at each speed (`all`: every mode; "
        "`lowest:K`: the K of lowest natural frequency), tracked into branches by MAC, with "
        "instability thresholds and first-order critical speeds located."
    )
    loads = [x for r in rows for k in ("ross_load_avg_1min", "freerotor_load_avg_1min")
             for pair in r[k] for x in pair]
    out.append("")
    out.append(
        f"1-minute load average during the runs: {min(loads):.2f}–{max(loads):.2f} "
        f"on {meta['machine']['cores']} cores ({meta['started']} to {meta['finished']})."
    )
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--install", action="store_true",
                    help=f"create the venv and pip-install {ROSS_SPEC} into it, then compare")
    ap.add_argument("--install-only", action="store_true", help="install, do not compare")
    ap.add_argument("--venv", type=Path, default=None, help="default: target/ross-venv")
    ap.add_argument("--systems", default="compressor,rotor", help="compressor,rotor")
    ap.add_argument("--speeds", type=int, default=100)
    ap.add_argument("--from", dest="from_", type=float, default=0.0, help="rad/s")
    ap.add_argument("--to", default="99,1000", help="top speeds of the grids, rad/s")
    ap.add_argument("--ross-k", default="default,6,20",
                    help="ROSS's `frequencies` values; `default` is run_campbell's own")
    ap.add_argument("--threads", default="default,1",
                    help="`default` (each tool as installed) and/or a thread count for both")
    ap.add_argument("--repeat", type=int, default=1, help="timed runs per case (median kept)")
    ap.add_argument("--freerotor-modes", default="all",
                    help="comma-separated campbell_scaling --modes specs, `K` standing for "
                         "ROSS's K of each case (e.g. all,lowest:K)")
    ap.add_argument("--build", action="store_true", help="rebuild the freerotor example first")
    ap.add_argument("--json", type=Path, default=None, help="default: target/ross_compare.json")
    ap.add_argument("--from-json", type=Path, default=None,
                    help="print the table of a saved run's JSON, run nothing")
    ap.add_argument("--ross-worker", nargs=2, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.ross_worker:
        ross_worker(*a.ross_worker)
        return

    if a.from_json:
        saved = json.loads(a.from_json.read_text())
        print(markdown(saved["rows"], saved["meta"]))
        return
    venv = a.venv or target_dir() / "ross-venv"
    if a.install or a.install_only:
        install(venv)
        if a.install_only:
            return
    probe = ross_probe(venv)
    version = probe["version"]
    exe = freerotor_binary(a.build)
    # a tiny diagram first, so that an unknown --freerotor-modes fails before ROSS's long runs
    templates = [m.strip() for m in a.freerotor_modes.split(",")]
    for m in templates:
        run_freerotor(exe, 2, {"from": 0.0, "to": 1.0, "speeds": 2}, "1", m.replace("K", "6"))
    systems = [s.strip() for s in a.systems.split(",")]
    for s in systems:
        if s not in SYSTEMS:
            die(f"--systems {s}: one of {', '.join(SYSTEMS)}")
    tops = [float(x) for x in a.to.split(",")]
    threads = [t.strip() for t in a.threads.split(",")]
    for t in threads:
        if t != "default" and not t.isdigit():
            die(f"--threads {t}: `default` or a number")

    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    rows, ross_info, fr_runs = [], {}, []
    default_k = probe["default_k"]
    ks = list(
        dict.fromkeys(default_k if k.strip() == "default" else int(k) for k in a.ross_k.split(","))
    )
    for s in systems:
        sysd = SYSTEMS[s]
        for t in threads:
            cases = [
                {"from": a.from_, "to": top, "speeds": a.speeds, "k": k}
                for top in tops
                for k in ks
            ]
            print(f"ROSS {sysd['ross']}, threads {t}: {len(cases)} cases", file=sys.stderr)
            info = run_ross(venv, sysd["ross"], cases, t, a.repeat)
            if info["cases"][0]["ndof"] != sysd["dof"]:
                die(f"{sysd['ross']} has {info['cases'][0]['ndof']} DOF, expected {sysd['dof']}")
            ross_info[f"{s}/{t}"] = info
            for top in tops:
                case = {"from": a.from_, "to": top, "speeds": a.speeds}
                print(f"freerotor free_chain({sysd['bodies']}), 0–{top:g}, threads {t}",
                      file=sys.stderr)
                cache = {}
                for rc in info["cases"]:
                    if rc["to"] != top:
                        continue
                    for tmpl in templates:
                        # `K` in a template: the number of modes ROSS computes in this case
                        spec = tmpl.replace("K", str(rc["k"]))
                        if spec not in cache:
                            fr = [run_freerotor(exe, sysd["bodies"], case, t, spec)
                                  for _ in range(a.repeat)]
                            fr_runs.append({"system": s, "threads": t, "modes": spec, **case,
                                            "runs": fr})
                            cache[spec] = fr
                        fr = cache[spec]
                        f_cpu = med([x["cpu_s"] for x in fr])
                        f_wall = med([x["wall_s"] for x in fr])
                        r_cpu = med([x["cpu_s"] for x in rc["runs"]])
                        r_wall = med([x["wall_s"] for x in rc["runs"]])
                        rows.append(
                            {
                                "system": s,
                                "ross_example": sysd["ross"],
                                "bodies": sysd["bodies"],
                                "dof": sysd["dof"],
                                "from": a.from_,
                                "to": top,
                                "speeds": a.speeds,
                                "threads": t,
                                "k": rc["k"],
                                "k_is_ross_default": rc["k"] == info["default_frequencies"],
                                "ross_cpu_s": r_cpu,
                                "ross_wall_s": r_wall,
                                "ross_busy_threads": max(x["busy_threads"] for x in rc["runs"]),
                                "ross_modes_per_speed": rc["modes_per_speed"],
                                "ross_load_avg_1min": [x["load_avg_1min"] for x in rc["runs"]],
                                "freerotor_cpu_s": f_cpu,
                                "freerotor_wall_s": f_wall,
                                "freerotor_threads": fr[0]["threads"],
                                "freerotor_modes": fr[0]["modes"],
                                "freerotor_modes_per_speed": fr[0]["modes_per_speed"],
                                "freerotor_branches": fr[0]["branches"],
                                "freerotor_thresholds": fr[0]["thresholds"],
                                "freerotor_critical": fr[0]["critical"],
                                "freerotor_peak_rss_mib": fr[0]["peak_rss_mib"],
                                "freerotor_load_avg_1min": [x["load_avg_1min"] for x in fr],
                                "ratio_cpu": r_cpu / f_cpu,
                                "ratio_wall": r_wall / f_wall,
                            }
                        )
    rows.sort(key=lambda r: (-r["dof"], r["to"], r["threads"] != "default", r["threads"], r["k"],
                             r["freerotor_modes"] != "all"))
    meta = {
        "started": started,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": {
            "cores": os.cpu_count(),
            "cpu": platform.processor() or platform.machine(),
            "kernel": platform.release(),
        },
        "ross_version": version,
        "ross_default_frequencies": default_k,
        "freerotor_commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "notes": [
            "CPU time is process CPU time, all threads (ROSS: time.process_time in the worker; "
            "freerotor: getrusage in the example); wall is the run's own clock",
            "ROSS: run_campbell(np.linspace(from, to, speeds), frequencies=K) on a fresh rotor "
            "after an untimed warm-up; freerotor: campbell() of free_chain(bodies)",
            "threads `default`: ROSS as installed (OpenBLAS's own thread count), freerotor on all "
            "cores; a number: OPENBLAS_NUM_THREADS etc. for ROSS, --threads for freerotor",
        ],
    }
    md = markdown(rows, meta)
    out = {"meta": meta, "rows": rows, "ross": ross_info, "freerotor": fr_runs}
    path = a.json or target_dir() / "ross_compare.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1))
    print(md)
    print(f"\nROSS {version} (run_campbell default K = {default_k}); JSON: {path}")


if __name__ == "__main__":
    main()
