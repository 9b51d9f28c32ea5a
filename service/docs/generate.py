"""Fill the generated blocks of README.md and docs/**/*.md; check that no figure is hand-written.

`python -m service.docs` (`make docs`) rewrites only the text between the marker lines of those
files (`service.docs.blocks`), from the settings' field descriptions, the `ceci` parser, the
app's OpenAPI schemas and replies, package docstrings and the committed artifacts (`reports/`,
`bench/*.json`, the model cards), and writes no other file. `--out DIR` writes the pages under
DIR instead; `--check` changes nothing and exits 1 when a page is stale or holds a figure
outside a generated block.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from pathlib import Path

from model.paths import REPO_ROOT
from service.docs.blocks import find_figures, render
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m service.docs", description=__doc__)
    parser.add_argument("--out", type=Path, help="write the pages under this folder instead")
    parser.add_argument("--check", action="store_true", help="change nothing; exit 1 if stale")
    args = parser.parse_args(argv)
    problems = [
        f"{path.relative_to(REPO_ROOT)}:{line}: figure {figure!r} outside a generated block"
        for path in doc_files()
        for line, figure in find_figures(path.read_text(encoding="utf-8"))
    ]
    if args.check:
        with tempfile.TemporaryDirectory() as tmp:
            stale = generate(Path(tmp))
        problems += [f"{p.relative_to(REPO_ROOT)}: not current (make docs)" for p in stale]
    else:
        verb = "updated" if args.out is None else "differs from the committed page:"
        for path in generate(args.out):
            print(f"{verb} {path.relative_to(REPO_ROOT)}")
    if problems:
        print("\n".join(problems), file=sys.stderr)
    return 1 if problems else 0
