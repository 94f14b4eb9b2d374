"""Benchmarks (``phverify bench``). Every figure is printed next to a baseline measured
in the same run, so the ratios mean something on any machine.

1. Foundation: structure check + both derivations + both energy-balance proofs for a
   mass-spring-damper chain with 10, 20, 40 states; baseline: the same proof by naive
   sympy expansion of the residual for the smallest chain.
2. Dissipation inequality throughput for Example 2 (vectorised CasADi map vs. a
   Python loop over the same compiled Functions).
3. OCP solve for Example 1 (DDR), N = 10^2, 10^3, 10^4: mapped transcription vs. a
   straightforward CasADi Opti formulation built step by step in a Python loop.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import casadi as ca
import numpy as np
import sympy as sp

from phverify.core.region import Box
from phverify.examples import mass_spring_damper_chain
from phverify.ocp.transcription import TransitionOCP
from phverify.properties import energy_balance, turnpike
from phverify.properties.spec import SchemeContext, manifold_of
from phverify.properties.strict_dissipativity import slack
from phverify.run.case import load_case
from phverify.run.validation import validate
from phverify.schemes import discretize

CASES = Path(__file__).resolve().parent.parent / "cases"
T = TypeVar("T")


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def bench_foundation(sizes) -> None:
    print("== structure + midpoint & DDR derivation + energy-balance proofs (mass-spring-damper chain)")
    for n in sizes:
        system = mass_spring_damper_chain((n + 1) // 2, wall=n % 2 == 0)   # exactly n states
        region = Box.around([], system.n)
        _, t_val = _timed(lambda: validate(system, region))
        t_der, t_proof = 0.0, 0.0
        for scheme in ("midpoint", "ddr"):
            model, t = _timed(lambda: discretize(system, scheme, 1))
            t_der += t
            finding, t = _timed(lambda: energy_balance.check(SchemeContext(model, None, region, 0)))
            t_proof += t
            assert finding.status.value == "proved", finding.evidence
        print(f"n = {system.n:3d}: structure {t_val:6.2f} s, derivations {t_der:6.2f} s, proofs {t_proof:6.2f} s, "
              f"total {t_val + t_der + t_proof:6.2f} s")
    system = mass_spring_damper_chain((sizes[0] + 1) // 2, wall=sizes[0] % 2 == 0)
    model = discretize(system, "ddr", 1)
    _, t_naive = _timed(lambda: sp.expand(energy_balance.residual(model)))
    _, t_exact = _timed(lambda: energy_balance.check(SchemeContext(model, None, Box.around([], system.n), 0)))
    print(f"baseline n = {system.n}: naive sympy expansion of the residual {t_naive:.3f} s vs exact quadratic-form "
          f"proof {t_exact:.3f} s (ratio {t_naive / t_exact:.1f}x)")


def opti_loop_solve(case, model, N: int) -> float:
    """Baseline: CasADi Opti, constraints added one step at a time in a Python loop."""
    L = model.linear
    A, Bd = np.array(L.A, dtype=float), np.array(L.Bd, dtype=float)
    Cy, Dy = np.array(L.Cy, dtype=float), np.array(L.Dy, dtype=float)
    h = float(model.step)
    opti = ca.Opti()
    X = opti.variable(model.n, N + 1)
    U = opti.variable(model.m, N)
    cost: ca.MX | int = 0
    for k in range(N):
        opti.subject_to(X[:, k + 1] == ca.mtimes(A, X[:, k]) + ca.mtimes(Bd, U[:, k]))
        cost += h * ca.dot(U[:, k], ca.mtimes(Cy, X[:, k]) + ca.mtimes(Dy, U[:, k]))
        opti.subject_to(opti.bounded(-case.problem.u_max, U[:, k], case.problem.u_max))
    opti.subject_to(X[:, 0] == np.array(case.problem.x0))
    opti.subject_to(X[:, N] == np.array(case.problem.xN))
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": 0, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10})
    return float(opti.solve().value(cost))


def bench_ocp(horizons=(100, 1000, 10000), baseline_max: int = 10000) -> None:
    print("== DT-OCP solve, Example 1 (DDR): TransitionOCP (a linear model: linear_qp, IPOPT as fallback) vs Opti "
          "built in a Python loop")
    from phverify.numeric.compile import CompiledModel
    case = load_case(CASES / "paper_example_1.py")
    assert case.problem is not None, "Example 1 declares its transition problem"
    model = discretize(case.system, "ddr", 1)
    compiled = CompiledModel(model)
    for N in horizons:
        ocp, t_build = _timed(lambda: TransitionOCP(compiled, case.problem, N))
        sol, t_solve = _timed(lambda: ocp.solve())
        line = f"N = {N:6d}: build {t_build:6.2f} s + solve {t_solve:6.2f} s = {t_build + t_solve:6.2f} s " \
               f"({sol.status}, cost {sol.cost:.6f})"
        if N <= baseline_max:
            cost, t_opti = _timed(lambda: opti_loop_solve(case, model, N))
            line += f"; Opti loop {t_opti:6.2f} s (cost {cost:.6f}), ratio {t_opti / (t_build + t_solve):.1f}x"
        print(line)


def calibration() -> float:
    """Seconds of the pure-Python calibration loop of issue 12 (the baseline of the exact rows)."""
    return _timed(lambda: sum(i * i for i in range(10**7)))[1]


def against_calibration(run: Callable[[], T]) -> tuple[T, float, str]:
    """(result, seconds, "= R x the calibration loop (before/after s)") for ``run()``, the loop timed
    right before and right after it: this machine's speed drifts by up to 1.6x within minutes, so a
    calibration taken at the start of the suite can be far from the one that applies."""
    before = calibration()
    result, t = _timed(run)
    after = calibration()
    mean = (before + after) / 2
    return result, t, f"= {t / mean:.1f}x the calibration loop ({before:.2f} s before, {after:.2f} s after)"


def direct_ipopt(model, problem, N: int):
    """Baseline: a direct IPOPT transcription of the same QP (Function.map dynamics, nlpsol), from zero."""
    from phverify.ocp.transcription import ipopt_linear_qp
    L = model.linear
    A, Bd, S = (np.array(M, dtype=float) for M in (L.A, L.Bd, model.stage_cost_matrix()))
    sol = ipopt_linear_qp(A, Bd, S, problem, N, zero_start=True)
    return sol.cost, sol.status, sol.x, sol.u


def bench_linear_qp(horizons, schemes=("ddr",)) -> None:
    print("== linear OCP, Example 1: phverify.ocp.linear_qp vs a direct IPOPT transcription (same run)")
    print("   (objectives: IPOPT's reported sum z^T S z, and both trajectories evaluated stably as "
          "H(x_N) - H(x_0) + sum ||G z_k||^2, G^T G = W)")
    from phverify.ocp.linear_qp import LinearQP
    case = load_case(CASES / "paper_example_1.py")
    for scheme in schemes:
        model = discretize(case.system, scheme, 1)
        solver, t_build = _timed(lambda: LinearQP(model))
        for N in horizons:
            ours, t_ours = _timed(lambda: solver.solve(case.problem, N))
            (cost, status, X, U), t_ipopt = _timed(lambda: direct_ipopt(model, case.problem, N))
            theirs = solver._reduced_cost(X, U)
            print(f"{scheme} N = {N:6d}: structured {t_ours:7.3f} s ({ours.status}, {ours.iterations} it, "
                  f"cost {ours.cost:.12f}); direct IPOPT {t_ipopt:7.3f} s ({status}, reported {cost:.12f}, "
                  f"its trajectory {theirs:.12f}); ratio {t_ipopt / t_ours:6.1f}x; relative difference "
                  f"{(ours.cost - theirs) / abs(theirs):+.1e} (vs reported {(ours.cost - cost) / abs(cost):+.1e}); "
                  f"max dynamics residual: structured {_dynamics_residual(model, ours.x, ours.u):.1e}, "
                  f"IPOPT {_dynamics_residual(model, X, U):.1e}")
        print(f"({scheme} solver built once per model in {t_build:.4f} s)")


def _dynamics_residual(model, X, U) -> float:
    """max_k |x_{k+1} - A x_k - Bd u_k|: how exactly a trajectory satisfies the dynamics (a lower cost
    of an equally feasible trajectory is the more accurate optimum)."""
    A, Bd = (np.array(M, dtype=float) for M in (model.linear.A, model.linear.Bd))
    X, U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
    return float(np.abs(X[1:] - X[:-1] @ A.T - U @ Bd.T).max())


def bench_chain(n: int) -> None:
    print(f"== chain n = {n}: check --checks structure,energy,manifold,dissipativity vs the calibration loop")
    t, ratio, proved = chain_seconds(n)
    print(f"n = {n}: {t:.2f} s {ratio}; {proved} proved findings")


def chain_seconds(n: int) -> tuple[float, str, int]:
    """One chain check (structure, energy, manifold, dissipativity; both schemes) of exactly n states:
    (seconds, the ratio to the calibration loop, proved findings)."""
    import tempfile

    from phverify.run.options import Options
    from phverify.run.pipeline import analyse_case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"chain_{n}.py"
        path.write_text("import phverify\n"
                        f"system = phverify.mass_spring_damper_chain({(n + 1) // 2}, wall={n % 2 == 0})\n"
                        f"x0 = [0.0] * {n}; x0[0] = 1.0\n"
                        f"problem = phverify.TransitionProblem(x0=x0, xN=[0.0] * {n}, u_max=20, horizons=(20,))\n")
        case = load_case(path)
        result, t, ratio = against_calibration(lambda: analyse_case(case, Options.build(checks=(
            "structure", "energy", "manifold", "dissipativity"))))
    return t, ratio, sum(f.status.value == "proved" for r in result.schemes.values() for f in r.findings)


def bench_scale(sizes=(100, 300, 1000)) -> None:
    """The growth of the exact linear pipeline with n (issue: linear models with a thousand states):
    the chain check at each size against the calibration loop, peak memory (max RSS, which only
    grows, so the rows run from small to large), and the exponent k of t ~ n^k fitted by least
    squares on log t against log n."""
    import resource
    print(f"== scale: chain check (structure..dissipativity, ddr + midpoint) at n = {', '.join(map(str, sizes))}")
    times = []
    for n in sizes:
        t, ratio, proved = chain_seconds(n)
        times.append(t)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20      # KiB -> GiB (Linux)
        print(f"n = {n}: {t:.2f} s {ratio}; {proved} proved findings; peak memory so far {peak:.2f} GiB")
    k, c = np.polyfit(np.log(sizes), np.log(times), 1)
    local = [np.log(times[i + 1] / times[i]) / np.log(sizes[i + 1] / sizes[i]) for i in range(len(sizes) - 1)]
    print(f"fitted exponent k = {k:.2f} (t ~ n^k over n = {sizes[0]}..{sizes[-1]}); between consecutive sizes: "
          + ", ".join(f"{e:.2f}" for e in local))


def bench_constant(sizes=(100, 200, 600, 1000), baseline_up_to: int = 200) -> None:
    """Assumption 8's certified c of a chain's linear F: the sparse inertia certificate in the step
    coordinates x = J_- w (certify/linear_constant.py) against, up to ``baseline_up_to`` states, the
    dense exact r x r LDL^T on M's normal basis that it replaced (N F^T F N^T - c^2 N N^T >= 0, with
    F = R^{1/2} Q J_-^{-1} and N computed here inside the timing), both at the certificate's c."""
    from phverify.certify.linear_constant import certified_linear_constant
    from phverify.core.discrete import j_minus_plus
    from phverify.core.qq import inverse_det_qq, ldl_psd, mul_qq, row_basis_qq
    print(f"== Assumption 8's constant: chain n = {', '.join(map(str, sizes))}, sparse certificate vs dense LDL^T")
    for n in sizes:
        system = mass_spring_damper_chain(n // 2, wall=True)
        Jm, _ = j_minus_plus(system, sp.Integer(1))
        found, t_new = _timed(lambda: certified_linear_constant(Jm, mul_qq(system.Q, system.R, system.Q)))
        line = f"n = {n}: certificate {t_new:.2f} s (c = {float(found.c):.9g}, dim M = {found.kernel_dim})"
        if n <= baseline_up_to:
            def dense():
                inverse, _ = inverse_det_qq(Jm)
                F = mul_qq(system.R, system.Q, inverse)           # same kernel and Gram as R^{1/2} Q J_-^{-1}
                N = row_basis_qq(F)
                gram = mul_qq(inverse.T, system.Q, system.R, system.Q, inverse)
                return ldl_psd(mul_qq(N, gram, N.T) - found.c**2 * mul_qq(N, N.T)).psd
            holds, t_old = _timed(dense)
            line += f"; dense LDL^T {t_old:.2f} s (holds = {holds}); dense / certificate = {t_old / t_new:.0f}x"
        print(line)


def bench_reachability(masses: int = 50, horizons=(20, 40)) -> None:
    """Unreachable horizons of a chain (n = 2 masses states, one input: N < n steps cannot bring mass 1
    back to rest with the others): the rank certificate modulo a prime against the feasibility LP
    (HiGHS) that decided them before, on the same model and horizons."""
    from phverify.core.cache import RUN_CACHE
    from phverify.core.model import TransitionProblem
    from phverify.ocp.reachability import certified_unreachable
    from phverify.ocp.transcription import reachable
    system = mass_spring_damper_chain(masses, wall=True)
    model = discretize(system, "ddr", 1)
    x0 = [0.0] * system.n
    x0[0] = 1.0
    problem = TransitionProblem(x0=x0, xN=[0.0] * system.n, u_max=20, horizons=tuple(horizons))
    assert model.linear is not None, "a chain is linear"
    A, Bd = np.array(model.linear.A, dtype=np.float64), np.array(model.linear.Bd, dtype=np.float64)
    print(f"== reachability: chain n = {system.n}, one input, N = {', '.join(map(str, horizons))} (all unreachable)")
    for N in horizons:
        RUN_CACHE.krylov.clear()                        # the certificate's Krylov data built inside the timing
        why, t_cert = _timed(lambda: certified_unreachable(model, problem.x0, problem.xN, N))
        lp, t_lp = _timed(lambda: reachable(A, Bd, problem, N))
        print(f"N = {N}: certificate {t_cert:.3f} s ({'proved unreachable' if why else 'undecided'}), LP {t_lp:.2f} s "
              f"(reachable = {lp}); LP / certificate = {t_lp / max(t_cert, 1e-9):.0f}x")


def bench_sampling(points: int = 1_000_000) -> None:
    print("== dissipation inequality sampling (strict_dissipativity.slack), warm, vs a CasADi map without twins")
    from phverify.core.cache import RUN_CACHE
    twins = RUN_CACHE.numpy_twins
    for name, scheme in (("paper_example_2.py", "ddr"), ("paper_example_1.py", "ddr")):
        case = load_case(CASES / name)
        assert case.problem is not None, f"{name} declares its transition problem"
        model = discretize(case.system, scheme, 1)
        ctx = SchemeContext(model, case.problem, Box.around([case.problem.x0, case.problem.xN], model.n), 0)
        manifold_of(ctx)
        rng = np.random.default_rng(0)
        X = ctx.region.sample(points, rng)
        U = rng.uniform(-50, 50, size=(len(X), model.m))
        slack(ctx, 0.05, X[:10], U[:10])
        _, t_fast = _timed(lambda: slack(ctx, 0.05, X, U))
        f = ctx.compiled
        saved = {g: twins.pop(g) for g in (f.step, f.H, f.stage_cost) if twins.peek(g) is not None}
        few = min(points, 200_000)
        slack(ctx, 0.05, X[:few], U[:few])
        _, t_map = _timed(lambda: slack(ctx, 0.05, X[:few], U[:few]))
        for g, twin in saved.items():
            twins.put(g, twin)
        print(f"{name} ({scheme}): {points / t_fast:,.0f} points/s (NumPy twins); CasADi map {few / t_map:,.0f} "
              f"points/s; ratio {(points / t_fast) / (few / t_map):.1f}x")


def bench_cases() -> None:
    import subprocess
    import sys
    import tempfile
    print("== phverify check cases/ vs the calibration loop (sequential per engine, and --jobs 2)")
    for flags in ([], ["--engine", "fatrop"], ["--jobs", "2"]):
        with tempfile.TemporaryDirectory() as tmp:
            _, t, ratio = against_calibration(lambda: subprocess.run(
                [sys.executable, "-m", "phverify", "check", str(CASES), "--quiet", "--report-dir", tmp,
                 "--json", str(Path(tmp) / "results.json"), *flags], capture_output=True))
            written = Path(tmp) / "results.json"
            split = time_split(written) if written.is_file() else None
        print(f"check cases/ {' '.join(flags) or '(sequential)'}: {t:.1f} s {ratio}; " + (
            f"summed over the cases: turnpike DT-OCP starts {split[0]:.1f} s (the first start of a horizon "
            f"includes building its solver), figures {split[1]:.1f} s" if split else "no results JSON was written"))


def time_split(results: Path) -> tuple[float, float]:
    """(seconds in the turnpike sweeps' DT-OCP solves, seconds drawing figures), summed over the cases of
    a results JSON (its run entries)."""
    import json
    cases = json.loads(results.read_text())["cases"]
    solves = sum(s for case in cases for rows in case.get("run", {}).get("solve_seconds", {}).values()
                 for row in rows for s in row)
    return solves, sum(case.get("run", {}).get("figure_seconds", 0.0) for case in cases)


def plain_ipopt(compiled, problem, N: int):
    """The baselines' own DT-OCP (not phverify's transcription): states then inputs, the expanded SX
    step and stage cost mapped over N, IPOPT with default options but a tight tolerance; returns
    (solver, lbx, ubx) with x_0, x_N fixed and |u| <= u_max."""
    n, m = compiled.model.n, compiled.model.m
    X, U = ca.SX.sym("X", n, N + 1), ca.SX.sym("U", m, N)
    step, stage = compiled.step.expand().map(N), compiled.stage_cost.expand().map(N)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": ca.sum2(stage(X[:, :-1], U)),
           "g": ca.vec(X[:, 1:] - step(X[:, :-1], U))}
    solver = ca.nlpsol("baseline", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                                                  "ipopt.tol": 1e-10})
    lbx, ubx = np.full((n, N + 1), -np.inf), np.full((n, N + 1), np.inf)
    lbx[:, 0] = ubx[:, 0] = problem.x0
    lbx[:, N] = ubx[:, N] = problem.xN
    u_max = float(problem.u_max)
    return (solver, np.concatenate([lbx.ravel(order="F"), np.full(m * N, -u_max)]),
            np.concatenate([ubx.ravel(order="F"), np.full(m * N, u_max)]))


def _straight_line(problem, N: int, m: int) -> np.ndarray:
    s = np.linspace(0, 1, N + 1)[:, None]
    X = (1 - s) * np.asarray(problem.x0, float) + s * np.asarray(problem.xN, float)
    return np.concatenate([X.ravel(), np.zeros(m * N)])


def independent_sweep(model, problem) -> tuple[list, float]:
    """Baseline: one plain IPOPT solve per horizon (:func:`plain_ipopt`, straight-line start, no
    start portfolio, no Theorem 15 legs)."""
    from phverify.numeric.compile import CompiledModel
    compiled = CompiledModel(model)
    costs = []
    t0 = time.perf_counter()
    for N in problem.horizons:
        solver, lower, upper = plain_ipopt(compiled, problem, N)
        sol = solver(x0=_straight_line(problem, N, model.m), lbx=lower, ubx=upper, lbg=0, ubg=0)
        costs.append(float(sol["f"]) if solver.stats()["success"] else float("nan"))
    return costs, time.perf_counter() - t0


def bench_example_2_sweep(engines=("ipopt", "fatrop")) -> None:
    print("== Example 2 (DDR) turnpike sweep: phverify check --checks turnpike per engine vs an independent sweep")
    from phverify.run.options import Options
    from phverify.run.pipeline import analyse_case
    case = load_case(CASES / "paper_example_2.py")
    assert case.problem is not None, "Example 2 declares its transition problem"
    model = discretize(case.system, "ddr", 1)
    costs, t_ind = independent_sweep(model, case.problem)
    print(f"independent single-start sweep of N = {list(case.problem.horizons)}: {t_ind:.2f} s")
    for engine in engines:
        options = Options.build(schemes=("ddr",), checks=("turnpike",), engine=engine)
        result, t = _timed(lambda: analyse_case(case, options))
        finding = result.finding("ddr", turnpike.NAME)
        sweep = turnpike.sweep_of(finding)
        ours = sweep.costs if sweep else []
        better = sum(1 for a, b in zip(ours, costs) if np.isfinite(b) and a <= b + 1e-9 * (1 + abs(b)))
        per_start = [s for row in sweep.solve_seconds for s in row] if sweep else []
        print(f"{engine:>6}: {t:.2f} s ({finding.status.value}; {len(per_start)} starts, solving "
              f"{sum(per_start):.2f} s, {1e3 * sum(per_start) / max(1, len(per_start)):.1f} ms per start); ratio "
              f"{t / t_ind:.1f}x the independent sweep; cost <= the independent one at {better} of the "
              f"{sum(np.isfinite(costs))} horizons where it converged (of {len(costs)})")


def run_benchmarks(args) -> int:
    """Full suite, or ``--quick`` (or ``--sizes quick``): the issue-12 rows in under a minute."""
    only = getattr(args, "only", None)
    if only:
        names = only.split(",")
        unknown = [name for name in names if name not in ROWS]
        if unknown:
            from phverify.core.errors import DeclarationError
            raise DeclarationError(f"--only {','.join(unknown)}: no such benchmark row",
                                   f"choose from {', '.join(ROWS)}")
    quick = bool(getattr(args, "quick", False)) or getattr(args, "sizes", "") == "quick"
    calib = calibration()
    print(f"calibration loop sum(i*i for i in range(10**7)): {calib:.3f} s")
    if only:
        for name in names:
            ROWS[name]()
        return 0
    if quick:
        bench_linear_qp((10_000,))
        bench_chain(40)
        bench_sampling(200_000)
        return 0
    bench_linear_qp((10_000, 100_000))
    bench_linear_qp((10_000,), ("midpoint",))
    for n in (80, 160):
        bench_chain(n)
    bench_sampling()
    bench_reachability()
    bench_example_2_sweep()
    bench_cases()
    sizes = [int(s) for s in args.sizes.split(",")]
    bench_foundation(sizes)
    bench_ocp()
    bench_mpc()
    bench_trust()
    bench_interrupt()
    return 0


def naive_mpc_loop(model, mpc, N: int) -> float:
    """Baseline: the same receding-horizon loop with a fresh CasADi Opti problem built and solved by
    IPOPT at every closed-loop step (no reuse, no warm start); returns J_cl."""
    L = model.linear
    A, Bd = np.array(L.A, dtype=float), np.array(L.Bd, dtype=float)
    S = np.array(model.stage_cost_matrix(), dtype=float)
    x, total = np.asarray(mpc.x0, dtype=float), 0.0
    u_max = mpc.input_bounds(model.m)
    for _ in range(mpc.steps):
        opti = ca.Opti()
        X, U = opti.variable(model.n, N + 1), opti.variable(model.m, N)
        cost: ca.MX | int = 0
        for k in range(N):
            stage = ca.vertcat(X[:, k], U[:, k])
            cost += ca.mtimes([stage.T, S, stage])
            opti.subject_to(X[:, k + 1] == ca.mtimes(A, X[:, k]) + ca.mtimes(Bd, U[:, k]))
            opti.subject_to(opti.bounded(-u_max, U[:, k], u_max))
        opti.subject_to(X[:, 0] == x)
        if mpc.terminal == "equality":
            opti.subject_to(X[:, N] == 0)
        opti.minimize(cost)
        opti.solver("ipopt", {"print_time": 0, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.tol": 1e-10})
        u = np.atleast_1d(opti.solve().value(U[:, 0]))
        z = np.concatenate([x, u])
        total += float(z @ S @ z)
        x = A @ x + Bd @ u
    return total


def bench_mpc() -> None:
    print("== closed-loop MPC (phverify.ocp.receding): one OCP per N, re-posed from each x_k, vs a fresh Opti per step")
    from phverify.numeric.implicit import compile_model
    from phverify.ocp.receding import receding_horizon
    for name, baseline in (("paper_example_1", True), ("two_inputs_two_masses", True), ("paper_example_2", False)):
        case = load_case(CASES / f"{name}.py")
        assert case.mpc is not None, f"{name} declares an MPC problem"
        model = discretize(case.system, "ddr", case.step)
        compiled = compile_model(model)
        n, m = model.n, model.m
        for N in case.mpc.horizons:
            run, t = _timed(lambda: receding_horizon(compiled, case.mpc, N, np.zeros(n), np.zeros(m)))
            line = (f"{name} (ddr, {case.mpc.terminal}) N = {N:3d}, K = {case.mpc.steps}: {t:6.2f} s, {run.solves} "
                    f"OCP solves, {1e3 * t / max(1, run.solves):6.2f} ms per solve")
            if baseline:
                cost, t_naive = _timed(lambda: naive_mpc_loop(model, case.mpc, N))
                line += (f"; fresh Opti per step {t_naive:6.2f} s (ratio {t_naive / t:5.1f}x), J_cl {run.cost:.9f} vs "
                         f"{cost:.9f}")
            print(line)


def trust_systems():
    """Nonlinear pH systems written for this benchmark (not tuned on): n = 3 with a rank-1
    damping R(x) = r(x) b b^T, r = (1 + x1^2)^(3/2), n = 4 with a non-polynomial damping
    R(x) = diag(1/(1 + x1^2), exp(-x2^2)/2, 0, 0), and n = 3 with the rank-1 damping
    diag(0, 0, 1/4 + 3 tanh(x1 x2)^2), whose local minima oscillate with period 2 and are found
    by few starts (issue 20: an independent 24-start solve beat phverify at N = 20 there, until the
    portfolio drew starts in the box of the ends as that solve does, so that row no longer tests it
    blind); and two written later, before any result was seen: n = 3 with the saturating drag
    R = diag(1/10 + x2^2 / (1 + x2^2), 0, 0), n = 4 with R = diag(0, 0, 0, 1/5 + sin(x1)^2)."""
    from phverify.core.model import PHSystem, TransitionProblem
    a, b, c = sp.symbols("a b c")
    r = (1 + a**2) ** sp.Rational(3, 2)
    three = PHSystem(states=(a, b, c), J=[[0, 1, 0], [-1, 0, 1], [0, -1, 0]],
                     R=[[r, r, 0], [r, r, 0], [0, 0, 0]], Q=sp.diag(1, 2, 1), B=[[1], [0], [0]],
                     R_sqrt=[[(1 + a**2) ** sp.Rational(3, 4), (1 + a**2) ** sp.Rational(3, 4), 0]],
                     name="trust: n = 3, rank-1 damping")
    p1, p2, q1, q2 = sp.symbols("p1 p2 q1 q2")
    four = PHSystem(states=(p1, p2, q1, q2), J=[[0, 0, 1, 0], [0, 0, -1, 1], [-1, 1, 0, 0], [0, -1, 0, 0]],
                    R=sp.diag(1 / (1 + p1**2), sp.exp(-p2**2) / 2, 0, 0), Q=sp.diag(1, 1, 2, 1),
                    B=[[1], [0], [0], [0]], name="trust: n = 4, non-polynomial damping")
    x1, x2, x3 = sp.symbols("x1 x2 x3")
    rugged = PHSystem(states=(x1, x2, x3), J=[[0, 1, 1], [-1, 0, 0], [-1, 0, 0]],
                      R=sp.diag(0, 0, sp.Rational(1, 4) + 3 * sp.tanh(x1 * x2) ** 2), Q=sp.diag(1, 2, 1),
                      B=[[1], [0], [0]], name="trust: n = 3, rank-1 tanh damping (rugged)")
    s1, s2, s3 = sp.symbols("s1 s2 s3")
    drag = PHSystem(states=(s1, s2, s3), J=[[0, 1, 0], [-1, 0, 2], [0, -2, 0]],
                    R=sp.diag(sp.Rational(1, 10) + s2**2 / (1 + s2**2), 0, 0), Q=sp.diag(2, 1, 1), B=[[0], [1], [0]],
                    name="trust: n = 3, saturating drag")
    w1, w2, w3, w4 = sp.symbols("w1 w2 w3 w4")
    far = PHSystem(states=(w1, w2, w3, w4), J=[[0, 1, 0, 0], [-1, 0, 1, 0], [0, -1, 0, 1], [0, 0, -1, 0]],
                   R=sp.diag(0, 0, 0, sp.Rational(1, 5) + sp.sin(w1) ** 2), Q=sp.diag(1, 3, 1, 2),
                   B=[[1], [0], [0], [0]], name="trust: n = 4, sin^2 damping at the far end")
    return [(three, TransitionProblem(x0=(1, 0, 1), xN=(0, 1, -1), u_max=5, horizons=(10, 20, 40, 80))),
            (four, TransitionProblem(x0=(1, 0, 1, 0), xN=(0, 0.5, 0, 1), u_max=5, horizons=(10, 20, 40, 80))),
            (rugged, TransitionProblem(x0=(2, -1, 1), xN=(-1, 1, 0), u_max=10, horizons=(5, 10, 20, 40))),
            (drag, TransitionProblem(x0=(1, -1, 0), xN=(0, 1, 1), u_max=3, horizons=(10, 20, 40))),
            (far, TransitionProblem(x0=(0, 1, -1, 0), xN=(1, 0, 0, -1), u_max=6, horizons=(10, 20, 40)))]


def independent_multistart(model, problem, N: int, starts: int = 24, seed: int = 1) -> float:
    """Baseline: the best of ``starts`` plain IPOPT solves (:func:`plain_ipopt`) from the straight
    line and seeded random states in the box spanned by x0 and xN (margin 1) with random inputs in
    the bound."""
    from phverify.numeric.compile import CompiledModel
    solver, lower, upper = plain_ipopt(CompiledModel(model), problem, N)
    n, m = model.n, model.m
    x0, xN, u_max = np.asarray(problem.x0, float), np.asarray(problem.xN, float), float(problem.u_max)
    rng = np.random.default_rng(seed)
    lo, hi = np.minimum(x0, xN) - 1, np.maximum(x0, xN) + 1
    best = np.inf
    for k in range(starts):
        guess = _straight_line(problem, N, m) if k == 0 else np.concatenate(
            [rng.uniform(lo, hi, (N + 1, n)).ravel(), rng.uniform(-u_max, u_max, (N, m)).ravel()])
        sol = solver(x0=guess, lbx=lower, ubx=upper, lbg=0, ubg=0)
        if solver.stats()["success"]:
            best = min(best, float(sol["f"]))
    return best


def bench_trust() -> None:
    print("== nonlinear optima on systems not tuned on: phverify's best of K starts vs an independent 24-start IPOPT")
    from phverify.run.case import Case
    from phverify.run.options import Options
    from phverify.run.pipeline import analyse_case
    for system, problem in trust_systems():
        case = Case(Path(f"{system.name}.py"), system, problem)
        model = discretize(system, "ddr", 1)
        (result, t) = _timed(lambda: analyse_case(case, Options.build(schemes=("ddr",), checks=("turnpike",),
                                                                       exact_horizons=True)))
        sweep = turnpike.sweep_of(result.finding("ddr", turnpike.NAME))
        if sweep is None:
            print(f"{system.name}: no sweep ({result.finding('ddr', turnpike.NAME).evidence[:120]})")
            continue
        for r in sweep.results:
            theirs, t_ind = _timed(lambda: independent_multistart(model, problem, r.N))
            ours = r.best.cost
            verdict = "matches" if ours <= theirs + 1e-6 * (1 + abs(theirs)) else f"WORSE by {ours - theirs:.3g}"
            print(f"{system.name} N = {r.N:3d}: phverify {ours:.8f} ({len(r.solve.attempts)} starts, best "
                  f"'{r.best.start}'), independent best of 24 {theirs:.8f} ({t_ind:.1f} s): {verdict}")
        print(f"{system.name}: phverify sweep {t:.1f} s")


def bench_interrupt(delays=(2.0, 4.0, 8.0, 16.0)) -> None:
    """Ctrl-C latency: SIGINT to ``phverify check`` of Example 2 with long horizons after each delay;
    the time from the signal to the process's exit (exit code 130 expected)."""
    import signal
    import subprocess
    import sys
    import tempfile
    print("== Ctrl-C latency: SIGINT during a long Example 2 sweep (N = 4000, 8000, 16000)")
    for delay in delays:
        with tempfile.TemporaryDirectory() as tmp:
            process = subprocess.Popen([sys.executable, "-m", "phverify", "check", str(CASES / "paper_example_2.py"),
                                        "--checks", "turnpike", "--horizons", "4000,8000,16000", "--exact-horizons",
                                        "--quiet", "--report-dir", tmp], stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)
            time.sleep(delay)
            sent = time.perf_counter()
            process.send_signal(signal.SIGINT)
            try:
                code = process.wait(timeout=120)
            except subprocess.TimeoutExpired:
                process.kill()
                code = process.wait()
            print(f"SIGINT after {delay:4.1f} s: exit {code} after {time.perf_counter() - sent:5.2f} s")


ROWS: dict[str, Callable[[], None]] = {
    "interrupt": bench_interrupt,
    "trust": bench_trust,
    "mpc": bench_mpc,
    "scale": bench_scale, "reachability": bench_reachability, "constant": bench_constant,
    "linear_qp": lambda: bench_linear_qp((10_000, 100_000)), "chain": lambda: bench_chain(160),
    "sampling": bench_sampling, "example_2": bench_example_2_sweep, "cases": bench_cases, "ocp": bench_ocp}


if __name__ == "__main__":   # python -m phverify.bench [--quick]
    import argparse
    parser = argparse.ArgumentParser()
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--sizes", default="10,20,40")
    raise SystemExit(run_benchmarks(parser.parse_args()))
