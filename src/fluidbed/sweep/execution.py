"""The execution of a sweep on Dask distributed: one task per case, run where a worker is free.

What runs where. The plan (:mod:`fluidbed.sweep.plan`) and the check of what is already done run in
the calling process; each case still to run is one ``client.submit`` of :func:`_case_task`, which runs
(or resumes) the case with :func:`fluidbed.runner.run_case` / :func:`fluidbed.runner.resume_run` on a
worker, then its analyses (:func:`fluidbed.analysis.report.analyze_run`), and returns its outcome; the
results table (:mod:`fluidbed.sweep.table`) is written by the calling process at the end. Without a
client or a scheduler address, :func:`run_sweep` starts a ``LocalCluster`` of worker processes, one
thread each (numba threads: cores / workers). The output folder must be visible to the workers under
the same path (one machine, or a shared file system).

Resuming. A case whose run folder holds its run at t_end (:meth:`fluidbed.io.run_folder.RunFolder.state`,
the runner's rule for "the same case" and how far its run is) and whose analyses ran with the same
options (:data:`ANALYSIS_RECORD`) is not submitted again: its rows are read back. A case whose run is
not there yet continues it from its checkpoint; a folder of another case is reported with the keys
that differ.

Failures. A case whose own input is bad (validation, a bed that does not fit: found by the plan; an
unstable run, a diverging gas solve: found on the worker) is reported with its error and the other
cases go on; a task that raised anything else is retried (``retries``), and one that died with its
worker is rescheduled by Dask and resumes from the case's checkpoint; ``timeout`` cancels what still
runs.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import threading
import time as wallclock
import uuid
from pathlib import Path
from typing import Any, Callable

from ..case import case_from_dict
from ..io.run_folder import RunFolder
from .plan import Sweep, SweepCase, analysis_folder, load_sweep, one_line
from .table import SweepOutcome, collect_statistics, read_json, write_json, write_results

__all__ = ["run_sweep", "TOPIC", "ANALYSIS_RECORD"]

TOPIC = "fluidbed-sweep"
"""Dask event topic on which the case tasks announce that they started."""

ANALYSIS_RECORD = "sweep_analysis.json"
"""Written into an analysis folder after the analysis finished: the options it ran with."""

SWEEP_FILE = "sweep.toml"
"""The sweep file as asked, copied into the output folder next to the results."""


def _norm(obj: Any) -> Any:
    """``obj`` as JSON gives it back (tuples as lists, keys sorted), for comparing options."""
    return json.loads(json.dumps(obj, sort_keys=True, default=str))


def _analysis_done(adir: Path, options: dict) -> bool:
    """The analysis in ``adir`` finished with ``options``."""
    record = read_json(adir / ANALYSIS_RECORD)
    return (record is not None and _norm(record.get("options")) == _norm(options)
            and (adir / "summary.json").exists())


def _emit(token: str, kind: str, **info) -> None:
    """Send the sweep the event ``kind`` of this task (on :data:`TOPIC`), with what its worker now executes."""
    try:
        from distributed import get_worker

        worker = get_worker()
        prefix = f"fluidbed-sweep-{token}-"
        executing = [str(ts.key)[len(prefix):] for ts in worker.state.executing if str(ts.key).startswith(prefix)]
        worker.log_event(TOPIC, {"token": token, "kind": kind, "pid": os.getpid(), "worker": worker.address,
                                 "executing": executing, **info})
    except Exception:  # not on a worker, or no scheduler to tell: progress only
        pass


def _case_errors() -> tuple[type[BaseException], ...]:
    """Errors that come from the case itself: reported, not retried."""
    from ..gas.solver import GasSolverDivergence
    from ..simulation import SimulationUnstable

    return (ValueError, SimulationUnstable, GasSolverDivergence)


def _simulate(job: dict, result: dict) -> None:
    """Run the case of ``job`` to its t_end in its folder: nothing when done, a resume when partial, else a new run."""
    from ..io.checkpoint import CheckpointError
    from ..runner import resume_run, run_case

    outdir = Path(job["outdir"])
    case = case_from_dict(job["case"])
    state = RunFolder(outdir).state(case)
    result["state_before"] = state
    if state == "done":
        return
    summary = None
    if state == "partial":
        try:
            summary = resume_run(outdir, t_end=case.time.t_end, progress=False, figures=job["figures"],
                                 device=case.device)
            result["resumed"] = True
        except CheckpointError as exc:  # unreadable checkpoint: start again
            result["notes"].append(f"checkpoint not usable ({one_line(exc)}); restarted from t = 0")
            summary = None
    if summary is None:
        if outdir.exists():
            shutil.rmtree(outdir)
        summary = run_case(case, outdir, progress=False, use_cache=job["bed_cache"], figures=job["figures"])
    result["ran"] = True
    if not summary.get("finished"):
        raise RuntimeError(f"{outdir}: the run stopped at t = {summary.get('time')} s before t_end")


def _case_task(job: dict) -> dict:
    """Run (or resume) one case and its analyses on a worker; returns its outcome."""
    t0 = wallclock.monotonic()
    _emit(job["token"], "start", case=job["id"])
    if job.get("threads"):
        import numba

        numba.set_num_threads(min(int(job["threads"]), numba.config.NUMBA_NUM_THREADS))  # this thread only
    result: dict[str, Any] = {"id": job["id"], "status": "done", "error": None, "resumed": False, "ran": False,
                              "pid": os.getpid(), "notes": [], "rows": {}}
    try:
        _simulate(job, result)  # anything else than a case error propagates: Dask retries the task
    except _case_errors() as exc:
        result.update(status="failed", error=one_line(exc), wall_s=wallclock.monotonic() - t0)
        return result
    outdir = Path(job["outdir"])
    for row in job["rows"]:
        r: dict[str, Any] = {"status": "done", "error": None, "stats": {}}
        adir = None
        if row["options"] is not None:
            adir = analysis_folder(outdir, row["analysis_id"])
            if not _analysis_done(adir, row["options"]):
                from ..analysis.report import analyze_run

                (adir / ANALYSIS_RECORD).unlink(missing_ok=True)
                try:
                    analyze_run(outdir, out_dir=adir, **row["options"])
                    write_json(adir / ANALYSIS_RECORD, {"options": row["options"]})
                except Exception as exc:  # the analysis of a finished run: deterministic, not retried
                    r.update(status="failed", error=f"analysis: {one_line(exc)}")
        if r["status"] == "done":
            r["stats"] = collect_statistics(outdir, adir, job["statistics"])
        result["rows"][row["id"]] = r
    if any(r["status"] != "done" for r in result["rows"].values()):
        result["status"] = "failed"
        result["error"] = next(r["error"] for r in result["rows"].values() if r["error"])
    result["wall_s"] = wallclock.monotonic() - t0
    return result


class _Progress:
    """Cases done, running, failed and waiting, one line per change (``[sweep] ...`` on ``stream``).

    Why not the rich bar of ``fluidbed run`` (:class:`fluidbed.reporters.ProgressReporter`,
    :class:`fluidbed.reporters.StepProgress`): that bar shows one loop's steps out of a total, updated
    by the thread that runs the loop. A sweep's progress comes from Dask: the workers' "start" events
    arrive on the client's event thread (:data:`TOPIC`; hence the lock), each naming the worker, its
    pid and what that worker now executes, so that a case whose worker died (gone from that worker's
    list, or started a second time) is told apart from one still running; and each event is worth a
    line of its own (which case started where, was restarted, failed and why) that a bar would
    overwrite. ``on_event(kind, case_id, info)`` sees every event, printed or not.
    """

    def __init__(self, total: int, enabled: bool, stream=None, on_event: Callable | None = None):
        self.total = total
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.on_event = on_event
        self.lock = threading.RLock()
        self.done: set[str] = set()
        self.failed: set[str] = set()
        self.running: dict[str, dict] = {}
        self.starts: dict[str, int] = {}
        self.leaving: set[str] = set()  # no longer executing, result not yet here

    def say(self, text: str) -> None:
        if self.enabled:
            with self.lock:
                print(f"[sweep] {text}", file=self.stream, flush=True)

    def status(self) -> str:
        settled = self.done | self.failed
        waiting = self.total - len(settled) - len(self.running) - len(self.leaving - settled)
        return (f"{len(self.done)}/{self.total} done, {len(self.running)} running, {len(self.failed)} failed, "
                f"{waiting} waiting")

    def event(self, kind: str, case_id: str, **info) -> None:
        with self.lock:
            if kind == "start":
                if case_id in self.done or case_id in self.failed:
                    return  # a late event
                self.starts[case_id] = self.starts.get(case_id, 0) + 1
                self.leaving.discard(case_id)
                worker = info.get("worker")
                executing = set(info.get("executing") or ()) | {case_id}
                for other, where in list(self.running.items()):  # what that worker no longer runs
                    if where.get("worker") == worker and other not in executing:
                        del self.running[other]
                        self.leaving.add(other)
                self.running[case_id] = info
                again = self.starts[case_id] > 1
                self.say(f"{'restarted' if again else 'started'} {case_id} on {info.get('worker', '?')} "
                         f"(pid {info.get('pid', '?')}){' - attempt ' + str(self.starts[case_id]) if again else ''}"
                         f" | {self.status()}")
            elif kind in ("done", "skipped"):
                self.running.pop(case_id, None)
                self.done.add(case_id)
                extra = info.get("detail", "")
                self.say(f"{kind} {case_id}{extra} | {self.status()}")
            elif kind == "failed":
                self.running.pop(case_id, None)
                self.failed.add(case_id)
                self.say(f"FAILED {case_id}: {info.get('error')} | {self.status()}")
            if self.on_event is not None:
                self.on_event(kind, case_id, info)


def _job(sweep: Sweep, sc: SweepCase, token: str) -> dict:
    """What a worker needs to run ``sc``: plain data (the case as JSON), no objects of the plan."""
    return {
        "id": sc.id,
        "token": token,
        "outdir": str(sweep.folder(sc)),
        "case": json.loads(sc.case.model_dump_json(exclude_none=True)),
        "rows": [{"id": r.id, "analysis_id": r.analysis_id, "options": r.analysis_options} for r in sc.rows],
        "statistics": sweep.statistics,
        "figures": sweep.figures,
        "bed_cache": sweep.bed_cache,
        "threads": sweep.threads_per_case,
    }


def _finished_locally(sweep: Sweep, sc: SweepCase) -> dict | None:
    """The rows of a case whose run and analyses are already in its folder, else None."""
    outdir = sweep.folder(sc)
    try:
        if RunFolder(outdir).state(sc.case) != "done":
            return None
    except (ValueError, FileNotFoundError):
        return None  # the task reports the foreign folder
    rows = {}
    for r in sc.rows:
        adir = None
        if r.analysis_options is not None:
            adir = analysis_folder(outdir, r.analysis_id)
            if not _analysis_done(adir, r.analysis_options):
                return None
        rows[r.id] = {"status": "done", "error": None,
                      "stats": collect_statistics(outdir, adir, sweep.statistics)}
    return rows


def _make_client(scheduler: str | None, workers: int | None, n_tasks: int):
    """(client, cluster): a client of ``scheduler``, or of a new LocalCluster (cluster None for a scheduler)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as exc:  # pragma: no cover - the dependency is declared
        raise RuntimeError(f"the sweep needs Dask distributed: pip install 'dask[distributed]' ({exc})") from None
    import logging

    if scheduler:
        client = Client(scheduler, timeout="30s")
        if workers:
            client.wait_for_workers(workers, timeout=300)
        return client, None
    cores = os.cpu_count() or 1
    n = workers or max(1, min(cores, n_tasks))
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0",  # a free port (the dashboard needs bokeh)
                               silence_logs=logging.CRITICAL,  # failures are reported by the sweep itself
                               env={"NUMBA_NUM_THREADS": str(max(1, cores // n))})
    except RuntimeError as exc:
        raise RuntimeError(f"the LocalCluster did not start ({one_line(exc)}); a script that starts a sweep "
                           "must do so under `if __name__ == \"__main__\":` (worker processes are spawned "
                           "and import the main module)") from None
    return Client(cluster), cluster


def run_sweep(sweep: Sweep | str | Path, *, client=None, scheduler: str | None = None, workers: int | None = None,
              output: str | Path | None = None, progress: bool = True, stream=None,
              on_event: Callable[[str, str, dict], None] | None = None,
              timeout: float | None = None) -> SweepOutcome:
    """Run every case of ``sweep`` not yet done, one Dask task per case, and write the results table.

    ``client``: a connected ``dask.distributed.Client`` to use (left open); otherwise one is made
    for ``scheduler`` (an address) or for a new ``LocalCluster`` of ``workers`` processes
    (default: one per core, at most one per case to run), and closed at the end.
    ``on_event(kind, case_id, info)``: called for "start" (info: worker, pid), "done", "skipped"
    and "failed" (info: error). ``timeout``: seconds after which the cases still running are
    cancelled and reported as failed (default: no limit).
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep, output=output)
    elif output is not None:
        sweep.output = Path(output).absolute()
    t0 = wallclock.monotonic()
    sweep.output.mkdir(parents=True, exist_ok=True)
    if sweep.source is not None and sweep.source != (sweep.output / SWEEP_FILE).absolute():
        shutil.copyfile(sweep.source, sweep.output / SWEEP_FILE)  # what was asked, next to the results
    prog = _Progress(len(sweep.cases), progress, stream, on_event)
    outcomes: dict[str, dict] = {}
    prog.say(f"{sweep.name}: {len(sweep.cases)} cases, {len(sweep.rows)} rows -> {sweep.output}")

    to_run: list[SweepCase] = []
    for sc in sweep.cases:
        if sc.error is not None:
            outcomes[sc.id] = {"id": sc.id, "status": "failed", "error": sc.error, "rows": {}}
            prog.event("failed", sc.id, error=sc.error)
            continue
        rows = _finished_locally(sweep, sc)
        if rows is not None:
            outcomes[sc.id] = {"id": sc.id, "status": "done", "error": None, "rows": rows, "skipped": True}
            prog.event("skipped", sc.id, detail=" (already done)")
        else:
            to_run.append(sc)

    if to_run:
        cluster = None
        own_client = client is None
        if own_client:
            client, cluster = _make_client(scheduler, workers, len(to_run))
        try:
            _run_on_dask(client, sweep, to_run, outcomes, prog, timeout)
        finally:
            if own_client:
                client.close()
            if cluster is not None:
                cluster.close()

    out = write_results(sweep, outcomes, t0)
    prog.say(f"finished in {out.wall_s:.1f} s: {out.n_done} rows done, {out.n_failed} failed; table {out.table}")
    return out


def _run_on_dask(client, sweep: Sweep, to_run: list[SweepCase], outcomes: dict, prog: _Progress,
                 timeout: float | None) -> None:
    """Submit one task per case of ``to_run`` to ``client`` and record each outcome as it comes in."""
    from dask.distributed import as_completed

    token = uuid.uuid4().hex[:12]

    def on_topic(event):
        msg = event[1] if isinstance(event, tuple) and len(event) == 2 else event
        if isinstance(msg, dict) and msg.get("token") == token and msg.get("kind") == "start":
            prog.event("start", msg["case"], worker=msg.get("worker"), pid=msg.get("pid"),
                       executing=msg.get("executing"))

    try:
        info = client.scheduler_info()
        prog.say(f"{len(to_run)} to run on {len(info.get('workers', {}))} workers "
                 f"(scheduler {info.get('address')}, dashboard {client.dashboard_link})")
        client.subscribe_topic(TOPIC, on_topic)
        futures = {}
        for sc in to_run:
            fut = client.submit(_case_task, _job(sweep, sc, token), key=f"fluidbed-sweep-{token}-{sc.id}",
                                retries=sweep.retries, pure=False)
            futures[fut] = sc
        remaining = dict(futures)
        try:
            for fut in as_completed(list(futures), timeout=timeout):
                remaining.pop(fut, None)
                _settle(fut, futures[fut], outcomes, prog)
        except TimeoutError:
            for fut, sc in remaining.items():
                fut.cancel()
                outcomes[sc.id] = {"id": sc.id, "status": "failed", "rows": {},
                                   "error": f"not finished within the sweep's timeout of {timeout:g} s"}
                prog.event("failed", sc.id, error=outcomes[sc.id]["error"])
    finally:
        try:
            client.unsubscribe_topic(TOPIC)
        except Exception:
            pass


def _settle(fut, sc: SweepCase, outcomes: dict, prog: _Progress) -> None:
    """Record the outcome of the finished (or failed, or cancelled) future ``fut`` of ``sc``."""
    if fut.status == "finished":
        res = fut.result()
    else:
        try:
            exc = fut.exception()
        except BaseException as e:  # cancelled
            exc = e
        res = {"id": sc.id, "status": "failed", "rows": {}, "error": f"{type(exc).__name__}: {one_line(exc)}"}
    outcomes[sc.id] = res
    if res["status"] == "done":
        detail = f" ({res.get('wall_s', 0):.1f} s{', resumed' if res.get('resumed') else ''}"
        detail += "" if res.get("ran") else ", analysis only"
        prog.event("done", sc.id, detail=detail + ")")
    else:
        prog.event("failed", sc.id, error=res["error"])
    fut.release()
