"""`ceci plan --png`: draw a plan on the floor (x, y), with matplotlib's Agg backend.

The drawing rules are the viewer's (service/api/static/viewer.js):

- rooms are squares named "id · label" (a Matterport room's generic label "room" gives way to
  its region label), over a light area: their bounding box when the metadata has one
  (`bbox_min`/`bbox_max`), else the hull of their objects;
- objects are dots, the task's candidates coloured by p(affordance) on one scale with a colour
  bar, the ranked targets ringed and labelled "#k id";
- the route follows each leg's travel path (`room_order[i].path`, the shortest path over
  `adjacent` edges that the cost measures), legs numbered, with the arrival cost at each room;
- labels are placed greedily, most important first (rooms, start, targets, arrival costs, other
  candidates, other objects), each at the first spot around its anchor that overlaps no other
  label, no marker (the start marker included) and no route line; a label with no free spot is
  left out;
- axes are in metres.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from model.graph.scene_graph import Layer, Node, SceneGraph
from service.cli.plan_reasons import reason_lines

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

XY = tuple[float, float]
ROUTE_COLOUR = "#c0392b"
GENERIC_ROOM_LABELS = frozenset({"room", "region", "unknown", ""})
REGION_LABEL_KEYS = ("mp3d_region_label", "region_label")
LABEL_GID = "label"  # gid prefix of every placed label (the tests read them back)
START_GID = "start"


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


def _mean(points: Sequence[XY]) -> XY:
    return (sum(p[0] for p in points) / len(points), sum(p[1] for p in points) / len(points))


def node_positions(graph: SceneGraph) -> dict[str, XY]:
    """(x, y) of every node that has one; a room or place without one gets the mean of its
    positioned objects (as the planner's travel costs do)."""
    out: dict[str, XY] = {n.id: (n.position[0], n.position[1]) for n in graph if n.position}
    for layer in (Layer.PLACE, Layer.ROOM):
        for node in graph.nodes_in(layer):
            if node.id in out:
                continue
            if layer is Layer.ROOM:
                objs = graph.objects_in_room(node.id)
            else:
                objs = [c for c in graph.children(node.id) if graph.node(c).layer is Layer.OBJECT]
            pts = [out[o] for o in objs if o in out]
            if pts:
                out[node.id] = _mean(pts)
    return out


def room_positions(graph: SceneGraph) -> dict[str, XY]:
    """Each room's (x, y): its own position, else the mean of its objects' positions."""
    positions = node_positions(graph)
    return {r.id: positions[r.id] for r in graph.nodes_in(Layer.ROOM) if r.id in positions}


# ---------------------------------------------------------------------- label placement
@dataclass(frozen=True, slots=True)
class Box:
    """A rectangle in display pixels (y up), owned by a marker or a label."""

    x: float
    y: float
    w: float
    h: float
    owner: str

    def overlaps(self, other: Box) -> bool:
        return (
            self.x < other.x + other.w
            and other.x < self.x + self.w
            and self.y < other.y + other.h
            and other.y < self.y + self.h
        )


class LabelPlacer:
    """Greedy placement: boxes kept in a grid of `cell`-pixel buckets; the viewer's rule."""

    def __init__(self, bounds: tuple[float, float, float, float], cell: float = 40.0):
        self.bounds = bounds  # x0, y0, x1, y1: labels stay inside
        self.cell = cell
        self.grid: dict[tuple[int, int], list[Box]] = {}

    def _cells(self, b: Box) -> list[tuple[int, int]]:
        c = self.cell
        xs = range(math.floor(b.x / c), math.floor((b.x + b.w) / c) + 1)
        ys = range(math.floor(b.y / c), math.floor((b.y + b.h) / c) + 1)
        return [(i, j) for i in xs for j in ys]

    def add(self, box: Box) -> None:
        for key in self._cells(box):
            self.grid.setdefault(key, []).append(box)

    def free(self, box: Box, ignore: str) -> bool:
        x0, y0, x1, y1 = self.bounds
        if box.x < x0 or box.y < y0 or box.x + box.w > x1 or box.y + box.h > y1:
            return False
        return not any(
            o.owner != ignore and box.overlaps(o)
            for k in self._cells(box)
            for o in self.grid.get(k, ())
        )

    def place(
        self, x: float, y: float, w: float, h: float, r: float, anchor: str, owner: str, rings: int
    ) -> tuple[Box, bool] | None:
        """The first free w×h spot around (x, y), beside a marker of radius r: (box, far)."""
        for ring in range(rings):
            g = r + 3 + ring * (h + 4)
            d = g * 0.7
            spots = [
                (x + g, y - h / 2),
                (x - g - w, y - h / 2),
                (x - w / 2, y + g),
                (x - w / 2, y - g - h),
                (x + d, y + d),
                (x + d, y - d - h),
                (x - d - w, y + d),
                (x - d - w, y - d - h),
            ]
            for bx, by in spots:
                box = Box(bx, by, w, h, owner)
                if self.free(box, anchor):
                    self.add(box)
                    return box, ring > 0
        return None


# ---------------------------------------------------------------------- drawing
def _hull(points: list[XY]) -> list[XY]:
    pts = sorted(set(points))
    if len(pts) < 3:
        return pts

    def cross(o: XY, a: XY, b: XY) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[XY] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[XY] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def _bbox(node: Node) -> tuple[XY, XY] | None:
    meta = node.metadata or {}
    lo, hi = meta.get("bbox_min"), meta.get("bbox_max")
    ok = all(
        isinstance(v, list | tuple)
        and len(v) >= 2
        and all(isinstance(c, int | float) and math.isfinite(c) for c in v[:2])
        for v in (lo, hi)
    )
    if not ok:
        return None
    assert isinstance(lo, list | tuple) and isinstance(hi, list | tuple)
    return (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1]))


def _objects_under(graph: SceneGraph, room: str) -> list[str]:
    return graph.objects_in_room(room)


def render_plan(graph: SceneGraph, plan: Mapping[str, Any], start: Sequence[float] | str) -> Figure:
    """The figure of `plan` (the POST /plan body) over `graph`; `start` is a point or node id.

    Raises PlotError when no node has a position.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon, Rectangle

    pos = node_positions(graph)
    if not pos:
        raise PlotError("the graph has no node positions, so it cannot be drawn")
    task = plan["task"]
    aff = str(task["affordance"])
    probs = {str(n["id"]): float(n["affordances"].get(aff, 0.0)) for n in plan["affordances"]}
    ranks = {str(t["id"]): i + 1 for i, t in enumerate(plan["targets"])}
    unit = "hops" if any("hop counts" in w for w in plan.get("warnings", ())) else "m"

    start_node: str | None = None
    start_xy: XY | None = None
    if isinstance(start, str):
        start_node = start
        start_xy = pos.get(start)
    else:
        start_xy = (float(start[0]), float(start[1]))

    rooms = [r for r in graph.nodes_in(Layer.ROOM) if r.id in pos]
    objects = [o for o in graph.nodes_in(Layer.OBJECT) if o.id in pos]
    extent: list[XY] = list(pos.values()) + ([start_xy] if start_xy else [])
    for r in rooms:
        box = _bbox(r)
        if box is not None:
            extent += list(box)
    xs, ys = [p[0] for p in extent], [p[1] for p in extent]
    span = max(max(xs) - min(xs), max(ys) - min(ys), 1.0)
    pad = 0.08 * span

    fig = Figure(figsize=(11.0, 8.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlim(min(xs) - pad, max(xs) + pad)
    ax.set_ylim(min(ys) - pad, max(ys) + pad)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="0.93", lw=0.8, zorder=0)
    title = task.get("text") or f"{task['category']}:{aff}"
    ax.set_title(
        f"{title}: {task['category']} → {aff}   (expected cost {plan['expected_cost']:.1f} "
        f"{unit}, success {plan['success_probability']:.2f})",
        fontsize=11,
    )

    # Room areas, adjacency.
    for r in rooms:
        box = _bbox(r)
        if box is not None:
            (x0, y0), (x1, y1) = box
            ax.add_patch(
                Rectangle((x0, y0), x1 - x0, y1 - y0, fc="#eef2f6", ec="#c3ccd6", lw=1, zorder=1)
            )
            continue
        pts = [pos[o] for o in _objects_under(graph, r.id) if o in pos] + [pos[r.id]]
        hull = _hull(pts)
        if len(hull) >= 3:
            ax.add_patch(
                Polygon(
                    hull,
                    closed=True,
                    fc="#eef2f6",
                    ec="#eef2f6",
                    lw=18,
                    joinstyle="round",
                    zorder=1,
                )
            )
    for e in graph.adjacent_edges():
        if e.source in pos and e.target in pos:
            (x0, y0), (x1, y1) = pos[e.source], pos[e.target]
            ax.plot([x0, x1], [y0, y1], ls=(0, (5, 4)), lw=1.1, color="#a8b3bf", zorder=2)
    places = [pos[p.id] for p in graph.nodes_in(Layer.PLACE) if p.id in pos]
    if places:
        ax.scatter(
            [p[0] for p in places],
            [p[1] for p in places],
            marker="s",
            s=10,
            color="#95a5a6",
            zorder=3,
        )

    # Objects.
    others = [o for o in objects if o.id not in probs]
    cands = [o for o in objects if o.id in probs]
    if others:
        ax.scatter(
            [pos[o.id][0] for o in others],
            [pos[o.id][1] for o in others],
            s=14,
            color="#a3acb5",
            zorder=4,
            label="other object",
        )
    if cands:
        coloured = ax.scatter(
            [pos[o.id][0] for o in cands],
            [pos[o.id][1] for o in cands],
            c=[probs[o.id] for o in cands],
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            s=[90 if o.id in ranks else 55 for o in cands],
            edgecolors="#1d2733",
            linewidths=0.8,
            zorder=5,
            label=f"{task['category']} (colour: p({aff}))",
        )
        fig.colorbar(coloured, ax=ax, label=f"p({aff}) of each {task['category']}", shrink=0.7)
        tg = [o for o in cands if o.id in ranks]
        if tg:
            ax.scatter(
                [pos[o.id][0] for o in tg],
                [pos[o.id][1] for o in tg],
                s=210,
                facecolors="none",
                edgecolors=ROUTE_COLOUR,
                linewidths=1.8,
                zorder=5,
                label="#k target (ranked)",
            )
    ax.scatter(
        [pos[r.id][0] for r in rooms],
        [pos[r.id][1] for r in rooms],
        marker="s",
        s=70,
        facecolors="white",
        edgecolors="#34495e",
        linewidths=1.4,
        zorder=6,
        label="room (id · label)",
    )

    # The route along the travel paths.
    legs: list[list[XY]] = []
    prev = start_node
    for i, visit in enumerate(plan["room_order"]):
        path = list(visit.get("path") or ([prev, visit["room"]] if prev else [visit["room"]]))
        pts = [pos[n] for n in path if n in pos]
        if i == 0 and start_xy is not None and start_node is None:
            pts.insert(0, start_xy)
        prev = str(visit["room"])
        legs.append(pts)
    for k, pts in enumerate(legs):
        if len(pts) < 2:
            continue
        ax.plot(
            [p[0] for p in pts],
            [p[1] for p in pts],
            color=ROUTE_COLOUR,
            lw=2.4,
            solid_joinstyle="round",
            zorder=7,
            label="route along travel paths" if k == 0 else None,
        )
        ax.annotate(
            "",
            xy=pts[-1],
            xytext=pts[-2],
            zorder=7,
            arrowprops={
                "arrowstyle": "-|>",
                "color": ROUTE_COLOUR,
                "lw": 0,
                "mutation_scale": 16,
                "shrinkA": 0,
                "shrinkB": 7,
            },
        )
    if start_xy is not None:
        ax.scatter(
            [start_xy[0]],
            [start_xy[1]],
            marker="*",
            s=260,
            color=ROUTE_COLOUR,
            edgecolors="white",
            linewidths=0.8,
            zorder=9,
            label="start",
            gid=START_GID,
        )

    _place_labels(fig, ax, graph, plan, pos, rooms, objects, probs, ranks, legs, start_xy, unit)
    ax.legend(loc="upper left", bbox_to_anchor=(1.22, 1.0), fontsize=9, frameon=False)
    return fig


def _place_labels(
    fig: Figure,
    ax: Axes,
    graph: SceneGraph,
    plan: Mapping[str, Any],
    pos: dict[str, XY],
    rooms: list[Node],
    objects: list[Node],
    probs: dict[str, float],
    ranks: dict[str, int],
    legs: list[list[XY]],
    start_xy: XY | None,
    unit: str,
) -> None:
    """Leg numbers and labels, placed in display pixels clear of each other and the markers."""
    from matplotlib.font_manager import FontProperties

    ax.apply_aspect()
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    to_px = ax.transData.transform
    bb = ax.get_window_extent(renderer)
    placer = LabelPlacer((bb.x0 + 2, bb.y0 + 2, bb.x1 - 2, bb.y1 - 2))
    px_per_pt = fig.dpi / 72.0

    def marker(xy: XY, radius_pt: float, owner: str) -> None:
        x, y = to_px(xy)
        r = radius_pt * px_per_pt
        placer.add(Box(x - r, y - r, 2 * r, 2 * r, owner))

    for o in objects:
        marker(pos[o.id], 7.5 if o.id in ranks else 4.5 if o.id in probs else 2.5, o.id)
    for r in rooms:
        marker(pos[r.id], 5.0, r.id)
    if start_xy is not None:
        marker(start_xy, 9.0, START_GID)

    # Leg numbers, part-way along each leg where they cover nothing.
    for k, pts in enumerate(legs):
        spot = _along_free([tuple(to_px(p)) for p in pts], placer, f"leg{k}", 9.0 * px_per_pt)
        if spot is None:
            continue
        xd, yd = ax.transData.inverted().transform(spot)
        ax.text(
            xd,
            yd,
            str(k + 1),
            ha="center",
            va="center",
            fontsize=8.5,
            fontweight="bold",
            color=ROUTE_COLOUR,
            zorder=10,
            bbox={"boxstyle": "circle,pad=0.25", "fc": "white", "ec": ROUTE_COLOUR, "lw": 1.2},
        )

    # The route's lines, sampled every 8 px: labels keep off them where they can.
    for pts in legs:
        px = [tuple(to_px(p)) for p in pts]
        for (x0, y0), (x1, y1) in itertools.pairwise(px):
            steps = math.ceil(math.dist((x0, y0), (x1, y1)) / 8.0)
            for k in range(steps + 1):
                t = k / steps if steps else 0.0
                cx, cy = x0 + (x1 - x0) * t, y0 + (y1 - y0) * t
                placer.add(Box(cx - 2, cy - 2, 4, 4, "route"))

    # (text, anchor, xy, marker radius in points, rings to try, text style)
    labels: list[tuple[str, str, XY, float, int, dict[str, Any]]] = []
    room_style = {"fontsize": 9.5, "fontweight": "bold", "color": "#1d2733"}
    for r in rooms:
        labels.append((room_name(r), r.id, pos[r.id], 6.0, 4, room_style))
    if start_xy is not None:
        labels.append(
            ("start", START_GID, start_xy, 9.0, 3, {"fontsize": 9, "color": ROUTE_COLOUR})
        )
    for t in plan["targets"]:
        tid = str(t["id"])
        if tid in pos:
            labels.append(
                (
                    f"#{ranks[tid]} {tid}",
                    tid,
                    pos[tid],
                    7.5,
                    3,
                    {"fontsize": 9, "fontweight": "bold", "color": "#7b1f15"},
                )
            )
    reason_style = {"fontsize": 7.5, "color": "#3d4853"}
    for tid, text in reason_lines(plan).items():  # `--explain`: each target's top reasons
        if tid in pos:
            labels.append((text, tid, pos[tid], 7.5, 3, reason_style))
    for k, v in enumerate(plan["room_order"]):
        rid = str(v["room"])
        if rid in pos:
            text = f"visit {k + 1}: {float(v['arrival_cost']):.1f} {unit}"
            labels.append((text, rid, pos[rid], 6.0, 4, {"fontsize": 8.5, "color": ROUTE_COLOUR}))
    minor = {"fontsize": 8, "color": "#5b6776"}
    labels += [
        (o.id, o.id, pos[o.id], 4.5, 1, minor)
        for o in objects
        if o.id in probs and o.id not in ranks
    ]
    labels += [(o.id, o.id, pos[o.id], 2.5, 1, minor) for o in objects if o.id not in probs]

    pad_pt = 1.5
    for i, (text, anchor, xy, r_pt, rings, style) in enumerate(labels):
        props = FontProperties(size=style["fontsize"], weight=style.get("fontweight", "normal"))
        sizes = [  # per line: matplotlib measures a newline as a missing glyph
            renderer.get_text_width_height_descent(line, props, ismath=False)
            for line in text.split("\n")
        ]
        w = max(s[0] for s in sizes) + 2 * pad_pt * px_per_pt
        line_h = max(s[1] for s in sizes)
        h = line_h * (1 + 1.2 * (len(sizes) - 1)) + 2 * pad_pt * px_per_pt  # line spacing 1.2
        x, y = to_px(xy)
        placed = placer.place(x, y, w, h, r_pt * px_per_pt, anchor, f"{LABEL_GID}:{i}", rings)
        if placed is None:
            continue
        box, far = placed
        # Offsets in points from the anchor to the box's lower-left corner, text inside the pad.
        dx = (box.x - x) / px_per_pt + pad_pt
        dy = (box.y - y) / px_per_pt + pad_pt
        artist = ax.annotate(
            text,
            xy,
            xytext=(dx, dy),
            textcoords="offset points",
            ha="left",
            va="bottom",
            zorder=11,
            annotation_clip=False,
            bbox={
                "boxstyle": f"square,pad={pad_pt / style['fontsize']:.3f}",
                "fc": "white",
                "ec": "none",
                "alpha": 0.85,
            },
            **{k: v for k, v in style.items() if k != "fontsize"},
            fontsize=style["fontsize"],
        )
        artist.set_gid(f"{LABEL_GID}:{anchor}")
        if far:
            cx = min(max(x, box.x), box.x + box.w)
            cy = min(max(y, box.y), box.y + box.h)
            inv = ax.transData.inverted()
            (x0, y0), (x1, y1) = inv.transform((x, y)), inv.transform((cx, cy))
            ax.plot([x0, x1], [y0, y1], color="#8795a1", lw=0.7, zorder=10)


def _along_free(
    pts: list[tuple[float, float]], placer: LabelPlacer, owner: str, radius: float
) -> tuple[float, float] | None:
    """A free spot 40% (else 25%, 60%, 75%, 50%) of the way along the polyline."""
    if len(pts) < 2:
        return None
    seg = [math.dist(a, b) for a, b in itertools.pairwise(pts)]
    total = sum(seg)
    if total < 3 * radius:
        return None
    for f in (0.4, 0.25, 0.6, 0.75, 0.5):
        left = total * f
        for i, d in enumerate(seg):
            if left <= d or i == len(seg) - 1:
                t = min(1.0, left / d) if d else 0.0
                x = pts[i][0] + (pts[i + 1][0] - pts[i][0]) * t
                y = pts[i][1] + (pts[i + 1][1] - pts[i][1]) * t
                box = Box(x - radius, y - radius, 2 * radius, 2 * radius, owner)
                if placer.free(box, owner):
                    placer.add(box)
                    return x, y
                break
            left -= d
    return None


def draw_plan(
    graph: SceneGraph,
    plan: Mapping[str, Any],
    start: Sequence[float] | str,
    path: str | Path,
) -> Path:
    """Write a PNG of `plan` (the POST /plan body) over `graph`. `start` is a point or node id.

    Raises PlotError when no node has a position.
    """
    fig = render_plan(graph, plan, start)
    out = Path(path)
    fig.savefig(out, format="png", bbox_inches="tight")
    return out
