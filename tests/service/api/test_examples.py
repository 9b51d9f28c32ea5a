"""The example graphs: package data (the OpenAPI examples), linked from the top-level
examples/, and valid; the Dockerfile is sound. (The client's tests, against a live server, are
in tests/examples/test_client.py.)"""

from __future__ import annotations

import json
import re
import tomllib
from importlib.resources import files
from typing import Any

import pytest

from model.graph.scene_graph import Layer, SceneGraph
from service.api.schemas import examples
from tests.service.support import REPO_ROOT

PACKAGE_EXAMPLES = REPO_ROOT / "service" / "api" / "examples"


@pytest.mark.parametrize("name", [examples.EXAMPLE_GRAPH, examples.EXAMPLE_SPARK_DSG])
def test_each_example_graph_has_one_copy_the_package_data(name: str) -> None:
    packaged = PACKAGE_EXAMPLES / f"{name}.json"
    top_level = REPO_ROOT / "examples" / f"{name}.json"
    assert top_level.is_symlink() and top_level.resolve() == packaged.resolve()
    assert not packaged.is_symlink()
    resource = files("service.api").joinpath("examples", f"{name}.json")
    assert resource.read_bytes() == packaged.read_bytes()
    assert examples.example(name) == json.loads(packaged.read_text("utf-8"))


def test_the_examples_are_listed_as_package_data() -> None:
    pyproject = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert "examples/*.json" in pyproject["tool"]["setuptools"]["package-data"]["service.api"]


def test_example_graph_is_an_office_floor_with_kitchen_and_meeting_room(
    example_graph_data: dict[str, Any],
) -> None:
    g = SceneGraph.from_dict(example_graph_data)
    assert g.warnings == []
    rooms = {n.id: n for n in g.nodes_in(Layer.ROOM)}
    assert {"kitchen", "meeting_room"} <= set(rooms)
    assert all(n.position is not None for n in g.nodes if n.layer is not Layer.BUILDING)
    assert len(g.adjacent_edges()) >= len(rooms) - 1


def _final_stage(dockerfile: str) -> str:
    return re.split(r"^FROM ", dockerfile, flags=re.M)[-1]


def test_dockerfile_runtime_stage() -> None:
    text = (REPO_ROOT / "Dockerfile").read_text(encoding="utf-8")
    final = _final_stage(text)
    assert text.count("FROM python:3.11-slim") == 2
    assert re.search(r"^USER ceci$", final, re.M)
    assert "HEALTHCHECK" in final and "/readyz" in final and "urllib" in final
    assert 'CMD ["ceci", "serve"]' in final and "CECI_HOST=0.0.0.0" in final
    assert "EXPOSE 8000" in final
    assert not re.search(r"apt-get|gcc|build-essential|pip install", final)


def test_dockerfile_torch_pin_matches_constraints() -> None:
    text = (REPO_ROOT / "Dockerfile").read_text(encoding="utf-8")
    pinned = re.search(r"^torch==(\S+)$", (REPO_ROOT / "constraints.txt").read_text(), re.M)
    assert pinned is not None
    assert f"--index-url https://download.pytorch.org/whl/cpu torch=={pinned.group(1)}" in text


def test_dockerfile_copies_only_what_dockerignore_keeps() -> None:
    text = (REPO_ROOT / "Dockerfile").read_text(encoding="utf-8")
    ignored = {
        line.strip()
        for line in (REPO_ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    copied = [
        src
        for line in re.findall(r"^COPY (?!--from)(.+)$", text, re.M)
        for src in line.split()[:-1]
    ]
    assert copied, "no COPY lines found"
    for src in copied:
        assert src not in ignored, f"{src} is copied but .dockerignore drops it"
        assert any(REPO_ROOT.glob(src)), f"{src} is missing"  # a path or a glob


def test_dockerfile_installs_the_hydra_extra() -> None:
    text = (REPO_ROOT / "Dockerfile").read_text(encoding="utf-8")
    assert re.search(r"^RUN pip install -c constraints\.txt '\.\[hydra\]'", text, re.M)


def test_makefile_takes_torch_from_the_dockerfiles_cpu_index() -> None:
    docker = (REPO_ROOT / "Dockerfile").read_text(encoding="utf-8")
    make = (REPO_ROOT / "Makefile").read_text(encoding="utf-8")
    docker_index = re.search(r"--index-url (\S+) torch==", docker)
    make_index = re.search(r"^TORCH_INDEX \?= (\S+)$", make, re.M)
    assert docker_index and make_index
    assert make_index.group(1) == docker_index.group(1) == "https://download.pytorch.org/whl/cpu"
    assert "--index-url $(TORCH_INDEX) torch==$(TORCH_VERSION)" in make
    assert "TORCH_VERSION := $(shell sed -n 's/^torch==//p' constraints.txt)" in make
