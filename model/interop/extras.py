"""Optional packages: importing one, or saying which extra installs it."""

from __future__ import annotations

import importlib
from types import ModuleType

HYDRA_EXTRA = "ceci-planner[hydra]"  # spark_dsg: Spark-DSG graphs and Matterport3D houses


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra that provides it."""

    def __init__(self, feature: str, module: str, extra: str = HYDRA_EXTRA):
        self.feature = feature
        self.module = module
        self.extra = extra
        super().__init__(
            f"{feature} needs the optional package {module!r}, which is not installed; "
            f"install it with: pip install '{extra}'"
        )


def import_extra(feature: str, module: str = "spark_dsg", extra: str = HYDRA_EXTRA) -> ModuleType:
    """Import `module` for `feature`, or raise `MissingExtraError` naming `extra`."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(feature, module, extra) from exc
