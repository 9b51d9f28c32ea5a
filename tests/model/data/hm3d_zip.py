"""Writes a tiny statistics zip in HM3DSem v0.2's layout (no real data)."""

from __future__ import annotations

import csv
import io
import zipfile
from pathlib import Path

# (scene, region, "raw_id:raw_id:...", weighted room proposal)
RegionRow = tuple[str, int, str, str]


def _csv(header: list[str], rows: list[list[str]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    writer.writerows(rows)
    return buf.getvalue()


def write_hm3d_zip(path: Path, regions: list[RegionRow]) -> Path:
    """The two CSV members `model.data.hm3d.read_regions` reads, plus a `__MACOSX/` junk entry."""
    neighborhoods = _csv(
        [
            "Scene Name",
            "Region #",
            "# Unique Categories",
            "# Objects",
            "Object Instances in Region",
            "Category",
        ],
        [[s, str(r), "0", str(len(inst.split(":"))), inst, ""] for s, r, inst, _ in regions],
    )
    votes = _csv(
        ["Scene Name", "Region #", "Bathroom", "Weighted Room Proposal"],
        [[s, str(r), "0", f" {room}"] for s, r, _, room in regions],
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("__MACOSX/._Per_Scene_Region_Neighborhoods.csv", b"\x00\x05\x16\x07junk")
        zf.writestr("Per_Scene_Region_Neighborhoods.csv", neighborhoods)
        zf.writestr("Per_Scene_Region_Weighted_Votes.csv", votes)
    return path
