"""Pictures of an on-line replanning run (:mod:`sensorimotor.maps.replanning`): an animation and a summary.

:func:`render_animation` writes every step as a frame drawn with OpenCV (the leaky map as
``log10(−φ)``, static obstacles black, the moving block red, walker, trail and goal): a GIF through
``cv2.imwriteanimation`` where OpenCV has it (else MP4 with a warning), or an MP4. :func:`plot_summary`
draws the whole run and the sweeps and time of every update with matplotlib.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from pda import checks
from pda.atomic import atomic_write
from sensorimotor.maps.grid import GridMap
from sensorimotor.maps.replanning import ReplanningRun

__all__ = ["activity_frames", "gif_available", "plot_summary", "render_animation"]

# ---------------------------------------------------------------------------------------------- pictures
_RED, _WHITE, _BLACK, _MAGENTA = (0, 0, 255), (255, 255, 255), (0, 0, 0), (255, 0, 255)  # BGR
_BANNER = 18  # pixels of text above each frame


def _decades(run: ReplanningRun) -> tuple[np.ndarray, float, float]:
    """``(T, K)`` ``log10(−φ)`` of every kept map (NaN where ``φ >= 0``) and the colour range shared by all frames."""
    if run.potentials is None:
        raise ValueError("the run kept no maps: run it with keep_maps=True to draw its activity")
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = np.where(run.potentials < 0, np.log10(-run.potentials), np.nan)
    live = logs[np.isfinite(logs)]
    if not len(live):
        return logs, 0.0, 1.0
    low, high = float(np.percentile(live, 1)), float(live.max())
    return logs, low, max(high, low + 1e-9)


def _scale(grid: GridMap, scale: int | None) -> int:
    if scale is None:
        return max(1, 320 // max(grid.width, grid.height))
    return checks.count("scale (pixels per cell)", scale)


def activity_frames(run: ReplanningRun, scale: int | None = None, every: int = 1) -> Iterator[np.ndarray]:
    """The animation's frames, one per ``every`` steps (and the last step), drawn with OpenCV.

    Each frame shows the step's map as ``log10(−φ)`` on the free cells (viridis, one colour range
    for the whole run; cells without activity in its darkest colour), static obstacles black, the
    moving block red, the walker's trail and the walker white, the goal a magenta star, and a line
    of text: step, sweeps and what the walker did.

    Args:
        run: a run with its maps kept.
        scale: pixels per cell (default: the map about 320 pixels across).
        every: draw every this many steps.

    Returns:
        An iterator of ``(H · scale + 18, W · scale, 3)`` uint8 BGR images, drawn as they are taken.

    Raises:
        ValueError: a run without maps, ``scale`` or ``every`` not a positive integer.
    """
    every = checks.count("every", every)
    s = _scale(run.scenario.grid, scale)
    logs, low, high = _decades(run)  # checked here, before the first frame is asked for
    return _frames(run, s, every, logs, low, high)


def _frames(run: ReplanningRun, s: int, every: int, logs: np.ndarray, low: float, high: float) -> Iterator[np.ndarray]:
    """The frames of :func:`activity_frames` at ``s`` pixels per cell, colours spanning ``[low, high]``."""
    grid = run.scenario.grid
    free = grid.free
    centre = run.walker * s + s // 2  # (T + 1, 2) pixel centres of the walker's cells
    picks = list(range(0, run.steps, every))
    if picks[-1] != run.steps - 1:
        picks.append(run.steps - 1)
    for t in picks:
        level = np.zeros(free.shape)
        level[free] = np.nan_to_num((logs[t] - low) / (high - low), nan=0.0)
        image = cv2.applyColorMap(np.round(255 * np.clip(level, 0, 1)).astype(np.uint8), cv2.COLORMAP_VIRIDIS)
        image[~free] = _BLACK
        x, y, w, h = run.block[t]
        image[y : y + h, x : x + w] = _RED
        image = cv2.resize(image, (grid.width * s, grid.height * s), interpolation=cv2.INTER_NEAREST)
        thick = max(1, s // 3)
        cv2.polylines(image, [centre[: t + 2].astype(np.int32).reshape(-1, 1, 2)], False, _WHITE, thick)
        gx, gy = run.goal[t] * s + s // 2
        cv2.drawMarker(image, (int(gx), int(gy)), _BLACK, cv2.MARKER_STAR, max(6, 3 * s), thick + 2)
        cv2.drawMarker(image, (int(gx), int(gy)), _MAGENTA, cv2.MARKER_STAR, max(6, 3 * s), thick)
        wx, wy = centre[t + 1]
        cv2.circle(image, (int(wx), int(wy)), max(2, (2 * s) // 3), _WHITE, -1)
        cv2.circle(image, (int(wx), int(wy)), max(2, (2 * s) // 3), _BLACK, 1)
        banner = np.zeros((_BANNER, image.shape[1], 3), np.uint8)
        text = f"step {t + 1}/{run.steps}  sweeps {run.sweeps[t]}  {run.action[t]}"
        cv2.putText(banner, text, (3, _BANNER - 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, _WHITE, 1, cv2.LINE_AA)
        yield np.concatenate([banner, image])


def gif_available() -> bool:
    """Whether this OpenCV writes animated GIFs (``cv2.imwriteanimation``, OpenCV >= 4.11, built with GIF)."""
    return hasattr(cv2, "imwriteanimation") and hasattr(cv2, "Animation") and bool(cv2.haveImageWriter("a.gif"))


def _write_gif(file: str, frames: list[np.ndarray], fps: float) -> None:
    animation = cv2.Animation()
    animation.frames = frames
    animation.durations = [max(10, round(1000 / fps))] * len(frames)
    animation.loop_count = 0  # repeat for ever
    if not cv2.imwriteanimation(file, animation):
        raise RuntimeError(f"OpenCV {cv2.__version__} could not write the GIF {file}")


def _write_mp4(file: str, frames, fps: float) -> None:
    writer = None
    try:
        for frame in frames:
            if writer is None:
                size = (frame.shape[1], frame.shape[0])
                writer = cv2.VideoWriter(file, cv2.VideoWriter.fourcc(*"mp4v"), float(fps), size)
                if not writer.isOpened():
                    raise RuntimeError(f"OpenCV {cv2.__version__} cannot write MP4 ('mp4v') video to {file}")
            writer.write(frame)
    finally:
        if writer is not None:
            writer.release()


def render_animation(
    run: ReplanningRun, path: str | Path, fps: float = 12.0, scale: int | None = None, every: int | None = None
) -> Path:
    """Save the run as an animation (frames of :func:`activity_frames`), atomically.

    A ``.gif`` path is written with ``cv2.imwriteanimation``; where this OpenCV cannot write GIFs
    the animation goes to the same path with ``.mp4`` instead, with a warning. A ``.mp4`` path is
    written with ``cv2.VideoWriter`` (fourcc ``mp4v``).

    Args:
        run: a run with its maps kept.
        path: the file, ending in ``.gif`` or ``.mp4``.
        fps: frames per second.
        scale: pixels per cell (default: about 320 pixels across).
        every: draw every this many steps (default: at most 200 frames).

    Returns:
        The path written.

    Raises:
        ValueError: another suffix, ``fps <= 0``, a run without maps.
    """
    path = Path(path)
    kind = path.suffix.lower()
    if kind not in (".gif", ".mp4"):
        raise ValueError(f"unknown animation format {path.suffix!r} for {path}: use .gif or .mp4")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    every = max(1, -(-run.steps // 200)) if every is None else every
    frames = activity_frames(run, scale, every)
    if kind == ".gif" and not gif_available():
        warnings.warn(
            f"OpenCV {cv2.__version__} cannot write animated GIFs; writing MP4 instead", RuntimeWarning, stacklevel=2
        )
        path, kind = path.with_suffix(".mp4"), ".mp4"
    if kind == ".gif":
        return atomic_write(path, lambda tmp: _write_gif(tmp, list(frames), fps))
    return atomic_write(path, lambda tmp: _write_mp4(tmp, frames, fps))


def plot_summary(run: ReplanningRun, path: str | Path, dpi: int = 110) -> Path:
    """Save the summary picture, atomically (matplotlib, headless).

    Left: the final map (``log10(−φ)``, when the run kept its maps), the walker's whole
    trajectory, the goal's track and every cell the block covered (final block solid). Right:
    sweeps per step with the cold solve's sweeps as a horizontal line (unreachable steps shaded),
    and the update time per step.

    Returns:
        The path written.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure  # no pyplot: no GUI backend, nothing global changed
    from matplotlib.patches import Rectangle

    grid = run.scenario.grid
    fig = Figure(figsize=(12, 5.6), layout="constrained")
    left, right = fig.subfigures(1, 2, width_ratios=[1, 1.15], squeeze=False)[0]
    ax = left.subplots()
    image = np.full(grid.free.shape, np.nan)
    if run.potentials is not None:
        logs, low, high = _decades(run)
        image[grid.free] = np.nan_to_num(logs[-1], nan=low)
        art = ax.imshow(image, cmap="viridis", vmin=low, vmax=high, interpolation="nearest")
        left.colorbar(art, ax=ax, fraction=0.046, pad=0.02, label=f"log10(−φ), leaky map κ = {run.leak:g}")
    else:
        image[grid.free] = 1.0
        ax.imshow(image, cmap="Greys", vmin=0, vmax=2, interpolation="nearest")
    ax.set_facecolor("black")
    covered = np.zeros(grid.free.shape, bool)
    for x, y, w, h in run.block:
        covered[y : y + h, x : x + w] = True
    ax.imshow(np.where(covered, 1.0, np.nan), cmap=ListedColormap(["red"]), alpha=0.3, interpolation="nearest")
    x, y, w, h = run.block[-1]
    ax.add_patch(Rectangle((x - 0.5, y - 0.5), w, h, color="red", label="moving block (final; shade: its track)"))
    ax.plot(run.goal[:, 0], run.goal[:, 1], color="gold", lw=3, alpha=0.8, label="goal track")
    ax.plot(run.walker[:, 0], run.walker[:, 1], color="white", lw=1.6, label="walker trajectory")
    ax.plot(*run.walker[0], "o", color="white", mec="black", ms=8, label="walker start")
    ax.plot(*run.goal[-1], "*", color="magenta", mec="black", ms=16, label="goal (final)")
    ax.set(xlim=(-0.5, grid.width - 0.5), ylim=(grid.height - 0.5, -0.5), xlabel="x (column, cells)",
           ylabel="y (row, cells)")  # fmt: skip
    ax.set_title(f"{grid.name}: {run.status} after {run.steps} steps, path {run.path_length:.1f} cells")
    # below the map, where it hides no cell; grey, so that the white trajectory shows
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncols=2, fontsize=8, facecolor="0.8")

    top, bottom = right.subplots(2, 1, sharex=True)
    steps = np.arange(1, run.steps + 1)
    for a in (top, bottom):
        for t in np.flatnonzero(~run.solved):
            a.axvspan(t + 0.5, t + 1.5, color="0.85", lw=0)
    top.step(steps, run.sweeps, where="mid", color="tab:blue", label="update (first: cold; stuck sweeps included)")
    top.axhline(run.cold_sweeps, color="tab:red", ls="--", label=f"cold solve of the final problem ({run.cold_sweeps})")
    headroom = 1.6 * max(int(np.max(run.sweeps, initial=0)), run.cold_sweeps, 1)  # room for the legend above the steps
    top.set(ylabel="spreading sweeps (count)", ylim=(0, headroom),
            title=f"tol {run.tol:g}, budget {run.budget} sweeps per call")  # fmt: skip
    top.legend(fontsize=8, loc="upper right")
    bottom.plot(steps, run.seconds * 1e3, color="tab:green", lw=1)
    bottom.set(
        xlabel="control step (grey: goal unreachable)",
        ylabel="update time (ms)",
        title=f"{run.updates_per_second:.0f} updates/s",
    )
    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=dpi, format=Path(path).suffix[1:] or "png"))
