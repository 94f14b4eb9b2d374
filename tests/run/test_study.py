"""phverify study: step parsing, the JSON contract, M_h -> M_0 as h -> 0, the exact scheme's costs
under step halving, and identical results sequentially and with --jobs 2."""
import json

import numpy as np
import pytest
import sympy as sp

from phverify.cli import main
from phverify.core.errors import DeclarationError
from phverify.run.study import horizon, parse_steps, run_study

CASE = "cases/paper_example_1.py"
KEYS = {"scheme", "step", "T", "N", "params", "cost", "weighted_sum", "weighted_sum_M0", "c",
        "strict_dissipativity", "manifold"}


def test_parse_steps_exact():
    assert parse_steps("1, 1/2,0.1") == [("1", 1), ("1/2", sp.Rational(1, 2)), ("0.1", sp.Rational(1, 10))]
    for bad in ("0", "-1", "x", ""):
        with pytest.raises(DeclarationError):
            parse_steps(bad)
    assert horizon("10", sp.Rational(1, 10)) == 100 and horizon("1", sp.Rational(2, 3)) == 2


@pytest.fixture(scope="module")
def study():
    return run_study(CASE, "1,1/2,1/10,1/100", "10,20,40")["study"]


@pytest.mark.slow
def test_rows_and_contract(study):
    rows = study["rows"]
    assert len(rows) == 3 * 4 * 3
    assert all(KEYS <= set(r) for r in rows)
    assert all(r["success"] for r in rows)
    assert {r["step"] for r in rows} == {"1", "1/2", "1/10", "1/100"}
    status = {r["scheme"]: set() for r in rows}
    for r in rows:
        status[r["scheme"]].add(r["strict_dissipativity"])
    assert status == {"ddr": {"proved"}, "midpoint": {"failed"}, "exact": {"passed"}}   # never "proved" for exact
    one = [r for r in rows if r["scheme"] == "ddr" and r["step"] == "1"][0]
    assert one["manifold"] == ["p1 - p2 + q = 0"]                                         # the paper's M at h = 1
    assert one["strict_dissipativity_detail"]["c2"] == "12/25"


def test_manifold_tends_to_M0(study):
    """Example 1: M_h = {h^-1 (p1 - p2) + q = 0} for DDR and midpoint tends to M_0 = {p1 = p2}; the exact
    scheme's M_h is M_0 at every h."""
    for scheme in ("ddr", "midpoint"):
        angles = [next(r["angle_to_M0_deg"] for r in study["rows"] if r["scheme"] == scheme and r["step"] == s)
                  for s in ("1", "1/2", "1/10", "1/100")]
        assert all(a > b for a, b in zip(angles, angles[1:])) and angles[-1] < 0.5
        # hand-derived: angle between normals (1,-1,h) and (1,-1,0) is atan(h / sqrt 2)
        for a, h in zip(angles, (1, 0.5, 0.1, 0.01)):
            assert a == pytest.approx(np.degrees(np.arctan(h / np.sqrt(2))), rel=1e-9)
    assert all(r["angle_to_M0_deg"] < 1e-8 for r in study["rows"] if r["scheme"] == "exact")


def test_exact_costs_do_not_increase_when_the_step_is_halved(study):
    """Inputs held on [kh, (k+1)h] are also held on the halves, so the exact scheme's optimal cost at
    h/2 is at most that at h (same T)."""
    for T in ("10", "20", "40"):
        costs = {r["step"]: r["cost"] for r in study["rows"] if r["scheme"] == "exact" and r["T"] == T}
        assert costs["1/2"] <= costs["1"] * (1 + 1e-9)
        assert costs["1/100"] <= costs["1/10"] * (1 + 1e-9)   # 1/100 refines 1/10


@pytest.mark.slow
def test_sequential_equals_jobs_2(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    args = [CASE, "--steps", "1,1/2,1/10,1/100", "--times", "10,20"]
    assert main(["study", *args, "--json", str(a), "--report-dir", str(tmp_path / "ra")]) == 0
    assert main(["study", *args, "--json", str(b), "--report-dir", str(tmp_path / "rb"), "--jobs", "2"]) == 0
    assert a.read_text() == b.read_text()
    assert (tmp_path / "ra" / "paper_example_1_study.md").read_text() == \
        (tmp_path / "rb" / "paper_example_1_study.md").read_text()
    doc = json.loads(a.read_text())
    assert doc["study"]["case"] == "paper_example_1" and len(doc["study"]["rows"]) == 3 * 4 * 2
    text = (tmp_path / "ra" / "paper_example_1_study.md").read_text()
    assert "**midpoint**: not strictly dissipative" in text and "**ddr**: strictly dissipative" in text


def test_scheme_subset_and_bad_scheme(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["study", CASE, "--steps", "1", "--times", "10", "--schemes", "exact",
                 "--json", str(out), "--report-dir", str(tmp_path)]) == 0
    assert {r["scheme"] for r in json.loads(out.read_text())["study"]["rows"]} == {"exact"}
    assert main(["study", CASE, "--steps", "1", "--schemes", "euler", "--report-dir", str(tmp_path)]) == 2
    assert main(["study", CASE, "--steps", "1/0", "--report-dir", str(tmp_path)]) == 2


@pytest.mark.slow
def test_nonlinear_case_runs_the_ddr_only(tmp_path, capsys):
    """Example 2 (nonlinear R(x)): the DDR rows come from the check pipeline, their costs are the best of
    K starts with a gap to the energy lower bound; naming the midpoint scheme for it is refused."""
    out = tmp_path / "s.json"
    assert main(["study", "cases/paper_example_2.py", "--steps", "1,1/10", "--times", "5,10", "--json", str(out),
                 "--report-dir", str(tmp_path)]) == 0
    study = json.loads(out.read_text())["study"]
    assert study["schemes"] == ["ddr"] and set(study["schemes_left_out"]) == {"midpoint", "exact"}
    rows = study["rows"]
    assert len(rows) == 4 and all(r["success"] for r in rows)
    assert all(r["optimum"].startswith("best of ") and r["gap"] >= -1e-9 for r in rows)
    assert {r["manifold"][0] for r in rows} == {"2*x1 + x2 = 0", "20*x1 + x2 = 0"}
    assert main(["study", "cases/paper_example_2.py", "--steps", "1", "--schemes", "midpoint",
                 "--report-dir", str(tmp_path)]) == 2
    assert "use --schemes ddr" in capsys.readouterr().err


@pytest.mark.parametrize("h", [1, sp.Rational(1, 2), sp.Rational(1, 10), sp.Rational(1, 100), sp.Rational(1, 1000)])
def test_example_2_manifold_is_2x1_plus_h_x2(h):
    """Example 2's DDR at step h: J_- = [[1 + h r(x), -h/2], [h, 1]] (r = R_11), so the first row of
    R^{1/2} Q J_-^{-1} is proportional to (1, h/2): M_h = {2 x1 + h x2 = 0} (hand-derived), which tends
    to M_0 = ker R^{1/2} Q = {x1 = 0}; the angle between the normals (2, h) and (1, 0) is atan(h / 2)."""
    from phverify import discretize, load_case
    from phverify.numeric.geometry import derive_manifold
    M = derive_manifold(discretize(load_case("cases/paper_example_2.py").system, "ddr", h))
    normal = M.normal
    assert normal.shape == (1, 2) and normal[0, 0] * h == 2 * normal[0, 1]
    from phverify.run.study import _angle_deg, _m0, _orthonormal_normal
    N0, _ = _m0(load_case("cases/paper_example_2.py").system)
    angle = _angle_deg(_orthonormal_normal(normal, 2), N0)
    assert angle == pytest.approx(np.degrees(np.arctan(float(h) / 2)), rel=1e-9)


@pytest.mark.slow
def test_param_grid_crossed_with_steps(tmp_path):
    """--param L=1/2,2 on the RLC circuit: 2 param points x 2 steps x 3 schemes units; each row carries
    its params, and a row at L = 2 equals a plain study of a copy of the case declared with L = 2."""
    out = tmp_path / "grid.json"
    assert main(["study", "cases/rlc_circuit.py", "--steps", "1,1/2", "--times", "10", "--param", "L=1/2,2",
                 "--json", str(out), "--report-dir", str(tmp_path)]) == 0
    rows = json.loads(out.read_text())["study"]["rows"]
    assert len(rows) == 2 * 2 * 3
    assert {r["params"]["L"] for r in rows} == {"1/2", "2"}
    source = open("cases/rlc_circuit.py").read()
    assert "L: 0.5" in source
    copy = tmp_path / "rlc_L2.py"
    copy.write_text(source.replace("L: 0.5", "L: 2"))
    plain = run_study(str(copy), "1,1/2", "10")["study"]["rows"]
    at_2 = [r for r in rows if r["params"]["L"] == "2"]
    assert [(r["scheme"], r["step"], r["cost"], r["c"]) for r in at_2] == \
        [(r["scheme"], r["step"], r["cost"], r["c"]) for r in plain]
    assert len({r["cost"] for r in rows if r["scheme"] == "ddr" and r["step"] == "1"}) == 2   # L matters


def test_param_errors(tmp_path, capsys):
    for bad, words in ((["--param", "zz=1"], "declares no param zz"), (["--param", "L"], "NAME=V1,V2"),
                       (["--param", "L=x"], "is not a number"), (["--param", "L=1", "--param", "L=2"], "twice")):
        assert main(["study", "cases/rlc_circuit.py", "--steps", "1", *bad, "--report-dir", str(tmp_path)]) == 2
        assert words in capsys.readouterr().err
    assert not list(tmp_path.glob("*.md"))                       # refused before any report is written


def test_dask_local_cluster_gives_identical_rows(tmp_path):
    """The same four-step study of Example 1 on a dask.distributed LocalCluster started here (skipped
    when the optional extra phverify[dask] is not installed)."""
    distributed = pytest.importorskip("distributed")
    from phverify.run.executor import ExecutorSpec
    sequential = run_study(CASE, "1,1/2,1/10,1/100", "10,20")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        on_dask = run_study(CASE, "1,1/2,1/10,1/100", "10,20", executor=ExecutorSpec(dask=cluster.scheduler_address))
    assert json.dumps(on_dask, sort_keys=True) == json.dumps(sequential, sort_keys=True)


def test_dask_unreachable_or_missing_is_refused(tmp_path, capsys):
    from phverify.core.errors import UnsupportedError
    from phverify.run.executor import ExecutorSpec
    with pytest.raises(UnsupportedError, match="Dask scheduler|phverify\\[dask\\]"):
        run_study(CASE, "1", "10", executor=ExecutorSpec(dask="tcp://127.0.0.1:9", connect_timeout=0.5))
    with pytest.raises(SystemExit) as stop:                          # argparse: the flags exclude each other
        main(["study", CASE, "--steps", "1", "--jobs", "2", "--dask", "tcp://127.0.0.1:9"])
    assert stop.value.code == 2
    assert "not allowed with" in capsys.readouterr().err


def test_progress_bar_counts_units():
    import io

    from phverify.run.executor import ExecutorSpec, Progress, run_units
    stream = io.StringIO()
    bar = Progress(3, "units", stream=stream, enabled=True)
    for _ in range(3):
        bar.step()
    text = stream.getvalue()
    assert "1/3" in text and "3/3" in text and text.endswith("\n") and "#" * 24 in text
    assert run_units(pow, [(2, 3), (3, 2)], ExecutorSpec(jobs=2), progress=False) == [8, 9]
    with pytest.raises(DeclarationError):
        ExecutorSpec(jobs=0)


def test_check_on_dask_equals_sequential(tmp_path):
    """`phverify check --dask ADDRESS` on a LocalCluster: the same JSON (outside `run`) as sequential."""
    distributed = pytest.importorskip("distributed")
    runs = {}
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        for name, flags in (("seq", []), ("dask", ["--dask", cluster.scheduler_address])):
            out = tmp_path / name
            assert main(["check", CASE, "--quiet", "--report-dir", str(out), "--json", str(out / "r.json"),
                         *flags]) == 0
            doc = json.loads((out / "r.json").read_text())
            doc.pop("run", None)
            for case in doc["cases"]:
                case.pop("run")
            runs[name] = doc
    assert runs["seq"] == runs["dask"]


def test_midpoint_counterexample_needs_2_over_h_per_unit_state(study):
    """Example 1, midpoint: zero dissipation needs p1 = p2 at the midpoint xbar = (x + x+)/2, and
    2 (xbar - x) = h (J - R) xbar + h B u. From x = (1, 0, 0): the q row gives q_bar = 0, the p2 row
    p2_bar = 0, so xbar = 0 and the p1 row gives -2 = h u: u = -2/h (hand-derived). With u_max = 50 it
    fits while max|x_i| <= 25 h, and
    at the size of x_0 = (1, 1, 1) it is admissible iff 2/h <= 50, i.e. at h = 1, 1/2, 1/10, not at 1/100."""
    first = {r["step"]: r for r in study["rows"] if r["scheme"] == "midpoint"}
    for label, h in (("1", 1), ("1/2", 0.5), ("1/10", 0.1), ("1/100", 0.01)):
        r = first[label]
        assert r["strict_dissipativity_detail"]["counterexample"]["u"] == [str(sp.Rational(-2) / sp.Rational(label))]
        assert r["counterexample_fits_up_to"] == pytest.approx(25 * h)
        assert r["counterexample_admissible_at_x0"] is (h >= 1 / 25)


def test_every_param_point_is_validated_before_any_work(tmp_path, capsys):
    """A study reports nothing for a system `phverify check` would refuse: --param L=-1 makes Q indefinite
    (Q = diag(1/L, 1/C)), L=0 makes it undefined; both exit 2 with one line and write no report."""
    for value, words in (("-1", "positive definite"), ("0", "undefined")):
        out = tmp_path / value
        assert main(["study", "cases/rlc_circuit.py", "--steps", "1", "--times", "10", "--param", f"L=1/2,{value}",
                     "--report-dir", str(out)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and words in err and "internal error" not in err
        assert not out.exists()


@pytest.mark.slow
def test_nonlinear_c_is_converted_to_the_study_convention():
    """The check pipeline's c is per unit time (slack h (||F||^2 - c^2 dist^2)); the study's c satisfies
    d >= c^2 dist^2, so study c = c_check sqrt(h) and c_rate = c_check (Example 2 at h = 1/2, and the
    linear RLC circuit, whose study c comes from the exact decision, at h = 1/2)."""
    from phverify.run.case import load_case
    from phverify.run.options import Options
    from phverify.run.pipeline import analyse_case
    for path, h in (("cases/paper_example_2.py", "1/2"), ("cases/rlc_circuit.py", "1/2")):
        result = analyse_case(load_case(path), Options.build(schemes=("ddr",), step=sp.Rational(h),
                                                      checks=("structure", "energy", "manifold", "dissipativity")))
        c_check = result.finding("ddr", "strict_dissipativity").details["c"]
        row = run_study(path, h, "5", schemes=("ddr",))["study"]["rows"][0]
        assert row["c_rate"] == pytest.approx(c_check, rel=1e-6)
        assert row["c"] == pytest.approx(c_check * np.sqrt(0.5), rel=1e-6)


def test_times_and_steps_are_sorted_and_deduplicated():
    a = run_study(CASE, "1/2,1", "40,10", schemes=("midpoint",))["study"]
    b = run_study(CASE, "1,1/2,1", "10,40,10", schemes=("midpoint",))["study"]
    assert a["rows"] == b["rows"] and a["times"] == ["10", "40"] and a["steps"] == ["1", "1/2"]


@pytest.mark.slow
def test_unsolved_rows_carry_no_numbers(tmp_path):
    """msd_chain_5 at h = 1, T = 10: x_N is unreachable in 10 steps under |u| <= 20 (an LP decides);
    such a row has no cost or sums and is named in the report, and the study still exits 0."""
    out = tmp_path / "s.json"
    assert main(["study", "cases/msd_chain_5.py", "--steps", "1", "--times", "10,20", "--schemes", "ddr",
                 "--json", str(out), "--report-dir", str(tmp_path)]) == 0
    rows = json.loads(out.read_text())["study"]["rows"]
    short = next(r for r in rows if r["T"] == "10")
    assert short["solver_status"] == "unreachable" and short["cost"] is None and short["weighted_sum"] is None
    assert "cannot be reached" in (tmp_path / "msd_chain_5_study.md").read_text()


def test_dask_scheduler_without_workers_is_refused():
    distributed = pytest.importorskip("distributed")
    from phverify.core.errors import UnsupportedError
    from phverify.run.executor import ExecutorSpec
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(UnsupportedError, match="no workers"):
            run_study(CASE, "1", "10", executor=ExecutorSpec(dask=cluster.scheduler_address, connect_timeout=1))


@pytest.mark.slow
def test_a_linear_case_beyond_the_dense_size_takes_the_pipeline_route(monkeypatch, capsys):
    """Beyond EXACT_DENSE_MAX states (forced here: 4 < n = 10 of msd_chain_5) the DDR and midpoint rows come
    from the check pipeline's sparse step route and the dense zero-order-hold scheme is left out (naming it
    is refused). Against the dense route's rows (the exact Schur-complement decision, the dense QP): the
    same costs and sums, the same strict-dissipativity decision, the same c."""
    import phverify.core.discrete as discrete
    case, schemes = "cases/msd_chain_5.py", ("ddr", "midpoint")
    dense = run_study(case, "1", "10,20", schemes=schemes)["study"]
    monkeypatch.setattr(discrete, "EXACT_DENSE_MAX", 4)
    large = run_study(case, "1", "10,20")["study"]
    assert large["schemes"] == list(schemes) and set(large["schemes_left_out"]) == {"exact"}
    assert len(large["rows"]) == len(dense["rows"]) == 4 and sum(r["success"] for r in large["rows"]) == 2
    for a, b in zip(dense["rows"], large["rows"]):
        assert (a["scheme"], a["N"], a["success"]) == (b["scheme"], b["N"], b["success"])
        if not a["success"]:            # N = 10: N m < n, certified unreachable on both routes
            assert a["solver_status"] == b["solver_status"] == "unreachable" and b["cost"] is None
            continue
        assert b["optimum"] == "global (convex QP)"
        assert b["cost"] == pytest.approx(a["cost"], rel=1e-8, abs=1e-10)
        assert b["weighted_sum"] == pytest.approx(a["weighted_sum"], rel=1e-6, abs=1e-9)
        assert b["strict_dissipativity"] == a["strict_dissipativity"]
        assert (a["c"] is None) == (b["c"] is None)
        if a["c"] is not None:
            assert b["c"] == pytest.approx(a["c"], rel=1e-6)
    assert main(["study", case, "--steps", "1", "--schemes", "exact"]) == 2
    assert "use --schemes ddr,midpoint" in capsys.readouterr().err


def _blas_threads() -> list:
    from threadpoolctl import threadpool_info
    return sorted({pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"})


def test_every_unit_runs_with_one_blas_thread_whatever_runs_it():
    """A threaded BLAS sums large products in another order, so units (a 1000-state study's angles)
    would differ in the last digits between executors: each runs with one BLAS thread, sequentially and
    in local processes alike, and the caller's own setting is restored afterwards."""
    from phverify.run.executor import ExecutorSpec, run_units
    before = _blas_threads()
    assert before, "numpy's BLAS is loaded (np is imported above), so threadpoolctl must see it"
    for spec in (ExecutorSpec(), ExecutorSpec(jobs=2)):
        assert run_units(_blas_threads, [(), ()], spec) == [[1], [1]]
    assert _blas_threads() == before
