"""Figures of the turnpike sweep (matplotlib, PNG), each placed under the finding it supports:

- per scheme, under its turnpike finding: the optimal states, dist(x_k, M) and the
  optimal input at the largest horizon (the paper's Fig. 1 has one such column per
  scheme), and for n = 2 the phase plane with M (the paper's Fig. 2): the trajectory
  coloured by time k, start and end marked, with a zoomed panel on the part near M
  where the trajectory rests (the turnpike segment);
- under the turnpike comparison across schemes: sum_k dist^2 against N for every scheme
  with the bound C of Theorem 15 (sum turnpike).

Every axis is labelled. PNGs are written without metadata that changes between runs
(no timestamp, no software string), so an unchanged case gives byte-identical files.
"""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
from typing import TYPE_CHECKING  # noqa: E402

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from phverify.properties.turnpike import TurnpikeSweep, sweep_of  # noqa: E402
from phverify.report.io import write_atomic  # noqa: E402

if TYPE_CHECKING:
    from phverify.run.pipeline import CaseResult

plt.rcParams.update({"figure.dpi": 100, "font.size": 9, "svg.hashsalt": "phverify"})

# Fixed margins (fractions of the figure) instead of a layout engine: constrained layout re-draws
# every tick label several times and took about half of each figure's time.
_MARGINS = {"solution": dict(left=0.14, right=0.97, bottom=0.08, top=0.95, hspace=0.12),
            "sums": dict(left=0.15, right=0.97, bottom=0.14, top=0.96),
            "phase_plane": dict(left=0.05, right=0.91, bottom=0.12, top=0.93, wspace=0.25)}
_COLORBAR = (0.925, 0.12, 0.012, 0.81)   # [left, bottom, width, height] of the phase plane's colour bar
REST_FRACTION = 0.05  # the turnpike segment: steps closer to M than this fraction of the ends' distance


def _save(fig, path: Path) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    plt.close(fig)
    write_atomic(path, buffer.getvalue())


def _turnpike(result: CaseResult) -> dict[str, TurnpikeSweep]:
    """The turnpike sweep of every scheme that solved one."""
    out = {}
    for scheme, sr in result.schemes.items():
        sweep = next((s for s in map(sweep_of, sr.findings) if s is not None and s.results), None)
        if sweep is not None:
            out[scheme] = sweep
    return out


def draw(result: CaseResult, figure_dir: Path, report_dir: Path) -> dict:
    """Draw the case's figures; returns {(scheme, "turnpike") or "comparison": [(caption, path
    relative to the report), ...]} for :func:`phverify.report.markdown.render`."""
    findings = _turnpike(result)
    placed: dict = {}
    if not findings:
        return placed
    names = list(result.case.system.state_labels)
    inputs = list(result.case.system.input_labels)
    for scheme, f in sorted(findings.items(), key=lambda kv: kv[0] != "midpoint"):
        items = placed.setdefault((scheme, "turnpike"), [])
        bounds = result.case.problem.input_bounds(result.case.system.m) if result.case.problem else None
        items.append(_sweep_panels(scheme, f, names, figure_dir, report_dir, bounds, inputs))
        if len(names) == 2:
            items.append(_phase_plane(scheme, f, names, figure_dir, report_dir))
    placed["comparison"] = [_sums(findings, figure_dir, report_dir)]
    return placed


def _sweep_panels(scheme, f, names, figure_dir, report_dir, bounds=None, inputs=None):
    last = f.results[-1]
    k = np.arange(last.N + 1)
    fig, axes = plt.subplots(3, 1, figsize=(6, 7), sharex=True, gridspec_kw=_MARGINS["solution"])
    for i, name in enumerate(names[:8]):
        axes[0].plot(k, last.best.x[:, i], label=name)
    axes[0].set_title(f"{scheme}: optimal solution, N = {last.N}")
    axes[0].set_ylabel("state x_k")
    axes[0].legend(loc="best", fontsize=7, ncol=2 if len(names) > 4 else 1)
    axes[1].semilogy(k, np.maximum(last.dist, 1e-16))
    decades_axis(axes[1].yaxis)
    axes[1].set_ylabel("dist(x_k, M)")
    for j in range(min(last.best.u.shape[1], 4)):
        axes[2].step(np.arange(last.N), last.best.u[:, j], where="post",
                     label=inputs[j] if inputs else f"u_{j + 1}")
    if bounds is not None and np.all(np.isfinite(bounds)) and len(set(np.asarray(bounds).tolist())) == 1:
        u_max = float(bounds[0])             # the admissible inputs |u_i| <= u_max: drawn when the input gets near
        if np.abs(last.best.u).max(initial=0.0) >= 0.5 * u_max:
            for side in (-1, 1):
                axes[2].axhline(side * u_max, ls=":", color="gray", lw=0.8,
                                label=rf"$|u| \leq {u_max:g}$" if side > 0 else None)
        else:
            axes[2].plot([], [], " ", label=rf"$|u| \leq {u_max:g}$ (beyond the axis)")
        axes[2].legend(fontsize=7)
    axes[2].set_ylabel("input u_k")
    axes[2].set_xlabel("time step k")
    if last.best.u.shape[1] > 1:
        axes[2].legend(fontsize=7)
    caption = (f"{scheme}: optimal states, distance to M and input at the largest horizon N = {last.N} "
               "(one column of the paper's Fig. 1)")
    return caption, write_figure(fig, figure_dir / f"{scheme}_solution.png", report_dir)


def _sums(findings, figure_dir, report_dir):
    fig, ax = plt.subplots(figsize=(5, 3.5), gridspec_kw=_MARGINS["sums"])
    for scheme, f in sorted(findings.items()):
        ax.loglog(f.horizons, np.maximum(f.sum_dist2, 1e-16), "o-", label=scheme)
        if f.C:
            ax.axhline(f.C, ls="--", color="gray", label=f"{scheme}: bound C (Theorem 15)")
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter
    plain_log_axis(ax, [N for f in findings.values() for N in f.horizons])   # ticks at the horizons
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0), numticks=8))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())                # no overlapping minor labels
    ax.set_xlabel("horizon N")
    ax.set_ylabel("sum_k dist^2(x*_k, M)")
    ax.legend(fontsize=7)
    return ("Sum turnpike: sum of squared distances to M against the horizon N, every scheme",
            write_figure(fig, figure_dir / "sum_dist2.png", report_dir))


def plain_log_axis(ax, values) -> None:
    """A log x axis ticked at the given values, labelled as plain numbers (10, 20, 40, not 2x10^1)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator
    ax.xaxis.set_major_locator(FixedLocator(sorted(set(values))))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))


def decades_axis(axis) -> None:
    """A log axis ticked at powers of ten (at most eight), labelled 1e-08 rather than in mathtext, without
    minor ticks: a distance axis spans up to 16 decades, and its 9 minor ticks per decade cost more to draw
    than the rest of the figure. An axis spanning under two decades is ticked at 1, 2 and 5 times them."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullLocator
    lo, hi = sorted(axis.get_view_interval())
    subs = (1.0, 2.0, 5.0) if lo > 0 and np.log10(hi / lo) < 2 else (1.0,)
    axis.set_major_locator(LogLocator(base=10, subs=subs, numticks=8))
    axis.set_minor_locator(NullLocator())
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.0e}"))


def rest_segment(dist: np.ndarray) -> np.ndarray:
    """Indices k of the turnpike segment: the steps whose distance to M is at most
    REST_FRACTION of the larger of dist(x_0, M) and dist(x_N, M) (of the largest
    distance when both ends lie on M); at least the three closest steps."""
    dist = np.asarray(dist, dtype=float)
    scale = max(dist[0], dist[-1]) or dist.max()
    near = np.flatnonzero(dist <= REST_FRACTION * max(scale, 1e-300))
    if len(near) < min(3, len(dist)):
        near = np.sort(np.argsort(dist, kind="stable")[:min(3, len(dist))])
    return near


def _window(points: np.ndarray, margin: float = 0.15, equal: bool = False):
    """Axis limits around the points; ``equal``: the same span on both axes (so that M
    is drawn with its true slope)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-3 * (1 + np.abs(hi)))
    if equal:
        centre, span = (lo + hi) / 2, np.full_like(span, span.max())
        lo, hi = centre - span / 2, centre + span / 2
    return lo - margin * span, hi + margin * span


def _phase_plane(scheme, f, names, figure_dir, report_dir):
    last = f.results[-1]
    X, N, M = last.best.x, last.N, f.manifold
    rest = rest_segment(last.dist)
    k0, k1 = int(rest[0]), int(rest[-1])
    panels = [(_window(X, 0.05), "whole trajectory"),
              (_window(np.vstack([X[0], X[-1], X[rest]]), equal=True), "start, end and M"),
              (_window(X[rest], 0.3, equal=True), f"close-up of the segment near M (k = {k0}..{k1})")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4), gridspec_kw=_MARGINS["phase_plane"])
    for ax, ((lo, hi), title) in zip(axes, panels):
        manifold_curve(ax, M, lo, hi)
        segments = np.stack([X[:-1], X[1:]], axis=1)
        lines = LineCollection(segments, cmap="viridis", norm=plt.Normalize(0, N), linewidths=1.2)
        lines.set_array(np.arange(N, dtype=float))
        ax.add_collection(lines)
        points = ax.scatter(X[:, 0], X[:, 1], c=np.arange(N + 1), cmap="viridis", vmin=0, vmax=N, s=9, zorder=3)
        ax.plot(*X[0], marker="^", ms=9, color="tab:green", mec="k", ls="none", zorder=4, label="start x_0")
        ax.plot(*X[-1], marker="s", ms=8, color="tab:red", mec="k", ls="none", zorder=4, label="end x_N")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.set_title(f"{scheme}, N = {N}: {title}", fontsize=9)
    axes[1].legend(fontsize=7, loc="best")
    fig.colorbar(points, cax=fig.add_axes(_COLORBAR), label="time step k")
    caption = (f"{scheme}: phase plane at N = {N} with M (as in the paper's Fig. 2), coloured by time step k, start "
               f"and end marked; the middle panel shows x_0, x_N and M, the right one the {len(rest)} steps "
               f"(k = {k0}..{k1}) closer to M than {REST_FRACTION:g} times the ends' distance to it: where the "
               "trajectory reaches M, rests and leaves it for x_N")
    return caption, write_figure(fig, figure_dir / f"{scheme}_phase_plane.png", report_dir)


def manifold_curve(ax, M, lo, hi) -> None:
    """M within the window: the zero level of each of its equations e(x) = 0."""
    import sympy as sp
    if getattr(M, "aux", 0):     # an implicit M (Definition 5, general H): zero levels of F(x) on a coarser grid
        _implicit_manifold_curve(ax, M, lo, hi)
        return
    g1 = np.linspace(lo[0], hi[0], 201)
    g2 = np.linspace(lo[1], hi[1], 201)
    G1, G2 = np.meshgrid(g1, g2)
    if M.is_subspace and M.dimension == 0:             # M = {0}: a point, not the axes' zero levels
        ax.plot([0], [0], "k*", ms=10, zorder=5, label=r"$M = \{0\}$")
        return
    if not M.equations:                                 # M = R^n: every state; nothing to draw
        ax.plot([], [], " ", label=r"$M = \mathbb{R}^n$ (every state is on M)")
        return
    for e in M.equations:
        try:
            with np.errstate(all="ignore"):
                Z = np.broadcast_to(np.asarray(sp.lambdify(M.states, e, "numpy")(G1, G2), dtype=float), G1.shape)
        except Exception:   # an equation numpy cannot evaluate: M is named in the legend only
            continue
        if np.nanmin(Z) < 0 < np.nanmax(Z):
            ax.contour(G1, G2, Z, levels=[0.0], colors="k", linewidths=0.9)
    ax.plot([], [], "k-", label="M: " + ", ".join(f"${sp.latex(sp.sympify(e))} = 0$" for e in M.equations))


def _implicit_manifold_curve(ax, M, lo, hi) -> None:
    """F(x) = R(x)^{1/2} grad_bar H|_x^{x^aut(x)} on a 121 x 121 grid (Newton per point), zero levels."""
    from phverify.numeric.compile import batch
    from phverify.numeric.implicit import compile_model
    G1, G2 = np.meshgrid(np.linspace(lo[0], hi[0], 121), np.linspace(lo[1], hi[1], 121))
    F = batch(compile_model(M.model).F, np.column_stack([G1.ravel(), G2.ravel()]))
    for j in range(F.shape[1]):
        Z = F[:, j].reshape(G1.shape)
        if np.nanmin(Z) < 0 < np.nanmax(Z):
            ax.contour(G1, G2, Z, levels=[0.0], colors="k", linewidths=0.9)
    ax.plot([], [], "k-", label=r"M: $R(x)^{1/2}\,\bar\nabla H|_x^{x^{\mathrm{aut}}(x)} = 0$")


def write_figure(fig, path: Path, report_dir: Path) -> str:
    _save(fig, path)
    return str(path.relative_to(report_dir)) if path.is_relative_to(report_dir) else str(path)
