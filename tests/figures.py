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
from dataclasses import dataclass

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


@dataclass(frozen=True)
class _Drawing:
    """A drawn figure, as the checks below see it.

    Attributes:
        label: how the messages name the figure.
        index: every axes (colour bars included) and its number.
        owner: ``id(text) -> axes`` (:func:`_owners`).
        width: the figure's width in pixels.
        height: its height in pixels.
    """

    label: str
    index: dict[Axes, int]
    owner: dict[int, Axes]
    width: float
    height: float

    def name(self, ax: Axes | None) -> str:
        return _axes_name(ax, self.index)

    def outside(self, extent) -> list[str]:
        """The sides of the figure a display box reaches beyond, and by how much."""
        sides = []
        if extent.x0 < -TOLERANCE:
            sides.append(f"left by {-extent.x0:.0f} px")
        if extent.x1 > self.width + TOLERANCE:
            sides.append(f"right by {extent.x1 - self.width:.0f} px")
        if extent.y0 < -TOLERANCE:
            sides.append(f"bottom by {-extent.y0:.0f} px")
        if extent.y1 > self.height + TOLERANCE:
            sides.append(f"top by {extent.y1 - self.height:.0f} px")
        return sides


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
        axes = fig.findobj(lambda a: isinstance(a, Axes))
        index = {ax: i for i, ax in enumerate(dict.fromkeys(axes))}
        d = _Drawing(label, index, _owners(fig, list(index)), fig.bbox.width, fig.bbox.height)
        latest = {id(text): (text, extent) for text, extent in drawn}  # a text drawn twice: where it ended
        placed = list(latest.values())
        boxes = [(ax, ax.get_window_extent(renderer)) for ax in index if _on(ax)]
        return [
            *_cut_off_texts(d, drawn),
            *_overlapping_texts(d, placed),
            *_texts_into_axes(d, placed, boxes),
            *_legends_outside(d, fig, renderer),
            *_unlabelled_axes(d, {id(text) for text, _ in drawn}),
        ]
    finally:
        if dpi is not None and dpi != "figure":
            fig.dpi = old_dpi


def _on(ax: Axes) -> bool:
    """Whether ``ax`` is shown with its axes (not off, not invisible)."""
    return ax.get_visible() and (ax._axis3don if ax.name == "3d" else ax.axison)


def _cut_off_texts(d: _Drawing, drawn: list) -> list[str]:
    """Texts that reach outside the figure."""
    found = []
    for text, extent in drawn:
        sides = d.outside(extent)
        if sides:
            found.append(
                f"{d.label}, {d.name(d.owner.get(id(text)))}: the text {text.get_text()!r} is cut off "
                f"(outside the figure at the {', '.join(sides)})"
            )
    return found


def _overlapping_texts(d: _Drawing, placed: list) -> list[str]:
    """Texts of different axes (or of an axes and the figure) that overlap."""
    found = []
    for i, (text, extent) in enumerate(placed):
        mine = d.owner.get(id(text))
        for other, where in placed[i + 1 :]:
            theirs = d.owner.get(id(other))
            if theirs is mine:
                continue  # texts of one axes (e.g. an annotation on a tick label) are its own affair
            if _overlap(extent, where):
                found.append(
                    f"{d.label}: the text {text.get_text()!r} of {d.name(mine)} overlaps the text "
                    f"{other.get_text()!r} of {d.name(theirs)}"
                )
    return found


def _texts_into_axes(d: _Drawing, placed: list, boxes: list) -> list[str]:
    """Texts that run into the box of another (shown) axes."""
    found = []
    for text, extent in placed:
        mine = d.owner.get(id(text))
        for ax, box in boxes:
            related = mine is not None and (
                ax in mine.child_axes or mine in ax.child_axes or ax._twinned_axes.joined(ax, mine)
            )
            if ax is mine or related:
                continue  # its own axes, an inset of it, or a twin on the same box
            if _overlap(extent, box):
                found.append(f"{d.label}: the text {text.get_text()!r} of {d.name(mine)} runs into {d.name(ax)}")
    return found


def _legends_outside(d: _Drawing, fig: Figure, renderer) -> list[str]:
    """Visible legends that reach outside the figure."""
    found = []
    for legend in fig.findobj(lambda a: isinstance(a, Legend)):
        if not legend.get_visible():
            continue
        sides = d.outside(legend.get_window_extent(renderer))
        if sides:
            texts = [t.get_text() for t in legend.get_texts()][:3]
            holder = legend.axes if isinstance(getattr(legend, "parent", None), Axes) else None
            found.append(
                f"{d.label}, {d.name(holder)}: the legend {texts} reaches outside the figure ({', '.join(sides)})"
            )
    return found


def _unlabelled_axes(d: _Drawing, shown: set[int]) -> list[str]:
    """Shown axes with tick labels (``shown``: the ids of the drawn texts) but no label on that axis."""
    return [
        f"{d.label}, {d.name(ax)}: {missing}" for ax in d.index if _on(ax) for missing in _missing_labels(ax, shown)
    ]


def _missing_labels(ax: Axes, shown: set[int]) -> list[str]:
    """What labels ``ax`` lacks: a colour bar's on its long axis, a 3-D axes' x, y, z, a plot's x and y
    where it shows tick labels."""
    if hasattr(ax, "_colorbar"):
        colorbar = ax._colorbar
        long = getattr(colorbar, "long_axis", ax.yaxis if colorbar.orientation == "vertical" else ax.xaxis)
        return [] if long.get_label_text().strip() else ["the colour bar has no label on its long axis"]
    missing = []
    if ax.name == "3d":
        for letter in "xyz":
            axis = getattr(ax, f"{letter}axis")
            if axis.get_visible() and not axis.get_label_text().strip():
                missing.append(f"the 3-D axes has no {letter} label")
        return missing
    for letter in "xy":
        axis = getattr(ax, f"{letter}axis")
        ticks = _tick_labels(axis) & shown
        if axis.get_visible() and ticks and not (axis.label.get_visible() and axis.get_label_text().strip()):
            missing.append(f"the {letter} axis shows tick labels but has no {letter} label")
    return missing


def _overlap(a, b) -> bool:
    """Whether two display boxes overlap by more than the tolerance both ways."""
    dx = min(a.x1, b.x1) - max(a.x0, b.x0)
    dy = min(a.y1, b.y1) - max(a.y0, b.y0)
    return dx > TOLERANCE and dy > TOLERANCE


def assert_readable(fig: Figure, name: str = "", dpi: float | None = None) -> None:
    """Fail, listing every problem, unless ``fig`` is readable (module docstring)."""
    found = problems(fig, name, dpi)
    assert not found, "unreadable figure:\n  " + "\n  ".join(found)
