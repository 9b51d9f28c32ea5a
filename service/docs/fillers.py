"""The fillers of generated blocks: marker argument → markdown (links relative to `docs/`)."""

from __future__ import annotations

import argparse
import ast
import functools
import json
import math
import os
import re
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any
from unittest import mock

from model.paths import DEFAULT_CHECKPOINT, REPO_ROOT

CLI_COLUMNS = "82"  # argparse wraps help to $COLUMNS - 2
PACKAGES = ("model", "planner", "service", "bench")  # the packages `packages` lists


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _load(path: str | Path) -> Any:
    return json.loads((REPO_ROOT / path).read_text(encoding="utf-8"))


def _joined(values: dict[str, Any]) -> str:
    return ", ".join(f"{k} {v}" for k, v in values.items())


def _shown_default(value: object) -> str:
    if value is None:
        return "unset"
    if isinstance(value, Path):
        value = value.relative_to(REPO_ROOT) if value.is_relative_to(REPO_ROOT) else value
    elif isinstance(value, bool):
        value = str(value).lower()
    return f"`{value}`"


def config(_: str) -> str:
    """The settings table, from the `Settings` fields and their descriptions."""
    from service.api.config import Settings

    rows = [
        (f"`CECI_{name.upper()}`", _shown_default(field.default), field.description or "")
        for name, field in Settings.model_fields.items()
    ]
    return _table(("variable", "default", "what"), rows)


def cli(_: str) -> str:
    """Every `ceci` command's `--help`, sub-commands included."""
    from service.cli.main import build_parser

    def walk(parser: argparse.ArgumentParser) -> Iterator[argparse.ArgumentParser]:
        yield parser
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in action.choices.values():
                    yield from walk(sub)

    with mock.patch.dict(os.environ, {"COLUMNS": CLI_COLUMNS}):
        parts = [
            f"### `{p.prog}`\n\n```text\n{p.format_help().rstrip()}\n```\n"
            for p in walk(build_parser())
        ]
    return "\n".join(parts)


def packages(_: str) -> str:
    """Each package with the first line of its docstring."""
    inits = [p for top in PACKAGES for p in (REPO_ROOT / top).rglob("__init__.py")]
    rows = []
    for init in sorted(inits):
        doc = ast.get_docstring(ast.parse(init.read_text(encoding="utf-8"))) or ""
        rows.append((f"`{init.parent.relative_to(REPO_ROOT)}/`", doc.split("\n")[0]))
    return _table(("package", "what it holds"), rows)


def formats(_: str) -> str:
    """The graph formats of the registry, and where each can be used."""
    from model.interop.formats import FORMATS

    rows = [
        (
            f"`{f.name}`",
            f.title,
            "yes" if f.read is not None else "no",
            f"`--from {f.cli_name}`" if f.load is not None else "no",
            ", ".join(f"`{s}`" for s in f.suffixes) or "–",
            f"`{f.extra_module}`" if f.extra_module else "–",
        )
        for f in FORMATS
    ]
    header = ("name", "format", "served (API, `--format`)", "`ceci import`", "suffixes", "needs")
    return _table(header, rows)


@functools.cache
def app() -> Any:
    """One app of the default settings, for its OpenAPI schemas and the examples."""
    from service.api.app import create_app
    from service.api.config import Settings

    return create_app(Settings(log_level="warning"))


def _type(s: dict[str, Any]) -> str:
    if "$ref" in s:
        return str(s["$ref"]).rsplit("/", 1)[1]
    if "anyOf" in s or "oneOf" in s:
        return " or ".join(_type(x) for x in s.get("anyOf") or s["oneOf"])
    if "enum" in s:
        return " or ".join(f"`{json.dumps(e)}`" for e in s["enum"])
    if s.get("type") == "array":
        return f"list of {_type(s.get('items', {}))}"
    if s.get("type") == "object" and isinstance(s.get("additionalProperties"), dict):
        return f"{{name: {_type(s['additionalProperties'])}}}"
    if s.get("type", "object") != "object":
        return str(s["type"])
    return str(s.get("title", "object"))


def schema(names: str) -> str:
    """The fields of OpenAPI component schemas of the app, with their descriptions."""
    parts = []
    for name in names.split():
        s = app().openapi()["components"]["schemas"][name]
        rows = []
        for field, prop in s.get("properties", {}).items():
            default = f"`{json.dumps(prop['default'])}`" if "default" in prop else "optional"
            default = "required" if field in s.get("required", ()) else default
            rows.append(
                (f"`{field}`", _type(prop), default, " ".join(prop.get("description", "").split()))
            )
        doc = " ".join(s.get("description", "").split())
        parts.append(f"`{name}`: {doc}\n\n" + _table(("field", "type", "default", "what"), rows))
    return "\n".join(parts)


def bench(prefix: str) -> str:
    """The rows of `bench/results.json` whose `what` starts with `prefix` (all without one)."""
    results = _load("bench/results.json")
    met = {True: "yes", False: "**no**", None: "–"}
    rows = [
        (r["what"], r["goal"], r["measured"], met[r.get("met")])
        for r in results["rows"]
        if r["what"].startswith(prefix)
    ]
    if not rows:
        raise ValueError(f"bench/results.json has no row starting {prefix!r}")
    m = results.get("machine", {})
    where = f"run of {results.get('when', '?')}: {m.get('cpu_count', '?')} CPUs, torch "
    where += f"{m.get('torch', '?')}, {m.get('torch_threads', '?')} torch thread(s)"
    return _table(("what", "goal", "measured", "met"), rows) + f"\n`bench/results.json`, {where}.\n"


def _flat(value: dict[str, Any], prefix: str = "") -> Iterator[tuple[str, Any]]:
    """(dotted key, value) of each scalar; an object of scalars is one row, lists are left out."""
    for key, v in value.items():
        if isinstance(v, dict) and all(isinstance(x, dict | list) for x in v.values()):
            yield from _flat(v, f"{prefix}{key}.")
        elif isinstance(v, dict):
            yield (
                f"{prefix}{key}",
                _joined({k: x for k, x in v.items() if not isinstance(x, dict | list)}),
            )
        elif not isinstance(v, list):
            yield f"{prefix}{key}", v


def json_table(arg: str) -> str:
    """`FILE[#KEY]` of a JSON artifact: a list of objects as a table, an object a row a scalar."""
    name, _, key = arg.partition("#")
    value = _load(name)
    value = value[key] if key else value
    if isinstance(value, list):
        header = list(value[0])
        table = _table(header, [[row.get(k, "") for k in header] for row in value])
    else:
        table = _table(("", ""), [(f"`{k}`", v) for k, v in _flat(value)])
    return f"From [`{name}`](../{name}):\n\n{table}"


def missions(_: str) -> str:
    """Mean walk per strategy of the fetch missions, from `bench/results.json`."""
    row = next(r for r in _load("bench/results.json")["rows"] if "overall" in r.get("details", {}))
    details = row["details"]
    cases = [("all tasks", details["overall"]), *details["tasks"].items()]
    strategies = list(details["overall"]["mean_m"])
    rows = [
        (task, case["missions"], *(f"{case['mean_m'][s]['mean']:.1f} m" for s in strategies))
        for task, case in cases
    ]
    layout = _joined(details.get("run", {}).get("layout", {}))
    note = f"\nLayout of the synthetic buildings: {layout}.\n" if layout else ""
    return _table(("task", "missions", *(f"`{s}`" for s in strategies)), rows) + note


def cards(_: str) -> str:
    """The shipped checkpoints, from their model cards."""
    rows = []
    for path in sorted((REPO_ROOT / "model" / "weights").glob("*.json")):
        card = _load(path)
        rows.append(
            (
                f"[`{path.stem}`](../model/weights/{path.name})",
                card.get("name"),
                card.get("version"),
                card.get("network"),
                f"`{card.get('sha256', '')[:16]}…`",
                card.get("training", {}).get("stopped", "–"),
            )
        )
    header = ("card", "name", "version", "network", "sha256", "training")
    return _table(header, rows)


def training(_: str) -> str:
    """The shipped model's data, training and calibration, from its card."""
    card = _load(DEFAULT_CHECKPOINT.with_suffix(".json"))
    data, train = card.get("data", {}), card.get("training", {})
    labelled, nodes = data.get("labelled_nodes", {}), data.get("category_nodes", {})
    rows = [
        ("scenes", _joined(data.get("scenes", {}))),
        ("graphs (with the augmented copies)", _joined(data.get("graphs", {}))),
        ("HM3D instances", _joined(data.get("instances", {}))),
        (
            "labelled of all category nodes, train",
            _joined(
                {c: f"{n} / {nodes['train'][c]}" for c, n in labelled.get("train", {}).items()}
            ),
        ),
        ("network", _joined(card.get("model_config", {}))),
        ("training", _joined(card.get("train_config", {}))),
        ("stopped", train.get("stopped", "–")),
        ("validation loss at the best epoch", f"{train.get('val_loss', math.nan):.4f}"),
    ]
    for head, fit in card.get("calibration", {}).items():
        raw, cal = fit["out_of_fold_raw"], fit["out_of_fold_calibrated"]
        rows.append(
            (
                f"calibration of `{head}` (adopted: {'yes' if fit['adopted'] else 'no'})",
                f"out-of-fold log loss {raw['log_loss']:.3f} → {cal['log_loss']:.3f}, "
                f"ECE {raw['ece']:.3f} → {cal['ece']:.3f}",
            )
        )
    for key in ("source_sha256", "metadata_sha256"):
        if key in data:
            rows.append((f"data `{key}`", f"`{data[key]}`"))
    return _table(("", f"{card.get('name')} {card.get('version')}"), rows)


def limits(which: str) -> str:
    """Fixed limits in the code: `api` (error bodies, JSON) or `planner`."""
    if which == "api":
        from service.api.errors import MAX_ERROR_ITEMS, MIN_ERROR_BYTES
        from service.api.json_body import MAX_JSON_DEPTH

        rows: list[tuple[str, object]] = [
            ("problems listed in one error body", MAX_ERROR_ITEMS),
            ("bytes they may take (or the request's size, if larger)", f"{MIN_ERROR_BYTES:,}"),
            ("JSON nesting depth of a body or file", f"{MAX_JSON_DEPTH:,}"),
        ]
    else:
        from planner.limits import MAX_ORDER_ROOMS, MAX_PATH_WORK
        from planner.plan import PlanOptions

        rows = [
            ("rooms solved exactly, by default", PlanOptions().exact_max_rooms),
            ("candidate rooms ordered at most (else 413)", f"{MAX_ORDER_ROOMS:,}"),
            ("shortest-path work at most, n · (V + 2E) (else 413)", f"{MAX_PATH_WORK:,}"),
        ]
    return _table(("limit", "value"), rows)


def include(arg: str) -> str:
    """A section of a generated markdown file, `FILE#HEADING`, up to its next heading."""
    name, heading = arg.split("#", 1)
    lines = (REPO_ROOT / name).read_text(encoding="utf-8").split("\n")
    heads = [i for i, line in enumerate(lines) if line[:1] == "#"] + [len(lines)]
    start = next((i for i in heads[:-1] if lines[i].lstrip("#").strip() == heading), None)
    if start is None:
        raise ValueError(f"{name} has no heading {heading!r}")
    end = next(i for i in heads if i > start)
    base = Path(name).parent.as_posix()
    body = "\n".join(lines[start + 1 : end]).strip()
    body = re.sub(r"\]\((?!https?:|#|/)([^)]+)\)", rf"](../{base}/\1)", body)
    return f"From [`{name}`](../{name}):\n\n{body}\n"


FILLERS: dict[str, Callable[[str], str]] = {
    "json": json_table,
    **{f.__name__: f for f in (bench, cards, cli, config, formats, include, limits, missions)},
    **{f.__name__: f for f in (packages, schema, training)},
}
