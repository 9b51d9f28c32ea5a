"""The pinned runtime set (the project's dependencies and its `hydra` extra, at the pins of
constraints.txt) resolves for linux/aarch64 CPython 3.11 as wheels, by pip's dry run: metadata
only, no wheel is downloaded. The packages that aarch64 builds from source are listed with the
reason; anything else without an aarch64 wheel fails the test, named.

pip evaluates environment markers for the interpreter running it, not the target platform, and
matches each `--platform` tag exactly (hence the list of older manylinux tags a glibc 2.28
aarch64 system also takes). Needs PyPI; skips only when it cannot be reached."""

from __future__ import annotations

import importlib.metadata
import json
import re
import subprocess
import sys
import tomllib
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import pytest
from packaging.requirements import Requirement

REPO = Path(__file__).resolve().parent.parent
PYPI_SIMPLE = "https://pypi.org/simple"
PYTHON_VERSION = "3.11"
# A glibc 2.28 aarch64 system (Debian bookworm is 2.36, Jetson's Ubuntu 20.04 is 2.31) takes
# every manylinux wheel up to its glibc.
PLATFORMS = [f"manylinux_2_{minor}_aarch64" for minor in range(28, 16, -1)]
PLATFORMS.append("manylinux2014_aarch64")


@dataclass(frozen=True)
class FromSource:
    why: str
    pure: bool  # a pure-Python sdist: its wheel is built here and holds for aarch64 as it is


BUILT_FROM_SOURCE = {
    "wordllama": FromSource(
        "no aarch64 wheel in any version: the Docker builder stage builds it from its sdist "
        "(gcc and g++ there, not in the runtime stage)",
        pure=False,
    ),
    "zmq": FromSource(
        "spark-dsg's dependency: a pure-Python shim for pyzmq, published only as an sdist",
        pure=True,
    ),
}


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def pins() -> dict[str, str]:
    out = {}
    for line in (REPO / "constraints.txt").read_text(encoding="utf-8").splitlines():
        if "==" in line and not line.lstrip().startswith("#"):
            name, version = line.split("==", 1)
            out[canonical(name)] = version.strip()
    return out


def runtime_requirements() -> list[Requirement]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return [
        Requirement(r)
        for r in [*project["dependencies"], *project["optional-dependencies"]["hydra"]]
    ]


def pypi_or_skip() -> None:
    try:
        urllib.request.urlopen(f"{PYPI_SIMPLE}/pip/", timeout=15).close()
    except (urllib.error.URLError, OSError) as exc:
        pytest.skip(f"PyPI is unreachable ({exc}): the aarch64 resolution needs its index")


def pip(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "pip", "--disable-pip-version-check", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False)


def unresolved(output: str) -> list[str]:
    """The packages pip's failed resolution names as having no matching distribution."""
    names = re.findall(r"No matching distribution found for ([A-Za-z0-9_.\-]+)", output)
    names += re.findall(r"Cannot install ([A-Za-z0-9_.\-]+)", output)
    block = re.search(r"available for your environment:((?:\n {4}\S+)+)", output)
    if block:
        names += block.group(1).split()
    return sorted({canonical(n) for n in names} - {"none"})


def test_pinned_set_resolves_as_aarch64_wheels(tmp_path: Path) -> None:
    pypi_or_skip()
    pinned = pins()
    requirements = [r for r in runtime_requirements() if canonical(r.name) not in BUILT_FROM_SOURCE]
    for req in runtime_requirements():  # a direct dependency built from source: its own deps
        if canonical(req.name) in BUILT_FROM_SOURCE:
            own = importlib.metadata.requires(req.name) or []
            requirements += [Requirement(r) for r in own if "extra ==" not in r]
    wheelhouse = tmp_path / "wheels"
    for name, source in BUILT_FROM_SOURCE.items():
        if source.pure:  # build the wheel from its sdist, as an aarch64 install would
            built = pip(
                "wheel",
                "--no-deps",
                "--no-binary",
                name,
                f"{name}=={pinned[name]}",
                "-w",
                str(wheelhouse),
            )
            assert built.returncode == 0, f"{name}'s sdist does not build:\n{built.stderr[-3000:]}"
            (wheel,) = wheelhouse.glob(f"{name}-*.whl")
            assert wheel.name.endswith("-py3-none-any.whl"), wheel.name
    report = tmp_path / "report.json"
    platform_args = [a for p in PLATFORMS for a in ("--platform", p)]
    done = pip(
        "install",
        "--dry-run",
        "--ignore-installed",
        "--report",
        str(report),
        *platform_args,
        "--python-version",
        PYTHON_VERSION,
        "--implementation",
        "cp",
        "--only-binary=:all:",
        "--find-links",
        str(wheelhouse),
        "-c",
        str(REPO / "constraints.txt"),
        *map(str, requirements),
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, (
        f"no linux/aarch64 wheel for {unresolved(output) or 'some package'} "
        f"(pip's dry run):\n{output[-3000:]}"
    )
    installed = json.loads(report.read_text(encoding="utf-8"))["install"]
    names = {canonical(i["metadata"]["name"]): i for i in installed}
    for name in (canonical(r.name) for r in requirements):
        assert name in names, f"{name} is not in the resolution"
    for name, item in names.items():
        filename = item["download_info"]["url"].rsplit("/", 1)[-1]
        assert filename.endswith(".whl"), filename
        assert filename.endswith("-none-any.whl") or "aarch64" in filename, filename
        if name in pinned:
            assert item["metadata"]["version"] == pinned[name], name
    assert "zmq" in names  # the sdist-only shim came in through spark-dsg, as built here


@pytest.mark.parametrize("name", sorted(BUILT_FROM_SOURCE))
def test_packages_built_from_source_have_an_sdist_and_no_aarch64_wheel(name: str) -> None:
    pypi_or_skip()
    version = pins()[name]
    request = urllib.request.Request(
        f"{PYPI_SIMPLE}/{name}/", headers={"Accept": "application/vnd.pypi.simple.v1+json"}
    )
    with urllib.request.urlopen(request, timeout=30) as response:
        files = [f["filename"] for f in json.load(response)["files"]]
    of_pin = [f for f in files if f.startswith(f"{name}-{version}")]
    assert f"{name}-{version}.tar.gz" in of_pin, f"{name}=={version} has no sdist: {of_pin}"
    arm = [f for f in of_pin if f.endswith(".whl") and ("aarch64" in f or "none-any" in f)]
    assert arm == [], (
        f"{name}=={version} now has a wheel for aarch64 ({arm}): drop it from BUILT_FROM_SOURCE"
    )


def test_the_compiler_stays_in_the_docker_builder_stage() -> None:
    dockerfile = (REPO / "Dockerfile").read_text(encoding="utf-8")
    builder, runtime = dockerfile.split("\nFROM ", 2)[1:]
    assert "AS builder" in builder.splitlines()[0]
    assert "g++" in builder and "gcc" in builder
    assert "g++" not in runtime and "gcc" not in runtime and "build-essential" not in runtime
    assert "COPY --from=builder /opt/venv /opt/venv" in runtime
