"""Figures of a scenario's runs, as the paper shows them (Sec. 4, Figs. 3-16), written as PNG.

Every ``plot_*`` function draws one figure from result columns (``runs`` maps controller name ->
columns, as returned by ``closed_loop.simulate`` or ``results.read_csv``), writes it atomically
(a temporary file in the target directory, then ``os.replace``) and returns its path.

Figures are drawn on the Agg canvas directly (``matplotlib.figure.Figure``), not via pyplot: no
global backend switch, no figure registry, so plotting is safe in any host process. Long series
are decimated for drawing with a min/max envelope (peaks survive; metrics never use this).
"""

from __future__ import annotations

import math
import os
import secrets
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from . import metrics as M
from .figure_names import (CAPTIONS, FIGURE_GROUPS, FIGURES, FREE_ROLL_FIGURES,  # noqa: F401 (re-exported)
                           has_free_roll, scenario_stems)

Columns = Mapping[str, np.ndarray]
Runs = Mapping[str, Columns]
PathLike = Union[str, Path]

#: Consistent colour and label per controller across all figures.
CONTROLLER_STYLE: Dict[str, Tuple[str, str]] = {
    "proposed": ("#d62728", "Proposed"),
    "comparison1": ("#1f77b4", "Comparison 1"),
    "comparison2": ("#2ca02c", "Comparison 2"),
}
FIGSIZE = (10.0, 6.0)
DPI = 120
#: Points per drawn line at most (the figure is ~1200 px wide).
MAX_POINTS = 4000
#: Height of an axes title (axes fraction, plus matplotlib's pad): given, so that matplotlib
#: does not measure every tick label to place it (a tenth of a figure's drawing time); where no
#: tick labels sit above an axes this is where it would place it. The 3-D axes keep the
#: automatic place.
TITLE_Y = 1.0
#: Length (s) of the zoom windows on the transients (start and each setpoint change).
ZOOM_SECONDS = 30.0


# --------------------------------------------------------------------------- helpers

def style(controller: str) -> Tuple[str, str]:
    """(colour, label) of a controller; unknown names get a neutral grey and their own name."""
    return CONTROLLER_STYLE.get(controller, ("#555555", controller))


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> Tuple[np.ndarray, np.ndarray]:
    """At most ~max_points samples of (t, y) keeping each bin's min and max (and both ends)."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = t.size
    if n <= max_points or max_points < 4:
        return t, y
    bins = max_points // 2
    size = int(math.ceil(n / bins))
    padded = np.concatenate([y, np.full(bins * size - n, y[-1])]).reshape(bins, size)
    base = np.arange(bins) * size
    idx = np.concatenate([base + np.argmin(padded, axis=1), base + np.argmax(padded, axis=1), [0, n - 1]])
    idx = np.unique(np.clip(idx, 0, n - 1))
    return t[idx], y[idx]


def _figure(figsize: Tuple[float, float] = FIGSIZE) -> Figure:
    fig = Figure(figsize=figsize, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: PathLike) -> Path:
    """Write ``fig`` as PNG atomically (temporary file beside ``path``, then os.replace).

    The rendered RGB image is stored with a 256-colour palette: line plots use few colours, so
    this is visually lossless (mean channel error ~1/255, on anti-aliased edges only) and makes
    the files about three times smaller than RGBA. The fast-octree palette and zlib's default
    effort (no ``optimize``) take ~15 ms per figure; median cut plus ``optimize`` took ~100 ms
    for a 10 % smaller file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    image = Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB").quantize(
        colors=256, method=Image.Quantize.FASTOCTREE)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        image.save(tmp, format="PNG")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _figure_legend(fig: Figure, ax, ncol: int) -> None:
    """One legend for a multi-panel figure, under the title (it hides no data)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=ncol, fontsize=9, frameon=False,
               bbox_to_anchor=(0.5, 0.96))


def _margins(fig: Figure, top: float, left: float = 0.95, right: float = 0.32, bottom: float = 0.6,
             wspace: float = 0.2, hspace: float = 0.2) -> None:
    """Fixed margins (inches; ``wspace``/``hspace`` as fractions of an axes) for ``fig``.

    They were taken from ``fig.tight_layout`` on both scenarios' figures, with a little slack:
    the labels of these figures hardly change width, and tight_layout measured every tick label
    of every figure anew (about half of a figure's drawing time).
    """
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1.0 - right / w, bottom=bottom / h, top=1.0 - top / h,
                        wspace=wspace, hspace=hspace)


def _setpoint_changes(runs: Runs) -> List[float]:
    for cols in runs.values():
        if "runner.theta_d" in cols:
            return M.setpoint_changes(cols)
    return []


def _mark_changes(ax, changes: Sequence[float]) -> None:
    for tc in changes:
        ax.axvline(tc, color="0.5", lw=0.8, ls=":", zorder=0)


def _line(ax, cols: Columns, y: np.ndarray, controller: str) -> None:
    colour, label = style(controller)
    t, yd = decimate(cols["time"], y)
    ax.plot(t, yd, color=colour, label=label, lw=1.1)


def _title(scenario: str, what: str) -> str:
    return f"{scenario}: {what}" if scenario else what


def _time_axis(ax, cols: Columns) -> None:
    t = np.asarray(cols["time"])
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.grid(True, alpha=0.3)


# --------------------------------------------------------------------------- figures

def _time_panels(runs: Runs, figsize: Tuple[float, float], ylabels: Sequence[str],
                 series: Callable[[int, str, Columns], np.ndarray],
                 extra: Optional[Callable[[int, Any], None]] = None, legend_columns: int = 3) -> Tuple[Figure, Any]:
    """A figure of panels stacked over a shared time axis, one per ``ylabels`` entry: in panel i
    every controller's ``series(i, controller, columns)``, then ``extra(i, ax)`` if given, the
    setpoint changes and the time axis; the legend of the first panel above them all."""
    fig = _figure(figsize)
    axes = fig.subplots(len(ylabels), 1, sharex=True)
    changes = _setpoint_changes(runs)
    first = next(iter(runs.values()))
    for i, (ax, ylabel) in enumerate(zip(axes, ylabels)):
        for ctrl, cols in runs.items():
            _line(ax, cols, series(i, ctrl, cols), ctrl)
        if extra is not None:
            extra(i, ax)
        ax.set_ylabel(ylabel)
        _mark_changes(ax, changes)
        _time_axis(ax, first)
    axes[-1].set_xlabel("time (s)")
    _figure_legend(fig, axes[0], legend_columns)
    return fig, axes


def plot_attitude_error_components(runs: Runs, path: PathLike, scenario: str = "") -> Path:
    """Fig. 3/10: components of e = vee(log(R_d^T R)) vs time, one panel each, all controllers."""
    errors = {ctrl: M.attitude_error_vector(cols) for ctrl, cols in runs.items()}
    fig, _ = _time_panels(runs, (10.0, 7.0), [f"$e_{comp}$ (rad)" for comp in "xyz"],
                          lambda i, ctrl, cols: errors[ctrl][:, i])
    fig.suptitle(_title(scenario, r"attitude error components $e = \mathrm{vee}(\log(R_d^\top R))$"))
    _margins(fig, top=0.92, hspace=0.13)
    return save_png(fig, path)


def plot_error_norm(runs: Runs, path: PathLike, scenario: str = "") -> Path:
    """|e| vs time on a log scale, all controllers (shows the residual error of each)."""
    fig = _figure()
    ax = fig.subplots()
    for ctrl, cols in runs.items():
        _line(ax, cols, np.maximum(M.attitude_error(cols), 1e-6), ctrl)
    ax.set_yscale("log")
    _mark_changes(ax, _setpoint_changes(runs))
    _time_axis(ax, next(iter(runs.values())))
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$|e|$ (rad, log scale)")
    ax.legend(loc="upper right", ncol=3, fontsize=9)
    ax.set_title(_title(scenario, "attitude error norm"), y=TITLE_Y)
    _margins(fig, top=0.4)
    return save_png(fig, path)


def plot_pointing_error(runs: Runs, path: PathLike, scenario: str = "") -> Path:
    """Angle between the body x-axis and its desired direction vs time (deg, log scale)."""
    fig = _figure()
    ax = fig.subplots()
    for ctrl, cols in runs.items():
        _line(ax, cols, np.maximum(np.degrees(M.pointing_error(cols)), 1e-4), ctrl)
    ax.set_yscale("log")
    _mark_changes(ax, _setpoint_changes(runs))
    _time_axis(ax, next(iter(runs.values())))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("pointing error (deg, log scale)")
    ax.legend(loc="upper right", ncol=3, fontsize=9)
    ax.set_title(_title(scenario, r"pointing error $\angle(R e_1, R_d e_1)$"), y=TITLE_Y)
    _margins(fig, top=0.4)
    return save_png(fig, path)


def plot_torques(runs: Runs, path: PathLike, limit: float, scenario: str = "",
                 zoom: float = ZOOM_SECONDS) -> Path:
    """Fig. 4/11: applied torques tau_y, tau_z with the +-limit, whole run plus zooms.

    Columns: the whole run, then the first ``zoom`` seconds and ``zoom`` seconds after each
    setpoint change (where the paper discusses saturation).
    """
    first = next(iter(runs.values()))
    t = np.asarray(first["time"])
    t0, t1 = float(t[0]), float(t[-1])
    windows = [(t0, t1), (t0, min(t0 + zoom, t1))]
    for tc in _setpoint_changes(runs):
        windows.append((max(tc - 0.1 * zoom, t0), min(tc + zoom, t1)))
    ncol = len(windows)
    fig = _figure((10.0 if ncol <= 2 else 12.0, 6.5))
    widths = [2.0] + [1.0] * (ncol - 1)
    axes = fig.subplots(2, ncol, sharey="row", squeeze=False, gridspec_kw={"width_ratios": widths})
    for row, axis in enumerate("yz"):
        for col, (a, b) in enumerate(windows):
            ax = axes[row, col]
            for ctrl, cols in runs.items():
                tt = np.asarray(cols["time"])
                sel = (tt >= a) & (tt <= b)
                colour, label = style(ctrl)
                td, yd = decimate(tt[sel], np.asarray(cols[f"runner.tau_{axis}_applied"])[sel])
                ax.step(td, yd, where="post", color=colour, label=label, lw=1.0)
            for s in (limit, -limit):
                ax.axhline(s, color="k", ls="--", lw=0.9)
            ax.set_xlim(a, b)
            ax.grid(True, alpha=0.3)
            if col == 0:
                ax.set_ylabel(rf"$\tau_{axis}$ applied (N m)")
            if row == 1:
                ax.set_xlabel("time (s)")
            if row == 0:
                ax.set_title("whole run" if col == 0 else f"zoom {a:.4g}-{b:.4g} s", fontsize=10, y=TITLE_Y)
            if col > 1:
                _mark_changes(ax, _setpoint_changes(runs))
    lim_pad = 1.15 * limit
    axes[0, 0].set_ylim(-lim_pad, lim_pad)
    axes[1, 0].set_ylim(-lim_pad, lim_pad)
    _figure_legend(fig, axes[0, 0], 3)
    fig.suptitle(_title(scenario, rf"applied control torques (dashed: $\pm${limit:g} N m limit)"))
    _margins(fig, top=1.02, left=0.8, wspace=0.12, hspace=0.18)
    return save_png(fig, path)


def plot_normalized_indicators(normalized: Mapping[str, Mapping[str, float]], path: PathLike,
                               scenario: str = "",
                               indicators: Sequence[str] = M.PAPER_INDICATORS) -> Path:
    """Fig. 5/12: J_i / sum_j J_j for ISE, ITSE, CE as grouped bars, one colour per controller."""
    fig = _figure()
    ax = fig.subplots()
    names = list(normalized)
    x = np.arange(len(indicators))
    width = 0.8 / max(len(names), 1)
    for i, ctrl in enumerate(names):
        colour, label = style(ctrl)
        vals = [float(normalized[ctrl].get(m, math.nan)) for m in indicators]
        bars = ax.bar(x + (i - (len(names) - 1) / 2.0) * width, vals, width * 0.95, color=colour, label=label)
        for bar, v in zip(bars, vals):
            if math.isfinite(v):
                ax.text(bar.get_x() + bar.get_width() / 2.0, v + 0.01, f"{v:.3f}", ha="center",
                        va="bottom", fontsize=8)
    if names:
        ax.axhline(1.0 / len(names), color="0.4", ls=":", lw=1.0, label="equal share")
    ax.set_xticks(x)
    ax.set_xticklabels([m.upper() for m in indicators])
    ax.set_ylabel(r"normalized indicator $J_i\,/\,\Sigma_j J_j$ (1)")
    top = max([float(v) for d in normalized.values() for v in d.values() if math.isfinite(float(v))] + [0.5])
    ax.set_ylim(0.0, min(1.0, top + 0.12))
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(loc="upper right", fontsize=9)
    ax.set_title(_title(scenario, "normalized indicators (smaller is better)"), y=TITLE_Y)
    _margins(fig, top=0.4, left=0.72, right=0.18, bottom=0.42)
    return save_png(fig, path)


def plot_fls_weights(columns: Columns, path: PathLike, scenario: str = "") -> Path:
    """Fig. 6/13: the ten IT2-FLS weights Theta of the proposed controller vs time."""
    fig = _figure((10.0, 6.5))
    axes = fig.subplots(2, 1, sharex=True)
    cmap = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd"]
    for ax, axis, what in zip(axes, "yz", ("pitch", "yaw")):
        i = 1
        while f"controller.fls_weight_{axis}_{i}" in columns:
            t, y = decimate(columns["time"], np.asarray(columns[f"controller.fls_weight_{axis}_{i}"]))
            ax.plot(t, y, color=cmap[(i - 1) % len(cmap)], lw=1.1, label=rf"$\Theta_{{{i},{axis}}}$")
            i += 1
        ax.set_ylabel(f"{what} weights (1)")
        _time_axis(ax, columns)
        ax.legend(loc="upper right", ncol=5, fontsize=8)
    _mark_changes(axes[0], M.setpoint_changes(columns))
    _mark_changes(axes[1], M.setpoint_changes(columns))
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(_title(scenario, "IT2-FLS weights of the proposed controller"))
    _margins(fig, top=0.5, hspace=0.1)
    return save_png(fig, path)


def plot_lambda(columns: Columns, path: PathLike, scenario: str = "") -> Path:
    """Fig. 7/14: the saturation auxiliary state lambda of the proposed controller vs time."""
    fig = _figure()
    ax = fig.subplots()
    for axis, colour in zip("yz", ("#1f77b4", "#ff7f0e")):
        t, y = decimate(columns["time"], np.asarray(columns[f"controller.lambda_{axis}"]))
        ax.plot(t, y, color=colour, lw=1.2, label=rf"$\lambda_{axis}$ ({'pitch' if axis == 'y' else 'yaw'})")
    _mark_changes(ax, M.setpoint_changes(columns))
    _time_axis(ax, columns)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(r"$\lambda$ (1)")
    ax.legend(loc="upper right", fontsize=9)
    ax.set_title(_title(scenario, r"saturation auxiliary state $\lambda$ of the proposed controller"), y=TITLE_Y)
    _margins(fig, top=0.4)
    return save_png(fig, path)


def desired_quaternion(theta_d: np.ndarray, psi_d: np.ndarray) -> np.ndarray:
    """Unit quaternion (scalar first, q0 >= 0) of R_d = Rz(psi_d) Ry(theta_d), shape (n, 4)."""
    ch, sh = np.cos(np.asarray(theta_d) / 2.0), np.sin(np.asarray(theta_d) / 2.0)
    cp, sp = np.cos(np.asarray(psi_d) / 2.0), np.sin(np.asarray(psi_d) / 2.0)
    q = np.stack([cp * ch, -sp * sh, cp * sh, sp * ch], axis=-1)
    return np.where(q[:, :1] < 0.0, -q, q)


def plot_quaternion(runs: Runs, path: PathLike, scenario: str = "") -> Path:
    """Fig. 8/15: attitude quaternion q0..q3 vs time, all controllers, with the desired one dashed."""
    first = next(iter(runs.values()))
    qd = desired_quaternion(first["runner.theta_d"], first["runner.psi_d"])

    def desired(i: int, ax: Any) -> None:
        t, y = decimate(first["time"], qd[:, i])
        ax.plot(t, y, color="k", ls="--", lw=0.9, label="desired")

    fig, _ = _time_panels(runs, (10.0, 7.5), [f"$q_{i}$ (1)" for i in range(4)],
                          lambda i, ctrl, cols: np.asarray(cols[f"plant.q{i}"]), desired, legend_columns=4)
    fig.suptitle(_title(scenario, "attitude quaternion (scalar first, $q_0 \\geq 0$)"))
    _margins(fig, top=0.88, left=1.02, hspace=0.19)
    return save_png(fig, path)


def plot_trajectory(runs: Runs, path: PathLike, scenario: str = "") -> Path:
    """Fig. 9/16: 3-D path (NED, depth z drawn downward) and its vertical-plane view x-z."""
    fig = _figure((11.0, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for ctrl, cols in runs.items():
        colour, label = style(ctrl)
        n = np.asarray(cols["time"]).size
        step = max(1, n // MAX_POINTS)
        x, y, z = (np.asarray(cols[f"plant.{c}"])[::step] for c in "xyz")
        ax3.plot(x, y, z, color=colour, lw=1.2, label=label)
        ax2.plot(x, z, color=colour, lw=1.2, label=label)
        ax3.scatter([x[0]], [y[0]], [z[0]], color="k", s=12)
        ax2.plot([x[-1]], [z[-1]], "o", color=colour, ms=4)
    ax2.plot([0.0], [0.0], "ko", ms=4, label="start")
    ax3.invert_zaxis()
    ax3.set_xlabel("x north (m)")
    ax3.set_ylabel("y east (m)")
    ax3.set_zlabel("z (m, NED: down +)", labelpad=8)
    ax3.set_title("3-D path (NED)", fontsize=10)
    ax2.invert_yaxis()
    ax2.set_xlabel("x north (m)")
    ax2.set_ylabel("z (m, NED: positive down; axis drawn downward)")
    ax2.set_title("vertical plane x-z (dots: end points)", fontsize=10, y=TITLE_Y)
    ax2.grid(True, alpha=0.3)
    ax2.legend(loc="best", fontsize=8)
    fig.suptitle(_title(scenario, "trajectory (NED; z < 0 is above the start point)"))
    _margins(fig, top=0.68, left=0.16, right=0.16, wspace=0.27)
    return save_png(fig, path)


def plot_roll(runs: Runs, path: PathLike, scenario: str = "") -> Path:
    """Roll angle phi and roll rate omega_x of the plant vs time (deg, deg/s), all controllers.

    phi is the plant's ZYX Euler angle: near theta = +-90 deg (Scenario 1's vertical dive) it is
    not defined by the attitude alone (only phi -+ psi is), so read it with the rate below.
    """
    columns = ("plant.phi", "plant.omega_x")
    fig, _ = _time_panels(runs, (10.0, 6.5), (r"roll angle $\phi$ (deg)", r"roll rate $\omega_x$ (deg/s)"),
                          lambda i, ctrl, cols: np.degrees(np.asarray(cols[columns[i]], dtype=np.float64)))
    fig.suptitle(_title(scenario, r"roll: Euler angle $\phi$ and body rate $\omega_x$ of the plant"))
    _margins(fig, top=0.84, hspace=0.1)
    return save_png(fig, path)


# --------------------------------------------------------------------------- all figures

def plot_figures(stems: Sequence[str], runs: Runs, out_dir: PathLike, scenario: str, limit: float,
                 normalized: Optional[Mapping[str, Mapping[str, float]]] = None,
                 proposed: str = "proposed") -> Dict[str, Path]:
    """The figures ``stems`` of one scenario into ``out_dir`` as ``<scenario>_<stem>.png``; stem -> path.

    ``normalized`` is needed for "indicators" only (default: the normalized ISE/ITSE/CE of ``runs``).
    """
    out = Path(out_dir)

    def p(stem: str) -> Path:
        return out / f"{scenario}_{stem}.png"

    paths: Dict[str, Path] = {}
    for stem in stems:
        if stem == "attitude_error":
            paths[stem] = plot_attitude_error_components(runs, p(stem), scenario)
        elif stem == "error_norm":
            paths[stem] = plot_error_norm(runs, p(stem), scenario)
        elif stem == "pointing_error":
            paths[stem] = plot_pointing_error(runs, p(stem), scenario)
        elif stem == "torques":
            paths[stem] = plot_torques(runs, p(stem), limit, scenario)
        elif stem == "indicators":
            if normalized is None:
                raw = {c: M.compute_metrics(cols, limit).as_dict() for c, cols in runs.items()}
                normalized = M.normalize(raw, M.PAPER_INDICATORS)
            paths[stem] = plot_normalized_indicators(normalized, p(stem), scenario)
        elif stem == "fls_weights":
            paths[stem] = plot_fls_weights(runs[proposed], p(stem), scenario)
        elif stem == "lambda":
            paths[stem] = plot_lambda(runs[proposed], p(stem), scenario)
        elif stem == "quaternion":
            paths[stem] = plot_quaternion(runs, p(stem), scenario)
        elif stem == "trajectory":
            paths[stem] = plot_trajectory(runs, p(stem), scenario)
        elif stem == "roll":
            paths[stem] = plot_roll(runs, p(stem), scenario)
        else:
            raise ValueError(f"no figure {stem!r}; known: {', '.join(CAPTIONS)}")
    return paths


def plot_scenario(runs: Runs, out_dir: PathLike, scenario: str, limit: float,
                  normalized: Optional[Mapping[str, Mapping[str, float]]] = None,
                  proposed: str = "proposed", free_roll: Optional[bool] = None) -> Dict[str, Path]:
    """Every figure of one scenario into ``out_dir`` as ``<scenario>_<stem>.png``; stem -> path.

    ``normalized`` defaults to the normalized ISE/ITSE/CE of ``runs``; the proposed controller's
    own figures (FLS weights, lambda) are drawn only if ``runs`` has it; the roll figure
    (``FREE_ROLL_FIGURES``) only with ``free_roll`` (default: ``has_free_roll(runs)``).
    """
    return plot_figures(scenario_stems(runs, proposed, free_roll), runs, out_dir, scenario, limit,
                        normalized, proposed)
