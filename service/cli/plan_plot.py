"""`ceci plan --png`: draw a plan on the floor (x, y) with matplotlib's Agg backend, as the
viewer (service/api/static/viewer.js) does: room areas, objects coloured by p(affordance),
ranked targets, the route along its travel paths; adjustText keeps the labels clear.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from itertools import pairwise
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from model.graph.scene_graph import Layer, Node, SceneGraph
from service.cli.affordance import reason_lines

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.transforms import Bbox

XY = tuple[float, float]
ROUTE_COLOUR = "#c0392b"
AREA_COLOUR = "#eef2f6"
GENERIC_ROOM_LABELS = frozenset({"room", "region", "unknown", ""})
REGION_LABEL_KEYS = ("mp3d_region_label", "region_label")
LABEL_GID = "label"  # gid prefix of every label ("label:<anchor id>"; the tests read them)
START_GID = "start"
# Scatter keywords of each kind of marker.
_MARK: dict[str, dict[str, Any]] = {
    "place": {"marker": "s", "s": 10, "color": "#95a5a6", "zorder": 3},
    "other": {"s": 14, "color": "#a3acb5", "zorder": 4, "label": "other object"},
    "candidate": {"cmap": "viridis", "vmin": 0, "vmax": 1, "ec": "#1d2733", "lw": 0.8, "zorder": 5},
    "target": {"s": 210, "fc": "none", "ec": ROUTE_COLOUR, "lw": 1.8, "zorder": 5},
    "room": {"marker": "s", "s": 70, "fc": "white", "ec": "#34495e", "lw": 1.4, "zorder": 6},
    "start": {"marker": "*", "s": 260, "c": ROUTE_COLOUR, "ec": "white", "lw": 0.8, "zorder": 9},
}
# Text keywords of each kind of label, and the side of its anchor it starts on.
_LABEL: dict[str, tuple[dict[str, Any], str]] = {
    "room": ({"fontsize": 9.5, "fontweight": "bold", "color": "#1d2733"}, "right"),
    "start": ({"fontsize": 9, "color": ROUTE_COLOUR}, "left"),
    "target": ({"fontsize": 9, "fontweight": "bold", "color": "#7b1f15"}, "right"),
    "reasons": ({"fontsize": 7.5, "color": "#3d4853"}, "below"),
    "cost": ({"fontsize": 8.5, "color": ROUTE_COLOUR}, "below"),
    "minor": ({"fontsize": 8, "color": "#5b6776"}, "right"),
}
# A label's first place: pixels from its anchor (clear of the start's star, the largest
# marker), and its alignment there.
_SIDES = {"right": ((14, 0), "left", "center"), "left": ((-14, 0), "right", "center")}
_SIDES["below"] = ((0, -14), "center", "top")
_BOX: dict[str, Any] = {"boxstyle": "square,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.85}
_CIRCLE: dict[str, Any] = dict(boxstyle="circle,pad=0.25", fc="white", ec=ROUTE_COLOUR, lw=1.2)
_NUMBER: dict[str, Any] = dict(ha="center", va="center", fontsize=8.5, fontweight="bold", zorder=10)
_NUMBER |= {"color": ROUTE_COLOUR, "bbox": _CIRCLE}
_ROUTE: dict[str, Any] = {"color": ROUTE_COLOUR, "lw": 2.4, "solid_joinstyle": "round", "zorder": 7}
_ARROW: dict[str, Any] = dict(arrowstyle="-|>", color=ROUTE_COLOUR, lw=0, mutation_scale=16)
_ARROW["shrinkB"] = 7
# adjustText's settings: a fixed number of steps, so that the drawing is reproducible.
_ADJUST: dict[str, Any] = {"iter_lim": 120, "expand": (1.1, 1.3), "force_static": (0.3, 0.5)}
_ADJUST |= {"force_pull": 0.002, "pull_threshold": 25, "avoid_self": False}
_ADJUST |= {"prevent_crossings": False}  # no arrows of its own: the leaders are drawn after


class PlotError(ValueError):
    """The graph cannot be drawn (no positions to place it by)."""


def room_name(node: Node) -> str:
    """ "id · label"; a generic label ("room") gives way to the metadata's region label."""
    label = node.label
    if label.strip().lower() in GENERIC_ROOM_LABELS:
        for key in REGION_LABEL_KEYS:
            region = node.metadata.get(key) if node.metadata else None
            if isinstance(region, str) and region.strip():
                label = region.strip()
                break
    return f"{node.id} · {label}" if label and label != node.id else node.id


def node_positions(graph: SceneGraph) -> dict[str, XY]:
    """(x, y) of every node; a room or place without one gets its objects' mean."""
    out: dict[str, XY] = {n.id: (n.position[0], n.position[1]) for n in graph if n.position}
    for node in [*graph.nodes_in(Layer.PLACE), *graph.nodes_in(Layer.ROOM)]:
        if node.layer is Layer.ROOM:
            objs = graph.objects_in_room(node.id)
        else:
            objs = [c for c in graph.children(node.id) if graph.node(c).layer is Layer.OBJECT]
        pts = [out[o] for o in objs if o in out]
        if node.id not in out and pts:
            out[node.id] = tuple(map(float, np.mean(pts, axis=0)))  # type: ignore[assignment]
    return out


def _bbox(node: Node) -> tuple[XY, XY] | None:
    meta: Mapping[str, Any] = node.metadata or {}
    try:
        box = np.asarray([meta["bbox_min"][:2], meta["bbox_max"][:2]], dtype=np.float64)
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    ok = box.shape == (2, 2) and np.isfinite(box).all()
    return ((box[0, 0], box[0, 1]), (box[1, 0], box[1, 1])) if ok else None


def _area(ax: Axes, graph: SceneGraph, room: Node, pos: dict[str, XY]) -> None:
    """A room's light area: its bounding box, else the convex hull of it and its objects."""
    from matplotlib.patches import Polygon, Rectangle
    from scipy.spatial import ConvexHull, QhullError

    box = _bbox(room)
    if box is not None:
        (x0, y0), (x1, y1) = box
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fc=AREA_COLOUR, ec="#c3ccd6", zorder=1))
        return
    pts = np.array([pos[o] for o in graph.objects_in_room(room.id) if o in pos] + [pos[room.id]])
    try:
        hull = pts[ConvexHull(pts).vertices]
    except (QhullError, ValueError):  # fewer than 3 points, or all on a line
        return
    ax.add_patch(Polygon(hull, fc=AREA_COLOUR, ec=AREA_COLOUR, lw=18, joinstyle="round", zorder=1))


def _legs(plan: Mapping[str, Any], pos: dict[str, XY], start: Sequence[float] | str) -> list[Any]:
    """Each leg of the route as an [n, 2] array: the positions along its travel path, the
    first leg from the start position when the start is a point."""
    legs, prev = [], start if isinstance(start, str) else None
    for i, visit in enumerate(plan["room_order"]):
        path = visit.get("path") or ([prev, visit["room"]] if prev else [visit["room"]])
        pts = [pos[n] for n in path if n in pos]
        if i == 0 and not isinstance(start, str):
            pts.insert(0, (float(start[0]), float(start[1])))
        legs.append(np.array(pts, dtype=float).reshape(-1, 2))
        prev = str(visit["room"])
    return legs


def _along(pts: Any, fraction: float) -> XY:
    """The point `fraction` of the way along the polyline `pts` ([n, 2], n ≥ 2)."""
    run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])  # [n]
    x, y = (np.interp(fraction * run[-1], run, pts[:, i]) for i in (0, 1))
    return float(x), float(y)


def render_plan(graph: SceneGraph, plan: Mapping[str, Any], start: Sequence[float] | str) -> Figure:
    """The figure of `plan` (the POST /plan body) over `graph`; `start` is a point or node id.
    Raises PlotError when no node has a position."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    pos = node_positions(graph)
    if not pos:
        raise PlotError("the graph has no node positions, so it cannot be drawn")
    task, aff = plan["task"], str(plan["task"]["affordance"])
    probs = {str(n["id"]): float(n["affordances"].get(aff, 0.0)) for n in plan["affordances"]}
    ranks = {str(t["id"]): i + 1 for i, t in enumerate(plan["targets"])}
    unit = "hops" if any("hop counts" in w for w in plan.get("warnings", ())) else "m"
    start_xy = pos.get(start) if isinstance(start, str) else (float(start[0]), float(start[1]))
    rooms = [r for r in graph.nodes_in(Layer.ROOM) if r.id in pos]
    objects = [o for o in graph.nodes_in(Layer.OBJECT) if o.id in pos]
    extent = [*pos.values(), *([start_xy] if start_xy else [])]
    extent += [p for r in rooms for p in (_bbox(r) or ())]
    (x0, y0), (x1, y1) = np.min(extent, axis=0), np.max(extent, axis=0)
    pad = 0.08 * max(x1 - x0, y1 - y0, 1.0)

    fig = Figure(figsize=(11.0, 8.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set(aspect="equal", xlim=(x0 - pad, x1 + pad), ylim=(y0 - pad, y1 + pad))
    ax.set(xlabel="x (m)", ylabel="y (m)")
    ax.grid(True, color="0.93", lw=0.8, zorder=0)
    title = f"{task.get('text') or task['category'] + ':' + aff}: {task['category']} → {aff}"
    figures = f"expected cost {plan['expected_cost']:.1f} {unit}, success "
    ax.set_title(f"{title}   ({figures}{plan['success_probability']:.2f})", fontsize=11)

    def mark(kind: str, nodes: Sequence[Node], **extra: Any) -> Any:
        xs, ys = [pos[n.id][0] for n in nodes], [pos[n.id][1] for n in nodes]
        return ax.scatter(xs, ys, **(_MARK[kind] | extra))

    for r in rooms:
        _area(ax, graph, r, pos)
    for e in graph.adjacent_edges():
        if e.source in pos and e.target in pos:
            xs, ys = zip(pos[e.source], pos[e.target], strict=True)
            ax.plot(xs, ys, ls=(0, (5, 4)), lw=1.1, color="#a8b3bf", zorder=2)
    mark("place", [p for p in graph.nodes_in(Layer.PLACE) if p.id in pos])
    others = [o for o in objects if o.id not in probs]
    cands = [o for o in objects if o.id in probs]
    markers = [mark("other", others), mark("room", rooms, label="room (id · label)")]
    if cands:
        sizes, colours = [90 if o.id in ranks else 55 for o in cands], [probs[o.id] for o in cands]
        what = f"{task['category']} (colour: p({aff}))"
        markers.append(mark("candidate", cands, c=colours, s=sizes, label=what))
        fig.colorbar(markers[-1], ax=ax, label=f"p({aff}) of each {task['category']}", shrink=0.7)
        mark("target", [o for o in cands if o.id in ranks], label="#k target (ranked)")
    legs = _legs(plan, pos, start)
    for k, pts in enumerate(legs):
        if len(pts) >= 2:
            label = "route along travel paths" if k == len(legs) - 1 else None
            ax.plot(*pts.T, **_ROUTE, label=label)
            ax.annotate("", xy=pts[-1], xytext=pts[-2], zorder=7, arrowprops=_ARROW)
            markers.append(ax.text(*_along(pts, 0.4), str(k + 1), **_NUMBER))
    start_marker = None
    if start_xy is not None:
        start_marker = ax.scatter(*start_xy, **_MARK["start"], label="start", gid=START_GID)
        markers.append(start_marker)

    # (text, anchor id, where, kind), most important first.
    labels = [(room_name(r), r.id, pos[r.id], "room") for r in rooms]
    labels += [("start", START_GID, start_xy, "start")] if start_xy is not None else []
    labels += [(f"#{ranks[t]} {t}", t, pos[t], "target") for t in ranks if t in pos]
    labels += [(text, t, pos[t], "reasons") for t, text in reason_lines(plan).items()]
    for k, v in enumerate(plan["room_order"]):
        if str(v["room"]) in pos:
            text = f"visit {k + 1}: {float(v['arrival_cost']):.1f} {unit}"
            labels.append((text, str(v["room"]), pos[str(v["room"])], "cost"))
    major = len(labels)
    labels += [(o.id, o.id, pos[o.id], "minor") for o in cands if o.id not in ranks]
    labels += [(o.id, o.id, pos[o.id], "minor") for o in others]
    _place_labels(fig, ax, labels, major, markers, legs, start_marker)
    ax.legend(loc="upper left", bbox_to_anchor=(1.22, 1.0), fontsize=9, frameon=False)
    return fig


Label = tuple[str, str, XY, str]  # text, anchor id, where, kind (a key of `_LABEL`)


def _place_labels(
    fig: Figure,
    ax: Axes,
    labels: list[Label],
    major: int,
    obstacles: list[Any],
    legs: list[Any],
    start: Any,
) -> None:
    """Spread the first `major` labels with adjustText clear of `obstacles` and the route; then
    move each label the least way clear of those kept (or drop it), joined to its anchor."""
    from adjustText import adjust_text
    from matplotlib.patches import FancyArrowPatch
    from matplotlib.transforms import Bbox

    fig.draw_without_rendering()  # the final transforms
    to_px, to_data = ax.transData.transform, ax.transData.inverted().transform
    texts = []
    for text, anchor, where, kind in labels:
        style, side = _LABEL[kind]
        offset, ha, va = _SIDES[side]
        at = to_data(np.add(to_px(where), offset))
        gid = f"{LABEL_GID}:{anchor}"
        texts.append(
            ax.text(at[0], at[1], text, gid=gid, ha=ha, va=va, zorder=11, bbox=_BOX, **style)
        )
    # The route, sampled every metre: points to keep clear of.
    pairs = [(a, b) for leg in legs for a, b in pairwise(leg)]
    route = [np.linspace(a, b, 2 + int(math.dist(a, b))) for a, b in pairs]
    xs, ys = np.concatenate(route).T if route else ([], [])
    fixed = _pixel_boxes(ax, obstacles)  # the obstacles, then the route's points
    fixed += [Bbox([p - 2, p + 2]) for p in to_px(np.column_stack([xs, ys]))]
    if major:  # the obstacles with 3-pixel margins, in data coordinates
        boxes = [b.padded(3).transformed(ax.transData.inverted()) for b in fixed]
        adjust_text(texts[:major], objects=boxes, ax=ax, **_ADJUST)
    kept = [] if start is None else _pixel_boxes(ax, [start])
    for i, (artist, (_, _, where, _)) in enumerate(zip(texts, labels, strict=True)):
        extent = _pixel_boxes(ax, [artist])[0]
        shift = _clearing_shift(extent, kept if i < major else kept + fixed)
        if shift is None:
            artist.remove()
            continue
        artist.set_position(tuple(to_data(to_px(artist.get_position()) + shift)))
        kept.append(extent.translated(*shift))
        if math.dist(to_px(where), kept[-1].get_points().mean(axis=0)) > 18:
            leader = FancyArrowPatch(
                artist.get_position(), where, patchA=artist.get_bbox_patch(), arrowstyle="-"
            )
            ax.add_patch(leader).set(color="#8795a1", lw=0.7, zorder=10)


def _clearing_shift(extent: Bbox, kept: list[Bbox]) -> tuple[float, float] | None:
    """The shortest x or y shift (pixels, at most two label heights) taking `extent` clear of
    `kept`; None when there is none."""
    hits = [b for b in kept if extent.overlaps(b)]
    shifts = [(0.0, 0.0)] if not hits else []
    for b in hits:
        shifts += [(b.x1 - extent.x0 + 1, 0.0), (b.x0 - extent.x1 - 1, 0.0)]
        shifts += [(0.0, b.y1 - extent.y0 + 1), (0.0, b.y0 - extent.y1 - 1)]
    for dx, dy in sorted(shifts, key=lambda d: abs(d[0]) + abs(d[1])):
        if abs(dx) + abs(dy) > 2 * extent.height:
            break
        if not any(extent.translated(dx, dy).overlaps(b) for b in kept):
            return dx, dy
    return None


def _pixel_boxes(ax: Axes, artists: list[Any]) -> list[Bbox]:
    """The pixel extents of each scatter marker and each other artist in `artists`."""
    from matplotlib.collections import PathCollection
    from matplotlib.transforms import Bbox

    renderer = ax.figure.canvas.get_renderer()  # type: ignore[attr-defined]
    boxes = []
    for artist in artists:
        if not isinstance(artist, PathCollection):
            boxes.append(artist.get_window_extent(renderer))
            continue
        centres = ax.transData.transform(artist.get_offsets())  # [n, 2]
        sizes = np.broadcast_to(artist.get_sizes(), len(centres))  # [n], points²
        radii = np.sqrt(sizes) / 2 * ax.figure.dpi / 72  # [n], pixels
        boxes += [Bbox([c - r, c + r]) for c, r in zip(centres, radii, strict=True)]
    return boxes


def draw_plan(
    graph: SceneGraph, plan: Mapping[str, Any], start: Sequence[float] | str, path: str | Path
) -> Path:
    """Write `render_plan` as a PNG (atomically: the previous file or the whole new one).
    Raises OutputWriteError naming `path`."""
    from model.files import atomic_output

    out = Path(path)
    figure = render_plan(graph, plan, start)
    with atomic_output(out) as f:
        figure.savefig(f, format="png", bbox_inches="tight")
    return out
