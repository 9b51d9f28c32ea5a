"""`ceci plan --png`: draw a plan on the floor (x, y), with matplotlib's Agg backend.

Rooms are labelled boxes joined by their adjacency, objects are dots, each candidate object is
coloured by its probability of the task's affordance, and the room visit order is drawn as
arrows from the start.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from model.graph.scene_graph import Layer, SceneGraph
from service.cli.plan_reasons import draw_reasons


class PlotError(ValueError):
    """The graph cannot be drawn (no positions to place it by)."""


XY = tuple[float, float]


def room_positions(graph: SceneGraph) -> dict[str, XY]:
    """Each room's (x, y): its own position, else the mean of its objects' positions."""
    out: dict[str, XY] = {}
    for room in graph.nodes_in(Layer.ROOM):
        if room.position is not None:
            out[room.id] = (room.position[0], room.position[1])
            continue
        pts = [
            p
            for oid in graph.objects_in_room(room.id)
            if (p := graph.node(oid).position) is not None
        ]
        if pts:
            out[room.id] = (sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts))
    return out


def draw_plan(
    graph: SceneGraph,
    plan: Mapping[str, Any],
    start: Sequence[float] | str,
    path: str | Path,
) -> Path:
    """Write a PNG of `plan` (the POST /plan body) over `graph`. `start` is a point or node id.

    Raises PlotError when neither rooms nor objects have positions.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rooms = room_positions(graph)
    objects = {
        n.id: (n.position[0], n.position[1])
        for n in graph.nodes_in(Layer.OBJECT)
        if n.position is not None
    }
    if not rooms and not objects:
        raise PlotError("the graph has no node positions, so it cannot be drawn")
    task = plan["task"]
    aff = str(task["affordance"])
    probs = {str(n["id"]): float(n["affordances"].get(aff, 0.0)) for n in plan["affordances"]}
    ranks = {str(t["id"]): i + 1 for i, t in enumerate(plan["targets"])}

    fig = Figure(figsize=(9.0, 7.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{task.get('text') or task['category']}: {task['category']} → {aff}")

    for edge in graph.adjacent_edges():
        if edge.source in rooms and edge.target in rooms:
            (x0, y0), (x1, y1) = rooms[edge.source], rooms[edge.target]
            ax.plot([x0, x1], [y0, y1], ls="--", lw=1.0, color="0.75", zorder=1)
    for rid, (x, y) in rooms.items():
        ax.text(
            x,
            y,
            graph.node(rid).label,
            ha="center",
            va="center",
            fontsize=9,
            zorder=2,
            bbox={"boxstyle": "round", "fc": "0.95", "ec": "0.5"},
        )

    others = [xy for oid, xy in objects.items() if oid not in probs]
    if others:
        ax.scatter(
            [xy[0] for xy in others],
            [xy[1] for xy in others],
            s=12,
            color="0.6",
            zorder=3,
            label="other object",
        )
    cands = [oid for oid in objects if oid in probs]
    if cands:
        pts = ax.scatter(
            [objects[o][0] for o in cands],
            [objects[o][1] for o in cands],
            c=[probs[o] for o in cands],
            cmap="viridis",
            vmin=0.0,
            vmax=1.0,
            s=60,
            edgecolors="black",
            linewidths=0.6,
            zorder=4,
            label=f"{task['category']} (colour: p({aff}))",
        )
        fig.colorbar(pts, ax=ax, label=f"p({aff})", shrink=0.8)
        for oid in cands:
            if oid in ranks:
                x, y = objects[oid]
                ax.annotate(
                    f"#{ranks[oid]} {oid}",
                    (x, y),
                    xytext=(5, 5),
                    textcoords="offset points",
                    fontsize=8,
                    zorder=5,
                )

    draw_reasons(ax, plan, objects)  # --explain: the top reasons beside each target

    route: list[XY] = []
    if isinstance(start, str):
        if start in rooms:
            route.append(rooms[start])
        else:
            node_pos = graph.node(start).position if start in graph else None
            if node_pos is not None:
                route.append((node_pos[0], node_pos[1]))
    else:
        route.append((float(start[0]), float(start[1])))
    if route:
        ax.scatter(
            [route[0][0]], [route[0][1]], marker="*", s=220, color="red", zorder=6, label="start"
        )
    route += [rooms[str(v["room"])] for v in plan["room_order"] if v["room"] in rooms]
    legs = [(a, b) for a, b in itertools.pairwise(route) if a != b]
    for i, (a, b) in enumerate(legs):
        ax.annotate(
            "",
            xy=b,
            xytext=a,
            zorder=5,
            arrowprops={
                "arrowstyle": "-|>",
                "color": "tab:red",
                "lw": 1.8,
                "shrinkA": 12,
                "shrinkB": 12,
            },
        )
        # The leg number, a third of the way along (clear of rooms passed at the midpoint).
        tx, ty = a[0] + (b[0] - a[0]) / 3, a[1] + (b[1] - a[1]) / 3
        ax.text(tx, ty, str(i + 1), color="tab:red", fontsize=9, zorder=6)
    ax.legend(loc="best", fontsize=8)
    out = Path(path)
    fig.savefig(out, format="png", bbox_inches="tight")
    return out
