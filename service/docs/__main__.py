"""Fill the generated blocks of README.md and docs/**/*.md from the code and the committed
artifacts, writing no other file; `--check` changes nothing and exits 1 when a page is stale or
holds a figure outside a generated block."""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from model.paths import REPO_ROOT
from service.docs.blocks import find_figures
from service.docs.generate import doc_files, generate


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


if __name__ == "__main__":
    sys.exit(main())
