"""Pictures of predictions and of evaluation reports, drawn with matplotlib's Agg canvas.

- :func:`save_motion` draws one window (a :class:`Scene`): as ``.gif`` or ``.mp4``, an
  animation with one frame per model frame, the observed motion and then the ``N`` predicted
  futures (thin, one colour each) beside the ground truth (bold black), their hip
  trajectories traced on the floor; as ``.png``, a grid of the final pose of the ground truth
  and of each sample, and a top view of all hip trajectories.
- :func:`plot_metrics` compares evaluation reports: the best-of-N pose error against the
  prediction horizon, and diversity (APD) against accuracy (ADE).

No pyplot and no display: figures are plain :class:`matplotlib.figure.Figure` objects on an
Agg canvas, so importing this module changes no global matplotlib state.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import animation, colormaps
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MultipleLocator
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from dmmgan.metrics import frame_distances
from dmmgan.predict import Predictor
from dmmgan.representation import pose_vectors
from dmmgan.skeleton import Skeleton

ANIMATION_INCHES = (6.4, 6.4)  # at the default 80 dpi: 512 x 512 pixels
PANEL_INCHES = 3.0  # each panel of the summary grid, at 100 dpi: 300 x 300 pixels
METRICS_INCHES = (11.0, 4.5)  # at 100 dpi: 1100 x 450 pixels
OBSERVED_COLOR = "#4a6fa5"
TRUTH_COLOR = "black"
CONTEXT_COLOR = "#c4c4c4"
GRID_STEPS = (0.25, 0.5, 1.0, 2.0, 5.0)  # metres between grid lines: at most 8 per axis
_ELEVATION, _AZIMUTH = 14.0, -62.0  # the fixed camera of every 3D view
_MIN_SPAN = 1.2  # metres: the smallest floor extent shown, so a person standing still fits


@dataclass(frozen=True)
class Scene:
    """One window to draw, global joint positions in metres, z up.

    ``observed (T_obs, J, 3)``; ``future (T_pred, J, 3)``, the ground truth, or ``None``
    where there is none (a prediction past the end of a recording: only animations draw it);
    ``predicted (N, T_pred, J, 3)``; ``fps``, the model's rate; ``title``, what the window is.
    """

    observed: np.ndarray
    future: np.ndarray | None
    predicted: np.ndarray
    skeleton: Skeleton
    fps: float
    title: str = ""

    @property
    def num_frames(self) -> int:
        """``T_obs + T_pred``: the frames of an animation."""
        return len(self.observed) + self.predicted.shape[1]

    def time(self, frame: int) -> float:
        """Seconds from the last observed frame to animation ``frame`` (<= 0 while observed)."""
        return (frame - len(self.observed) + 1) / self.fps


def predict_scene(predictor: Predictor, motion: np.ndarray, title: str = "") -> Scene:
    """Predict from the first ``T_obs`` frames of ``motion (T_obs + T_pred, J, 3)``; the rest
    is the ground truth."""
    observed = predictor.protocol.observed_frames
    prediction = predictor(motion[:observed])
    return Scene(observed=motion[:observed], future=motion[observed:], predicted=prediction.joints,
                 skeleton=predictor.skeleton, fps=predictor.protocol.fps, title=title)


def sample_colors(count: int) -> list[tuple[float, ...]]:
    """One colour per sample: tab10 for up to ten samples, else evenly spaced along turbo."""
    if count <= 10:
        return [colormaps["tab10"](index) for index in range(count)]
    return [colormaps["turbo"](value) for value in np.linspace(0.05, 0.95, count)]


def save_motion(scene: Scene, path: str | Path, *, dpi: int | None = None) -> Path:
    """Write ``scene`` to ``path``: ``.gif`` or ``.mp4`` (animation, default 80 dpi) or
    ``.png`` (summary grid, default 100 dpi). An ``.mp4`` needs ffmpeg on the PATH."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4", ".png"):
        raise ValueError(f"cannot write {str(path)!r}: give a .gif, .mp4 or .png file")
    if suffix == ".mp4" and not animation.writers.is_available("ffmpeg"):
        raise ValueError("writing an .mp4 needs ffmpeg on the PATH (for example: apt-get install "
                         "ffmpeg); write a .gif instead")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png" and scene.future is None:
        raise ValueError(f"cannot write {str(path)!r}: the summary grid compares the samples "
                         "with the ground truth, and this scene has none; write a .gif instead")
    if suffix == ".png":
        _save_summary(scene, path, dpi or 100)
    else:
        _save_animation(scene, path, dpi or 80)
    return path


def _bones(joints: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """``joints (J, 3)`` -> bone segments ``(J - 1, 2, 3)``."""
    children, parents = np.array(skeleton.bones).T
    return np.stack([joints[children], joints[parents]], axis=1)


def _floor(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip positions ``(T, 3)`` -> the x, y and z (= 0) of their trace on the floor."""
    return points[:, 0], points[:, 1], np.zeros(len(points))


def _limits(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(low (3,), high (3,))`` of ``points (..., 3)`` with a margin, the floor
    (z = 0) included and at least ``_MIN_SPAN`` across the floor."""
    flat = points.reshape(-1, 3)
    low, high = flat.min(0) - 0.1, flat.max(0) + 0.1
    low[2], high[2] = 0.0, max(high[2], 1.0)
    centre, half = (low[:2] + high[:2]) / 2, np.maximum((high[:2] - low[:2]) / 2, _MIN_SPAN / 2)
    low[:2], high[:2] = centre - half, centre + half
    return low, high


def grid_step(low: np.ndarray, high: np.ndarray) -> float:
    """Metres between the grid lines of a 3D view of ``low``-``high``: the smallest of
    ``GRID_STEPS`` that draws at most 8 lines along each axis."""
    span = float((high - low).max())
    return next((step for step in GRID_STEPS if span / step <= 8), GRID_STEPS[-1])


def _axes_3d(figure: Figure, position: Any, low: np.ndarray, high: np.ndarray, *,
             labels: bool, zoom: float) -> Axes:
    """A 3D axes with equal scale on all axes, bounded by ``low``/``high``, the fixed camera
    and a grid line every :func:`grid_step`; tick labels only with ``labels``."""
    ax = figure.add_subplot(position, projection="3d")
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_zlim(low[2], high[2])
    ax.set_box_aspect(tuple(high - low), zoom=zoom)
    ax.view_init(elev=_ELEVATION, azim=_AZIMUTH)
    ax.tick_params(labelsize=7, pad=0)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MultipleLocator(grid_step(low, high)))
        axis.set_pane_color((0.96, 0.96, 0.96, 1.0))
        if labels:
            axis.set_label_text(f"{axis.axis_name} (m)", fontsize=8)
            axis.labelpad = -4
        else:
            axis.set_ticklabels([])
    return ax


def _save_animation(scene: Scene, path: Path, dpi: int) -> None:
    skeleton, observed_count = scene.skeleton, len(scene.observed)
    colors = sample_colors(len(scene.predicted))
    figure = Figure(figsize=ANIMATION_INCHES)
    FigureCanvasAgg(figure)
    truth = scene.future is not None
    low, high = _limits(np.concatenate([scene.observed, *([scene.future] if truth else []),
                                        *scene.predicted]))
    ax = _axes_3d(figure, 111, low, high, labels=True, zoom=0.95)
    figure.subplots_adjust(left=0.0, right=0.97, bottom=0.0, top=0.9)

    observed_hip = ax.plot(*_floor(scene.observed[:1, 0]), color=OBSERVED_COLOR, lw=2)[0]
    sample_hips = [ax.plot([], [], [], color=color, lw=1.0)[0] for color in colors]
    truth_hip = ax.plot([], [], [], color=TRUTH_COLOR, lw=2.2)[0]
    start = _bones(scene.observed[0], skeleton)
    observed_body = Line3DCollection(start, colors=OBSERVED_COLOR, linewidths=2.6)
    sample_bodies = [Line3DCollection(start, colors=[color], linewidths=1.0, alpha=0.85)
                     for color in colors]
    truth_body = Line3DCollection(start, colors=TRUTH_COLOR, linewidths=2.6)
    for collection in (observed_body, *sample_bodies, truth_body):
        ax.add_collection3d(collection, autolim=False)
    figure.legend(
        handles=[Line2D([], [], color=OBSERVED_COLOR, lw=2.6, label="observed"),
                 *([Line2D([], [], color=TRUTH_COLOR, lw=2.6, label="ground truth")] if truth else []),
                 Line2D([], [], color=colors[0], lw=1.0,
                        label=f"{len(colors)} predicted samples (one colour each)")],
        loc="upper left", bbox_to_anchor=(0.01, 0.93), fontsize=8, frameon=False)
    if scene.title:
        figure.suptitle(scene.title, fontsize=10, x=0.02, y=0.985, ha="left")

    def draw(frame: int) -> None:
        observing = frame < observed_count
        ax.set_title(f"t = {scene.time(frame):+.1f} s ({'observed' if observing else 'predicted'})",
                     fontsize=11, loc="right")
        observed_hip.set_data_3d(*_floor(scene.observed[:min(frame + 1, observed_count), 0]))
        observed_body.set_visible(observing)
        for body in sample_bodies:
            body.set_visible(not observing)
        truth_body.set_visible(truth and not observing)
        if observing:
            observed_body.set_segments(_bones(scene.observed[frame], skeleton))
            return
        step = frame - observed_count
        last = scene.observed[-1:, 0]
        if truth:
            truth_hip.set_data_3d(*_floor(np.concatenate([last, scene.future[:step + 1, 0]])))
            truth_body.set_segments(_bones(scene.future[step], skeleton))
        for sample, hip, body in zip(scene.predicted, sample_hips, sample_bodies):
            hip.set_data_3d(*_floor(np.concatenate([last, sample[:step + 1, 0]])))
            body.set_segments(_bones(sample[step], skeleton))

    gif = path.suffix.lower() == ".gif"
    writer = animation.PillowWriter(fps=scene.fps) if gif else animation.FFMpegWriter(fps=scene.fps)
    with writer.saving(figure, str(path), dpi):
        for frame in range(scene.num_frames):
            draw(frame)
            writer.grab_frame()


def grid_shape(panels: int) -> tuple[int, int]:
    """``(rows, columns)`` of a summary grid of ``panels`` panels, about 4:3."""
    columns = math.ceil(math.sqrt(panels * 4 / 3))
    return math.ceil(panels / columns), columns


def _save_summary(scene: Scene, path: Path, dpi: int) -> None:
    """The grid: the final pose of the ground truth and of each sample, then the top view."""
    skeleton, samples = scene.skeleton, scene.predicted
    colors = sample_colors(len(samples))
    rows, columns = grid_shape(len(samples) + 2)
    figure = Figure(figsize=(columns * PANEL_INCHES, rows * PANEL_INCHES))
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(rows, columns, left=0.01, right=0.99, bottom=0.04, top=0.9,
                               wspace=0.05, hspace=0.12)
    last = scene.observed[-1]
    hips = np.concatenate([scene.future[:, 0], *samples[:, :, 0]])
    low, high = _limits(np.concatenate([last, scene.future[-1], *samples[:, -1], hips]))
    # Each sample's ADE, the mean over frames of its pose's distance to the ground truth: (N,).
    ade = frame_distances(pose_vectors(samples)[None], pose_vectors(scene.future)[None])[0].mean(-1)
    best = int(ade.argmin())
    panels = [("ground truth", scene.future, TRUTH_COLOR, 2.6)]
    panels += [(f"sample {index + 1}: ADE {ade[index]:.2f}" + (" (best)" if index == best else ""),
                sample, color, 1.8) for index, (sample, color) in enumerate(zip(samples, colors))]
    for index, (label, motion, color, width) in enumerate(panels):
        ax = _axes_3d(figure, grid[index // columns, index % columns], low, high, labels=False,
                      zoom=1.15)
        ax.add_collection3d(Line3DCollection(_bones(last, skeleton), colors=CONTEXT_COLOR,
                                             linewidths=1.0), autolim=False)
        if index:  # a sample: the ground truth's end faintly, for comparison
            ax.add_collection3d(Line3DCollection(_bones(scene.future[-1], skeleton),
                                                 colors=TRUTH_COLOR, linewidths=1.2, alpha=0.4),
                                autolim=False)
            ax.plot(*_floor(scene.future[:, 0]), color=TRUTH_COLOR, lw=1.0, alpha=0.3)
        ax.add_collection3d(Line3DCollection(_bones(motion[-1], skeleton), colors=[color],
                                             linewidths=width), autolim=False)
        ax.plot(*_floor(np.concatenate([last[None, 0], motion[:, 0]])), color=color, lw=1.5)
        ax.set_title(label, fontsize=9, fontweight="bold" if index - 1 == best else "normal")
    top = figure.add_subplot(grid[(len(panels)) // columns, len(panels) % columns])
    _draw_top_view(top, scene, colors)
    seconds = len(scene.future) / scene.fps
    figure.suptitle(f"{scene.title + ': ' if scene.title else ''}poses at t = +{seconds:.1f} s\n"
                    "light grey: last observed pose; faint black: ground truth; "
                    f"floor lines: hip paths; grid: {grid_step(low, high):g} m", fontsize=10)
    figure.savefig(path, dpi=dpi)


def _draw_top_view(ax: Axes, scene: Scene, colors: list[tuple[float, ...]]) -> None:
    """Hip trajectories seen from above: observed, ground truth and each sample."""
    last = scene.observed[-1:, 0, :2]
    for index, (sample, color) in enumerate(zip(scene.predicted, colors)):
        ax.plot(*np.concatenate([last, sample[:, 0, :2]]).T, color=color, lw=1.2,
                label="samples" if index == 0 else None)
    ax.plot(*np.concatenate([last, scene.future[:, 0, :2]]).T, color=TRUTH_COLOR, lw=2.4,
            label="ground truth")
    ax.plot(*scene.observed[:, 0, :2].T, color=OBSERVED_COLOR, lw=2.4, label="observed")
    ax.plot(*last.T, "o", color=OBSERVED_COLOR, ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.15)
    ax.grid(alpha=0.3)
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8, labelpad=1)
    ax.set_title("hip trajectories (top view)", fontsize=9)
    ax.legend(fontsize=7, loc="best")


def load_reports(paths: list[str | Path]) -> dict[str, dict[str, Any]]:
    """Evaluation reports by method name, from JSON files written by ``dmmgan evaluate --json``
    (one report, named by its ``method``) or by ``dmmgan demo`` (``{method: report}``).

    A name seen in an earlier file gets the file's name appended.
    """
    reports: dict[str, dict[str, Any]] = {}
    for path in map(Path, paths):
        try:
            content = json.loads(path.read_text())
        except json.JSONDecodeError as error:
            raise ValueError(f"{str(path)!r} is not JSON: {error}") from error
        if isinstance(content, dict) and "metrics" in content:
            found = {str(content.get("method", path.stem)): content}
        elif isinstance(content, dict) and content and all(
                isinstance(value, dict) and "metrics" in value for value in content.values()):
            found = content
        else:
            raise ValueError(f"{str(path)!r} holds no evaluation report: expected the JSON of "
                             "'dmmgan evaluate --json' or the results.json of 'dmmgan demo'")
        for name, report in found.items():
            reports[f"{name} ({path.stem})" if name in reports else name] = report
    return reports


def _horizons(metrics: dict[str, float]) -> list[tuple[float, float]]:
    """``(seconds, value)`` of the ``de@{seconds}s`` metrics, by horizon."""
    found = [(float(name[3:-1]), value) for name, value in metrics.items()
             if name.startswith("de@") and name.endswith("s")]
    return sorted(found)


def plot_metrics(reports: dict[str, dict[str, Any]], path: str | Path, *, dpi: int = 100) -> Path:
    """Draw the reports' error against horizon and their APD against ADE into ``path``."""
    if not reports:
        raise ValueError("no reports to plot")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure = Figure(figsize=METRICS_INCHES)
    FigureCanvasAgg(figure)
    horizon_ax, scatter_ax = figure.subplots(1, 2)
    colors = sample_colors(len(reports))
    for (name, report), color in zip(reports.items(), colors):
        metrics = report["metrics"]
        horizons = _horizons(metrics)
        if horizons:
            horizon_ax.plot(*zip(*horizons), "o-", color=color, label=name)
        if "apd" in metrics and "ade" in metrics:
            scatter_ax.scatter(metrics["ade"], metrics["apd"], color=color, s=40, label=name,
                               zorder=3)
            scatter_ax.annotate(name, (metrics["ade"], metrics["apd"]), fontsize=8,
                                xytext=(5, 4), textcoords="offset points")
    seconds = sorted({second for report in reports.values()
                      for second, _ in _horizons(report["metrics"])})
    horizon_ax.set_xticks(seconds)
    horizon_ax.set_xlabel("prediction horizon (s)")
    horizon_ax.set_ylabel("best-of-N pose error at the horizon (m)")
    horizon_ax.set_title("error against horizon (de@t; lower is better)", fontsize=10)
    horizon_ax.set_ylim(bottom=0)
    scatter_ax.set_xlabel("ADE (m; lower is better)")
    scatter_ax.set_ylabel("APD (m; higher is more diverse)")
    scatter_ax.set_title("diversity against accuracy", fontsize=10)
    scatter_ax.margins(0.2)
    for ax in (horizon_ax, scatter_ax):
        ax.grid(alpha=0.3)
    horizon_ax.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=dpi)
    return path
