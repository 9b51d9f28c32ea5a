"""Fill the generated blocks of every page (`service.docs.blocks`) with the fillers."""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

from model.paths import REPO_ROOT
from service.docs.blocks import render
from service.docs.examples import ExampleRunner
from service.docs.fillers import FILLERS


def doc_files(root: Path = REPO_ROOT) -> list[Path]:
    """The files `make docs` may rewrite: README.md and docs/**/*.md."""
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def generate(out: Path | None = None) -> list[Path]:
    """Fill every page, in place or at the same paths under `out`; returns the pages whose
    committed text differs from the filled one."""
    changed = []
    with ExitStack() as stack:
        fillers: dict[str, Callable[[str], str]] = {**FILLERS, "example": ExampleRunner(stack)}
        for path in doc_files():
            text = path.read_text(encoding="utf-8")
            new = render(text, fillers)
            if out is not None:
                target = out / path.relative_to(REPO_ROOT)
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_text(new, encoding="utf-8")
            elif new != text:
                path.write_text(new, encoding="utf-8")
            if new != text:
                changed.append(path)
    return changed
