"""Batch solving from Python: one row per scenario as an Arrow table, plus the per-scenario files
(the layout of ``stride batch``: ``OUT/ID/solution.json``, ``trajectory.csv``, and ``record.json``
written last, atomically, as the finished marker).

:func:`local` runs on this machine's threads; :func:`ray` spreads the same work over a Ray cluster
(``ray.init()`` first); neither schedules anything beyond handing each scenario to a worker.
"""
from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterable, List, Optional, Sequence

from . import Scenario, Solution, solve, solve_many

#: The columns of a batch table, in order.
COLUMNS = (
    "id",
    "scenario",
    "robot",
    "status",
    "converged",
    "iterations",
    "objective",
    "solve_seconds",
    "duration",
    "message",
)


def _atomic_write(path: str, text: str) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def write_case(out: str, case_id: str, solution: Solution) -> Dict[str, Any]:
    """Writes one case's folder ``out/case_id`` and returns its record (``record.json`` last)."""
    d = os.path.join(out, case_id)
    os.makedirs(d, exist_ok=True)
    _atomic_write(os.path.join(d, "solution.json"), solution.to_json())
    _atomic_write(os.path.join(d, "trajectory.csv"), solution.to_csv())
    record = solution.record(case_id)
    _atomic_write(os.path.join(d, "record.json"), json.dumps(record, indent=2))
    return record


def table(records: Sequence[Dict[str, Any]]):
    """The records as a ``pyarrow.Table`` (columns :data:`COLUMNS`)."""
    import pyarrow as pa

    return pa.table({c: [r[c] for r in records] for c in COLUMNS})


def _ids(scenarios: Sequence[Scenario]) -> List[str]:
    names = [s.name for s in scenarios]
    if len(set(names)) == len(names):
        return names
    return [f"{i:05}-{n}" for i, n in enumerate(names, start=1)]


def _scenarios(items: Iterable[Any]) -> List[Scenario]:
    out = []
    for s in items:
        if isinstance(s, Scenario):
            out.append(s)
        elif isinstance(s, dict):
            out.append(Scenario.from_dict(s))
        elif isinstance(s, str) and s in __import__("stride").builtin_scenarios():
            out.append(Scenario.builtin(s))
        else:
            out.append(Scenario.from_file(s))
    return out


def local(
    scenarios: Iterable[Any],
    out: Optional[str] = None,
    jobs: Optional[int] = None,
    progress: Any = None,
    **solve_kwargs: Any,
):
    """Solves ``scenarios`` on this machine's threads; returns the Arrow table (one row each) and,
    with ``out``, writes each case's folder."""
    items = _scenarios(scenarios)
    ids = _ids(items)
    sols = solve_many(items, jobs=jobs, progress=progress, **solve_kwargs)
    records = [
        write_case(out, i, s) if out else s.record(i) for i, s in zip(ids, sols)
    ]
    return table(records)


def _solve_one(scenario_json: str, case_id: str, out: Optional[str], kwargs: Dict[str, Any]):
    sol = solve(Scenario.from_json(scenario_json), **kwargs)
    return write_case(out, case_id, sol) if out else sol.record(case_id)


def ray(
    scenarios: Iterable[Any],
    out: Optional[str] = None,
    num_cpus: float = 1,
    progress: Any = None,
    **solve_kwargs: Any,
):
    """Solves ``scenarios`` as Ray tasks (one task per scenario, ``num_cpus`` each, every solve
    single-threaded) on the cluster ``ray.init()`` connected to; returns the Arrow table in the
    order of ``scenarios`` and, with ``out`` (a folder every worker can write), each case's folder.

    ``progress`` is ``True`` (tqdm) or a callable ``progress(done, total)``."""
    import ray as _ray

    items = _scenarios(scenarios)
    ids = _ids(items)
    solve_kwargs.setdefault("single_thread", True)
    task = _ray.remote(num_cpus=num_cpus)(_solve_one)
    refs = [task.remote(s.to_json(), i, out, solve_kwargs) for s, i in zip(items, ids)]
    from . import _progress_bar

    bar = _progress_bar(progress, len(refs))
    pending = list(refs)
    done = 0
    while pending:
        ready, pending = _ray.wait(pending, num_returns=1)
        done += len(ready)
        if bar is not None:
            bar.update(len(ready))
        elif callable(progress):
            progress(done, len(refs))
    if bar is not None:
        bar.close()
    return table(_ray.get(refs))
