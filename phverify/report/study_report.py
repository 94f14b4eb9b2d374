"""The Markdown report and figures of ``phverify study`` (document of :func:`phverify.run.study.run_study`).

- one table, one row per (params, scheme, h, T);
- the manifolds M_h and the strict-dissipativity decision per (params, scheme, h), with the
  counterexample direction and the largest state scale whose zero-dissipation input fits u_max;
- figures: the time-weighted sums h·Σ dist²(x_k, M_h) and h·Σ dist²(x_k, M_0) against T (one line
  per scheme and h), and M_h's angle to M_0 and c/√h against h (one line per scheme);
- a plain-language conclusion per scheme (and params point) saying which claim holds: exact strict
  dissipativity, only bounded sums under the input bound, or neither.
"""
from __future__ import annotations

import math
from fractions import Fraction
from pathlib import Path

from phverify.report.figures import _save, plain_log_axis, plt


def _fmt(v, digits=4) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _point(row) -> str:
    return ", ".join(f"{k} = {v}" for k, v in row["params"].items())


def _groups(rows, grid: bool):
    """Rows grouped by params point (one group without a grid), in the document's order."""
    out: dict = {}
    for r in rows:
        out.setdefault(_point(r) if grid else "", []).append(r)
    return out


def _sum_trend(rows, steps) -> tuple[list, list, list, list]:
    """(growing, steady, zero, undecided) per step, each as 'h (T = a to b)', by the check pipeline's
    rule (:func:`phverify.properties.turnpike.growth_trend`): a verdict needs at least three solved
    times T spanning at least MIN_SPAN (16x), read over the largest ones; 'zero' lists the steps
    whose sums vanish (trajectories on M_h)."""
    from phverify.properties.turnpike import MIN_SPAN, growth_trend
    grows: list[str] = []
    steady: list[str] = []
    zero: list[str] = []
    undecided: list[str] = []
    for s in steps:
        solved = [r for r in rows if r["step"] == s and r["weighted_sum"] is not None]
        if len(solved) < 2:
            continue
        first, last = solved[0], solved[-1]
        label = f"{s} (T = {first['T']} to {last['T']})"
        Ts = [float(Fraction(r["T"])) for r in solved]
        sums = [r["weighted_sum"] for r in solved]
        if all(v <= 0 for v in sums):
            zero.append(label)
            continue
        if len(solved) < 3 or Ts[-1] / Ts[0] < MIN_SPAN:
            undecided.append(f"{label}: {len(solved)} times spanning {Ts[-1] / Ts[0]:g}x")
            continue
        kind = growth_trend(Ts, sums, 1e-12 * (1 + max(abs(v) for v in sums))).kind
        {"growing": grows, "bounded": steady}.get(kind, undecided).append(label)
    return grows, steady, zero, undecided


def conclusion(scheme: str, rows: list) -> str:
    """Which claim holds for ``scheme`` over the steps tried (rows of one scheme and params point)."""
    steps = list(dict.fromkeys(r["step"] for r in rows))
    decided = {r["step"]: r["strict_dissipativity"] for r in rows}
    holds = [s for s in steps if decided[s] in ("proved", "passed")]
    fails = [s for s in steps if decided[s] == "failed"]
    method = rows[0]["strict_dissipativity_detail"].get("method", "")
    exact = all(decided[s] == "proved" for s in holds)
    grows, steady, zero, undecided = _sum_trend(rows, steps)
    parts = []
    if grows:
        parts.append(f"grow with T (the check pipeline's growth rule) at h = {', '.join(grows)}")
    if steady:
        parts.append(f"stay bounded at h = {', '.join(steady)}")
    if zero:
        parts.append(f"are zero (the optimal states lie on M_h) at h = {', '.join(zero)}")
    if undecided:
        parts.append(f"have no verdict at h = {'; '.join(undecided)} (the rule needs three times T spanning "
                     "at least 16x)")
    unsolved = [f"T = {r['T']}, h = {r['step']} ({r['solver_status']})" for r in rows if r["weighted_sum"] is None]
    if parts:
        sums_text = "the time-weighted sums h·Σdist²(x_k, M_h) " + " and ".join(parts)
    else:
        sums_text = "no trend of the time-weighted sums could be read (fewer than two solved times T per step)"
    if unsolved:
        sums_text += f"; without a solution: {', '.join(unsolved)}"
    nonlinear = any((r.get("optimum") or "").startswith("best of") for r in rows)
    optima = " (along best-of-K optima, not proven global)" if nonlinear else ""
    trivial = [s for s in holds if not next(r["c"] for r in rows if r["step"] == s)]
    if holds and not fails and trivial:
        return (f"**{scheme}**: M_h is the whole space at h = {', '.join(trivial)} (dist(x, M_h) = 0 for every x), "
                f"so the inequality holds trivially and says nothing strict ({method}); {sums_text}.")
    if scheme == "exact" and holds and not fails:
        return (f"**{scheme}**: M_h is chosen as ker S_h (the states from which some held input dissipates "
                "nothing), so strict dissipativity with storage H w.r.t. M_h holds by construction; what is "
                f"measured is c > 0 at every step tried ({method}); {sums_text}. Numerical evidence with a "
                "stated tolerance, not a proof.")
    if holds and not fails:
        if not exact:
            kind = "This is numerical evidence with a stated tolerance, not a proof."
        elif nonlinear:
            kind = ("This is strict dissipativity (Definition 2) proved on the region V where c was certified, "
                    "the hypothesis of Theorem 15's sum turnpike there.")
        else:
            kind = "This is exact strict dissipativity (Definition 2), the hypothesis of Theorem 15's sum turnpike."
        return (f"**{scheme}**: strictly dissipative with storage H w.r.t. M_h at every step tried, decided by "
                f"{method}; {sums_text}{optima}. {kind}")
    if fails and not holds:
        tail = (" — where they stay bounded that is only evidence under the input bound (the optimiser does not "
                "use the cheat there), not strict dissipativity" if steady else "")
        return (f"**{scheme}**: not strictly dissipative with storage H w.r.t. M_h at any step tried (decided by "
                f"{method}; the minimising input cancels the dissipation off M_h — Proposition 4 when ran B ⊄ M_h — "
                "and the counterexample is homogeneous, so it scales into any input bound; a state bound is not "
                f"considered); {sums_text}{optima}{tail}.")
    return (f"**{scheme}**: strictly dissipative at h = {', '.join(holds) or '–'}, "
            f"not at h = {', '.join(fails) or '–'} "
            f"(decided by {method}); {sums_text}{optima}.")


def _table(rows, grid: bool) -> list[str]:
    head = (["params"] if grid else []) + ["scheme", "h", "T", "N", "cost", "optimum", "gap", "Σ_h", "Σ_0", "c", "c/√h",
                                           "strict diss.", "angle", "solver"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = ([_point(r)] if grid else []) + [
            r["scheme"], r["step"], r["T"], str(r["N"]), _fmt(r["cost"], 8), _fmt(r.get("optimum")),
            _fmt(r.get("gap"), 3),
            _fmt(r["weighted_sum"]), _fmt(r["weighted_sum_M0"]), _fmt(r["c"]), _fmt(r["c_rate"]),
            r["strict_dissipativity"], _fmt(r["angle_to_M0_deg"], 3), r["solver_status"]]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _manifolds(rows, grid: bool) -> list[str]:
    lines, seen = [], set()
    for r in rows:
        key = (_point(r), r["scheme"], r["step"])
        if key in seen:
            continue
        seen.add(key)
        detail = r["strict_dissipativity_detail"]
        extra = ""
        cex = detail.get("counterexample")
        if cex:
            extra = f"; counterexample direction x = {cex['x']}, u = {cex['u']}"
            fit = r.get("counterexample_fits_up_to")
            if fit is not None and math.isfinite(fit):
                extra += (f" — its input fits the bound u_max only while max|x_i| <= {fit:.4g} (Proposition 4's "
                          "counterexample exists at every h, but a small h needs a large input per unit state)")
                admissible = r.get("counterexample_admissible_at_x0")
                if admissible is not None:
                    extra += ("; at the size of this case's x_0 it is " + ("admissible" if admissible else
                              "not admissible (the input bound blocks it there)"))
        where = f"{_point(r)}: " if grid else ""
        lines.append(f"- {where}{r['scheme']}, h = {r['step']}: M_h = {{{', '.join(r['manifold']) or 'R^n'}}}; "
                     f"{detail.get('evidence', '')}{extra}")
        other = r.get("other_storage")
        if other:
            lines.append(f"  - other quadratic storage functions S = ½xᵀPx (SDP, `{other['status']}`): "
                         f"{other['evidence']}")
    return lines


def render_markdown(document: dict, figures: dict | None = None) -> str:
    study = document["study"]
    rows, grid = study["rows"], bool(study.get("params"))
    lines = [f"# Step-size study: {study['case']}", "",
             "One row per " + ("(params, scheme, h, T)" if grid else "(scheme, h, T)") + ", N = round(T/h). "
             "`Σ_h` = h·Σ_{k<N} dist²(x_k, M_h), `Σ_0` = the same for M_0 = ker R^{1/2}Q (– where M_0 is not one "
             "subspace). `c`: best constant with d(x, u) ≥ c²·dist(x, M_h)² per step (storage H); `c/√h` per unit "
             "time, which is the `c` that `phverify check` reports (there d = h‖F‖² ≥ h c² dist²). "
             "`angle`: largest principal angle between M_h and M_0 (degrees). `optimum`: the convex QP's global "
             "optimum (linear), or the best of K starts of the portfolio (nonlinear) with `gap` = cost − the energy "
             "lower bound H(x_N) − H(x_0) + min_u d(x_0, u) (DDR: h‖F(x_0)‖²).", ""]
    for scheme, why in study.get("schemes_left_out", {}).items():
        lines.append(f"Scheme `{scheme}` left out: it {why}.")
    if study.get("schemes_left_out"):
        lines.append("")
    lines += _table(rows, grid)
    unsolved = [r for r in rows if r["solver_status"] not in ("skipped",) and not r["success"]]
    if unsolved:
        lines += ["", "Rows without a solution (no cost or sums are reported for them):", ""]
        lines += [f"- {r['scheme']}, h = {r['step']}, T = {r['T']} (N = {r['N']}): "
                  f"{r.get('unreachable') or 'the solver ended ' + r['solver_status']}"
                  f"{'; x_N is ' + r['reachability'] if r.get('reachability') else ''}" for r in unsolved]
    lines += ["", "## Manifolds and strict dissipativity", ""] + _manifolds(rows, grid)
    lines += ["", "## Figures", ""]
    for caption, path in (figures or {}).items():
        lines += [f"![{caption}]({path})", "", f"*{caption}*", ""]
    if not figures:
        lines += ["(no figures: run through `phverify study`, which draws them)", ""]
    lines += ["## Conclusions", ""]
    for point, own in _groups(rows, grid).items():
        if grid:
            lines += [f"### {point}", ""]
        for scheme in study["schemes"]:
            mine = [r for r in own if r["scheme"] == scheme and r["strict_dissipativity"] != "skipped"]
            if mine:
                lines += [conclusion(scheme, mine), ""]
    return "\n".join(lines).rstrip() + "\n"


def draw(document: dict, figure_dir: Path, report_dir: Path) -> dict:
    """Draw the study's figures into ``figure_dir``; {caption: path relative to ``report_dir``}."""
    study = document["study"]
    rows, grid = study["rows"], bool(study.get("params"))
    figure_dir.mkdir(parents=True, exist_ok=True)
    out = {}
    for i, (point, own) in enumerate(_groups(rows, grid).items()):
        suffix = f"_{i + 1}" if grid else ""
        path = figure_dir / f"weighted_sums{suffix}.png"
        _draw_sums(own, path, point)
        out[f"time-weighted sums against T{f' ({point})' if grid else ''}"] = path.relative_to(report_dir).as_posix()
    path = figure_dir / "angle_and_c.png"
    _draw_angle_and_c(rows, grid, path)
    out["angle of M_h to M_0 and c/√h against h"] = path.relative_to(report_dir).as_posix()
    return out


def _lines(rows, key_of) -> dict:
    """{label: [(x, y), ...]} for the rows, x and y chosen by ``key_of(row) -> (label, x, y)``."""
    series: dict = {}
    for r in rows:
        label, x, y = key_of(r)
        if y is not None:
            series.setdefault(label, []).append((x, y))
    return series


SCHEME_STYLE = {"ddr": ("-", "o"), "midpoint": ("--", "s"), "exact": (":", "^")}


def _draw_sums(rows, path: Path, point: str) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    steps = list(dict.fromkeys(r["step"] for r in rows))
    colour = {s: plt.cm.viridis(i / max(len(steps) - 1, 1)) for i, s in enumerate(steps)}
    Ts = [float(Fraction(r["T"])) for r in rows]
    for ax, key, title in ((axes[0], "weighted_sum", "h·Σ dist²(x_k, M_h)"),
                           (axes[1], "weighted_sum_M0", "h·Σ dist²(x_k, M_0)")):
        series = _lines(rows, lambda r: ((r["scheme"], r["step"]), float(Fraction(r["T"])), r[key]))
        for (scheme, step), points in series.items():
            xs, ys = zip(*points)
            line, marker = SCHEME_STYLE.get(scheme, ("-", "o"))
            ax.plot(xs, [max(y, 1e-300) for y in ys], linestyle=line, marker=marker, color=colour[step],
                    label=f"{scheme}, h = {step}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        plain_log_axis(ax, Ts)
        ax.set_xlabel("physical time T = N h")
        ax.set_ylabel(title)
        ax.set_title(title + (f" ({point})" if point else ""))
        ax.grid(True, which="both", alpha=0.3)
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.tight_layout()
    _save(fig, path)


def _draw_angle_and_c(rows, grid: bool, path: Path) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    first_T: dict[tuple[str, str], str] = {}
    for r in rows:
        first_T.setdefault((_point(r), r["scheme"]), r["T"])
    once = [r for r in rows if r["T"] == first_T[(_point(r), r["scheme"])]]

    def label(r):
        return r["scheme"] + (f" ({_point(r)})" if grid else "")
    for ax, key, name in ((axes[0], "angle_to_M0_deg", "angle(M_h, M_0) [degrees]"),
                          (axes[1], "c_rate", "c/√h (per unit time)")):
        for lab, points in _lines(once, lambda r: (label(r), float(Fraction(r["step"])), r[key])).items():
            xs, ys = zip(*sorted(points))
            line, marker = SCHEME_STYLE.get(lab.split(" ")[0], ("-", "o"))
            ax.plot(xs, ys, linestyle=line, marker=marker, label=lab)
        ax.set_xscale("log")
        plain_log_axis(ax, [float(Fraction(r["step"])) for r in once])
        ax.set_xlabel("step size h")
        ax.set_ylabel(name)
        ax.grid(True, which="both", alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    _save(fig, path)
