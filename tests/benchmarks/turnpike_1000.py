"""Benchmark: the whole check of a 1000-state linear chain, turnpike included, and the turnpike's
optimal costs against an independent sparse solve.

The model: 500 masses (spring 4, mass 1/4, a damper to ground on every mass), a force on every
--stride-th mass (n = 1000, m = 500 / stride), declared from scipy.sparse integer matrices, h = 1,
x_0 = (1/2, 0, ..., 0), x_N = 0, |u| <= --u-max, horizons N = 10, 20, 40, 80, 160.

One line per step:
  check     `phverify.check` with every check, both schemes: seconds, the ratio to the calibration
            loop sum(i*i for i in range(10**7)) timed before and after (the machine is shared), peak
            memory (max RSS), each finding's status and the turnpike's evidence;
  N = ...   per scheme and horizon, the turnpike's optimal cost, the independent cost of
            tests/independent.py (sparse_qp_cost: the equality-constrained QP built from J, R, Q, B
            with scipy.sparse, solved by splu with proximal-point refinement; only where no input
            bound is active, which the line says) and their relative difference (target: <= 1e-8).

    python tests/benchmarks/turnpike_1000.py [--masses 500] [--stride 1] [--u-max 10]
"""
from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from independent import sparse_qp_cost  # noqa: E402

import phverify  # noqa: E402
from phverify.bench import calibration  # noqa: E402

CASE = """import numpy as np
import scipy.sparse as sps
import phverify

masses, stride, u_max = {masses}, {stride}, {u_max}
K = 4 * (2 * sps.eye(masses, dtype=int) - sps.eye(masses, k=1, dtype=int) - sps.eye(masses, k=-1, dtype=int))
Z, eye = sps.csr_matrix((masses, masses), dtype=int), sps.eye(masses, dtype=int)
forced = list(range(0, masses, stride))
B = sps.csr_matrix((np.ones(len(forced), dtype=int), ([masses + i for i in forced], range(len(forced)))),
                   shape=(2 * masses, len(forced)))
system = phverify.PHSystem.from_matrices(sps.bmat([[Z, eye], [-eye, Z]]), sps.bmat([[Z, None], [None, eye]]),
                                         sps.bmat([[K, None], [None, 4 * eye]]), B)
x0 = [0.0] * (2 * masses)
x0[0] = 0.5
problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * (2 * masses), u_max=u_max, horizons=(10, 20, 40, 80, 160))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--masses", type=int, default=500)
    parser.add_argument("--stride", type=int, default=1)
    parser.add_argument("--u-max", type=float, default=10.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"chain_{2 * args.masses}.py"
        path.write_text(CASE.format(masses=args.masses, stride=args.stride, u_max=args.u_max))
        case = phverify.load_case(path)
        system, x0, n = case.system, case.problem.x0, case.system.n
        before = calibration()
        t = time.perf_counter()
        result = phverify.check(case)
        seconds = time.perf_counter() - t
        after = calibration()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"check n = {n}, m = {system.m}: {seconds:.1f} s = {seconds / before:.1f}x / {seconds / after:.1f}x the "
          f"calibration loop ({before:.2f} s before, {after:.2f} s after); peak memory {peak:.2f} GiB")
    for scheme, findings in result.schemes.items():
        print(f"  {scheme}: " + ", ".join(f"{f.name} {f.status.value}" for f in findings.findings))
        turnpike = result.finding(scheme, "turnpike")
        print(f"    turnpike {turnpike.status.value}: {turnpike.evidence[:400]}")
        sweep = getattr(turnpike, "payload", None)
        for r in getattr(sweep, "results", []):
            sol = r.best
            active = np.abs(sol.u).max(initial=0.0) >= args.u_max * (1 - 1e-6)
            line = f"    N = {r.N}: cost {sol.cost:.12g} ({sol.status}, {sol.seconds:.1f} s)"
            if sol.success and not active:
                reference = sparse_qp_cost(system, scheme, 1.0, x0, [0.0] * n, r.N)
                difference = abs(sol.cost - reference) / abs(reference)
                line += f"; scipy {reference:.12g}, relative difference {difference:.1e}"
            elif active:
                line += "; an input bound is active (no equality-constrained reference)"
            print(line, flush=True)


if __name__ == "__main__":
    main()
