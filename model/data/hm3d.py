"""Reader for the HM3D-Semantics v0.2 statistics zip, as Matterport distributes it."""

from __future__ import annotations

import csv
import io
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

NEIGHBORHOODS = "Per_Scene_Region_Neighborhoods.csv"
WEIGHTED_VOTES = "Per_Scene_Region_Weighted_Votes.csv"


class HM3DFormatError(ValueError):
    """The zip or one of its CSV members is not in the expected form."""


@dataclass(frozen=True, slots=True)
class Instance:
    raw_name: str  # raw category, e.g. "office chair"
    instance_id: str  # the annotation's instance number, unique within a scene


@dataclass(frozen=True, slots=True)
class Region:
    scene: str  # e.g. "00006-HkseAnWCgqk"
    region: int
    instances: tuple[Instance, ...]
    room_type: str  # HM3D weighted room proposal, "" if none; evaluation metadata only


def _member(zf: zipfile.ZipFile, name: str) -> str:
    # The zip also holds __MACOSX/._* resource forks with the same base names: skip them.
    for info in zf.infolist():
        if info.filename.rsplit("/", 1)[-1] == name and not info.filename.startswith("__MACOSX"):
            return zf.read(info).decode("utf-8-sig")
    raise HM3DFormatError(f"{name} not found in the zip")


def _split_instances(field: str, where: str) -> Iterator[Instance]:
    for token in field.split(":"):
        if not token:
            continue
        raw, sep, inst = token.rpartition("_")
        if not sep or not raw:
            raise HM3DFormatError(f"{where}: instance {token!r} is not <raw category>_<id>")
        yield Instance(raw, inst)


def read_regions(zip_path: str | Path) -> list[Region]:
    """Every (scene, region) with its object instances and room-type vote, in file order."""
    try:
        zf = zipfile.ZipFile(zip_path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise HM3DFormatError(f"{zip_path}: {exc}") from exc
    with zf:
        votes: dict[tuple[str, int], str] = {}
        for row in csv.DictReader(io.StringIO(_member(zf, WEIGHTED_VOTES))):
            key = (row["Scene Name"], int(row["Region #"]))
            votes[key] = (row.get("Weighted Room Proposal") or "").strip()
        regions: list[Region] = []
        reader = csv.DictReader(io.StringIO(_member(zf, NEIGHBORHOODS)))
        for lineno, row in enumerate(reader, start=2):
            try:
                scene, region = row["Scene Name"], int(row["Region #"])
                field = row["Object Instances in Region"] or ""
            except (KeyError, ValueError, TypeError) as exc:
                raise HM3DFormatError(f"{NEIGHBORHOODS} line {lineno}: {exc}") from exc
            instances = tuple(_split_instances(field, f"{NEIGHBORHOODS} line {lineno}"))
            regions.append(Region(scene, region, instances, votes.get((scene, region), "")))
    return regions


def read_splits(metadata_csv: str | Path) -> dict[str, str]:
    """Scene name → official split (`train` or `val`) from HM3D's metadata.csv."""
    with open(metadata_csv, newline="", encoding="utf-8") as f:
        return {row["scene"]: row["split"] for row in csv.DictReader(f)}
