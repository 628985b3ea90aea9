"""The samples file is built from numpy buffers (no pandas): its columns as pyarrow reads them."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
from conftest import S

from pipeline.api import load_keypoints
from pipeline.io.apkm import read_apkm, write_apkm
from pipeline.model.relations.allen import KEYPOINTS
from pipeline.stages.fit import fit_table


def test_action_ids_beyond_ascii_and_the_samples_read_back_as_written(tmp_path: Path) -> None:
    rows = [
        (demo, hand, verb, obj, base + start * S, base + end * S)
        for demo, base in (("d1", 0), ("d2", 100 * S), ("d3", 200 * S))
        for hand, verb, obj, start, end in (
            ("left", "tenir", "bol", 0, 5),
            ("left", "poser", "", 5, 6),
            ("right", "mélanger", "fouet", 1, 4),
            ("right", "注ぐ", "牛乳", 4, 5),
        )
    ]
    frame = pd.DataFrame(rows, columns=["demo_id", "hand", "verb", "object", "start_ns", "end_ns"])
    apkm = fit_table(load_keypoints(frame), jobs=1)
    path = tmp_path / "apkm.json"
    write_apkm(apkm, path, {"path": "keypoints.parquet", "sha256": "0" * 64})
    table = pq.read_table(tmp_path / "apkm.samples.parquet")
    expected = [(a1, a2) for (a1, a2), p in apkm.pairs.items() for _ in range(p.n)]
    assert list(zip(table["a1"].to_pylist(), table["a2"].to_pylist(), strict=True)) == expected
    assert ("mélanger fouet", "注ぐ 牛乳") in apkm.pairs
    read, _ = read_apkm(path)
    for key, pair in apkm.pairs.items():
        for k in KEYPOINTS:
            assert read.pairs[key].samples[k].tolist() == pair.samples[k].tolist()
