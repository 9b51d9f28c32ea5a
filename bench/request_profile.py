"""Where a POST /affordance request's time goes, in-process, section by section (medians).

Sections follow the request path: the body parse the service runs (`parse_graph_body`: one
msgspec pass over the bytes, the graph-level checks, the pydantic model; the graph a
`SceneGraph`), with its parts (`msgspec_decode`, `graph_checks`) and, for comparison, what it
replaced (`orjson_loads` then `SceneGraph.from_dict` over Python objects); encoding
(`encode_graph`), the model (reference `predict` and `FastCECI.probs`, same weights), the
prediction dict (`Predictor.predict` minus encoding and model) and response encoding
(`orjson.dumps`, and response-model validation + `json.dumps` for comparison). Transport
(uvicorn, HTTP parsing, middleware, the worker-thread hop) is the end-to-end p50 minus these.
"""

from __future__ import annotations

import json
import time
from typing import Any

import msgspec
import orjson
import torch

from bench.common import bench_network, building_json, time_median
from model.data.encoding import encode_graph
from model.graph.scene_graph import SceneGraph
from model.nn.fast_inference import FastCECI
from model.nn.network import category_mask, graph_data, predict
from model.nn.predictor import ModelInfo, Predictor
from model.taxonomy.raw_mapping import load_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy


def profile(nodes: int, repeats: int = 30, budget_s: float = 3.0) -> dict[str, Any]:
    """Median wall and CPU milliseconds per section of one /affordance request (`nodes` nodes).

    CPU time (`time.process_time`, all threads of this process) is the steadier figure when
    other processes share the machine.
    """
    from pydantic import TypeAdapter

    from model.graph.document import document_type, graph_from_document
    from model.graph.types import GraphLimits
    from service.api.json_body import parse_graph_body
    from service.api.schemas import AffordanceRequest, AffordanceResponse
    from service.pipeline import affordance_body

    tax = load_taxonomy()
    mapping = load_raw_mapping(taxonomy=tax)
    net, _ = bench_network(tax)
    predictor = Predictor(net, tax, mapping, ModelInfo("bench", "0", "0" * 64))
    fast = FastCECI.from_network(net)
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    raw = json.dumps({"graph": building_json(nodes, seed=1)}).encode()
    data: dict[str, Any] = json.loads(raw)
    limits = GraphLimits()
    graph_raw = orjson.dumps(data["graph"])
    decoder = msgspec.json.Decoder(document_type(limits))
    doc = decoder.decode(graph_raw)
    graph = SceneGraph.from_dict(data["graph"])
    enc = encode_graph(graph, tax, mapping)
    body = affordance_body(graph, predictor)
    out_adapter = TypeAdapter(AffordanceResponse)

    def encode_response() -> bytes:
        content = out_adapter.dump_python(out_adapter.validate_python(body), mode="json")
        return json.dumps(content, ensure_ascii=False, separators=(",", ":")).encode()

    sections = {
        "parse_graph_body": lambda: parse_graph_body(raw, AffordanceRequest, limits),
        "msgspec_decode": lambda: decoder.decode(graph_raw),
        "graph_checks": lambda: graph_from_document(doc),
        "orjson_loads": lambda: orjson.loads(raw),
        "scene_graph_from_dict": lambda: SceneGraph.from_dict(data["graph"], limits),
        "encode_graph": lambda: encode_graph(graph, tax, mapping),
        "model_reference": lambda: predict(net, graph_data(enc), mask),
        "model_fast": lambda: fast.probs(enc, mask),
        "predictor_predict_reference": lambda: predictor.predict(graph),
        "affordance_body_reference": lambda: affordance_body(graph, predictor),
        "encode_response": encode_response,
        "orjson_dumps_response": lambda: orjson.dumps(body),
    }
    warm = 2 if nodes <= 1_000 else 1
    out: dict[str, Any] = {"nodes": len(graph.nodes), "body_bytes": len(raw)}
    out["torch_threads"] = torch.get_num_threads()
    for label, clock in (("wall_ms", time.perf_counter), ("cpu_ms", time.process_time)):
        ms = {n: time_median(fn, repeats, warm, budget_s, clock).ms for n, fn in sections.items()}
        ms["prediction_dicts"] = max(
            0.0, ms["predictor_predict_reference"] - ms["encode_graph"] - ms["model_reference"]
        )
        out[label] = ms
    return out


def run(sizes: tuple[int, ...] = (200, 10_000)) -> dict[str, dict[str, Any]]:
    """The section profile at each size."""
    return {str(n): profile(n, repeats=30 if n <= 1_000 else 4) for n in sizes}


if __name__ == "__main__":
    for size, prof in run().items():
        print(f"--- {size} nodes ({prof['torch_threads']} torch threads): wall ms, cpu ms")
        for name, wall in prof["wall_ms"].items():
            print(f"  {name:30s} {wall:10.3f} {prof['cpu_ms'][name]:10.3f}")
