"""Tiny hand-made HM3D-like scenes for the CECI model tests (no real data).

Each scene is a building with a few themed rooms. The chair and fabric sub-categories (raw
labels) follow the room: office chairs in offices, kitchen chairs in kitchens, towels in
bathrooms, throws in living rooms; so the right answer depends on room context.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from model.data.encoding import EncodedGraph, encode_graph
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.checkpoint import save_checkpoint
from model.nn.config import ContextConfig, ContextTrainConfig, ModelConfig, TrainConfig
from model.taxonomy.raw_mapping import RawMapping, parse_raw_mapping
from model.taxonomy.room_types import load_room_types
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy
from model.training.calibrated_run import train_calibrated
from model.training.gcn import train_gcn

RAW_TSV = """raw_name\tclass\taffordances\tnote
office chair\tchair\tdragged\twheels
kitchen chair\tchair\tcarried\tlight
step stool\tchair\tstepped,carried\t
bath towel\tfabric\twet_surface\t
throw blanket\tfabric\tfurniture\t
doormat\tfabric\tfloor,wet_surface\t
wall\tdrop\t\t
"""

# room type → (context classes, sub-category raw label of the room's chair/fabric)
THEMES: dict[str, tuple[tuple[str, ...], str, str]] = {
    "office": (("desk", "monitor", "computer"), "chair", "office chair"),
    "kitchen": (("refrigerator", "stove", "kitchen_counter"), "chair", "kitchen chair"),
    "bathroom": (("toilet", "sink", "bathtub"), "fabric", "bath towel"),
    "living room": (("sofa", "tv", "coffee_table"), "fabric", "throw blanket"),
}


def taxonomy() -> Taxonomy:
    return load_taxonomy()


def raw_mapping(tax: Taxonomy) -> RawMapping:
    return parse_raw_mapping(RAW_TSV, tax)


def scene(rooms: list[str], seed: int, prefix: str = "") -> SceneGraph:
    """A building with one room per entry of `rooms` (theme names); 1–2 labelled objects each."""
    rng = np.random.default_rng(seed)
    nodes = [Node(f"{prefix}b", Layer.BUILDING, "building")]
    edges: list[Edge] = []
    for r, theme in enumerate(rooms):
        context, cls, raw = THEMES[theme]
        rid = f"{prefix}r{r}"
        nodes.append(Node(rid, Layer.ROOM, "room", metadata={"room_type": theme}))
        edges.append(Edge(nodes[0].id, rid))
        for j, c in enumerate(context):
            if j == 0 or rng.random() < 0.8:
                oid = f"{rid}_c{j}"
                nodes.append(Node(oid, Layer.OBJECT, c))
                edges.append(Edge(rid, oid))
        for k in range(1 + int(rng.integers(0, 2))):
            oid = f"{rid}_t{k}"
            nodes.append(Node(oid, Layer.OBJECT, cls, raw_label=raw))
            edges.append(Edge(rid, oid))
    return SceneGraph(nodes, edges)


def encode(graph: SceneGraph, tax: Taxonomy, mapping: RawMapping, scene_id: str) -> EncodedGraph:
    """Encode with targets, scene id and per-row room types (as model.data.dataset does)."""
    enc = encode_graph(graph, tax, mapping, with_targets=True)
    enc.scene_id = scene_id
    enc.room_type = [
        str(graph.node(n).metadata.get("room_type", ""))
        if graph.node(n).layer is Layer.ROOM
        else ""
        for n in enc.node_ids
    ]
    return enc


def graphs(count: int, seed: int, tax: Taxonomy, mapping: RawMapping) -> list[EncodedGraph]:
    """`count` encoded scenes, each with 2–4 rooms of random themes."""
    rng = np.random.default_rng(seed)
    names = list(THEMES)
    out = []
    for i in range(count):
        rooms = [names[int(t)] for t in rng.integers(0, len(names), size=int(rng.integers(2, 5)))]
        out.append(encode(scene(rooms, seed * 1000 + i), tax, mapping, f"s{seed}_{i}"))
    return out


def tiny_configs(epochs: int = 30, seed: int = 0) -> tuple[ModelConfig, TrainConfig]:
    """A small v1 GCN and a short, seeded schedule for tests."""
    return (
        ModelConfig(hidden=16, dropout=0.0),
        TrainConfig(epochs=epochs, batch_size=8, patience=epochs, seed=seed, threads=1),
    )


def tiny_context_configs(
    epochs: int = 30, seed: int = 0, folds: int = 0, dropout: float = 0.0
) -> tuple[ContextConfig, ContextTrainConfig]:
    """A small v2 network and a short, seeded schedule for tests."""
    return (
        ContextConfig(hidden=16, dropout=dropout),
        ContextTrainConfig(
            epochs=epochs, lr=1e-2, batch_size=8, patience=epochs, seed=seed, folds=folds
        ),
    )


def train_tiny(path: Path, epochs: int = 30) -> Path:
    """Train a v2 network on 32 fixture scenes and save a checkpoint at `path`."""
    tax = taxonomy()
    mapping = raw_mapping(tax)
    model_config, train_config = tiny_context_configs(epochs)
    result = train_calibrated(
        graphs(32, 1, tax, mapping), graphs(6, 2, tax, mapping), tax, model_config, train_config
    )
    return save_checkpoint(
        path,
        result.model,
        tax,
        train_config,
        {"scenes": 32},
        result.val_metrics(),
        "tiny",
        "0",
        room_types=load_room_types(),
        calibration=result.calibration_dict(),
    )


def train_tiny_gcn(path: Path, epochs: int = 30) -> Path:
    """Train a v1 GCN on 32 fixture scenes and save a checkpoint at `path`."""
    tax = taxonomy()
    mapping = raw_mapping(tax)
    model_config, train_config = tiny_configs(epochs)
    result = train_gcn(
        graphs(32, 1, tax, mapping), graphs(6, 2, tax, mapping), tax, model_config, train_config
    )
    return save_checkpoint(
        path, result.model, tax, train_config, {"scenes": 32}, result.val_metrics(), "tiny", "0"
    )


def labelled_count(graphs: list[EncodedGraph]) -> int:
    """Nodes with ground truth over `graphs`."""
    total = 0
    for g in graphs:
        assert g.has_target is not None
        total += int(g.has_target.sum())
    return total
