"""README.md and docs/: the generated parts are current, no figure is written by hand, the
figure checker catches figures, and what the pages name exists."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from model.paths import REPO_ROOT
from service.docs import blocks
from service.docs.generate import doc_files, generate

# Paths the pages name that must exist: those under the project's own folders.
REPO_PATH = re.compile(
    r"`((?:model|planner|service|bench|tests|examples|reports|openapi|docs|\.ci)/[\w./{},-]*"
    r"|Dockerfile|Makefile|constraints\.txt|pyproject\.toml)`"
)


def _relative(path: Path) -> str:
    return path.relative_to(REPO_ROOT).as_posix()


def test_make_docs_output_equals_the_committed_docs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("CECI_DATA_DIR", str(tmp_path / "no-data"))  # it must not need the data
    generate(tmp_path / "out")
    stale = [
        _relative(path)
        for path in doc_files()
        if (tmp_path / "out" / _relative(path)).read_text(encoding="utf-8")
        != path.read_text(encoding="utf-8")
    ]
    assert stale == [], f"not current, run `make docs`: {stale}"


@pytest.mark.parametrize("path", doc_files(), ids=_relative)
def test_no_figure_is_written_outside_a_generated_block(path: Path) -> None:
    assert blocks.find_figures(path.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize(
    ("line", "figure"),
    [
        ("it walks 0.813x nearest-first's distance", "0.813x"),
        ("p50 2.42 ms against the goal", "2.42 ms"),
        ("52.8% of the category nodes", "52.8%"),
        ("over the 1,533 labelled test nodes", "1,533"),
        ("the run took 1243 s", "1243 s"),
        ("trained in 1243 seconds", "1243"),
        ("at 454 req/s", "454 req/s"),
        ("peak RSS 384 MB", "384 MB"),
        ("matches to 1e-6", "1e-6"),
        ("mean Brier 0.409", "0.409"),
        ("explaining costs 3.6× a plain request", "3.6×"),
        ("checkpoint 68ac5f906b548f70", "68ac5f906b548f70"),
        ("| chair | 0.454 / 1.396 |", "0.454"),
    ],
)
def test_the_checker_finds_a_hand_copied_figure(line: str, figure: str) -> None:
    found = blocks.find_figures(f"# A page\n\n{line}\n")
    assert (3, figure) in found


@pytest.mark.parametrize(
    "line",
    [
        "the shipped model, release 2.2, reads composite labels",
        "pinned `torch==2.13.0` from the CPU index",
        "serves on 127.0.0.1:8000 or `localhost:8000`",
        "HM3D-Semantics v0.2, and `model/weights/ceci_2.1.pt`",
        "tried with openapi-python-client 0.29.1",
        "[the index](https://download.pytorch.org/whl/cu126)",
        "`ceci train --version 2.2` and `ceci serve --port 9000`",
        "the two heads of the 45 classes, up to 12 rooms",
    ],
)
def test_the_checker_lets_non_figures_pass(line: str) -> None:
    assert blocks.find_figures(f"{line}\n") == []


def test_a_figure_passes_inside_a_generated_block_only() -> None:
    text = (
        "Measured:\n"
        "<!-- generated: bench -->\n"
        "| /plan | p50 4.59 ms |\n"
        "<!-- end: bench -->\n"
        "so the planner takes 4.59 ms.\n"
    )
    assert blocks.find_figures(text) == [(5, "4.59 ms")]


def test_an_unpaired_marker_is_an_error() -> None:
    with pytest.raises(ValueError, match="line 2: unpaired marker"):
        blocks.find_figures("text\n<!-- generated: bench -->\n0.5\n<!-- end: cli -->\n")


def test_render_rewrites_only_the_blocks() -> None:
    text = "Before 1.\n<!-- generated: fig two -->\nold\n<!-- end: fig -->\nAfter.\n"
    out = blocks.render(text, {"fig": lambda arg: f"new {arg}\n"})
    assert out == "Before 1.\n<!-- generated: fig two -->\nnew two\n<!-- end: fig -->\nAfter.\n"
    with pytest.raises(ValueError, match="unknown generated block 'fig'"):
        blocks.render(text, {})


def test_every_setting_has_a_description() -> None:
    from service.api.config import Settings

    missing = [name for name, f in Settings.model_fields.items() if not f.description]
    assert missing == []


def test_readme_is_short_and_says_where_ceci_is() -> None:
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    assert "make serve" in text and "make test" in text and ".venv/bin/ceci" in text


@pytest.mark.parametrize("path", doc_files(), ids=_relative)
def test_the_paths_and_links_a_page_names_exist(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    missing = []
    for name in REPO_PATH.findall(text):
        if not any((REPO_ROOT / p).exists() for p in _expand_braces(name.rstrip("/.,"))):
            missing.append(name)
    for link, anchor in re.findall(r"\]\(([^)#\s]*)(?:#([^)\s]*))?\)", text):
        if link.startswith(("http://", "https://")):
            continue
        target = path.parent / link if link else path
        if not target.exists():
            missing.append(link)
        elif anchor and target.suffix == ".md" and anchor not in _anchors(target):
            missing.append(f"{link}#{anchor}")
    assert missing == []


def _anchors(page: Path) -> set[str]:
    """The heading anchors GitHub gives a page: lower case, punctuation dropped, spaces to -."""
    headings = re.findall(r"^#+ (.+)$", page.read_text(encoding="utf-8"), re.M)
    return {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}


def test_the_cli_synopsis_lists_every_command_with_its_real_flags() -> None:
    from service.cli.main import build_parser

    text = (REPO_ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    block = text.split("```text\n", 1)[1].split("```", 1)[0]
    parser = build_parser()

    def subcommands(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
        subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        return dict(subs[0].choices) if subs else {}

    def leaves(p: argparse.ArgumentParser, name: str) -> set[str]:
        subs = subcommands(p)
        return {n for s, sp in subs.items() for n in leaves(sp, f"{name} {s}")} or {name}

    commands: dict[str, set[str]] = {}
    current = ""
    for line in block.splitlines():
        words = line.split()
        if words[0] == "ceci":
            sub, current = parser, "ceci"
            for word in words[1:]:
                if word not in subcommands(sub):
                    break
                sub, current = subcommands(sub)[word], f"{current} {word}"
            commands[current] = {o for a in sub._actions for o in a.option_strings}
        for flag in re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", line):
            assert flag in commands[current], f"docs/cli.md: {current} has no {flag}"
    assert set(commands) == leaves(parser, "ceci")


def _expand_braces(path: str) -> list[str]:
    match = re.search(r"\{([^}]*)\}", path)
    if not match:
        return [path]
    head, tail = path[: match.start()], path[match.end() :]
    return [x for part in match.group(1).split(",") for x in _expand_braces(head + part + tail)]
