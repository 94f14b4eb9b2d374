"""Figures of the turnpike sweep (matplotlib, PNG): optimal states and dist(x_k, M) at the
largest horizon, the optimal input, sum dist^2 against N for every scheme (the paper's
Fig. 1 side by side for midpoint and DDR), and for n = 2 the phase plane with M (Fig. 2)."""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..analysis import CaseResult  # noqa: E402
from .io import write_atomic  # noqa: E402

plt.rcParams.update({"figure.dpi": 100, "font.size": 9, "svg.hashsalt": "phverify"})


def _save(fig, path: Path) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", metadata={"Software": None})
    plt.close(fig)
    write_atomic(path, buffer.getvalue())


def _turnpike(result: CaseResult):
    out = {}
    for scheme, sr in result.schemes.items():
        f = next((f for f in sr.findings if f.name == "turnpike" and f.artifacts), None)
        if f is not None:
            out[scheme] = f
    return out


def draw(result: CaseResult, figure_dir: Path, report_dir: Path) -> list[tuple[str, str]]:
    """Draw the case's figures; returns (caption, path relative to the report) pairs."""
    findings = _turnpike(result)
    if not findings:
        return []
    names = [str(s) for s in result.case.system.states]
    figures = []
    fig, axes = plt.subplots(2, len(findings), figsize=(5 * len(findings), 5.5), squeeze=False, sharex="col")
    for col, (scheme, f) in enumerate(sorted(findings.items(), key=lambda kv: kv[0] != "midpoint")):
        last = f.artifacts["results"][-1]
        k = np.arange(last.N + 1)
        for i, name in enumerate(names[:8]):
            axes[0, col].plot(k, last.best.x[:, i], label=name)
        axes[0, col].set_title(f"{scheme}: optimal states, N = {last.N}")
        axes[0, col].legend(loc="best", fontsize=7)
        axes[1, col].semilogy(k, np.maximum(last.dist, 1e-16))
        axes[1, col].set_title(f"{scheme}: dist(x_k, M)")
        axes[1, col].set_xlabel("k")
    figures.append(("Optimal states and distance to M at the largest horizon (midpoint left, DDR right, as in the "
                    "paper's Fig. 1)", _write(fig, figure_dir / "states_and_distance.png", report_dir)))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for scheme, f in findings.items():
        ax.loglog(f.details["horizons"], np.maximum(f.details["sum_dist2"], 1e-16), "o-", label=scheme)
        if f.details.get("bound"):
            ax.axhline(f.details["bound"], ls="--", color="gray", label=f"{scheme}: bound C")
    ax.set_xlabel("N")
    ax.set_ylabel("sum_k dist^2(x*_k, M)")
    ax.legend(fontsize=7)
    figures.append(("Sum turnpike: sum of squared distances to M against the horizon",
                    _write(fig, figure_dir / "sum_dist2.png", report_dir)))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for scheme, f in findings.items():
        last = f.artifacts["results"][-1]
        ax.step(np.arange(last.N), last.best.u[:, 0], where="post", label=scheme)
    ax.set_xlabel("k")
    ax.set_ylabel("u_k")
    ax.legend(fontsize=7)
    figures.append(("Optimal input at the largest horizon", _write(fig, figure_dir / "input.png", report_dir)))
    if len(names) == 2:
        figures.append(_phase_plane(findings, names, figure_dir, report_dir))
    return figures


def _phase_plane(findings, names, figure_dir, report_dir):
    fig, ax = plt.subplots(figsize=(5, 4))
    for scheme, f in findings.items():
        last = f.artifacts["results"][-1]
        ax.plot(last.best.x[:, 0], last.best.x[:, 1], ".-", ms=3, lw=0.8, label=f"{scheme}, N = {last.N}")
        M = f.artifacts["manifold"]
        lim = np.abs(last.best.x).max() * 1.1 + 0.5
        grid = np.linspace(-lim, lim, 300)
        G1, G2 = np.meshgrid(grid, grid)
        D = M.distance(np.column_stack([G1.ravel(), G2.ravel()])).reshape(G1.shape) if M.is_subspace else None
        if D is not None:
            ax.contour(G1, G2, D, levels=[1e-9 + lim / 300], colors="k", linewidths=1)
        ax.plot([], [], "k-", label="M: " + ", ".join(e + " = 0" for e in M.equation_strings()))
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.legend(fontsize=7)
    return ("Phase plane: optimal trajectory and the manifold M (as in the paper's Fig. 2)",
            _write(fig, figure_dir / "phase_plane.png", report_dir))


def _write(fig, path: Path, report_dir: Path) -> str:
    _save(fig, path)
    return str(path.relative_to(report_dir)) if path.is_relative_to(report_dir) else str(path)
