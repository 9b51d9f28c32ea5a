"""Generated blocks, `<!-- generated: NAME ARG -->` to `<!-- end: NAME -->` lines, and the
figures (decimals, percentages, units, large numbers, hashes) written outside them."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator

# A marker is a whole line; one inside a sentence or a code span is text.
BLOCK = re.compile(
    r"^<!-- generated: (?P<name>[\w-]+)(?P<arg>[^>\n]*?) -->\n(?P<body>.*?)^<!-- end: (?P=name) -->$",
    re.S | re.M,
)
MARKER = re.compile(r"^<!-- (?:generated|end): ")

# A figure: a decimal or digit-grouped number, a percentage, a number with a unit of time, size,
# rate or ratio, scientific notation, a plain integer of four digits or more, or a hash.
FIGURE = re.compile(
    r"\d+(?:\.\d+)?\s?%"
    r"|\d+(?:\.\d+)?e[-+]?\d+"
    r"|\d+(?:\.\d+)?\s?(?:ms|µs|s|min|B|kB|KB|KiB|MB|MiB|GB|GiB|req/s|GFLOP/s|x|×)(?![\w/])"
    r"|\d+[.,]\d+"
    r"|(?<![\w./:#-])\d{4,}(?!\w)"
    r"|\b[0-9a-f]{16,}\b"
)
# Not figures: link targets and URLs, dotted versions and addresses, release and tool versions.
NOT_FIGURE = re.compile(
    r"\]\([^)\s]*\)|https?://\S+"
    r"|\b\d+(?:\.\d+){2,}\b"
    r"|(?:\bv|\bversion |\brelease |\bceci_|==|>=|--version |--port |Python |HTTP/)\d+(?:\.\d+)?"
)


def hand_written(text: str) -> Iterator[tuple[int, str]]:
    """(line number, line) of `text` outside generated blocks; raises on an unpaired marker."""
    kept, last = [], 0
    for m in BLOCK.finditer(text):
        kept.append((text[last : m.start()], text.count("\n", 0, m.start())))
        last = m.end()
    kept.append((text[last:], text.count("\n", 0, last)))
    for part, offset in kept:
        for i, line in enumerate(part.split("\n")):
            if MARKER.match(line):
                raise ValueError(f"line {offset + i + 1}: unpaired marker {line.strip()!r}")
            yield offset + i + 1, line


def find_figures(text: str) -> list[tuple[int, str]]:
    """(line number, figure) for each figure written outside a generated block."""
    found = []
    for number, line in hand_written(text):
        plain = NOT_FIGURE.sub(" ", line)
        found += [(number, m.group(0)) for m in FIGURE.finditer(plain)]
    return found


def render(text: str, fillers: dict[str, Callable[[str], str]]) -> str:
    """`text` with every generated block filled anew."""
    list(hand_written(text))  # unpaired markers raise here

    def fill(m: re.Match[str]) -> str:
        name, arg = m.group("name"), m.group("arg").strip()
        if name not in fillers:
            raise ValueError(f"unknown generated block {name!r}")
        head = f"<!-- generated: {name}{' ' + arg if arg else ''} -->"
        return f"{head}\n{fillers[name](arg)}<!-- end: {name} -->"

    return BLOCK.sub(fill, text)
