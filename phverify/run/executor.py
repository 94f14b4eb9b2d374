"""One executor for every set of independent work units: sequential, local processes, or Dask.

A *unit* is a module-level function applied to picklable arguments (a case path, a scheme, a
step ...) that returns a picklable value. The executor only decides where units run; results
come back in the order the units were given, so whatever runs them (``--jobs 1``, ``--jobs N``,
``--dask ADDRESS``) the documents built from the results are identical.

Bitwise identity across processes needs the same process state: floating-point results of
LAPACK/MUMPS can differ in the last bit with memory layout, which module imports change, so a
unit's first step is :func:`warm_imports` (every phverify module imported); and the same number of
BLAS threads, since a threaded product of large matrices sums in another order (a Dask worker runs
one, a local process as many as the cores: the 1000-state study's angles to M_0 differed in the
14th digit), so every unit runs with one BLAS thread (:func:`run_unit_alone`, threadpoolctl).

A progress bar goes to stderr when stderr is a terminal (units finished / units, elapsed time).
"""
from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from phverify.core.errors import DeclarationError, UnsupportedError


@dataclass(frozen=True)
class ExecutorSpec:
    """Where units run: ``jobs`` local processes (1 = in this process) or a Dask scheduler."""

    jobs: int = 1
    dask: str | None = None
    connect_timeout: float = 10.0     # seconds to reach the Dask scheduler

    def __post_init__(self):
        if self.jobs < 1:
            raise DeclarationError(f"--jobs {self.jobs} is not a positive number of processes", "write e.g. --jobs 2")
        if self.dask is not None and self.jobs != 1:
            raise DeclarationError("--jobs and --dask were both given", "choose one: --jobs N or --dask ADDRESS")
        if self.dask is not None and not self.dask.strip():
            raise DeclarationError("--dask was given an empty address", "write e.g. --dask tcp://127.0.0.1:8786")

    def describe(self) -> str:
        if self.dask:
            return f"dask scheduler {self.dask}"
        return "sequential" if self.jobs == 1 else f"{self.jobs} local processes"


class Progress:
    """``label [#####.....] 5/12  3.1 s`` rewritten in place on a terminal; silent otherwise."""

    def __init__(self, total: int, label: str, stream=None, enabled: bool | None = None):
        self.total, self.label, self.done = total, label, 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.began = time.perf_counter()

    def step(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        width = 24
        filled = round(width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        end = "\n" if self.done >= self.total else ""
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total}  "
                          f"{time.perf_counter() - self.began:.1f} s{end}")
        self.stream.flush()


def run_unit_alone(function: Callable, *unit):
    """function(*unit) with one BLAS thread, whatever runs it (see the module docstring)."""
    from threadpoolctl import threadpool_limits
    with threadpool_limits(limits=1, user_api="blas"):
        return function(*unit)


def run_units(function: Callable, units: Sequence[tuple], spec: ExecutorSpec = ExecutorSpec(),
              label: str = "units", progress: bool | None = None) -> list:
    """[function(*u) for u in units], run where ``spec`` says, results in the order of ``units``."""
    bar = Progress(len(units), label, enabled=progress)
    if spec.dask:
        return _run_dask(function, units, spec, bar)
    if spec.jobs == 1 or len(units) <= 1:
        results = []
        for unit in units:
            results.append(run_unit_alone(function, *unit))
            bar.step()
        return results
    from concurrent.futures import ProcessPoolExecutor, as_completed
    warm_imports()                    # once here: forked workers inherit the imports (0.75 s each otherwise)
    pool = ProcessPoolExecutor(max_workers=min(spec.jobs, len(units)))
    try:
        futures = {pool.submit(run_unit_alone, function, *unit): i for i, unit in enumerate(units)}
        results = [None] * len(units)
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            bar.step()
    except BaseException:             # a failing unit (or Ctrl-C): the units not yet started are cancelled
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return results


def warm_imports() -> None:
    """Import every phverify module now: a unit then runs in the same process state whether it is the
    first of its process or not (see the module docstring on round-off)."""
    import importlib
    import pkgutil
    from pathlib import Path
    package = str(Path(__file__).resolve().parents[1])     # the phverify folder, walked by path
    for info in pkgutil.walk_packages([package], "phverify."):
        if not info.name.endswith(("__main__", "pytest_plugin")):
            importlib.import_module(info.name)


def _run_dask(function: Callable, units: Sequence[tuple], spec: ExecutorSpec, bar: Progress) -> list:
    address = spec.dask
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UnsupportedError("--dask needs dask.distributed, which is not installed",
                               'install the optional extra: pip install "phverify[dask]"') from None
    try:
        client = Client(address, timeout=spec.connect_timeout)
    except (OSError, TimeoutError, ValueError, TypeError) as err:   # unreachable, malformed, tls without context
        raise UnsupportedError(f"cannot reach the Dask scheduler at {address} ({err})",
                               "start one with `dask scheduler` (and workers) or give its tcp://host:port") from None
    try:
        try:
            client.wait_for_workers(1, timeout=spec.connect_timeout)
        except TimeoutError:
            raise UnsupportedError(f"the Dask scheduler at {address} has no workers",
                                   "start workers with `dask worker ADDRESS`, or run with --jobs N") from None
        futures = [client.submit(run_unit_alone, function, *unit, pure=False) for unit in units]
        index = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(units)
        for future in as_completed(futures):
            results[index[future.key]] = future.result()
            bar.step()
        return results
    finally:
        client.close()
