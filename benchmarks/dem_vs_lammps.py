#!/usr/bin/env python3
"""Side-by-side DEM benchmark: fluidbed's DEM engine against LAMMPS (gran/hooke/history).

In one invocation, on one machine, this script

  (a) times LAMMPS on the settled slab bed of benchmarks/lammps/ (``timed.in``) with 2 MPI ranks and
      ``OMP_NUM_THREADS=1`` (settling the bed first with ``settle.in`` if the restart file is missing), and
      computes particle-steps/s = N * S / X from the log line
      "Loop time of X on P procs for S steps with N atoms";
  (b) runs ``fluidbed bench dem --n N --steps S --json`` (the ``fluidbed`` executable of the same virtual
      environment) and reads its JSON object (``particle_steps_per_s``, ``bytes_per_particle``,
      ``n_particles``, ``steps``);
  (c) prints a table with both figures and the ratio fluidbed / LAMMPS, the machine (CPU model, cores, load
      average), versions (LAMMPS, MPI, Python, numpy, numba) and the date, and writes a JSON file if asked.

If the fluidbed part fails (command missing, non-zero exit, no JSON), the LAMMPS figures are still reported
and the script exits with status 2; a LAMMPS failure gives status 1.

See benchmarks/README.md.  Example::

    .venv/bin/python benchmarks/dem_vs_lammps.py --n both --steps 500 --json bench.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_INPUTS = Path(__file__).parent / "lammps"
DEFAULT_LAMMPS_DIR = Path("/tmp/lmpbench")
DEFAULT_LMP_VENV = Path("/tmp/lmp")

# nlay -> N as measured for the benchmark inputs (LAMMPS's lattice fill of the 1.0 x 0.037 x H slab)
SIZES = {
    "100k": {"nlay": 70, "n": 100_450, "restart": "bed100k.restart"},
    "300k": {"nlay": 209, "n": 299_915, "restart": "bed300k.restart"},
}

FLUIDBED_KEYS = ("particle_steps_per_s", "bytes_per_particle", "n_particles", "steps")

LOOP_RE = re.compile(
    r"Loop time of\s+([0-9.eE+-]+)\s+on\s+(\d+)\s+procs?\s+for\s+(\d+)\s+steps\s+with\s+(\d+)\s+atoms"
)
CPU_RE = re.compile(r"([0-9.]+)% CPU use with (\d+) MPI tasks x (\d+) OpenMP threads")
VERSION_RE = re.compile(r"^LAMMPS \(([^)]*)\)", re.MULTILINE)


class BenchError(RuntimeError):
    """A part of the benchmark could not be run; the message says why."""


# --------------------------------------------------------------------------------------------- machine


def load_average() -> list[float]:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return [float(x) for x in os.getloadavg()]


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = os.cpu_count()
    mem_gib = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_gib = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return {
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": affinity,
        "mem_gib": mem_gib,
        "hostname": platform.node(),
        "kernel": platform.release(),
    }


def cpu_busy_fraction(interval: float = 5.0) -> float | None:
    """Fraction of all CPUs' time spent busy over the next `interval` seconds (from /proc/stat)."""
    def snap():
        f = [int(x) for x in Path("/proc/stat").read_text().splitlines()[0].split()[1:]]
        return f[3] + f[4], sum(f)  # idle + iowait, total
    try:
        i0, t0 = snap()
        time.sleep(interval)
        i1, t1 = snap()
    except (OSError, ValueError, IndexError):
        return None
    return 1.0 - (i1 - i0) / max(1, t1 - t0)


def wait_for_quiet(max_load: float | None, max_wait_s: float, label: str,
                   max_busy: float | None = None) -> dict:
    """Wait (up to max_wait_s) until the 1-min load average is at most max_load and/or the CPUs were busy at
    most max_busy of the last 5 s; return what was measured just before timing.

    The load average decays over minutes, so right after a timing (ours included) it stays high even on an idle
    machine; the busy fraction tells whether something else is running *now*.
    """
    t0 = time.monotonic()
    while True:
        load = load_average()
        busy = cpu_busy_fraction() if max_busy is not None else None
        ok = (max_load is None or load[0] <= max_load) and (max_busy is None or busy is None or busy <= max_busy)
        if ok or time.monotonic() - t0 >= max_wait_s:
            break
        print(f"  [{label}] load {load[0]:.2f}, busy {busy if busy is None else round(busy, 2)}: waiting ...",
              file=sys.stderr, flush=True)
        time.sleep(min(10.0, max(1.0, max_wait_s - (time.monotonic() - t0))))
    if not ok:
        print(f"  [{label}] machine still busy after {max_wait_s:.0f} s; timing anyway", file=sys.stderr,
              flush=True)
    return {"loadavg": load, "busy_5s": None if busy is None else round(busy, 3), "waited_s":
            round(time.monotonic() - t0, 1), "quiet": ok}


# --------------------------------------------------------------------------------------------- LAMMPS


def find_lmp(arg: str | None) -> Path:
    cands = [arg] if arg else [str(DEFAULT_LMP_VENV / "bin" / "lmp"), shutil.which("lmp")]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return Path(c)
    raise BenchError(
        "LAMMPS executable `lmp` not found (looked for "
        + ", ".join(str(c) for c in cands if c)
        + '). Install it with: python3 -m venv /tmp/lmp && /tmp/lmp/bin/pip install "lammps[mpi]"'
    )


def find_mpirun(arg: str | None, lmp: Path) -> Path:
    # the mpirun next to lmp is the one that matches the MPI library LAMMPS was linked with (the MPICH wheel)
    cands = [arg] if arg else [str(lmp.parent / "mpirun"), shutil.which("mpirun")]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return Path(c)
    raise BenchError("mpirun not found next to lmp nor on PATH; pass --mpirun")


def mpirun_flavour(mpirun: Path) -> str:
    try:
        out = subprocess.run([str(mpirun), "--version"], capture_output=True, text=True, timeout=30)
        text = out.stdout + out.stderr
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    if "Open MPI" in text or "OpenRTE" in text:
        return "openmpi"
    if "HYDRA" in text or "MPICH" in text.upper():
        m = re.search(r"Version:\s*(\S+)", text)
        return "mpich" + (f" {m.group(1)}" if m else "")
    return "unknown"


def mpirun_cmd(mpirun: Path, flavour: str, np_: int) -> list[str]:
    cmd = [str(mpirun)]
    if flavour.startswith("openmpi"):
        # Open MPI refuses root without this and refuses more ranks than cores; MPICH's hydra rejects both
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            cmd.append("--allow-run-as-root")
        cmd.append("--oversubscribe")
    return cmd + ["-np", str(np_)]


def lammps_env(lmp: Path) -> dict:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    env["PATH"] = str(lmp.parent) + os.pathsep + env.get("PATH", "")
    return env


def parse_lammps_log(text: str) -> dict:
    """Parse the last run of a LAMMPS log: loop time, procs, steps, atoms, CPU use, version, last thermo row."""
    loops = LOOP_RE.findall(text)
    if not loops:
        raise BenchError("no 'Loop time of X on P procs for S steps with N atoms' line in the LAMMPS log")
    x, p, s, n = loops[-1]
    res = {"loop_time_s": float(x), "procs": int(p), "steps": int(s), "n_particles": int(n)}
    res["particle_steps_per_s"] = res["n_particles"] * res["steps"] / res["loop_time_s"]
    m = VERSION_RE.search(text)
    res["lammps_version"] = m.group(1) if m else None
    cpu = CPU_RE.findall(text)
    if cpu:
        res["cpu_use_percent"] = float(cpu[-1][0])
        res["mpi_tasks"] = int(cpu[-1][1])
        res["omp_threads"] = int(cpu[-1][2])
    # last thermo table: header line starting with "Step", rows until "Loop time"
    lines = text.splitlines()
    hdr_idx = max((i for i, ln in enumerate(lines) if ln.split()[:1] == ["Step"]), default=None)
    if hdr_idx is not None:
        keys = lines[hdr_idx].split()
        last = None
        for ln in lines[hdr_idx + 1:]:
            if ln.startswith("Loop time"):
                break
            parts = ln.split()
            if len(parts) == len(keys):
                last = parts
        if last:
            try:
                res["thermo_last"] = {k: float(v) for k, v in zip(keys, last)}
            except ValueError:
                pass
    return res


def run_lmp(cmd: list[str], cwd: Path, env: dict, timeout: float, what: str) -> None:
    try:
        proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired as e:
        raise BenchError(f"{what}: timed out after {timeout:.0f} s: {' '.join(cmd)}") from e
    except OSError as e:
        raise BenchError(f"{what}: could not start {' '.join(cmd)}: {e}") from e
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-20:])
        raise BenchError(f"{what}: exit {proc.returncode}: {' '.join(cmd)}\n{tail}")


def settle_bed(size: str, args, lmp: Path, mpirun: Path, flavour: str) -> Path:
    spec = SIZES[size]
    restart = args.lammps_dir / spec["restart"]
    if restart.is_file():
        return restart
    args.lammps_dir.mkdir(parents=True, exist_ok=True)
    cmd = mpirun_cmd(mpirun, flavour, args.np[0]) + [
        str(lmp), "-var", "nlay", str(spec["nlay"]), "-var", "out", spec["restart"],
        "-var", "nset", str(args.settle_steps), "-in", str(args.inputs / "settle.in"),
        "-log", f"settle{size}.log", "-screen", "none",
    ]
    print(f"  settling {size} bed (missing {restart}): {' '.join(cmd)}", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    run_lmp(cmd, args.lammps_dir, lammps_env(lmp), args.settle_timeout, f"LAMMPS settle {size}")
    print(f"  settled {size} in {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
    if not restart.is_file():
        raise BenchError(f"LAMMPS settle {size}: finished but {restart} was not written")
    return restart


def time_lammps(size: str, np_: int, args, lmp: Path, mpirun: Path, flavour: str) -> dict:
    restart = settle_bed(size, args, lmp, mpirun, flavour)
    log = args.lammps_dir / f"timed{size}_np{np_}_s{args.steps}.log"
    cmd = mpirun_cmd(mpirun, flavour, np_) + [
        str(lmp), "-var", "in", restart.name, "-var", "nsteps", str(args.steps),
        "-in", str(args.inputs / "timed.in"), "-log", log.name, "-screen", "none",
    ]
    load = wait_for_quiet(args.max_load, args.max_wait, f"LAMMPS {size} np={np_}", args.max_busy)
    print(f"  LAMMPS {size} np={np_}: OMP_NUM_THREADS=1 {' '.join(cmd)}", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    run_lmp(cmd, args.lammps_dir, lammps_env(lmp), args.timeout, f"LAMMPS {size} np={np_}")
    wall = time.monotonic() - t0
    res = parse_lammps_log(log.read_text(errors="replace"))
    res.update({"np": np_, "wall_s": round(wall, 3), "log": str(log), "restart": str(restart),
                "command": "OMP_NUM_THREADS=1 " + " ".join(cmd), "before": load,
                "load_after": load_average()})
    if res["procs"] != np_:
        raise BenchError(f"LAMMPS {size}: asked for {np_} ranks but the log says {res['procs']} procs "
                         "(mpirun does not match the MPI library of lmp?)")
    return res


# --------------------------------------------------------------------------------------------- fluidbed


def find_fluidbed(arg: str | None) -> Path:
    cands = [arg] if arg else [
        str(Path(sys.executable).parent / "fluidbed"),   # same venv as the interpreter running this script
        str(REPO / ".venv" / "bin" / "fluidbed"),        # the repo's venv
    ]
    for c in cands:
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return Path(c)
    raise BenchError("fluidbed executable not found (looked for " + ", ".join(cands)
                     + "); install the package into the venv: .venv/bin/pip install -e .")


def extract_json_object(text: str) -> dict | None:
    """The JSON object printed by the command: the whole stdout, else the last parseable {...} in it."""
    text = text.strip()
    try:
        obj = json.loads(text)
        if isinstance(obj, dict):
            return obj
    except ValueError:
        pass
    dec = json.JSONDecoder()
    found = None
    for m in re.finditer(r"\{", text):
        try:
            obj, _ = dec.raw_decode(text, m.start())
        except ValueError:
            continue
        if isinstance(obj, dict):
            found = obj
    return found


def time_fluidbed(size: str, n: int, args, exe: Path) -> dict:
    cmd = [str(exe), "bench", "dem", "--n", str(n), "--steps", str(args.steps), "--json"]
    load = wait_for_quiet(args.max_load, args.max_wait, f"fluidbed {size}", args.max_busy)
    print(f"  fluidbed {size}: {' '.join(cmd)}", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
    except subprocess.TimeoutExpired as e:
        raise BenchError(f"fluidbed {size}: timed out after {args.timeout:.0f} s: {' '.join(cmd)}") from e
    except OSError as e:
        raise BenchError(f"fluidbed {size}: could not start {' '.join(cmd)}: {e}") from e
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-15:])
        raise BenchError(f"`fluidbed bench dem` failed (exit {proc.returncode}); is the command implemented "
                         f"yet?\n  command: {' '.join(cmd)}\n{tail}")
    obj = extract_json_object(proc.stdout)
    if obj is None:
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-15:]) or "(no output)"
        raise BenchError(f"`fluidbed bench dem` printed no JSON object; is the command implemented yet?\n"
                         f"  command: {' '.join(cmd)}\n{tail}")
    missing = [k for k in FLUIDBED_KEYS if k not in obj]
    if missing:
        raise BenchError(f"`fluidbed bench dem` JSON lacks keys {missing}: {json.dumps(obj)[:400]}")
    obj = dict(obj)
    obj.update({"command": " ".join(cmd), "wall_s": round(wall, 3), "before": load,
                "load_after": load_average()})
    return obj


def python_versions(fluidbed_exe: Path | None) -> dict:
    """Python / numpy / numba versions of the fluidbed venv (its interpreter), else of this interpreter."""
    code = ("import json,platform\nv={'python':platform.python_version()}\n"
            "for m in ('numpy','numba','fluidbed'):\n"
            "    try:\n        v[m]=__import__(m).__version__\n"
            "    except Exception as e:\n        v[m]=None\n"
            "print(json.dumps(v))")
    py = None
    if fluidbed_exe is not None:
        for cand in (fluidbed_exe.parent / "python", fluidbed_exe.parent / "python3"):
            if cand.is_file():
                py = cand
                break
    try:
        out = subprocess.run([str(py or sys.executable), "-c", code], capture_output=True, text=True,
                             timeout=120)
        v = json.loads(out.stdout.strip().splitlines()[-1])
        v["python_executable"] = str(py or sys.executable)
        return v
    except Exception:  # noqa: BLE001 - best effort
        return {"python": platform.python_version(), "python_executable": sys.executable}


# --------------------------------------------------------------------------------------------- report


def fmt(x, spec=".3e"):
    return "-" if x is None else format(x, spec)


def print_report(report: dict) -> None:
    m, v = report["machine"], report["versions"]
    print()
    print(f"DEM benchmark, fluidbed vs LAMMPS — {report['date']}")
    print(f"machine : {m['cpu_model']}, {m['cores']} cores ({m['cores_usable']} usable), "
          f"{m['mem_gib']} GiB, host {m['hostname']}")
    print(f"versions: LAMMPS {v.get('lammps') or '?'} ({v.get('mpi') or '?'}), Python {v.get('python')}, "
          f"numpy {v.get('numpy')}, numba {v.get('numba')}, fluidbed {v.get('fluidbed')}")
    print(f"load    : {report['load_start']} at start, {report['load_end']} at end (1/5/15 min)")
    print()
    hdr = (f"{'bed':>5} {'N':>8} {'steps':>6} {'LAMMPS ranks':>12} {'LAMMPS p-steps/s':>17} "
           f"{'%CPU':>5} {'load1':>5} {'fluidbed p-steps/s':>19} {'B/particle':>10} {'fluidbed/LAMMPS':>15}")
    print(hdr)
    print("-" * len(hdr))
    for r in report["results"]:
        fb = r.get("fluidbed") or {}
        fb_ps = fb.get("particle_steps_per_s")
        rows = r.get("lammps") or [None]
        for i, lm in enumerate(rows):
            lm_ps = lm.get("particle_steps_per_s") if lm else None
            ratio = fb_ps / lm_ps if (fb_ps and lm_ps) else None
            print(f"{r['size']:>5} {r['n_particles']:>8} {r['steps']:>6} "
                  f"{(lm['np'] if lm else '-'):>12} {fmt(lm_ps):>17} "
                  f"{(fmt(lm.get('cpu_use_percent'), '.0f') if lm else '-'):>5} "
                  f"{(fmt(lm['before']['loadavg'][0], '.2f') if lm else '-'):>5} "
                  f"{(fmt(fb_ps) if i == 0 else ''):>19} "
                  f"{(fmt(fb.get('bytes_per_particle'), '.0f') if i == 0 and fb else ''):>10} "
                  f"{fmt(ratio, '.3f'):>15}")
    for r in report["results"]:
        for key in ("lammps_error", "fluidbed_error"):
            if r.get(key):
                print(f"\n[{r['size']}] {key.replace('_', ' ')}: {r[key]}")
    print()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", choices=["100k", "300k", "both"], default="both", help="bed size (default both)")
    ap.add_argument("--steps", type=int, default=500, help="timed steps for both codes (default 500)")
    ap.add_argument("--lammps-dir", type=Path, default=DEFAULT_LAMMPS_DIR,
                    help="where the restarts and LAMMPS logs live (default /tmp/lmpbench)")
    ap.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the report as JSON here")
    ap.add_argument("--np", type=int, nargs="+", default=[2],
                    help="LAMMPS MPI ranks; several values time each, the ratio uses the first (default 2)")
    ap.add_argument("--inputs", type=Path, default=DEFAULT_INPUTS,
                    help="folder with settle.in and timed.in (default benchmarks/lammps)")
    ap.add_argument("--lmp", default=None, help="LAMMPS executable (default /tmp/lmp/bin/lmp, then PATH)")
    ap.add_argument("--mpirun", default=None, help="mpirun (default the one next to lmp, then PATH)")
    ap.add_argument("--fluidbed", default=None,
                    help="fluidbed executable (default the one of this interpreter's venv, then .venv/bin)")
    ap.add_argument("--settle-steps", type=int, default=5000, help="nset for settle.in (default 5000)")
    ap.add_argument("--skip-lammps", action="store_true", help="time fluidbed only")
    ap.add_argument("--skip-fluidbed", action="store_true", help="time LAMMPS only")
    ap.add_argument("--max-load", type=float, default=None,
                    help="before each timing wait until the 1-min load average is at most this")
    ap.add_argument("--max-wait", type=float, default=600.0,
                    help="longest wait in seconds for --max-load/--max-busy, per timing (default 600)")
    ap.add_argument("--max-busy", type=float, default=None,
                    help="before each timing wait until the CPUs were busy at most this fraction of 5 s "
                         "(e.g. 0.05; better than --max-load right after another timing)")
    ap.add_argument("--timeout", type=float, default=3600.0, help="limit per timed run in s (default 3600)")
    ap.add_argument("--settle-timeout", type=float, default=7200.0, help="limit per settle run in s")
    args = ap.parse_args(argv)
    if args.steps <= 0:
        ap.error("--steps must be positive")
    args.lammps_dir = args.lammps_dir.resolve()
    args.inputs = args.inputs.resolve()

    sizes = ["100k", "300k"] if args.n == "both" else [args.n]
    report = {
        "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine_info(),
        "load_start": load_average(),
        "steps": args.steps,
        "versions": {},
        "results": [],
    }

    lmp = mpirun = None
    flavour = None
    lammps_setup_error = None
    if not args.skip_lammps:
        try:
            for f in ("settle.in", "timed.in"):
                if not (args.inputs / f).is_file():
                    raise BenchError(f"LAMMPS input {args.inputs / f} not found (--inputs)")
            lmp = find_lmp(args.lmp)
            mpirun = find_mpirun(args.mpirun, lmp)
            flavour = mpirun_flavour(mpirun)
            report["versions"]["mpi"] = flavour
            report["versions"]["lmp"] = str(lmp)
            report["versions"]["mpirun"] = str(mpirun)
        except BenchError as e:
            lammps_setup_error = str(e)

    fb_exe = None
    fb_setup_error = None
    if not args.skip_fluidbed:
        try:
            fb_exe = find_fluidbed(args.fluidbed)
        except BenchError as e:
            fb_setup_error = str(e)
    report["versions"].update(python_versions(fb_exe))

    lammps_failed = fluidbed_failed = False
    for size in sizes:
        r = {"size": size, "n_particles": SIZES[size]["n"], "steps": args.steps, "lammps": [], "fluidbed": None}
        if not args.skip_lammps:
            if lammps_setup_error:
                r["lammps_error"] = lammps_setup_error
                lammps_failed = True
            else:
                for np_ in args.np:
                    try:
                        lm = time_lammps(size, np_, args, lmp, mpirun, flavour)
                        r["lammps"].append(lm)
                        r["n_particles"] = lm["n_particles"]
                        report["versions"]["lammps"] = lm.get("lammps_version")
                    except BenchError as e:
                        r["lammps_error"] = str(e)
                        lammps_failed = True
                        print(f"ERROR (LAMMPS): {e}", file=sys.stderr)
                        break
        if not args.skip_fluidbed:
            try:
                if fb_setup_error:
                    raise BenchError(fb_setup_error)
                r["fluidbed"] = time_fluidbed(size, r["n_particles"], args, fb_exe)
            except BenchError as e:
                r["fluidbed_error"] = str(e)
                fluidbed_failed = True
                print(f"ERROR (fluidbed): {e}", file=sys.stderr)
        fb_ps = (r["fluidbed"] or {}).get("particle_steps_per_s")
        lm_ps = r["lammps"][0]["particle_steps_per_s"] if r["lammps"] else None
        r["ratio_fluidbed_over_lammps"] = fb_ps / lm_ps if (fb_ps and lm_ps) else None
        report["results"].append(r)

    report["load_end"] = load_average()
    print_report(report)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
        print(f"wrote {args.json}")
    if lammps_failed:
        return 1
    if fluidbed_failed:
        print("fluidbed part FAILED (see above); LAMMPS figures reported.", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
