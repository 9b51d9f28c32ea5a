"""Scene graphs, taxonomy, HM3D dataset and the CECI affordance estimator (no HTTP)."""

from model.raw_mapping import LabelSource, RawMapping, Resolution, load_raw_mapping
from model.scene_graph import Edge, Layer, Node, Problem, Relation, SceneGraph, SceneGraphError
from model.taxonomy import Category, Taxonomy, label_key, load_taxonomy, normalize_label

__all__ = [
    "Category",
    "Edge",
    "LabelSource",
    "Layer",
    "Node",
    "Problem",
    "RawMapping",
    "Relation",
    "Resolution",
    "SceneGraph",
    "SceneGraphError",
    "Taxonomy",
    "label_key",
    "load_raw_mapping",
    "load_taxonomy",
    "normalize_label",
]
