"""One error format and one exit-code rule for every command (`service.cli.common`): 2 for bad
usage or input, 1 for failures, 141 (quietly) when the reader of stdout goes away."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from model.paths import hm3d_zip
from service.cli.main import main
from tests.model.data.hm3d_zip import write_hm3d_zip
from tests.model.training.tiny_cache import write_tiny_cache
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH, REPO_ROOT

REGIONS = [("00001-AAA", 0, "office chair_1:stool_2:wall_3:towel_4", "Office")]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, str]:
    bad_cache = tmp_path / "bad.npz"
    bad_cache.write_bytes(b"nope")
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    return {
        "{tmp}": str(tmp_path),
        "{missing}": str(tmp_path / "missing"),
        "{bad_cache}": str(bad_cache),
        "{under_a_file}": str(a_file / "out"),
        "{graph}": str(EXAMPLE_GRAPH),
        "{ckpt}": str(CHECKPOINT),
    }


# One bad input per command: exit 2, `ceci <command>: error: ` and what was wrong.
BAD_INPUT = [
    (["dataset", "build", "--data", "{missing}", "--out", "{tmp}/x.npz"], "HM3D data not found"),
    (["dataset", "info", "{bad_cache}"], "not a readable dataset cache"),
    (["train", "--dataset", "{bad_cache}", "--out", "{tmp}/c.pt"], "not a readable dataset"),
    (["evaluate", "--model-path", "{missing}.pt", "--out", "{tmp}/r"], "missing.pt"),
    (["model-card", "{missing}.pt"], "not found"),
    (["serve", "--model-path", "{missing}.pt"], "not found"),
    (["affordance", "{missing}.json", "--model-path", "{ckpt}"], "cannot read"),
    (["plan", "{graph}", "juggle it", "--start", "corridor", "--model-path", "{ckpt}"], "juggle"),
    (["import", "--from", "node-link", "{missing}.json", "--out", "{tmp}/g.json"], "missing"),
    (["taxonomy", "report", "--data", "{missing}"], "no HM3D data"),
]


@pytest.mark.parametrize(
    ("argv", "needle"), BAD_INPUT, ids=[a[0] + "-" + a[1] for a, _ in BAD_INPUT]
)
def test_bad_input_is_exit_2_with_the_one_prefix(
    files: dict[str, str], capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    args = [_fill(a, files) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    prog = "ceci " + " ".join(argv[:2] if argv[0] in ("dataset", "taxonomy") else argv[:1])
    assert err.startswith(f"{prog}: error: "), err
    assert needle in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["plan", "{graph}"], "the following arguments are required: TASK"),
        (["train", "--epochs", "0"], "argument --epochs: 0 is not >= 1"),
        (["train", "--dropout", "1"], "argument --dropout: 1 is not within [0.0, 1.0)"),
        (["plan", "{graph}", "t", "--start", "x", "--min-probability", "2"], "within [0.0, 1.0]"),
        (["dataset", "build", "--augment", "many"], "'many' is not an integer"),
        (["import", "--from", "obj", "x"], "invalid choice: 'obj'"),
    ],
)
def test_bad_usage_is_exit_2_with_the_same_prefix(
    files: dict[str, str], capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    with pytest.raises(SystemExit) as info:
        main([_fill(a, files) for a in argv])
    assert info.value.code == 2
    err = capsys.readouterr().err
    prog = "ceci " + " ".join(argv[:2] if argv[0] == "dataset" else argv[:1])
    assert f"{prog}: error: " in err and needle in err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train", "--dataset", "{cache}", "--out", "{under_a_file}/c.pt"], "is not a folder"),
        (["import", "--from", "node-link", "{nl}", "--out", "{under_a_file}/g.json"], "a_file"),
    ],
)
def test_an_output_that_cannot_be_written_is_exit_1(
    files: dict[str, str],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    needle: str,
) -> None:
    from model.interop.node_link import to_node_link
    from tests.model.interop.test_spark_dsg import our_graph

    files["{cache}"] = str(write_tiny_cache(tmp_path / "ds.npz", train=2))
    nl = tmp_path / "nl.json"
    nl.write_text(__import__("json").dumps(to_node_link(our_graph({}))))
    files["{nl}"] = str(nl)
    assert main([_fill(a, files) for a in argv]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"ceci {argv[0]}: error: ") and needle in err
    assert "Traceback" not in err


def test_a_crash_inside_training_is_exit_1_with_its_traceback(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import model.training.context as context_training
    import model.training.gcn as gcn_training

    def crash(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated failure inside the training loop")

    # The one training loop, where each network's recipe calls it.
    monkeypatch.setattr(context_training, "train_loop", crash)
    monkeypatch.setattr(gcn_training, "train_loop", crash)
    cache = write_tiny_cache(tmp_path / "ds.npz", train=2)
    out = tmp_path / "c.pt"
    argv = ["train", "--dataset", str(cache), "--out", str(out), "--folds", "0", "--quiet"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err  # a bug keeps its traceback, then the one error line
    assert err.rstrip().splitlines()[-1] == (
        "ceci train: error: unexpected RuntimeError: simulated failure inside the training loop"
    )
    assert not out.exists()


def test_evaluate_loads_the_model_of_ceci_model_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """Without --model-path, `ceci evaluate` uses the service's setting, like `ceci serve`."""
    monkeypatch.setenv("CECI_MODEL_PATH", str(tmp_path / "from_env.pt"))
    cache = write_tiny_cache(tmp_path / "ds.npz", train=2)
    assert main(["evaluate", "--dataset", str(cache), "--out", str(tmp_path / "r")]) == 2
    assert "from_env.pt" in capsys.readouterr().err
    monkeypatch.setenv("CECI_PORT", "not a port")
    assert main(["evaluate", "--dataset", str(cache), "--out", str(tmp_path / "r")]) == 2
    assert "ceci evaluate: error: invalid setting: CECI_PORT" in capsys.readouterr().err


def test_evaluate_names_a_missing_last_model_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "r"
    argv = ["evaluate", "--last-model-path", str(tmp_path / "gone.pt"), "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "ceci evaluate: error: checkpoint" in err and "gone.pt" in err and "not found" in err
    assert not (out / "report.md").exists()


def test_the_old_evaluate_and_import_spellings_still_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["evaluate", "--checkpoint", str(tmp_path / "old.pt"), "--out", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "ceci evaluate: warning: --checkpoint is now --model-path" in err and "old.pt" in err
    argv = ["import", "--from", "node-link", "x.json", "--out", "g.json", "--raw-mapping", "no.tsv"]
    assert main(argv) == 2
    assert "--raw-mapping is now --mapping" in capsys.readouterr().err


def test_a_closed_stdout_ends_quietly(tmp_path: Path) -> None:
    """`ceci taxonomy report ... | head -1`: the reader is gone before ceci writes."""
    write_hm3d_zip(hm3d_zip(tmp_path), REGIONS)
    read_end, write_end = os.pipe()
    os.close(read_end)  # no reader at all: the first write fails with EPIPE
    try:
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "service.cli.main",
                "taxonomy",
                "report",
                "--data",
                str(tmp_path),
            ],
            cwd=REPO_ROOT,
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert proc.stderr == ""
    assert proc.returncode == 141


def _fill(arg: str, files: dict[str, str]) -> str:
    for key, value in files.items():
        arg = arg.replace(key, value)
    return arg
