"""Finding the recordings in the sources (and leaving ttm-pipe's own artefacts out), choosing
each one's reader, and --topic.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.writer import Writer as McapWriter
from typer.testing import Result

from pipeline.errors import InputError
from pipeline.io import writers
from pipeline.io.keypoints import read_keypoints
from pipeline.io.messages import DEFAULT_TOPIC, observation_to_json
from pipeline.io.readers import discover, find_recordings, reader_for
from pipeline.model.actions import Observation
from pipeline.stages.extract import ExtractOptions, extract
from pipeline.stages.fit import fit
from pipeline.stages.infer import infer
from pipeline.stages.plan import plan
from pipeline.stages.synth import SynthOptions, synth

S = 1_000_000_000


def take(demo_id: str) -> list[Observation]:
    """A short two-handed demonstration."""
    base = 1_700_000_000 * S
    return [
        Observation(demo_id, "left", "hold", "cup", base + 1 * S, base + 4 * S + 1),
        Observation(demo_id, "right", "pour", "milk", base + 2 * S, base + 3 * S),
    ]


def demo_ids(out: Path) -> list[str]:
    return sorted(set(read_keypoints(out)["demo_id"]))


def run_extract(sources: list[Path], out: Path, options: ExtractOptions | None = None) -> int:
    return extract(sources, out, options, show_progress=False).recordings


# --- searching directories ------------------------------------------------------------


def _populate(root: Path, names: list[str]) -> None:
    for name in names:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if name.endswith(".csv"):
            writers.write_csv(path, take(path.stem))
        elif name.endswith(".bag"):
            writers.write_ros1_bag(path, take(path.stem))
        elif name.endswith(".mcap"):
            writers.write_mcap_json(path, take(path.stem))
        else:
            writers.write_ros2_bag(path, take(path.name))


def test_directory_is_searched_recursively_in_an_order_independent_of_creation(
    tmp_path: Path,
) -> None:
    names = ["b.csv", "a/y.mcap", "a/x_bag", "a/deep/z.bag", "c/d/e/w.csv"]
    _populate(tmp_path / "one", names)
    _populate(tmp_path / "two", names[::-1])

    one = [r.path.relative_to(tmp_path / "one") for r in discover([tmp_path / "one"])]
    two = [r.path.relative_to(tmp_path / "two") for r in discover([tmp_path / "two"])]

    assert sorted(one) == sorted(Path(n) for n in names)
    assert one == two
    assert all(r.root == tmp_path / "one" for r in discover([tmp_path / "one"]))
    assert run_extract([tmp_path / "one"], tmp_path / "k.parquet") == 5
    assert demo_ids(tmp_path / "k.parquet") == ["b", "w", "x_bag", "y", "z"]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_directory_is_one_recording_and_its_storage_is_not_read_again(
    storage: str, tmp_path: Path
) -> None:
    data = tmp_path / "data"
    data.mkdir()
    bag = data / "session_1"
    writers.write_ros2_bag(
        bag, take("session_1"), storage="mcap" if storage == "mcap" else "sqlite3"
    )
    # The bag holds a storage file with a recording suffix, which must not count again.
    assert [p.suffix for p in bag.iterdir() if p.name != "metadata.yaml"] == [
        ".mcap" if storage == "mcap" else ".db3"
    ]

    result = extract([data], tmp_path / "k.parquet", show_progress=False)

    assert [r.path for r in discover([data])] == [bag]
    assert (result.recordings, result.rows) == (1, 2)


def test_same_recording_named_twice_or_via_its_directory_is_read_once(tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    csv_path = data / "take.csv"
    writers.write_csv(csv_path, take("t"))
    bag = data / "bag_1"
    writers.write_ros2_bag(bag, take("b"))
    sources = [csv_path, csv_path, data, bag, data / ".." / "data" / "take.csv"]

    result = extract(sources, tmp_path / "k.parquet", show_progress=False)

    assert sorted(r.path.resolve() for r in discover(sources)) == [bag, csv_path]
    # Read twice, each segment would overlap its copy and extract would fail.
    assert (result.recordings, result.rows) == (2, 4)


def test_hidden_files_and_folders_are_skipped(tmp_path: Path) -> None:
    writers.write_csv(tmp_path / "visible.csv", take("visible"))
    writers.write_csv(tmp_path / ".hidden.csv", take("hidden_file"))
    (tmp_path / ".cache").mkdir()
    writers.write_csv(tmp_path / ".cache" / "copy.csv", take("hidden_folder"))
    writers.write_ros2_bag(tmp_path / ".bag_backup", take("hidden_bag"))

    run_extract([tmp_path], tmp_path / "k.parquet")

    assert [r.path for r in discover([tmp_path])] == [tmp_path / "visible.csv"]
    assert demo_ids(tmp_path / "k.parquet") == ["visible"]


def test_files_with_unknown_suffixes_in_a_searched_directory_are_ignored(
    tmp_path: Path,
) -> None:
    writers.write_csv(tmp_path / "labels.csv", take("labels"))
    writers.write_csv(tmp_path / "labels.csv.bak", take("backup"))
    (tmp_path / "notes.txt").write_text("not a recording\n")
    (tmp_path / "metadata.yaml.orig").write_text("not: a bag\n")

    run_extract([tmp_path], tmp_path / "k.parquet")

    assert [r.path for r in discover([tmp_path])] == [tmp_path / "labels.csv"]
    assert demo_ids(tmp_path / "k.parquet") == ["labels"]


def test_directory_without_recordings_is_an_input_error_naming_it(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("nothing here\n")

    with pytest.raises(InputError, match="no recordings found") as info:
        discover([tmp_path])
    assert info.value.path == tmp_path


def test_missing_source_is_an_input_error_naming_it(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file or directory") as info:
        discover([tmp_path / "missing.bag"])
    assert info.value.path == tmp_path / "missing.bag"


# --- choosing the reader by content ---------------------------------------------------


def _write_raw_mcap(path: Path, encoding: str) -> None:
    """An MCAP file without a profile and one channel of ``encoding`` (mcap library)."""
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="", library="test")
        schema = writer.register_schema("ttm_msgs/ActionSegment", "ros2msg", b"")
        channel = writer.register_channel(DEFAULT_TOPIC, encoding, schema)
        writer.add_message(channel, log_time=1, data=b"\x00\x01\x00\x00", publish_time=1)
        writer.finish()  # type: ignore[no-untyped-call]  # mcap ships no annotations here


def _mcap_json(d: Path) -> Path:
    writers.write_mcap_json(d / "take.mcap", take("t"))
    return d / "take.mcap"


def _mcap_ros2(d: Path) -> Path:
    writers.write_mcap_ros2(d / "take.mcap", take("t"))
    return d / "take.mcap"


def _mcap_cdr_without_profile(d: Path) -> Path:
    _write_raw_mcap(d / "take.mcap", "cdr")
    return d / "take.mcap"


def _ros2_bag(d: Path) -> Path:
    writers.write_ros2_bag(d / "bag", take("t"))
    return d / "bag"


def _ros2_bag_sqlite3_storage(d: Path) -> Path:
    return next(_ros2_bag(d).glob("*.db3"))


def _ros2_bag_mcap_storage(d: Path) -> Path:
    writers.write_ros2_bag(d / "bag", take("t"), storage="mcap")
    return next((d / "bag").glob("*.mcap"))


def _ros1_bag(d: Path) -> Path:
    writers.write_ros1_bag(d / "take.bag", take("t"))
    return d / "take.bag"


def _ros1_bag_named_csv(d: Path) -> Path:
    return _ros1_bag(d).rename(d / "take.csv")


def _mcap_json_named_json(d: Path) -> Path:
    return _mcap_json(d).rename(d / "take.json")


def _csv(d: Path) -> Path:
    writers.write_csv(d / "take.csv", take("t"))
    return d / "take.csv"


def _kit_json(d: Path) -> Path:
    (d / "take.json").write_text(json.dumps({"right_hand": [0, 1, 9], "left_hand": [0]}))
    return d / "take.json"


READER_CASES: dict[str, tuple[Callable[[Path], Path], str]] = {
    "mcap-json-channel": (_mcap_json, "mcap-json"),
    "mcap-ros2-profile": (_mcap_ros2, "ros"),
    "mcap-cdr-channel-without-profile": (_mcap_cdr_without_profile, "ros"),
    "ros2-bag-directory": (_ros2_bag, "ros"),
    "ros2-sqlite3-storage-file": (_ros2_bag_sqlite3_storage, "ros"),
    "ros2-mcap-storage-file": (_ros2_bag_mcap_storage, "ros"),
    "ros1-bag": (_ros1_bag, "ros"),
    "ros1-bag-by-magic-not-suffix": (_ros1_bag_named_csv, "ros"),
    "mcap-json-by-magic-not-suffix": (_mcap_json_named_json, "mcap-json"),
    "csv": (_csv, "csv"),
    "kit-json": (_kit_json, "bimacs"),
}


@pytest.mark.parametrize("case", sorted(READER_CASES))
def test_reader_is_chosen_by_content(case: str, tmp_path: Path) -> None:
    make, reader = READER_CASES[case]

    assert reader_for(make(tmp_path)).name == reader


def test_mcap_with_an_unsupported_encoding_is_an_input_error_naming_it(tmp_path: Path) -> None:
    _write_raw_mcap(tmp_path / "take.mcap", "protobuf")

    with pytest.raises(InputError, match="protobuf") as info:
        reader_for(tmp_path / "take.mcap")
    assert info.value.path == tmp_path / "take.mcap"


def test_file_of_unknown_content_and_suffix_is_an_input_error(tmp_path: Path) -> None:
    (tmp_path / "take.txt").write_text("demo_id,hand\n")

    with pytest.raises(InputError, match="not a recording") as info:
        reader_for(tmp_path / "take.txt")
    assert info.value.path == tmp_path / "take.txt"


def test_directory_without_bag_metadata_has_no_reader(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"metadata\.yaml"):
        reader_for(tmp_path)


def test_extract_reads_bare_ros2_storage_files_found_in_a_directory(tmp_path: Path) -> None:
    data = tmp_path / "data"
    data.mkdir()
    writers.write_ros2_bag(tmp_path / "bag_a", take("a"))
    writers.write_ros2_bag(tmp_path / "bag_b", take("b"), storage="mcap")
    next((tmp_path / "bag_a").glob("*.db3")).rename(data / "a.db3")
    next((tmp_path / "bag_b").glob("*.mcap")).rename(data / "b.mcap")

    assert run_extract([data], tmp_path / "k.parquet") == 2
    assert demo_ids(tmp_path / "k.parquet") == ["a", "b"]


# --- --topic ----------------------------------------------------------------------------

TopicWriter = Callable[[Path, list[Observation], str], Path]


def _on_topic_mcap_ros2(d: Path, obs: list[Observation], topic: str) -> Path:
    writers.write_mcap_ros2(d / "take.mcap", obs, topic=topic)
    return d / "take.mcap"


def _on_topic_mcap_json(d: Path, obs: list[Observation], topic: str) -> Path:
    writers.write_mcap_json(d / "take.mcap", obs, topic=topic)
    return d / "take.mcap"


def _on_topic_ros2_sqlite3(d: Path, obs: list[Observation], topic: str) -> Path:
    writers.write_ros2_bag(d / "bag", obs, topic=topic)
    return d / "bag"


def _on_topic_ros2_mcap(d: Path, obs: list[Observation], topic: str) -> Path:
    writers.write_ros2_bag(d / "bag", obs, storage="mcap", topic=topic)
    return d / "bag"


def _on_topic_ros1(d: Path, obs: list[Observation], topic: str) -> Path:
    writers.write_ros1_bag(d / "take.bag", obs, topic=topic, encoding="string")
    return d / "take.bag"


TOPIC_WRITERS: dict[str, TopicWriter] = {
    "mcap-ros2": _on_topic_mcap_ros2,
    "mcap-json": _on_topic_mcap_json,
    "ros2-sqlite3": _on_topic_ros2_sqlite3,
    "ros2-mcap": _on_topic_ros2_mcap,
    "ros1-string": _on_topic_ros1,
}


@pytest.mark.parametrize("fmt", sorted(TOPIC_WRITERS))
def test_recording_on_another_topic_is_read_with_the_topic_option(
    fmt: str, tmp_path: Path
) -> None:
    recording = TOPIC_WRITERS[fmt](tmp_path, take("t"), "/labels/hands")

    run_extract([recording], tmp_path / "k.parquet", ExtractOptions(topic="/labels/hands"))

    table = read_keypoints(tmp_path / "k.parquet")
    assert table["action"].tolist() == ["hold cup", "pour milk"]
    assert all(s.startswith(f"{recording}:/labels/hands@") for s in table["source"])


@pytest.mark.parametrize("fmt", sorted(TOPIC_WRITERS))
def test_missing_default_topic_is_an_input_error_naming_the_topics_present(
    fmt: str, tmp_path: Path
) -> None:
    recording = TOPIC_WRITERS[fmt](tmp_path, take("t"), "/labels/hands")

    with pytest.raises(InputError) as info:
        run_extract([recording], tmp_path / "k.parquet")

    assert info.value.path == recording
    assert DEFAULT_TOPIC in info.value.reason
    assert "/labels/hands" in info.value.reason
    assert "--topic" in info.value.reason
    assert not (tmp_path / "k.parquet").exists()


def test_topic_option_reads_only_that_topic_of_a_recording_with_several(
    tmp_path: Path,
) -> None:
    path = tmp_path / "take.mcap"
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="", library="test")
        schema = writer.register_schema("ttm_msgs/ActionSegment", "jsonschema", b"{}")
        for topic, obs in (("/a", take("on_a")), ("/b", take("on_b"))):
            channel = writer.register_channel(topic, "json", schema)
            for o in obs:
                data = observation_to_json(o).encode()
                writer.add_message(channel, log_time=o.end_ns, data=data, publish_time=o.end_ns)
        writer.finish()  # type: ignore[no-untyped-call]  # mcap ships no annotations here

    run_extract([path], tmp_path / "k.parquet", ExtractOptions(topic="/b"))

    assert demo_ids(tmp_path / "k.parquet") == ["on_b"]


# --- recording names: an empty demo id ----------------------------------------------


def _named_mcap_ros2(d: Path, obs: list[Observation]) -> Path:
    writers.write_mcap_ros2(d / "kitchen.take-3.mcap", obs)
    return d / "kitchen.take-3.mcap"


def _named_mcap_ros2_string(d: Path, obs: list[Observation]) -> Path:
    writers.write_mcap_ros2(d / "kitchen.take-3.mcap", obs, encoding="string")
    return d / "kitchen.take-3.mcap"


def _named_mcap_json(d: Path, obs: list[Observation]) -> Path:
    writers.write_mcap_json(d / "kitchen.take-3.mcap", obs)
    return d / "kitchen.take-3.mcap"


def _named_ros1(d: Path, obs: list[Observation]) -> Path:
    writers.write_ros1_bag(d / "kitchen.take-3.bag", obs)
    return d / "kitchen.take-3.bag"


def _named_csv(d: Path, obs: list[Observation]) -> Path:
    writers.write_csv(d / "kitchen.take-3.csv", obs)
    return d / "kitchen.take-3.csv"


def _named_ros2_sqlite3(d: Path, obs: list[Observation]) -> Path:
    writers.write_ros2_bag(d / "kitchen.take-3", obs)
    return d / "kitchen.take-3"


def _named_ros2_mcap(d: Path, obs: list[Observation]) -> Path:
    writers.write_ros2_bag(d / "kitchen.take-3", obs, storage="mcap")
    return d / "kitchen.take-3"


def _named_ros2_string(d: Path, obs: list[Observation]) -> Path:
    writers.write_ros2_bag(d / "kitchen.take-3", obs, encoding="string")
    return d / "kitchen.take-3"


# format -> (writer, the demo id an empty one becomes)
NAMED: dict[str, tuple[Callable[[Path, list[Observation]], Path], str]] = {
    "mcap-ros2": (_named_mcap_ros2, "kitchen.take-3"),
    "mcap-ros2-string": (_named_mcap_ros2_string, "kitchen.take-3"),
    "mcap-json": (_named_mcap_json, "kitchen.take-3"),
    "ros1": (_named_ros1, "kitchen.take-3"),
    "csv": (_named_csv, "kitchen.take-3"),
    # A bag directory's whole name: its storage files are kitchen.take-3.db3/.mcap.
    "ros2-sqlite3": (_named_ros2_sqlite3, "kitchen.take-3"),
    "ros2-mcap": (_named_ros2_mcap, "kitchen.take-3"),
    "ros2-string": (_named_ros2_string, "kitchen.take-3"),
}


@pytest.mark.parametrize("fmt", sorted(NAMED))
@pytest.mark.parametrize("via", ["file", "directory"])
def test_extract_reads_an_empty_demo_id_as_the_recording_name(
    fmt: str, via: str, tmp_path: Path
) -> None:
    write, expected = NAMED[fmt]
    data = tmp_path / "data"
    data.mkdir()
    recording = write(data, take(""))

    run_extract([recording if via == "file" else data], tmp_path / "k.parquet")

    assert read_keypoints(tmp_path / "k.parquet")["demo_id"].tolist() == [expected] * 2


def test_extract_reads_ros2_bag_with_empty_demo_id_as_directory_name_when_given_as_dot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = tmp_path / "session_07"
    writers.write_ros2_bag(bag, take(""))
    monkeypatch.chdir(bag)

    run_extract([Path()], tmp_path / "k.parquet")

    assert demo_ids(tmp_path / "k.parquet") == ["session_07"]


def test_empty_demo_id_is_kept_apart_from_given_ones_in_the_same_recording(
    tmp_path: Path,
) -> None:
    path = tmp_path / "mixed.csv"
    writers.write_csv(path, [*take(""), *take("named")])

    run_extract([path], tmp_path / "k.parquet")

    assert demo_ids(tmp_path / "k.parquet") == ["mixed", "named"]


@pytest.mark.parametrize(
    ("name", "write"),
    [("DEMO_01.BAG", writers.write_ros1_bag), ("DEMO_01.MCAP", writers.write_mcap_ros2)],
)
def test_a_recording_with_an_upper_case_suffix_is_read_as_its_content_says(
    tmp_path: Path, demos: list[Observation], name: str, write: Callable[..., None]
) -> None:
    # rosbags picks its reader by the lower-case suffix; the reader opens such a file
    # through a link, and everything it reports names the file itself.
    recording = tmp_path / name
    one = [o for o in demos if o.demo_id == "demo_01"]
    write(recording, one)
    assert discover([tmp_path])[0].path == recording
    result = extract([tmp_path], tmp_path / "k.parquet", show_progress=False)
    table = read_keypoints(tmp_path / "k.parquet")
    assert len(table) == len(one)
    assert all(source.startswith(f"{recording}:{DEFAULT_TOPIC}@") for source in table["source"])
    assert result.output == tmp_path / "k.parquet"


# --- ttm-pipe's own artefacts among the recordings ------------------------------------------

POURING_SPEC = Path(__file__).resolve().parents[2] / "sample_logs" / "specs" / "pouring.toml"


@pytest.fixture(scope="module")
def kit_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset folder as synth writes it: KIT JSON labels in bimacs/, spec.toml, truth.json."""
    folder = tmp_path_factory.mktemp("dataset")
    options = SynthOptions(demos=3, format="bimacs", truth_samples=20)
    synth(POURING_SPEC, folder, options, show_progress=False)
    assert {p.name for p in folder.iterdir()} == {"bimacs", "spec.toml", "truth.json"}
    return folder


def test_extract_of_a_dataset_folder_leaves_its_truth_out_and_says_so(
    cli: Callable[..., Result], kit_dataset: Path, tmp_path: Path
) -> None:
    out = tmp_path / "keypoints.parquet"
    result = cli("extract", kit_dataset, "-o", out)
    assert result.exit_code == 0, result.output
    truth = kit_dataset / "truth.json"
    assert result.stderr.splitlines() == [
        f"extract: 30 observations of 3 demonstrations from 3 recordings -> {out}",
        f"extract: left out 1 ttm-pipe artefact, not a recording: {truth} (truth/1)",
    ]
    assert demo_ids(out) == [f"bimacs/demo_00{i}" for i in (1, 2, 3)]
    inputs = [Path(i["path"]) for i in read_keypoints(out).attrs["ttm.inputs"]]
    assert sorted(p.parent.name for p in inputs) == ["bimacs"] * 3


def test_every_json_artefact_of_ttm_pipe_is_left_out_and_listed(
    kit_dataset: Path, tmp_path: Path
) -> None:
    folder = tmp_path / "build"
    shutil.copytree(kit_dataset, folder)
    keypoints = folder / "keypoints.parquet"
    extract([folder / "bimacs"], keypoints, show_progress=False)
    fit(keypoints, folder / "apkm.json", show_progress=False)
    infer(folder / "apkm.json", folder / "constraints.json")
    plan(folder / "constraints.json", folder / "plan.json")
    found = find_recordings([folder])
    assert sorted((a.path.name, a.tag) for a in found.artefacts) == [
        ("apkm.json", "apkm/2"),
        ("constraints.json", "constraints/1"),
        ("plan.json", "plan/1"),
        ("truth.json", "truth/1"),
    ]
    assert sorted(r.path.parent.name for r in found.recordings) == ["bimacs"] * 3


def test_a_folder_of_artefacts_only_has_no_recordings_and_names_them(
    kit_dataset: Path, tmp_path: Path
) -> None:
    shutil.copy(kit_dataset / "truth.json", tmp_path / "truth.json")
    with pytest.raises(InputError) as info:
        discover([tmp_path])
    assert info.value.path == tmp_path
    assert info.value.reason.endswith(
        f"; left out 1 ttm-pipe artefact, not a recording: {tmp_path / 'truth.json'} (truth/1))"
    )


def test_an_artefact_named_on_its_own_is_refused_as_no_recording(kit_dataset: Path) -> None:
    truth = kit_dataset / "truth.json"
    with pytest.raises(InputError) as info:
        run_extract([truth], kit_dataset.parent / "k.parquet")
    assert (info.value.path, info.value.reason) == (
        truth,
        "a ttm-pipe artefact (truth/1), not a recording",
    )


@pytest.mark.parametrize(
    "text",
    [
        '{"left_hand": [0, 1, 10], "right_hand": [0, 1,',  # a label file cut short
        '{"schema": "labels/1", "left_hand": [0, 1, 10]}',  # a tag of no ttm-pipe kind
        '["truth/1"]',
    ],
)
def test_a_bad_label_file_beside_the_artefacts_is_still_an_error(
    kit_dataset: Path, tmp_path: Path, text: str
) -> None:
    folder = tmp_path / "dataset"
    shutil.copytree(kit_dataset, folder)
    bad = folder / "bimacs" / "zz_bad.json"
    bad.write_text(text, encoding="utf-8")
    with pytest.raises(InputError) as info:
        run_extract([folder], tmp_path / "k.parquet")
    assert info.value.path == bad
