"""A check that a matplotlib figure is readable: nothing cut off, every shown axis labelled.

:func:`assert_readable` draws the figure with an Agg canvas and fails, naming the figure, the axes
and the text, when

* a drawn text (tick label, axis label, title, suptitle, legend text, annotation) reaches outside
  the figure (1 pixel of tolerance);
* a visible legend reaches outside the figure;
* drawn texts of different axes (or of an axes and the figure: suptitle, figure legend) overlap,
  or a text runs into another axes (e.g. a long title into the panel's colour bar);
* a visible 2-D axes shows tick labels on an axis without a label on that axis: the x and y axes
  of a plot, the long axis of a colour bar; a 3-D axes needs x, y and z labels. An axes that is
  off (``ax.axis("off")``) or invisible is exempt, and so is an axis that shows no tick labels
  (e.g. the inner axes of shared subplots).

Call it before the figure is first drawn or saved: it judges the drawing that ``savefig`` would
make of a fresh figure (constrained layout does not always settle in one draw).
"""

from __future__ import annotations

from contextlib import contextmanager

import matplotlib.text
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.legend import Legend

TOLERANCE = 1.0  # pixels


@contextmanager
def _recording_texts():
    """Record ``(text, window extent)`` of every Text drawn while inside (extents taken as drawn)."""
    drawn: list[tuple[matplotlib.text.Text, object]] = []
    original = matplotlib.text.Text.draw

    def draw(self, renderer):
        original(self, renderer)
        if renderer is not None and self.get_visible() and self.get_text().strip():
            # the text's own box, as drawn (an annotation's arrow is not a text)
            drawn.append((self, matplotlib.text.Text.get_window_extent(self, renderer)))

    matplotlib.text.Text.draw = draw
    try:
        yield drawn
    finally:
        matplotlib.text.Text.draw = original


def _axes_name(ax: Axes | None, index: dict) -> str:
    if ax is None:
        return "the figure"
    title = " / ".join(t for t in (ax.get_title(loc) for loc in ("left", "center", "right")) if t)
    if hasattr(ax, "_colorbar"):
        label = ax._colorbar.long_axis.get_label_text() if hasattr(ax._colorbar, "long_axis") else ""
        return f"colour bar {label!r}" if label else f"a colour bar (axes #{index.get(ax, '?')})"
    return f"axes {title!r}" if title else f"axes #{index.get(ax, '?')} (untitled)"


def _canvas(fig: Figure):
    """An Agg canvas for ``fig`` (a library ``Figure(...)`` has a base canvas that cannot draw)."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        return FigureCanvasAgg(fig)
    return fig.canvas


def _root(fig) -> Figure:
    while getattr(fig, "_parent", None) is not None:
        fig = fig._parent
    return fig


def _owners(fig: Figure, axes: list[Axes]) -> dict[int, Axes]:
    """``id(text) -> axes`` for the texts that belong to an axes: tick and axis labels, offset
    texts, titles, legend texts (tick labels know no axes of their own)."""
    owner: dict[int, Axes] = {}
    for ax in axes:
        for text in ax.findobj(lambda a: isinstance(a, matplotlib.text.Text)):
            owner.setdefault(id(text), ax)
        for axis in ax._axis_map.values():
            for tick in (*axis.majorTicks, *axis.minorTicks):
                owner[id(tick.label1)] = owner[id(tick.label2)] = ax
    return owner


def _tick_labels(axis) -> set[int]:
    return {id(label) for tick in (*axis.majorTicks, *axis.minorTicks) for label in (tick.label1, tick.label2)}


def problems(fig: Figure, name: str = "", dpi: float | None = None) -> list[str]:
    """Every readability problem of ``fig`` (empty when readable), each a line naming figure,
    axes and text. ``dpi``: draw at this resolution (as ``savefig(dpi=...)`` would)."""
    fig = _root(fig)
    label = f"figure {name!r}" if name else "figure"
    canvas = _canvas(fig)
    old_dpi = fig.dpi
    if dpi is not None and dpi != "figure":
        fig.dpi = dpi
    try:
        with _recording_texts() as drawn:
            canvas.draw()
        renderer = canvas.get_renderer()
        box = fig.bbox
        width, height = box.width, box.height
        axes = fig.findobj(lambda a: isinstance(a, Axes))
        index = {ax: i for i, ax in enumerate(dict.fromkeys(axes))}
        found: list[str] = []

        def outside(extent) -> list[str]:
            sides = []
            if extent.x0 < -TOLERANCE:
                sides.append(f"left by {-extent.x0:.0f} px")
            if extent.x1 > width + TOLERANCE:
                sides.append(f"right by {extent.x1 - width:.0f} px")
            if extent.y0 < -TOLERANCE:
                sides.append(f"bottom by {-extent.y0:.0f} px")
            if extent.y1 > height + TOLERANCE:
                sides.append(f"top by {extent.y1 - height:.0f} px")
            return sides

        owner = _owners(fig, list(index))
        for text, extent in drawn:
            sides = outside(extent)
            if sides:
                found.append(
                    f"{label}, {_axes_name(owner.get(id(text)), index)}: the text {text.get_text()!r} is cut off "
                    f"(outside the figure at the {', '.join(sides)})"
                )

        latest = {id(text): (text, extent) for text, extent in drawn}  # a text drawn twice: where it ended
        placed = list(latest.values())
        for i, (text, extent) in enumerate(placed):
            mine = owner.get(id(text))
            for other, where in placed[i + 1 :]:
                theirs = owner.get(id(other))
                if theirs is mine:
                    continue  # texts of one axes (e.g. an annotation on a tick label) are its own affair
                if _overlap(extent, where):
                    found.append(
                        f"{label}: the text {text.get_text()!r} of {_axes_name(mine, index)} overlaps the text "
                        f"{other.get_text()!r} of {_axes_name(theirs, index)}"
                    )

        def on(ax) -> bool:
            return ax.get_visible() and (ax._axis3don if ax.name == "3d" else ax.axison)

        boxes = [(ax, ax.get_window_extent(renderer)) for ax in index if on(ax)]
        for text, extent in placed:
            mine = owner.get(id(text))
            for ax, box in boxes:
                related = mine is not None and (
                    ax in mine.child_axes or mine in ax.child_axes or ax._twinned_axes.joined(ax, mine)
                )
                if ax is mine or related:
                    continue  # its own axes, an inset of it, or a twin on the same box
                if _overlap(extent, box):
                    found.append(
                        f"{label}: the text {text.get_text()!r} of {_axes_name(mine, index)} runs into "
                        f"{_axes_name(ax, index)}"
                    )

        for legend in fig.findobj(lambda a: isinstance(a, Legend)):
            if not legend.get_visible():
                continue
            sides = outside(legend.get_window_extent(renderer))
            if sides:
                texts = [t.get_text() for t in legend.get_texts()][:3]
                holder = legend.axes if isinstance(getattr(legend, "parent", None), Axes) else None
                found.append(
                    f"{label}, {_axes_name(holder, index)}: the legend {texts} reaches outside the figure "
                    f"({', '.join(sides)})"
                )

        shown = {id(text) for text, _ in drawn}
        for ax in index:
            if not on(ax):
                continue
            where = f"{label}, {_axes_name(ax, index)}"
            if hasattr(ax, "_colorbar"):
                colorbar = ax._colorbar
                long = getattr(colorbar, "long_axis", ax.yaxis if colorbar.orientation == "vertical" else ax.xaxis)
                if not long.get_label_text().strip():
                    found.append(f"{where}: the colour bar has no label on its long axis")
                continue
            if ax.name == "3d":
                for letter in "xyz":
                    axis = getattr(ax, f"{letter}axis")
                    if axis.get_visible() and not axis.get_label_text().strip():
                        found.append(f"{where}: the 3-D axes has no {letter} label")
                continue
            for letter in "xy":
                axis = getattr(ax, f"{letter}axis")
                ticks = _tick_labels(axis) & shown
                if axis.get_visible() and ticks and not (axis.label.get_visible() and axis.get_label_text().strip()):
                    found.append(f"{where}: the {letter} axis shows tick labels but has no {letter} label")
        return found
    finally:
        if dpi is not None and dpi != "figure":
            fig.dpi = old_dpi


def _overlap(a, b) -> bool:
    """Whether two display boxes overlap by more than the tolerance both ways."""
    dx = min(a.x1, b.x1) - max(a.x0, b.x0)
    dy = min(a.y1, b.y1) - max(a.y0, b.y0)
    return dx > TOLERANCE and dy > TOLERANCE


def assert_readable(fig: Figure, name: str = "", dpi: float | None = None) -> None:
    """Fail, listing every problem, unless ``fig`` is readable (module docstring)."""
    found = problems(fig, name, dpi)
    assert not found, "unreadable figure:\n  " + "\n  ".join(found)
