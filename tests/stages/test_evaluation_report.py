"""The evaluation's report: figures, summary.csv and report.html of evaluate's folders.

The evaluations are small real ones (pouring, the planner's demonstrations of
``test_evaluate``): three scenarios of six demonstrations, a second of other seeds, and
a third against a truth made with annotation noise of boundary sigma 0.05 s (that of the
bundled truth is 0). Their final figures and the noise sweep are recomputed here from
``evaluation.parquet`` with pandas.
"""

from __future__ import annotations

import base64
import json
import math
import re
import shutil
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import error_line
from test_evaluate import TRUTH, write_keypoints, write_labels
from typer.testing import Result

from pipeline.errors import InputError
from pipeline.io.digest import sha256_of
from pipeline.io.evaluation_folder import EvaluationRun, read_evaluation_folder
from pipeline.stages.evaluate import EvaluateOptions, evaluate
from pipeline.stages.evaluation_report import evaluation_report
from pipeline.stages.evaluation_report.summary import (
    NoiseLevel,
    noise_level,
    noise_sweep,
    sign_test,
)
from pipeline.stages.evaluation_report.summary import steps_behind as steps_behind_of

Cli = Callable[..., Result]

NOISE_FILES = ["noise_sweep.csv", "noise_sweep.png", "noise_sweep.svg"]
FIGURES = [
    "correct_scenarios.png",
    "correct_scenarios.svg",
    "learning_curve_pouring.png",
    "learning_curve_pouring.svg",
]


@pytest.fixture(scope="module")
def keypoints(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_keypoints(write_labels(tmp_path_factory.mktemp("pouring") / "labels"))


@pytest.fixture(scope="module")
def evaluation(keypoints: Path) -> Path:
    """The folder of an evaluation of 3 scenarios x 6 demonstrations, with its report."""
    out = keypoints.parent / "ev"
    options = EvaluateOptions(scenarios=3, demos=6)
    result = evaluate(keypoints, TRUTH, out, options, jobs=1, show_progress=False)
    assert result.report == out / "report.html"
    return out


@pytest.fixture(scope="module")
def other(keypoints: Path) -> Path:
    """A second, smaller evaluation of the same dataset (other draws)."""
    out = keypoints.parent / "other"
    options = EvaluateOptions(scenarios=2, demos=4, seed=7)
    evaluate(keypoints, TRUTH, out, options, jobs=1, show_progress=False)
    return out


def write_noisy_truth(path: Path, boundary: float) -> Path:
    """Write the bundled truth at ``path``, as made with boundary noise of ``boundary`` s."""
    doc = json.loads(TRUTH.read_text(encoding="utf-8"))
    doc["parameters"]["noise"] = {
        "jitter": 0.0,
        "fps": 30.0,
        "boundary": boundary,
        "offset": 0.0,
        "split": 0.0,
        "merge": 0.0,
        "merge_below": 0.5,
        "missed": 0.0,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def noisy(keypoints: Path) -> Path:
    """An evaluation of 2 scenarios x 4 demonstrations against a truth of sigma 0.05 s."""
    truth = write_noisy_truth(keypoints.parent / "noisy_truth" / "truth.json", 0.05)
    out = keypoints.parent / "noisy"
    options = EvaluateOptions(scenarios=2, demos=4, seed=5)
    evaluate(keypoints, truth, out, options, jobs=1, show_progress=False)
    return out


def expected_sweep(folders: dict[float, Path]) -> pd.DataFrame:
    """The noise sweep, from the tables by hand: each one's last step, per sigma."""
    rows = []
    for boundary, folder in sorted(folders.items()):
        table = pd.read_parquet(folder / "evaluation.parquet")
        last = table[table["step"] == table["step"].max()]
        for method, group in last.groupby("method"):
            rows.append(
                {
                    "task": "pouring",
                    "boundary": boundary,
                    "method": method,
                    "demos": last["step"].max(),
                    "scenarios": group["scenario"].nunique(),
                    "precision_mean": group["precision"].mean(),
                    "precision_std": np.std(group["precision"].to_numpy()),
                    "recall_mean": group["recall"].mean(),
                    "recall_std": np.std(group["recall"].to_numpy()),
                    "correct_share": 100 * group["correct_scenario"].sum() / len(group),
                    "behind_recall": steps_behind(table, str(method), "recall", "mean"),
                    "behind_correct": steps_behind(table, str(method), "correct_scenario", "sum"),
                    "significantly_behind_recall": steps_behind(
                        table, str(method), "recall", "mean", significantly=True
                    ),
                    "significantly_behind_correct": steps_behind(
                        table, str(method), "correct_scenario", "sum", significantly=True
                    ),
                }
            )
    return pd.DataFrame(rows)


def steps_behind(
    table: pd.DataFrame, method: str, column: str, how: str, *, significantly: bool = False
) -> int:
    """Steps at which ``method``'s mean recall (or correct count) is below the other's.

    ``significantly``: and the scenarios in which it is below outnumber those in which
    it is above so that a fair coin gives as many or more below with chance < 0.05
    (the one-sided sign test, by the binomial sum).
    """
    behind = 0
    for _, step in table.groupby("step"):
        values = step.groupby("method")[column].agg(how)
        others = values.drop(method)
        if not len(others) or not values[method] < others.max() - 1e-12:
            continue
        if significantly:
            mine = step[step["method"] == method].set_index("scenario")[column]
            theirs = step[step["method"] == others.idxmax()].set_index("scenario")[column]
            below, above = int((mine < theirs).sum()), int((mine > theirs).sum())
            n = below + above
            p = sum(math.comb(n, k) for k in range(below, n + 1)) / 2**n
            behind += p < 0.05
        else:
            behind += 1
    return behind


def expected_rows(folder: Path) -> pd.DataFrame:
    """The final figures, from the table by hand: steps 1, 5 and the last."""
    table = pd.read_parquet(folder / "evaluation.parquet")
    last = table["step"].max()
    rows = []
    for (method, step), group in table.groupby(["method", "step"]):
        if step not in {1, 5, last}:
            continue
        rows.append(
            {
                "method": method,
                "step": step,
                "scenarios": group["scenario"].nunique(),
                "precision_mean": group["precision"].mean(),
                "precision_std": np.std(group["precision"].to_numpy()),
                "recall_mean": group["recall"].mean(),
                "recall_std": np.std(group["recall"].to_numpy()),
                "correct": int(group["correct_scenario"].sum()),
                "fp": int(group["fp"].sum()),
                "entailed_fp": int(group["entailed_fp"].sum()),
            }
        )
    return pd.DataFrame(rows)


def test_evaluate_leaves_the_report_and_every_figure(evaluation: Path) -> None:
    names = {p.name for p in evaluation.iterdir()}
    assert {"report.html", "summary.csv", "comparison.csv", *FIGURES} <= names
    for name in FIGURES:
        data = (evaluation / name).read_bytes()
        assert data.startswith(b"\x89PNG" if name.endswith(".png") else b"<?xml")
    assert json.loads((evaluation / "evaluation.json").read_text())["task"] == "pouring"


def test_the_report_embeds_the_figures_and_nothing_else(evaluation: Path) -> None:
    page = (evaluation / "report.html").read_text(encoding="utf-8")
    assert "http" not in page
    assert "<script" not in page
    assert "url(" not in page
    sources = re.findall(r'src="data:image/png;base64,([^"]*)"', page)
    assert len(sources) == len(re.findall(r"src=", page)) == 2
    embedded = [base64.b64decode(s) for s in sources]
    assert embedded == [
        (evaluation / "learning_curve_pouring.png").read_bytes(),
        (evaluation / "correct_scenarios.png").read_bytes(),
    ]
    assert f"<td>dataset</td><td>{evaluation.parent / 'keypoints.parquet'}</td>" in page
    assert '<td>scenarios</td><td class="num">3</td>' in page
    assert '<td>tau</td><td class="num">0.9</td>' in page


def test_the_final_figures_are_those_of_the_table(evaluation: Path) -> None:
    expected = expected_rows(evaluation)
    assert sorted(set(expected["step"])) == [1, 5, 6]
    summary = pd.read_csv(evaluation / "summary.csv")
    assert set(summary["dataset"]) == {"pouring"}
    got = summary.drop(columns="dataset")
    assert list(got.columns) == list(expected.columns)
    assert got[["method", "step"]].to_numpy().tolist() == (
        expected[["method", "step"]].to_numpy().tolist()
    )
    for column in expected.columns[2:]:
        assert got[column].to_numpy() == pytest.approx(expected[column].to_numpy(), abs=1e-6)
    page = (evaluation / "report.html").read_text(encoding="utf-8")
    for r in expected.to_dict("records"):
        cells = [
            f"<td>pouring</td><td>{r['method']}</td>",
            f'<td class="num">{r["step"]}</td>',
            f'<td class="num">{r["precision_mean"]:.3f} ± {r["precision_std"]:.3f}</td>',
            f'<td class="num">{r["recall_mean"]:.3f} ± {r["recall_std"]:.3f}</td>',
            f"<td>{r['correct']} of 3</td>",
            f'<td class="num">{r["fp"]}</td><td class="num">{r["entailed_fp"]}</td>',
        ]
        assert f"<tr>{''.join(cells)}</tr>" in page


def test_the_same_evaluation_gives_the_same_bytes(evaluation: Path, tmp_path: Path) -> None:
    for out in (tmp_path / "a", tmp_path / "b"):
        result = evaluation_report([evaluation], out)
        assert sorted(p.name for p in out.iterdir()) == sorted(
            ["report.html", "summary.csv", "comparison.csv", *FIGURES]
        )
        assert [p.name for p in result.figures] == [*FIGURES[2:], *FIGURES[:2]]
    for path in (tmp_path / "a").iterdir():
        assert (tmp_path / "b" / path.name).read_bytes() == path.read_bytes(), path.name
        # ... and the report evaluate left in its own folder.
        assert (evaluation / path.name).read_bytes() == path.read_bytes(), path.name


def png_width(path: Path) -> int:
    """The width in pixels of a PNG (its IHDR chunk)."""
    width: int = struct.unpack(">I", path.read_bytes()[16:20])[0]
    return width


def test_two_evaluations_give_two_panels_of_correct_scenarios_and_no_noise_sweep(
    cli: Cli, evaluation: Path, other: Path, tmp_path: Path
) -> None:
    out = tmp_path / "both"
    result = cli("evaluation-report", evaluation, other, "-o", out)
    assert result.exit_code == 0, result.output
    # Both are pouring: the folders tell them apart.
    assert result.stderr == (
        f"evaluation-report: 2 datasets (ev, other) -> {out / 'report.html'}, "
        f"{out / 'summary.csv'}\n"
    )
    assert sorted(p.name for p in out.glob("*.png")) == [
        "correct_scenarios.png",
        "learning_curve_ev.png",
        "learning_curve_other.png",
    ]
    # One panel is 5.2 in wide at 100 dpi; the SVG keeps each title as a comment.
    assert png_width(out / "correct_scenarios.png") == 2 * png_width(
        evaluation / "correct_scenarios.png"
    )
    svg = (out / "correct_scenarios.svg").read_text(encoding="utf-8")
    assert "<!-- ev: correct learning scenarios of 3 -->" in svg
    assert "<!-- other: correct learning scenarios of 2 -->" in svg
    summary = pd.read_csv(out / "summary.csv")
    assert summary.groupby("dataset")["step"].max().to_dict() == {"ev": 6, "other": 4}
    page = (out / "report.html").read_text(encoding="utf-8")
    assert len(re.findall(r'src="data:image/png;base64,', page)) == 3
    # Both truths are the bundled one: a single noise level of pouring, so no sweep.
    assert not any((out / name).exists() for name in NOISE_FILES)
    assert "Noise sweep" not in page


def test_without_a_recorded_task_the_folder_names_the_dataset(
    evaluation: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "motor"
    shutil.copytree(evaluation, folder)
    run = json.loads((folder / "evaluation.json").read_text())
    del run["task"]  # as evaluation.json was before it recorded one
    (folder / "evaluation.json").write_text(json.dumps(run))
    result = evaluation_report([folder], tmp_path / "out")
    assert result.datasets == ("motor",)
    assert (tmp_path / "out" / "learning_curve_motor.svg").is_file()


@pytest.mark.parametrize(
    ("keep", "reason"),
    [
        (
            ["evaluation.json", "scenarios"],
            (
                "an unfinished evaluation: no evaluation.parquet yet (run the same ttm-pipe "
                "evaluate again to finish it)"
            ),
        ),
        ([], "not an evaluation's folder: no evaluation.json, no evaluation.parquet"),
    ],
)
def test_a_folder_without_a_table_is_one_error_line(
    cli: Cli, evaluation: Path, tmp_path: Path, keep: list[str], reason: str
) -> None:
    folder = tmp_path / "ev"
    folder.mkdir()
    for name in keep:
        source = evaluation / name
        if source.is_dir():
            shutil.copytree(source, folder / name)
        else:
            shutil.copyfile(source, folder / name)
    out = tmp_path / "out"
    line = error_line(cli("evaluation-report", evaluation, folder, "-o", out))
    assert line == f"error: {folder}: {reason}"
    assert not out.exists()


def test_a_missing_folder_and_a_foreign_table_are_input_errors(
    evaluation: Path, other: Path, tmp_path: Path
) -> None:
    with pytest.raises(InputError, match="no such folder") as caught:
        evaluation_report([tmp_path / "nowhere"], tmp_path / "out")
    assert caught.value.path == tmp_path / "nowhere"
    mixed = tmp_path / "mixed"
    shutil.copytree(evaluation, mixed)
    shutil.copyfile(other / "evaluation.parquet", mixed / "evaluation.parquet")
    with pytest.raises(InputError, match="holds the scores of another evaluation"):
        evaluation_report([mixed], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_two_noise_levels_of_a_task_give_a_noise_sweep(
    evaluation: Path, noisy: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    result = evaluation_report([noisy, evaluation], out)
    # Both are pouring: the folders keep their learning curves apart.
    assert result.datasets == ("noisy", "ev")
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [
            "report.html",
            "summary.csv",
            "comparison.csv",
            *NOISE_FILES,
            "correct_scenarios.png",
            "correct_scenarios.svg",
            "learning_curve_ev.png",
            "learning_curve_ev.svg",
            "learning_curve_noisy.png",
            "learning_curve_noisy.svg",
        ]
    )
    assert [p.name for p in result.figures[-2:]] == NOISE_FILES[1:]
    assert result.noise_sweep == out / "noise_sweep.csv"
    expected = expected_sweep({0.0: evaluation, 0.05: noisy})
    assert len(expected) == 4
    got = pd.read_csv(out / "noise_sweep.csv")
    assert list(got.columns) == list(expected.columns)
    for column in ("task", "boundary", "method", "demos", "scenarios"):
        assert got[column].tolist() == expected[column].tolist(), column
    for column in expected.columns[5:]:
        assert got[column].to_numpy() == pytest.approx(expected[column].to_numpy(), abs=1e-6)
    assert (out / "noise_sweep.png").read_bytes().startswith(b"\x89PNG")
    svg = (out / "noise_sweep.svg").read_text(encoding="utf-8")
    assert "<!-- pouring: precision after 4-6 demonstrations (band: one std) -->" in svg
    assert "<!-- pouring: correct learning scenarios (%) -->" in svg

    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.index("<h2>Final figures</h2>") < page.index("<h2>Noise sweep</h2>")
    sources = re.findall(r'src="data:image/png;base64,([^"]*)"', page)
    assert base64.b64decode(sources[-1]) == (out / "noise_sweep.png").read_bytes()
    for r in expected.to_dict("records"):
        cells = [
            "<td>pouring</td>",
            f'<td class="num">{r["boundary"]!r}</td><td>{r["method"]}</td>',
            f'<td class="num">{r["demos"]}</td><td class="num">{r["scenarios"]}</td>',
            f'<td class="num">{r["precision_mean"]:.3f} ± {r["precision_std"]:.3f}</td>',
            f'<td class="num">{r["recall_mean"]:.3f} ± {r["recall_std"]:.3f}</td>',
            f'<td class="num">{r["correct_share"]:.1f}</td>',
            (
                f"<td>{r['behind_recall']} / {r['behind_correct']} "
                f"({r['significantly_behind_recall']} / {r['significantly_behind_correct']})</td>"
            ),
        ]
        assert f"<tr>{''.join(cells)}</tr>" in page


def test_a_truth_is_found_beside_its_evaluation_and_only_as_evaluated(
    evaluation: Path, noisy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # a working folder that holds no truth
    # recorded relative to the evaluation's folder
    truth = noisy / json.loads((noisy / "evaluation.json").read_text())["truth"]["path"]

    def copy(name: str, recorded: str) -> EvaluationRun:
        folder = tmp_path / name
        shutil.copytree(noisy, folder)
        run = json.loads((folder / "evaluation.json").read_text())
        run["truth"]["path"] = recorded  # the key holds the digest only: the table fits
        (folder / "evaluation.json").write_text(json.dumps(run))
        return read_evaluation_folder(folder)

    beside = copy("beside", "truth.json")
    shutil.copyfile(truth, beside.folder / "truth.json")
    missing = copy("missing", "nowhere/truth.json")
    changed = copy("changed", "truth.json")
    write_noisy_truth(changed.folder / "truth.json", 0.1)  # not the truth evaluated against
    assert noise_level(beside) == NoiseLevel("pouring", 0.05)
    assert noise_level(missing) is None
    assert noise_level(changed) is None
    runs = [read_evaluation_folder(evaluation), beside, missing, changed]
    sweep = noise_sweep(runs)
    assert sweep[["boundary", "scenarios"]].drop_duplicates().to_numpy().tolist() == [
        [0.0, 3],
        [0.05, 2],
    ]
    assert noise_sweep([runs[0], missing, changed]).empty  # one level left: no sweep


@pytest.mark.parametrize(
    ("noise", "boundary"),
    [
        (None, 0.0),  # a truth of before annotation noise
        ({"jitter": 0.015}, 0.0),
        ({"boundary": 0.2, "split": 0.1}, 0.2),
        ({"boundary": 1}, 1.0),
    ],
)
def test_the_noise_level_is_the_truths_boundary_sigma(
    tmp_path: Path, noise: dict[str, float] | None, boundary: float
) -> None:
    doc = json.loads(TRUTH.read_text(encoding="utf-8"))
    doc["parameters"].pop("noise", None)
    if noise is not None:
        doc["parameters"]["noise"] = noise
    truth = tmp_path / "truth.json"
    truth.write_text(json.dumps(doc), encoding="utf-8")
    recorded = {"path": str(truth), "sha256": sha256_of(truth)}
    run = EvaluationRun(tmp_path, {"truth": recorded}, pd.DataFrame())
    assert noise_level(run) == NoiseLevel("pouring", boundary)


def test_a_boundary_sigma_that_is_no_number_is_an_input_error(tmp_path: Path) -> None:
    truth = write_noisy_truth(tmp_path / "truth.json", 0.0)
    doc = json.loads(truth.read_text(encoding="utf-8"))
    doc["parameters"]["noise"]["boundary"] = "0.05"
    truth.write_text(json.dumps(doc), encoding="utf-8")
    recorded = {"path": str(truth), "sha256": sha256_of(truth)}
    run = EvaluationRun(tmp_path, {"truth": recorded}, pd.DataFrame())
    with pytest.raises(
        InputError, match=r"parameters/noise/boundary: .* '0.05' is not of type 'number'"
    ):
        noise_level(run)


def test_a_step_is_significantly_behind_only_when_the_scenarios_say_so() -> None:
    # 10 scenarios, two methods, three steps. Step 1: "a" below in one scenario only
    # (p = 1/2). Step 2: below in 6, above in none (p = 1/64). Step 3: below in 6 and
    # above in 1: behind in the mean, p = (7 + 1)/128 = 0.0625, not below 0.05.
    rows = []
    below = {1: {0}, 2: set(range(6)), 3: set(range(6))}
    above = {1: set(), 2: set(), 3: {9}}
    for step in (1, 2, 3):
        for scenario in range(10):
            a = 0.9 if scenario in below[step] else 1.0
            a = 1.0 if scenario in above[step] else a
            b = 0.9 if scenario in above[step] else 1.0
            for method, recall in (("a", a), ("b", b)):
                rows.append(
                    {
                        "scenario": scenario,
                        "step": step,
                        "method": method,
                        "precision": 1.0,
                        "recall": recall,
                        "correct_scenario": recall == 1.0,
                    }
                )
    got = steps_behind_of(pd.DataFrame(rows)).set_index("method")
    assert got.loc["a"].to_dict() == {
        "behind_recall": 3,
        "behind_correct": 3,
        "significantly_behind_recall": 1,
        "significantly_behind_correct": 1,
    }
    assert list(got.loc["b"]) == [0, 0, 0, 0]
    assert sign_test(6, 0) == pytest.approx(1 / 64)
    assert sign_test(6, 1) == pytest.approx(8 / 128)


def test_the_methods_are_compared_step_by_step(
    evaluation: Path, other: Path, tmp_path: Path
) -> None:
    out = tmp_path / "both"
    result = evaluation_report([evaluation, other], out)
    assert result.comparison == out / "comparison.csv"
    expected = []
    for name, folder in (("ev", evaluation), ("other", other)):
        table = pd.read_parquet(folder / "evaluation.parquet")
        steps = table["step"].nunique()
        for measure, column, how in (
            ("precision", "precision", "mean"),
            ("recall", "recall", "mean"),
            ("correct", "correct_scenario", "sum"),
        ):
            # apkm behind symbolic, and symbolic behind apkm: apkm ahead.
            behind, ahead = (steps_behind(table, m, column, how) for m in ("apkm", "symbolic"))
            significantly = [
                steps_behind(table, m, column, how, significantly=True)
                for m in ("symbolic", "apkm")
            ]
            expected.append(
                {
                    "dataset": name,
                    "measure": measure,
                    "method": "apkm",
                    "other": "symbolic",
                    "steps": steps,
                    "ahead": ahead,
                    "level": steps - ahead - behind,
                    "behind": behind,
                    "significantly_ahead": significantly[0],
                    "significantly_behind": significantly[1],
                }
            )
    assert pd.read_csv(out / "comparison.csv").to_dict("records") == expected
    page = (out / "report.html").read_text(encoding="utf-8")
    assert "<h2>Methods compared, step by step</h2>" in page
    for r in expected:
        cells = [
            f"<td>{r['dataset']}</td><td>{r['measure']}</td><td>apkm against symbolic</td>",
            f'<td class="num">{r["steps"]}</td>',
            f"<td>{r['ahead']} ({r['significantly_ahead']})</td>",
            f'<td class="num">{r["level"]}</td>',
            f"<td>{r['behind']} ({r['significantly_behind']})</td>",
        ]
        assert f"<tr>{''.join(cells)}</tr>" in page


def test_one_method_alone_is_compared_with_nothing(keypoints: Path, tmp_path: Path) -> None:
    out = tmp_path / "alone"
    options = EvaluateOptions(scenarios=2, demos=3, methods=("apkm",))
    evaluate(keypoints, TRUTH, out, options, jobs=1, show_progress=False)
    assert not (out / "comparison.csv").exists()
    assert "Methods compared" not in (out / "report.html").read_text(encoding="utf-8")
