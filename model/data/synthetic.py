"""A seeded, license-free procedural building generator for tests and scale benchmarks."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy, read_toml

DEFAULT_THEMES_PATH = Path(__file__).with_name("synthetic_rooms.toml")
OBJECT_HEIGHT_M = 2.0  # objects lie between the floor (z = 0) and this height


class SyntheticError(ValueError):
    """A generator configuration or the themes file is invalid; the message lists each problem."""


@dataclass(frozen=True, slots=True)
class Theme:
    """A room theme: how often it is drawn and the classes its objects come from."""

    name: str
    weight: float
    classes: tuple[str, ...]


@dataclass(frozen=True)
class SyntheticConfig:
    """What to generate. Node count: 1 + rooms · (1 + objects_per_room [+ places_per_room])."""

    rooms: int  # number of room nodes (>= 0)
    objects_per_room: int  # objects in every room (>= 0)
    seed: int  # seeds every random draw
    positions: bool = True  # set `position` [x, y, z] in metres on every node
    adjacency: bool = True  # add `adjacent` edges between grid-neighbour rooms
    places: bool = False  # add a place layer between rooms and objects
    places_per_room: int = 4  # place nodes per room when `places` (>= 1)
    room_size: float = 5.0  # grid cell side in metres (> 0)
    extra_door_probability: float = 0.5  # chance a non-tree neighbour pair is also adjacent
    stray_fraction: float = 0.1  # share of objects drawn from all classes, not the room theme
    themes_path: Path | None = None  # default: the packaged synthetic_rooms.toml

    def __post_init__(self) -> None:
        problems = []
        for name in ("rooms", "objects_per_room", "seed"):
            if getattr(self, name) < 0:
                problems.append(f"{name}={getattr(self, name)} must be >= 0")
        if self.places_per_room < 1:
            problems.append(f"places_per_room={self.places_per_room} must be >= 1")
        if not (self.room_size > 0 and math.isfinite(self.room_size)):
            problems.append(f"room_size={self.room_size} must be a finite number > 0")
        for name in ("extra_door_probability", "stray_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                problems.append(f"{name}={getattr(self, name)} must be within [0, 1]")
        if problems:
            raise SyntheticError("invalid SyntheticConfig: " + "; ".join(problems))

    @property
    def num_nodes(self) -> int:
        """How many nodes `generate_building` returns for this configuration."""
        return 1 + self.rooms * self.num_nodes_per_room

    @classmethod
    def for_nodes(
        cls, total: int, objects_per_room: int = 20, seed: int = 0, **options: Any
    ) -> SyntheticConfig:
        """The configuration with the fewest rooms that gives at least `total` nodes."""
        base = cls(rooms=0, objects_per_room=objects_per_room, seed=seed, **options)
        return replace(base, rooms=max(0, math.ceil((total - 1) / base.num_nodes_per_room)))

    @property
    def num_nodes_per_room(self) -> int:
        """Nodes each room adds: itself, its objects and its places."""
        return 1 + self.objects_per_room + (self.places_per_room if self.places else 0)


def parse_themes(data: dict[str, Any], taxonomy: Taxonomy, source: str = "<memory>") -> list[Theme]:
    """Validate a parsed themes document; every problem is reported at once."""
    raw = data.get("themes")
    if not isinstance(raw, dict) or not raw:
        raise SyntheticError(f"{source}: expected at least one [themes.<name>] table")
    problems: list[str] = []
    themes: list[Theme] = []
    for name, t in raw.items():
        where = f"themes.{name}"
        weight = t.get("weight", 1.0) if isinstance(t, dict) else None
        classes = t.get("classes") if isinstance(t, dict) else None
        if not isinstance(weight, int | float) or isinstance(weight, bool) or weight <= 0:
            problems.append(f"{where}.weight: {weight!r} must be a number > 0")
            continue
        if not isinstance(classes, list) or not classes:
            problems.append(f"{where}.classes: expected a non-empty list of class names")
            continue
        unknown = [c for c in classes if c not in taxonomy.classes]
        if unknown:
            problems.append(f"{where}.classes: {unknown} are not taxonomy classes")
            continue
        themes.append(Theme(name, float(weight), tuple(classes)))
    if problems:
        raise SyntheticError(f"{source}: " + "; ".join(problems))
    return themes


def load_themes(path: Path | None = None, taxonomy: Taxonomy | None = None) -> list[Theme]:
    """Read and validate the themes file (default: the packaged one)."""
    p = Path(path) if path is not None else DEFAULT_THEMES_PATH
    return _load_themes_cached(str(p.resolve()), taxonomy or load_taxonomy())


@lru_cache(maxsize=8)
def _load_themes_cached(path: str, taxonomy: Taxonomy) -> list[Theme]:
    return parse_themes(read_toml(path, SyntheticError), taxonomy, source=path)


def _spanning_doors(
    rooms: int, cols: int, extra_probability: float, rng: np.random.Generator
) -> list[tuple[int, int]]:
    """Grid-neighbour room pairs: a random spanning tree plus extra pairs by probability."""
    pairs = [(r, r + 1) for r in range(rooms - 1) if (r + 1) % cols != 0]
    pairs += [(r, r + cols) for r in range(rooms - cols)]
    order = rng.permutation(len(pairs))
    keep_extra = rng.random(len(pairs)) < extra_probability  # [num_pairs]
    parent = list(range(rooms))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    doors: list[tuple[int, int]] = []
    for i in order.tolist():
        a, b = pairs[i]
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
            doors.append((a, b))
        elif keep_extra[i]:
            doors.append((a, b))
    return sorted(doors)


def generate_building(config: SyntheticConfig, taxonomy: Taxonomy | None = None) -> SceneGraph:
    """A building → room → (place →) object SceneGraph, identical for identical configs."""
    tax = taxonomy or load_taxonomy()
    themes = load_themes(config.themes_path, tax)
    rng = np.random.default_rng(config.seed)
    n_rooms, m = config.rooms, config.objects_per_room
    size = config.room_size
    cols = max(1, math.ceil(math.sqrt(n_rooms)))

    # Rooms: grid-cell centres at floor level, and a theme each.
    grid = np.arange(n_rooms)
    centres = np.stack(
        [(grid % cols + 0.5) * size, (grid // cols + 0.5) * size, np.zeros(n_rooms)], axis=1
    )  # [R, 3]
    weights = np.asarray([t.weight for t in themes])
    room_theme = rng.choice(len(themes), size=n_rooms, p=weights / weights.sum())  # [R]

    # Objects: a theme class (or, for strays, any class) and a position inside the room.
    width = max(len(t.classes) for t in themes)
    table = np.asarray(
        [[tax.classes.index(t.classes[j % len(t.classes)]) for j in range(width)] for t in themes]
    )  # [T, width]: class index per theme slot (short themes wrap, keeping uniform draws)
    lengths = np.asarray([len(t.classes) for t in themes])  # [T]
    obj_room = np.repeat(grid, m)  # [O]
    obj_theme = room_theme[obj_room]  # [O]
    slot = (rng.random(obj_room.size) * lengths[obj_theme]).astype(np.int64)  # [O]
    obj_class = table[obj_theme, slot]  # [O]
    stray = rng.random(obj_room.size) < config.stray_fraction  # [O]
    obj_class[stray] = rng.integers(len(tax.classes), size=int(stray.sum()))
    offsets = rng.uniform(-0.45 * size, 0.45 * size, size=(obj_room.size, 2))  # [O, 2]
    heights = rng.uniform(0.0, OBJECT_HEIGHT_M, size=(obj_room.size, 1))  # [O, 1]
    obj_pos = np.concatenate([centres[obj_room, :2] + offsets, heights], axis=1)  # [O, 3]

    doors = _spanning_doors(n_rooms, cols, config.extra_door_probability, rng)
    pos_or_none = _positions if config.positions else _no_positions
    middle = [cols * size / 2, math.ceil(n_rooms / cols) * size / 2, 0.0]  # of the grid
    nodes = [Node("building", Layer.BUILDING, "building", pos_or_none([middle])[0])]
    room_ids = [f"room_{r}" for r in range(n_rooms)]
    for rid, pos, t in zip(room_ids, pos_or_none(centres), room_theme.tolist(), strict=True):
        nodes.append(Node(rid, Layer.ROOM, "room", pos, metadata={"theme": themes[t].name}))
    edges = [Edge("building", rid) for rid in room_ids]
    if config.adjacency:
        edges += [Edge(room_ids[a], room_ids[b], Relation.ADJACENT) for a, b in doors]

    obj_parent: list[str] = [room_ids[r] for r in obj_room.tolist()]
    if config.places:
        p = config.places_per_room
        place_room = np.repeat(grid, p)  # [P_total]
        place_pos = np.concatenate(
            [
                centres[place_room, :2]
                + rng.uniform(-0.35 * size, 0.35 * size, size=(place_room.size, 2)),
                np.zeros((place_room.size, 1)),
            ],
            axis=1,
        )  # [P_total, 3]
        place_ids = [f"place_{r}_{j}" for r in range(n_rooms) for j in range(p)]
        for pid, pos in zip(place_ids, pos_or_none(place_pos), strict=True):
            nodes.append(Node(pid, Layer.PLACE, "place", pos))
        edges += [
            Edge(room_ids[r], pid) for r, pid in zip(place_room.tolist(), place_ids, strict=True)
        ]
        edges += [
            Edge(place_ids[r * p + j], place_ids[r * p + j + 1], Relation.ADJACENT)
            for r in range(n_rooms)
            for j in range(p - 1)
        ]
        if config.adjacency:
            edges += _place_links(doors, place_pos, place_ids, p)
        # Each object under its nearest place within its room.
        local = place_pos.reshape(n_rooms, p, 3)[obj_room, :, :2]  # [O, p, 2]
        nearest = np.argmin(((local - obj_pos[:, None, :2]) ** 2).sum(-1), axis=1)  # [O]
        obj_parent = [
            place_ids[r * p + j] for r, j in zip(obj_room.tolist(), nearest.tolist(), strict=True)
        ]

    obj_ids = [f"obj_{i}" for i in range(obj_room.size)]
    for oid, cls_i, pos in zip(obj_ids, obj_class.tolist(), pos_or_none(obj_pos), strict=True):
        nodes.append(Node(oid, Layer.OBJECT, tax.classes[cls_i], pos))
    edges += [Edge(par, oid) for par, oid in zip(obj_parent, obj_ids, strict=True)]
    meta = {"generator": "ceci-synthetic", "seed": config.seed, "rooms": n_rooms}
    return SceneGraph(nodes, edges, metadata=meta)


def _place_links(
    doors: list[tuple[int, int]], place_pos: np.ndarray, place_ids: list[str], p: int
) -> list[Edge]:
    """For each pair of adjacent rooms, an `adjacent` edge between their closest places."""
    links = []
    for a, b in doors:
        pa, pb = place_pos[a * p : (a + 1) * p, :2], place_pos[b * p : (b + 1) * p, :2]  # [p, 2]
        d = ((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1)  # [p, p]
        i, j = divmod(int(np.argmin(d)), p)
        links.append(Edge(place_ids[a * p + i], place_ids[b * p + j], Relation.ADJACENT))
    return links


def _positions(arr: np.ndarray | list[list[float]]) -> list[tuple[float, float, float] | None]:
    return [(float(x), float(y), float(z)) for x, y, z in np.asarray(arr).tolist()]


def _no_positions(arr: np.ndarray | list[list[float]]) -> list[tuple[float, float, float] | None]:
    return [None] * len(arr)
