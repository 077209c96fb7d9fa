"""stride: multi-contact locomotion by optimal control, from Python.

The native module (``stride._stride``, Rust through PyO3) does the work; this package re-exports it
and adds the pure-Python helpers: :func:`solve_many` (threads, progress bar) and
:mod:`stride.batch` (tables, result folders, Ray).

>>> import stride
>>> sol = stride.solve("walk")            # doctest: +SKIP
>>> sol.status, sol.c.shape               # doctest: +SKIP
('Converged', (125, 3))
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Any, Callable, Iterable, List, Optional

from ._stride import (  # noqa: F401  (re-exports)
    ContactWrenchCone,
    Mpc,
    Occupancy,
    Robot,
    RobotError,
    Scenario,
    ScenarioError,
    Solution,
    SolveError,
    StrideError,
    WholeBodyMotion,
    __version__,
    builtin_scenarios,
    generate,
    learn_occupancy,
    plant_step,
    solve,
    summarize,
)

__all__ = [
    "ContactWrenchCone",
    "Mpc",
    "Occupancy",
    "Robot",
    "RobotError",
    "Scenario",
    "ScenarioError",
    "Solution",
    "SolveError",
    "StrideError",
    "WholeBodyMotion",
    "builtin_scenarios",
    "generate",
    "learn_occupancy",
    "plant_step",
    "solve",
    "solve_many",
    "summarize",
]


def _progress_bar(progress: Any, total: int) -> Optional[Any]:
    """A tqdm bar when ``progress`` is True and tqdm is importable, else None."""
    if progress is True:
        try:
            from tqdm.auto import tqdm
        except ImportError:
            return None
        return tqdm(total=total, unit="solve")
    return None


def solve_many(
    scenarios: Iterable[Any],
    jobs: Optional[int] = None,
    progress: Any = None,
    **solve_kwargs: Any,
) -> List[Solution]:
    """Solves many scenarios on ``jobs`` threads (default: the machine's cores) and returns the
    solutions in the order of ``scenarios``.

    The solves release the GIL, so the threads run side by side; with more than one job each solve
    runs single-threaded. ``progress`` is ``True`` (a tqdm bar, when tqdm is importable) or a
    callable ``progress(done, total)`` called after each solve. The other keyword arguments go to
    :func:`solve`. A case whose input is rejected raises its error once the others are done.
    """
    import os

    items = list(scenarios)
    jobs = jobs or os.cpu_count() or 1
    if jobs > 1:
        solve_kwargs.setdefault("single_thread", True)
    bar = _progress_bar(progress, len(items))
    results: List[Any] = [None] * len(items)
    errors: List[BaseException] = []
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(solve, s, **solve_kwargs): i for i, s in enumerate(items)}
        for done, f in enumerate(as_completed(futures), start=1):
            try:
                results[futures[f]] = f.result()
            except StrideError as e:
                errors.append(e)
            if bar is not None:
                bar.update(1)
            elif callable(progress):
                progress(done, len(items))
    if bar is not None:
        bar.close()
    if errors:
        raise errors[0]
    return results
