"""Figures of the closed-loop MPC check (matplotlib, PNG), placed under the MPC comparison:

- dist(x_k, M) against the closed-loop time k, one line per horizon N, one panel per scheme
  (log axis);
- the excess e(N) = J_cl - V_K against N, one line per scheme;
- for n = 2, the closed-loop phase plane of the largest horizon per scheme, with M and the
  open-loop optimum of the same K steps beside it.

Written without metadata that changes between runs, as the turnpike's figures are.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from phverify.properties.closed_loop import ClosedLoopStudy
from phverify.report.figures import decades_axis, manifold_curve, plain_log_axis, plt, write_figure

if TYPE_CHECKING:
    from phverify.run.pipeline import CaseResult


def studies(result: CaseResult) -> dict[str, ClosedLoopStudy]:
    """The closed-loop study of every scheme that ran one."""
    out = {}
    for scheme, sr in result.schemes.items():
        for f in sr.findings:
            if isinstance(f.payload, ClosedLoopStudy) and f.payload.runs:
                out[scheme] = f.payload
    return out


def draw(result: CaseResult, figure_dir: Path, report_dir: Path) -> list[tuple[str, str]]:
    """The MPC figures as (caption, path relative to the report)."""
    found = studies(result)
    if not found:
        return []
    items = [_distances(found, figure_dir, report_dir), _excess(found, figure_dir, report_dir)]
    if result.case.system.n == 2:
        items.append(_phase_plane(found, list(result.case.system.state_labels), figure_dir, report_dir))
    return items


def _distances(found, figure_dir, report_dir):
    fig, axes = plt.subplots(1, len(found), figsize=(4.2 * len(found), 3.4), squeeze=False, sharey=True)
    for ax, (scheme, study) in zip(axes[0], found.items()):
        for r in study.runs:
            ax.semilogy(np.arange(len(r.dist)), np.maximum(r.dist, 1e-16), label=f"N = {r.N}")
        decades_axis(ax.yaxis)
        ax.set_title(f"{scheme}: closed loop, terminal {study.mpc.terminal}")
        ax.set_xlabel("closed-loop time k")
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("dist(x_k, M)")
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.15, top=0.9, wspace=0.1)
    return ("MPC: distance of the closed-loop state to M against k, one line per horizon N",
            write_figure(fig, figure_dir / "mpc_dist.png", report_dir))


def _excess(found, figure_dir, report_dir):
    fig, ax = plt.subplots(figsize=(5, 3.5))
    horizons = []
    for scheme, study in found.items():
        pairs = [(r.N, r.excess) for r in study.runs if r.excess is not None]
        if pairs:
            horizons += [N for N, _ in pairs]
            ax.loglog([N for N, _ in pairs], [max(e, 1e-16) for _, e in pairs], "o-", label=scheme)
    if horizons:
        plain_log_axis(ax, horizons)
    ax.set_xlabel("horizon N")
    ax.set_ylabel("excess e(N) = J_cl - V_K")
    ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.16, right=0.96, bottom=0.14, top=0.95)
    return ("MPC: excess of the closed-loop cost over the open-loop optimum of the same K steps, against N",
            write_figure(fig, figure_dir / "mpc_excess.png", report_dir))


def _phase_plane(found, names, figure_dir, report_dir):
    fig, axes = plt.subplots(1, len(found), figsize=(4.2 * len(found), 3.8), squeeze=False)
    for ax, (scheme, study) in zip(axes[0], found.items()):
        r = study.runs[-1]
        ax.plot(r.run.x[:, 0], r.run.x[:, 1], ".-", ms=3, label=f"closed loop, N = {r.N}")
        points = [r.run.x]
        if r.open_loop_x is not None:
            ax.plot(r.open_loop_x[:, 0], r.open_loop_x[:, 1], "--", lw=0.9,
                    label=f"open-loop optimum, K = {r.run.steps}")
            points.append(r.open_loop_x)
        ax.plot(r.run.x[0, 0], r.run.x[0, 1], "ko", ms=4, label="x_0")
        lo, hi = np.vstack(points).min(axis=0), np.vstack(points).max(axis=0)
        pad = 0.1 * np.maximum(hi - lo, 1e-3)
        lo, hi = lo - pad, hi + pad
        if study.manifold is not None:
            manifold_curve(ax, study.manifold, lo, hi)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.set_title(f"{scheme}: phase plane")
        ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.13, top=0.9, wspace=0.3)
    return ("MPC: the closed loop of the largest horizon in the phase plane, per scheme",
            write_figure(fig, figure_dir / "mpc_phase_plane.png", report_dir))
