"""examples/: the example graph is valid; the Dockerfile is sound. (The client's tests, against a
live server, are in tests/examples/test_client.py.)"""

from __future__ import annotations

import re
from typing import Any

from model.graph.scene_graph import Layer, SceneGraph
from tests.service.support import REPO_ROOT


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
        assert (REPO_ROOT / src).exists(), f"{src} is missing"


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


def _readme_section(title: str) -> str:
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    return text.split(f"\n## {title}\n", 1)[1].split("\n## ", 1)[0]


def test_readme_layout_names_existing_folders_and_files() -> None:
    layout = _readme_section("Layout")
    paths = [p for p in re.findall(r"`([^`\s]+)`", layout) if "/" in p or p.endswith(".py")]
    assert len(paths) >= 10
    for p in paths:
        for expanded in _expand_braces(p):
            candidates = [REPO_ROOT / expanded] + [
                REPO_ROOT / d / expanded for d in ("model/taxonomy", "service/cli")
            ]
            assert any(c.exists() for c in candidates), f"README layout: {p} does not exist"


def test_readme_cli_lists_every_command_with_its_real_flags() -> None:
    import argparse

    from service.cli.main import build_parser

    block = _readme_section("CLI").split("```text\n", 1)[1].split("```", 1)[0]
    parser = build_parser()
    commands: dict[str, set[str]] = {}
    for line in block.splitlines():
        words = line.split()
        if words[0] == "ceci":
            sub = parser
            name = ["ceci"]
            for w in words[1:]:
                subs = [a for a in sub._actions if isinstance(a, argparse._SubParsersAction)]
                if not subs or w not in subs[0].choices:
                    break
                sub, name = subs[0].choices[w], [*name, w]
            current = " ".join(name)
            commands[current] = {o for a in sub._actions for o in a.option_strings}
            flags_of = commands[current]
        for flag in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", line):
            assert flag in flags_of, f"README: {current} has no {flag}"
    assert set(commands) == {
        "ceci serve",
        "ceci affordance",
        "ceci plan",
        "ceci import",
        "ceci dataset build",
        "ceci dataset info",
        "ceci train",
        "ceci evaluate",
        "ceci model-card",
        "ceci taxonomy report",
    }


def test_readme_says_where_ceci_is() -> None:
    assert ".venv/bin/ceci" in (REPO_ROOT / "README.md").read_text(encoding="utf-8")


def _expand_braces(path: str) -> list[str]:
    match = re.search(r"\{([^}]*)\}", path)
    if not match:
        return [path]
    head, tail = path[: match.start()], path[match.end() :]
    return [x for part in match.group(1).split(",") for x in _expand_braces(head + part + tail)]
