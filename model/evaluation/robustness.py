"""How much the estimates move when a graph also holds objects that resolve to no class."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from model.interop.mp3d import Mp3dImportConfig, load_mp3d_house
from model.nn.predictor import Predictor


def unresolvable_shift(predictors: Mapping[str, Predictor], house: Path) -> dict[str, Any]:
    """Per predictor: mean and max |change| of object success and room estimates, and counts."""
    clean = load_mp3d_house(house)
    noisy = load_mp3d_house(house, Mp3dImportConfig(keep_dropped=True))
    out: dict[str, Any] = {
        "house": house.name,
        "nodes": len(clean.nodes),
        "unresolvable_added": len(noisy.nodes) - len(clean.nodes),
        "estimators": {},
    }
    for name, predictor in predictors.items():
        a, b = predictor.predict(clean), predictor.predict(noisy)
        objects = [abs(p - b.success[n][k]) for n, s in a.success.items() for k, p in s.items()]
        rooms = [
            abs(p - b.rooms[r][c][k])
            for r, cats in a.rooms.items()
            for c, s in cats.items()
            for k, p in s.items()
        ]
        out["estimators"][name] = {
            "objects": len(a.success),
            "rooms": len(a.rooms),
            "success_mean": float(np.mean(objects)) if objects else 0.0,
            "success_max": float(np.max(objects)) if objects else 0.0,
            "rooms_mean": float(np.mean(rooms)) if rooms else 0.0,
            "rooms_max": float(np.max(rooms)) if rooms else 0.0,
        }
    return out


SHIFT_GOAL = 0.02  # goal: mean change of the estimates when unresolvable objects are present


def shift_goal(result: Mapping[str, Any]) -> dict[str, Any]:
    """The goal on `unresolvable_shift`'s result (mean change <= SHIFT_GOAL), in the report's
    goal form."""
    ceci = result["estimators"]["ceci"]
    worst = max(ceci["success_mean"], ceci["rooms_mean"])
    return {
        "rule": f"mean change of the object and room estimates when the "
        f"{result['unresolvable_added']} unresolvable objects of {result['house']} are "
        f"present <= {SHIFT_GOAL}",
        "ceci": worst,
        "reference": SHIFT_GOAL,
        "met": worst <= SHIFT_GOAL,
    }


def robustness_markdown(result: Mapping[str, Any]) -> list[str]:
    """The report section: one row per estimator."""
    names = {"ceci": "CECI (evaluated checkpoint)", "previous": "previous shipped model"}
    lines = [
        "## Robustness to unresolvable objects",
        "",
        f"{result['house']} ({result['nodes']} nodes) read as imported and with its "
        f"{result['unresolvable_added']} objects that resolve to no class kept (walls, vents, "
        "...: labelled with their raw names, as a detector would report them); absolute change "
        "of every success probability of the shared objects and of every room estimate, "
        "context only.",
        "",
        "| estimator | objects | mean change | max change | rooms | mean change | max change |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, e in result["estimators"].items():
        lines.append(
            f"| {names.get(key, key)} | {e['objects']} | {e['success_mean']:.4f} | "
            f"{e['success_max']:.4f} | {e['rooms']} | {e['rooms_mean']:.4f} | "
            f"{e['rooms_max']:.4f} |"
        )
    return [*lines, ""]
