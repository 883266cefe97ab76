"""The paper's figures, as PNG files, from a run's metrics (``gcs plot``, ``--plot DIR``).

Everything comes from the metrics dict (:mod:`gcs.record.metrics`): its downsampled ``trajectory``
(positions, target, obstacles, about once a second) and the scenario fields (leader, z_d,
r0^α, r^α, safety distance and obstacle clearance). The figures:

- ``trajectory_3d.png``: the leader and the target in 3-D (Fig. 8);
- ``top_down.png``: every vehicle's track (the leader red), the target's track, the
  obstacles with their clearance, and the fleet drawn at a few instants with its neighbour
  links within r^α (Fig. 9, 10, 12);
- ``pair_distances.png``: the distance of every pair over time, r0^α and the safety
  distance marked (Fig. 11);
- ``altitude.png``: every vehicle's altitude over time, z_d marked;
- ``leader_target.png``: the leader-target distance over time.

matplotlib is an optional dependency (``pip install 'formation[plot]'``); only its
object-oriented API is used (``Figure``, Agg), so nothing global is touched.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

INSTANTS = 5
DPI = 120
LEADER_COLOUR = "tab:red"
TARGET_COLOUR = "tab:green"
OBSTACLE_COLOUR = "tab:purple"


class PlotError(Exception):
    """The figures cannot be drawn (no matplotlib, or not a metrics dict); the message says why."""


def require_matplotlib() -> None:
    """Raise :class:`PlotError` unless matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise PlotError("plots need matplotlib: pip install 'formation[plot]'") from None


class _Track:
    """The trajectory of a metrics dict as arrays: times (T,), positions (T, N, 3), target (T, 3),
    active (T, N), obstacles (T, M, 3)."""

    def __init__(self, metrics: dict[str, Any]) -> None:
        try:
            samples = metrics["trajectory"]
            self.t_s = np.array([s["t_s"] for s in samples], dtype=float)
            self.pos_m = np.array([s["pos_m"] for s in samples], dtype=float).reshape(len(samples), -1, 3)
            self.target_m = np.array([s["target_m"] for s in samples], dtype=float).reshape(len(samples), 3)
            self.active = np.array([s.get("active", [True] * self.pos_m.shape[1]) for s in samples], dtype=bool)
            self.obstacles_m = np.array([s.get("obstacles_m", []) for s in samples], dtype=float).reshape(
                len(samples), -1, 3)
        except (KeyError, TypeError, ValueError) as exc:
            raise PlotError(f"not the metrics of a run (its trajectory is unreadable: {exc})") from None
        if len(self.t_s) == 0:
            raise PlotError("the metrics hold no trajectory sample")
        self.leader = int(metrics.get("leader", 0))
        self.z_d_m: float | None = metrics.get("z_d_m")
        self.r0_alpha_m: float | None = metrics.get("r0_alpha_m")
        self.r_alpha_m: float | None = metrics.get("r_alpha_m")
        self.safety_m: float | None = metrics.get("safety_distance_m")
        self.clearance_m: float | None = metrics.get("min_obstacle_clearance_m")
        self.title = f"{metrics.get('scenario', '?')} ({metrics.get('model', '?')})"

    @property
    def vehicles(self) -> int:
        return self.pos_m.shape[1]

    def colour(self, i: int) -> str:
        return LEADER_COLOUR if i == self.leader else f"C{(i % 9) + (1 if i % 9 >= 3 else 0)}"


def _figure(width_in: float = 7.0, height_in: float = 5.0) -> Any:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")


def _trajectory_3d(track: _Track) -> Any:
    fig = _figure(7.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    leader = track.pos_m[:, track.leader]
    ax.plot(leader[:, 0], leader[:, 1], leader[:, 2], color=LEADER_COLOUR, label="leader")
    ax.plot(track.target_m[:, 0], track.target_m[:, 1], track.target_m[:, 2], color=TARGET_COLOUR,
            linestyle="--", label="target")
    ax.scatter(*leader[0], color=LEADER_COLOUR, marker="o")
    ax.scatter(*track.target_m[-1], color=TARGET_COLOUR, marker="*", s=80)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title(f"leader and target, {track.title}")
    ax.legend()
    return fig


def _instants(track: _Track) -> list[int]:
    count = min(INSTANTS, len(track.t_s))
    return sorted({int(round(k)) for k in np.linspace(0, len(track.t_s) - 1, count)})


def _top_down(track: _Track) -> Any:
    from matplotlib.patches import Circle

    fig = _figure(7.5, 6.5)
    ax = fig.add_subplot()
    for j in range(track.obstacles_m.shape[1]):
        path = track.obstacles_m[:, j]
        moving = np.ptp(path[:, :2], axis=0).max() > 1e-6
        if moving:
            ax.plot(path[:, 0], path[:, 1], color=OBSTACLE_COLOUR, linestyle=":", linewidth=1)
        for k in (_instants(track) if moving else [0]):
            if track.clearance_m:
                ax.add_patch(Circle(path[k, :2], track.clearance_m, color=OBSTACLE_COLOUR, alpha=0.15))
            ax.plot(*path[k, :2], marker="o", color=OBSTACLE_COLOUR, label="obstacle" if j == 0 and k == 0 else None)
    ax.plot(track.target_m[:, 0], track.target_m[:, 1], color=TARGET_COLOUR, linestyle="--", label="target")
    for i in range(track.vehicles):
        ax.plot(track.pos_m[:, i, 0], track.pos_m[:, i, 1], color=track.colour(i), linewidth=1,
                label="leader" if i == track.leader else ("members" if i == (1 if track.leader == 0 else 0) else None))
    for k in _instants(track):
        pos = track.pos_m[k]
        if track.r_alpha_m is not None:
            for i in range(track.vehicles):
                for j in range(i + 1, track.vehicles):
                    if np.linalg.norm(pos[i] - pos[j]) <= track.r_alpha_m:
                        ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="0.5", linewidth=0.8)
        for i in range(track.vehicles):
            ax.plot(*pos[i, :2], marker="^" if i == track.leader else "o", color=track.colour(i), markersize=5)
        ax.plot(*track.target_m[k, :2], marker="*", color=TARGET_COLOUR, markersize=9)
        ax.annotate(f"t={track.t_s[k]:.0f} s", pos[track.leader, :2], textcoords="offset points", xytext=(4, 4),
                    fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(f"top-down, {track.title}")
    ax.legend(loc="best", fontsize=8)
    return fig


def _pair_distances(track: _Track) -> Any:
    fig = _figure()
    ax = fig.add_subplot()
    n = track.vehicles
    for i in range(n):
        for j in range(i + 1, n):
            d = np.linalg.norm(track.pos_m[:, i] - track.pos_m[:, j], axis=1)
            d[~(track.active[:, i] & track.active[:, j])] = np.nan
            ax.plot(track.t_s, d, linewidth=1, label=f"{i}-{j}")
    if track.r0_alpha_m is not None:
        ax.axhline(track.r0_alpha_m, color="k", linestyle="--", linewidth=1, label="r0α")
    if track.safety_m is not None:
        ax.axhline(track.safety_m, color=LEADER_COLOUR, linestyle=":", linewidth=1, label="safety")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance (m)")
    ax.set_title(f"inter-robot distances, {track.title}")
    if n <= 8:
        ax.legend(fontsize=7, ncol=2)
    return fig


def _altitude(track: _Track) -> Any:
    fig = _figure()
    ax = fig.add_subplot()
    for i in range(track.vehicles):
        ax.plot(track.t_s, track.pos_m[:, i, 2], color=track.colour(i), linewidth=1,
                label="leader" if i == track.leader else None)
    if track.z_d_m is not None:
        ax.axhline(track.z_d_m, color="k", linestyle="--", linewidth=1, label="z_d")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("z up (m)")
    ax.set_title(f"altitude, {track.title}")
    ax.legend(fontsize=8)
    return fig


def _leader_target(track: _Track) -> Any:
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot()
    ax.plot(track.t_s, np.linalg.norm(track.pos_m[:, track.leader] - track.target_m, axis=1), color=LEADER_COLOUR)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("leader-target distance (m)")
    ax.set_title(f"leader to target, {track.title}")
    return fig


FIGURES = {
    "trajectory_3d.png": _trajectory_3d,
    "top_down.png": _top_down,
    "pair_distances.png": _pair_distances,
    "altitude.png": _altitude,
    "leader_target.png": _leader_target,
}


def write_figures(metrics: dict[str, Any], out_dir: Path) -> list[Path]:
    """Draw every figure of :data:`FIGURES` from ``metrics`` into ``out_dir`` (created); the paths.

    ``pair_distances.png`` needs two vehicles or more and is left out otherwise.

    Raises:
        PlotError: no matplotlib, or ``metrics`` is not the metrics of a run.
        OSError: the directory or a file cannot be written.
    """
    require_matplotlib()
    track = _Track(metrics)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, draw in FIGURES.items():
        if name == "pair_distances.png" and track.vehicles < 2:
            continue
        path = out_dir / name
        draw(track).savefig(path)
        written.append(path)
    return written
