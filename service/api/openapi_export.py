"""Write the app's OpenAPI document: `python -m service.api.openapi_export FILE` (deterministic)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fastapi import FastAPI


def openapi_document(app: FastAPI) -> dict[str, Any]:
    """The OpenAPI document of `app` (the model is not loaded)."""
    return app.openapi()


def render(document: dict[str, Any]) -> str:
    """Canonical JSON text of a document."""
    return json.dumps(document, indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m service.api.openapi_export",
        description="Write the service's OpenAPI document.",
        epilog="Example: python -m service.api.openapi_export openapi/openapi.json",
    )
    parser.add_argument("output", type=Path, help="file to write ('-' for stdout)")
    args = parser.parse_args(argv)
    from service.api.app import create_app
    from service.api.config import Settings

    text = render(openapi_document(create_app(Settings())))
    if str(args.output) == "-":
        sys.stdout.write(text)
    else:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
