"""Running a suite: one process per (case, method), a timeout, a resumable stream.

Cases survive each other: each (case, method) runs in its own process under a
timeout; an exception, a crash or a timeout is recorded as the case's status
(``ERROR``, ``CRASHED``, ``TIMEOUT``) with its message and time, and the suite goes
on. Every finished case is appended to ``results.jsonl`` at once (one JSON line, flushed
and synced), so an interrupted suite run again on the same directory resumes where it
stopped. Each replayed plan is kept in ``plans/<case>_<method>.json`` (``sdar-plan/1``),
so a contact or an error can be looked at again (``sdar validate``, the replay).
"""

from __future__ import annotations

import json
import multiprocessing
import multiprocessing.connection
import os
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .evaluation import DEFAULT_METHODS, METHODS, Case, failure_row, run_case, suite_cases
from .evaluation_report import make_plots, report
from .evaluation_summary import summarise

# Default time one (case, method) may take, planning, checking and replay together [s].
CASE_TIMEOUT = 900.0
STREAM_FORMAT = "sdar-bench-stream/1"


def case_context() -> multiprocessing.context.BaseContext:
    """Where case processes come from: a fork server, never a fork of the caller.

    The caller may have threads (an rclpy executor, a test runner's, BLAS's): a forked
    copy of a multi-threaded process can deadlock or crash (seen: a segfault in the
    garbage collector of a child forked from a process that had run rclpy). The fork
    server is a clean single-threaded process with the planner's modules imported once.
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["sdar_motion_planner.evaluation_runner"])
    return context


def _case_process(job: tuple, conn) -> None:
    """Worker process body: run one job, send its row (or the exception) back."""
    try:
        conn.send(("ok", run_case(job)))
    except BaseException as err:  # every failure of a case is its result
        conn.send(("error", f"{type(err).__name__}: {err}", traceback.format_exc(limit=3)))
    finally:
        conn.close()


def _progress(done: int, total: int, t0: float, last: str) -> None:
    width = 30
    filled = round(width * done / max(total, 1))
    elapsed = time.monotonic() - t0
    eta = elapsed / done * (total - done) if done else 0.0
    bar = "#" * filled + "-" * (width - filled)
    sys.stderr.write(
        f"\r[{bar}] {done}/{total} {elapsed:5.0f} s elapsed, ~{eta:4.0f} s left  {last:<40}"
    )
    sys.stderr.flush()


def _job_key(case: Case, method: str) -> str:
    return f"{case.name}/{method}"


def _read_stream(path: Path, header: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Rows already streamed by an interrupted run with the same settings (key → row)."""
    if not path.is_file():
        return {}
    rows: dict[str, dict[str, Any]] = {}
    with path.open() as f:
        lines = f.read().splitlines()
    try:
        first = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        first = None
    if first != header:
        path.replace(path.with_suffix(".jsonl.old"))  # another suite or settings: start afresh
        return {}
    for line in lines[1:]:
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut short by the interruption
        rows[f"{row['case']}/{row['method']}"] = row
    return rows


def _append(path: Path, record: dict[str, Any]) -> None:
    with path.open("a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def run_suite(
    name: str,
    out_dir: Path,
    *,
    cell_file: str | Path,
    workers: int | None = None,
    methods: Sequence[str] = DEFAULT_METHODS,
    cases: Sequence[Case] | None = None,
    replay: bool = True,
    case_timeout: float = CASE_TIMEOUT,
    resume: bool = True,
) -> dict[str, Any]:
    """Run a suite in parallel processes; writes results.jsonl, results.json, report.md, plots.

    Args:
        name: suite name (:func:`suite_cases`).
        out_dir: output directory.
        cell_file: the cell.
        workers: parallel processes (default: one per core).
        methods: methods to run.
        cases: the cases (default: the suite's).
        replay: replay SDAR's plans in the mesh simulation.
        case_timeout: wall time [s] after which a (case, method) is stopped and recorded
            as ``TIMEOUT``.
        resume: keep the rows an interrupted run streamed to ``out_dir/results.jsonl``
            with the same suite, cases, methods and replay setting.
    """
    cases = list(cases) if cases is not None else suite_cases(name)
    workers = workers or max(1, (os.cpu_count() or 1))
    out_dir.mkdir(parents=True, exist_ok=True)
    stream = out_dir / "results.jsonl"
    header = {
        "format": STREAM_FORMAT,
        "suite": name,
        "cell": str(Path(cell_file).resolve()),
        "cases": [c.name for c in cases],
        "methods": list(methods),
        "replay": replay,
    }
    done = _read_stream(stream, header) if resume else {}
    if not done:
        stream.write_text(json.dumps(header) + "\n")
    # Method after method: a case's grasp-room optima, computed by its first method, are
    # read from the cache by the others (two workers would otherwise compute them at once).
    references = str(out_dir / "references")
    jobs = [
        (str(cell_file), c, m, replay, references)
        for m in methods
        for c in cases
        if _job_key(c, m) not in done
    ]
    rows: list[dict[str, Any]] = list(done.values())
    total = len(rows) + len(jobs)
    t0 = time.monotonic()
    _progress(len(rows), total, t0, f"resumed {len(rows)}" if rows else "")
    context = case_context()
    running: dict[Any, tuple[tuple, Any, float]] = {}  # process -> (job, pipe, start)
    pending = list(jobs)
    loads: list[float] = []  # the machine's 1-minute load average, every half second
    while pending or running:
        loads.append(os.getloadavg()[0])
        while pending and len(running) < workers:
            job = pending.pop(0)
            parent, child = context.Pipe(duplex=False)
            proc = context.Process(target=_case_process, args=(job, child), daemon=True)
            proc.start()
            child.close()
            running[proc] = (job, parent, time.monotonic())
        multiprocessing.connection.wait(
            [conn for _, conn, _ in running.values()] + [p.sentinel for p in running], 0.5
        )
        for proc, (job, conn, start) in list(running.items()):
            _, case, method = job[:3]
            wall = time.monotonic() - start
            row = None
            if conn.poll():
                try:
                    message = conn.recv()
                except (EOFError, OSError):
                    message = None
                if message and message[0] == "ok":
                    row = message[1]
                elif message:
                    row = failure_row(case, method, "ERROR", message[1], wall)
                    row["traceback"] = message[2]
            elif not proc.is_alive():
                code = proc.exitcode
                row = failure_row(case, method, "CRASHED", f"worker exited with code {code}", wall)
            elif wall > case_timeout:
                proc.kill()
                row = failure_row(
                    case, method, "TIMEOUT", f"no result after {case_timeout:g} s", wall
                )
            if row is None:
                continue
            proc.join(5)
            conn.close()
            del running[proc]
            plan = row.pop("_plan", None)
            if plan is not None:
                plans = out_dir / "plans"
                plans.mkdir(exist_ok=True)
                (plans / f"{row['case']}_{row['method']}.json").write_text(json.dumps(plan))
            rows.append(row)
            _append(stream, row)
            mark = "ok" if row["success"] else row["status"]
            _progress(len(rows), total, t0, f"{row['case']} {row['method']} {mark}")
    sys.stderr.write("\n")
    order = {m: k for k, m in enumerate(methods)}
    rows.sort(key=lambda r: (r["category"], r["n"], r["seed"], order[r["method"]]))
    summary = summarise(rows, methods)
    doc = {
        "format": "sdar-bench/1",
        "suite": name,
        "workers": workers,
        "machine": {
            "cpus": os.cpu_count(),
            "load_1min_mean": round(sum(loads) / len(loads), 2) if loads else None,
            "load_1min_max": round(max(loads), 2) if loads else None,
        },
        "wall_time_s": round(time.monotonic() - t0, 1),
        "resumed": len(done),
        "case_timeout_s": case_timeout,
        "methods": {m: METHODS[m]["label"] for m in methods},
        "summary": summary,
        "results": rows,
    }
    (out_dir / "results.json").write_text(json.dumps(doc, indent=2) + "\n")
    plots = make_plots(rows, methods, out_dir)
    (out_dir / "report.md").write_text(report(doc, plots))
    return doc
