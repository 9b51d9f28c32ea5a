"""Hydra label spaces: semantic-label ids → names, from Hydra's YAML layout
(`label_names: [{label: 5, name: chair}, ...]`, other keys ignored), an inline mapping, or a
folder of such files picked by name."""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

SUFFIXES = (".yaml", ".yml")
HYDRA_SUFFIX = "_label_space"  # Hydra's file names: `ade20k_mp3d_label_space.yaml`
MAX_FILE_BYTES = 1024 * 1024
MAX_LABELS = 100_000
MAX_NAME_CHARS = 256


class LabelSpaceError(ValueError):
    """A label space cannot be read or is invalid; each problem names the file and its line or
    key."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True, slots=True)
class LabelSpace:
    """Names by semantic-label id, and where they came from (a file, or `request`)."""

    name: str
    names: Mapping[int, str]
    source: str = ""

    def __len__(self) -> int:
        return len(self.names)


def _line(node: yaml.Node) -> int:
    return node.start_mark.line + 1


def _scalar(loader: yaml.SafeLoader, node: yaml.Node) -> Any:
    return loader.construct_object(node, deep=True)


def parse_label_space(text: str, source: str, name: str) -> LabelSpace:
    """A label space from YAML text in Hydra's layout. Raises LabelSpaceError naming `source`
    and the line of every problem."""
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{source} line {mark.line + 1}" if mark is not None else source
        reason = getattr(exc, "problem", None) or str(exc)
        raise LabelSpaceError([f"{where}: not valid YAML ({reason})"]) from exc
    finally:
        loader.dispose()
    if not isinstance(root, yaml.MappingNode):
        kind = "empty" if root is None else f"a {_kind(root)}"
        raise LabelSpaceError(
            [
                f"{source}: expected a mapping with a 'label_names' list "
                f"(label_names: [{{label: 5, name: chair}}, ...]), got {kind}"
            ]
        )
    items = None
    for key, value in root.value:
        if isinstance(key, yaml.ScalarNode) and key.value == "label_names":
            items = value
    if items is None:
        raise LabelSpaceError([f"{source}: no 'label_names' key (Hydra's label-space layout)"])
    if not isinstance(items, yaml.SequenceNode):
        raise LabelSpaceError(
            [f"{source} line {_line(items)}: 'label_names' must be a list, got a {_kind(items)}"]
        )
    problems: list[str] = []
    names: dict[int, str] = {}
    first_line: dict[int, int] = {}
    for i, item in enumerate(items.value):
        where = f"{source} line {_line(item)} (label_names[{i}])"
        if not isinstance(item, yaml.MappingNode):
            problems.append(f"{where}: expected {{label: ID, name: NAME}}, got a {_kind(item)}")
            continue
        fields = {k.value: v for k, v in item.value if isinstance(k, yaml.ScalarNode)}
        label_node, name_node = fields.get("label"), fields.get("name")
        if label_node is None or name_node is None:
            missing = [k for k in ("label", "name") if k not in fields]
            problems.append(f"{where}: missing key {' and '.join(map(repr, missing))}")
            continue
        label = _scalar(loader, label_node) if isinstance(label_node, yaml.ScalarNode) else None
        value = _scalar(loader, name_node) if isinstance(name_node, yaml.ScalarNode) else None
        problem = entry_problem(label, value)
        if problem is not None:
            problems.append(f"{where}: {problem}")
            continue
        assert isinstance(label, int) and isinstance(value, str)
        if label in names:
            problems.append(
                f"{where}: duplicate label id {label} (first on line {first_line[label]})"
            )
            continue
        names[label], first_line[label] = value.strip(), _line(item)
    if len(names) > MAX_LABELS:
        problems.append(f"{source}: {len(names)} labels; at most {MAX_LABELS}")
    if problems:
        raise LabelSpaceError(problems)
    return LabelSpace(name, names, source)


def entry_problem(label: Any, name: Any) -> str | None:
    """Why `(label, name)` is not a label-space entry (an integer id ≥ 0 and a non-empty name),
    or None."""
    if isinstance(label, bool) or not isinstance(label, int):
        return f"label id {label!r} is not an integer"
    if label < 0:
        return f"label id {label} is negative"
    if not isinstance(name, str):
        return f"name of label {label} must be text, got {name!r}"
    if not name.strip():
        return f"name of label {label} is empty"
    if len(name) > MAX_NAME_CHARS:
        return f"name of label {label} is longer than {MAX_NAME_CHARS} characters"
    return None


def _kind(node: yaml.Node) -> str:
    if isinstance(node, yaml.MappingNode):
        return "mapping"
    if isinstance(node, yaml.SequenceNode):
        return "list"
    return f"scalar {node.value!r}" if node.value else "empty value"


def space_name(path: Path) -> str:
    """The name a file is picked by: its stem, less Hydra's `_label_space` suffix."""
    stem = path.stem
    return stem[: -len(HYDRA_SUFFIX)] if stem.endswith(HYDRA_SUFFIX) else stem


def load_label_space(path: str | os.PathLike[str]) -> LabelSpace:
    """Read one label-space file. Raises LabelSpaceError naming the file."""
    p = Path(path)
    if not p.is_file():
        what = "a folder, not a file" if p.is_dir() else "no such file"
        raise LabelSpaceError([f"{p}: {what}"])
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise LabelSpaceError([f"{p}: cannot read ({exc.strerror or exc})"]) from exc
    if len(raw) > MAX_FILE_BYTES:
        raise LabelSpaceError([f"{p}: {len(raw)} bytes; at most {MAX_FILE_BYTES}"])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise LabelSpaceError([f"{p}: not UTF-8 text (byte {exc.start})"]) from exc
    return parse_label_space(text, str(p), space_name(p))


def label_space_from_mapping(
    mapping: Mapping[Any, Any], where: str = "labelspace", name: str = "request"
) -> LabelSpace:
    """An inline `{id: name}` label space (ids may be integer strings, as JSON keys are).
    Raises LabelSpaceError naming each bad key."""
    problems: list[str] = []
    names: dict[int, str] = {}
    if len(mapping) > MAX_LABELS:
        raise LabelSpaceError([f"{where}: {len(mapping)} labels; at most {MAX_LABELS}"])
    for key, value in mapping.items():
        label: Any = key
        if isinstance(key, str) and key.isdigit() and key.isascii():  # JSON keys: "5"
            label = int(key)
        problem = entry_problem(label, value)
        if problem is not None:
            problems.append(f"{where}[{key!r}]: {problem}")
        elif label in names:
            problems.append(f"{where}[{key!r}]: duplicate label id {label}")
        else:
            names[label] = value.strip()
    if problems:
        raise LabelSpaceError(problems)
    return LabelSpace(name, names, where)


@dataclass(frozen=True, slots=True)
class LabelSpaces:
    """The configured label spaces: one file (also the default) or a folder's files by name."""

    root: str
    by_name: Mapping[str, LabelSpace] = field(default_factory=dict)
    default: LabelSpace | None = None

    def __iter__(self) -> Iterator[LabelSpace]:
        return iter(self.by_name.values())

    def get(self, name: str) -> LabelSpace:
        """The label space called `name`. Raises LabelSpaceError listing the names there are."""
        space = self.by_name.get(name) or self.by_name.get(name.removesuffix(HYDRA_SUFFIX))
        if space is None:
            known = ", ".join(sorted(self.by_name)) or "none"
            raise LabelSpaceError(
                [f"no label space named {name!r} in {self.root} (known: {known})"]
            )
        return space


def load_label_spaces(path: str | os.PathLike[str]) -> LabelSpaces:
    """A file (the default, and picked by its name) or a folder of `*.yaml`/`*.yml` files
    (picked by name, no default). Raises LabelSpaceError with every bad file's problems."""
    p = Path(path)
    if p.is_file():
        space = load_label_space(p)
        return LabelSpaces(str(p), {space.name: space}, space)
    if not p.is_dir():
        raise LabelSpaceError([f"{p}: no such file or folder"])
    problems: list[str] = []
    by_name: dict[str, LabelSpace] = {}
    files = sorted(f for f in p.iterdir() if f.suffix in SUFFIXES and f.is_file())
    if not files:
        raise LabelSpaceError([f"{p}: a folder with no label-space file (*.yaml, *.yml)"])
    for f in files:
        try:
            space = load_label_space(f)
        except LabelSpaceError as exc:
            problems.extend(exc.problems)
            continue
        if space.name in by_name:
            problems.append(f"{f}: label space {space.name!r} also in {by_name[space.name].source}")
            continue
        by_name[space.name] = space
    if problems:
        raise LabelSpaceError(problems)
    return LabelSpaces(str(p), by_name)


def pick_label_space(
    requested: LabelSpace | str | None, configured: LabelSpaces | None
) -> LabelSpace | None:
    """The request's label space (inline, or a configured one by name), else the configured
    default, else None. Raises LabelSpaceError for a name that is not configured."""
    if isinstance(requested, LabelSpace):
        return requested
    if requested is not None:
        if configured is None:
            raise LabelSpaceError(
                [f"label space {requested!r} is not configured: no label spaces are"]
            )
        return configured.get(requested)
    return configured.default if configured is not None else None
