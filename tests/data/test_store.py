"""The HDF5 demonstration store: round trip, robomimic layout, checks that read every chunk,
checksums, typed and atomic append, stray copies of killed writers."""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import os
import signal
import socket
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from mimetic.cli import main
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, check_store, reading


def _episode(length: int, seed: int, terminated: bool = False) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory(
        observations={"agentview_image": rng.integers(0, 255, (length + 1, 8, 8, 3),
                                                      dtype=np.uint8),
                      "robot0_eef_pos": rng.normal(size=(length + 1, 3))},
        actions=rng.normal(size=(length, 7)), rewards=rng.normal(size=length),
        terminated=terminated)


def test_round_trip_keeps_every_array_and_flag(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "Lift", {"horizon": 10})
    episodes = [_episode(5, 0), _episode(3, 1, terminated=True)]
    assert store.append(episodes) == [0, 1]
    assert len(store) == 2
    for original, loaded in zip(episodes, store, strict=True):
        for key in ("agentview_image", "robot0_eef_pos"):
            np.testing.assert_array_equal(loaded.observations[key],  # type: ignore[index]
                                          original.observations[key])  # type: ignore[index]
        np.testing.assert_array_equal(loaded.actions, original.actions)
        np.testing.assert_array_equal(loaded.rewards, original.rewards)  # type: ignore[arg-type]
        assert loaded.terminated == original.terminated
    assert store.env_args["env_name"] == "Lift"


def test_files_follow_the_robomimic_layout(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "Lift")
    store.append([_episode(4, 2)])
    with h5py.File(store.path, "r") as handle:
        demo = handle["data/demo_0"]
        assert demo.attrs["num_samples"] == 4
        assert demo["obs/agentview_image"].shape == (4, 8, 8, 3)
        assert demo["obs/agentview_image"].compression == "gzip"
        assert demo["obs/agentview_image"].chunks == (1, 8, 8, 3)
        assert demo["actions"].shape == (4, 7) and demo["dones"].shape == (4,)
        assert json.loads(handle["data"].attrs["env_args"])["env_name"] == "Lift"
        assert handle["data"].attrs["total"] == 1


def test_array_observations_round_trip(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "gridworld")
    episode = Trajectory(observations=np.arange(4.0).reshape(4, 1), actions=np.zeros((3, 2)))
    store.append([episode])
    loaded = store.episode(0)
    np.testing.assert_array_equal(loaded.observations, episode.observations)
    assert loaded.rewards is None


def test_append_rejects_episodes_that_do_not_match_the_store(tmp_path: Path) -> None:
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "Lift")
    store.append([_episode(3, 0)])
    other = Trajectory(observations={"state": np.zeros((4, 2))}, actions=np.zeros((3, 7)))
    with pytest.raises(ValueError, match="observation keys"):
        store.append([other])
    assert len(store) == 1


def _append_forever(path: str) -> None:
    store = DemonstrationStore(path)
    while True:
        store.append([_episode(50, 9)])


def test_a_writer_killed_mid_append_leaves_a_sound_file(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    store = DemonstrationStore.create(path, "Lift")
    store.append([_episode(5, 0)])
    context = multiprocessing.get_context("fork")
    for delay in (0.05, 0.15, 0.3):
        before = len(store)
        writer = context.Process(target=_append_forever, args=(str(path),))
        writer.start()
        time.sleep(delay)
        os.kill(writer.pid, signal.SIGKILL)  # type: ignore[arg-type]
        writer.join()
        assert check_store(path) == []
        assert len(store) >= before
        np.testing.assert_array_equal(store.episode(0).actions, _episode(5, 0).actions)


def test_check_names_the_episode_and_key_of_each_kind_of_damage(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(4, 0), _episode(4, 1)])
    assert check_store(path) == []
    with h5py.File(path, "r+") as handle:
        handle["data/demo_1/actions"][2, 0] = np.nan
        del handle["data/demo_1/rewards"]
        handle["data/demo_1/rewards"] = np.zeros(3)
        del handle["data/demo_0/obs/agentview_image"]
        handle["data/demo_0/obs/agentview_image"] = np.zeros((4, 8, 8, 3), dtype=np.float32)
    problems = "\n".join(check_store(path))
    assert "episode 1, key actions: contains NaN" in problems
    assert "episode 1, key rewards: 3 samples, expected num_samples = 4" in problems
    assert "episode 0, key obs/agentview_image: images must be uint8" in problems


def test_check_reports_missing_keys_and_wrong_counts(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(4, 0)])
    with h5py.File(path, "r+") as handle:
        del handle["data/demo_0/dones"]
        handle["data"].attrs["total"] = 2
    problems = "\n".join(check_store(path))
    assert "episode 0: missing key 'dones'" in problems
    assert "total'] is 2 but there are 1 episodes" in problems


def test_a_truncated_file_is_reported_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(30, 0)])
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    (problem,) = check_store(path)
    assert str(path) in problem and "truncated or damaged" in problem
    with pytest.raises(ValueError, match="truncated or damaged"):
        DemonstrationStore(path)


def test_cli_info_and_check(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(4, 0), _episode(6, 1)])
    assert main(["data", "info", str(path)]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["episodes"] == 2 and info["transitions"] == 10
    assert info["observations"]["agentview_image"]["dtype"] == "uint8"
    assert main(["data", "check", str(path)]) == 0
    assert "OK" in capsys.readouterr().out
    with h5py.File(path, "r+") as handle:
        handle["data/demo_0/actions"][0, 0] = np.nan
    assert main(["data", "check", str(path)]) == 1
    assert "episode 0, key actions: contains NaN" in capsys.readouterr().out


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _damage_chunk(path: Path, dataset: str, row: int) -> None:
    """Overwrite the stored bytes of the chunk holding sample ``row`` of ``dataset``."""
    with h5py.File(path, "r") as handle:
        values = handle[dataset]
        coordinate = (row - row % values.chunks[0],) + (0,) * (values.ndim - 1)
        info = values.id.get_chunk_info_by_coord(coordinate)
    with open(path, "r+b") as handle:
        handle.seek(info.byte_offset + 2)
        handle.write(bytes(255 - b for b in path.read_bytes()[info.byte_offset + 2:
                                                              info.byte_offset + info.size]))


def test_check_reads_every_image_chunk_and_names_the_damaged_frames(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(12, 0), _episode(12, 1)])
    _damage_chunk(path, "data/demo_1/obs/agentview_image", 7)
    problems = check_store(path)
    assert len(problems) == 1, problems
    assert f"{path}: episode 1, key obs/agentview_image, samples 7-7: cannot be read" in \
        problems[0]
    # --quick reads metadata and the float arrays only: the damaged image chunk is missed
    assert check_store(path, quick=True) == []
    with pytest.raises(OSError, match=rf"{path}: episode 1, key obs/agentview_image: read "
                                      r"failed \(damaged file\? run `mimetic data check"):
        DemonstrationStore(path).episode(1)


def test_reading_an_episode_with_a_missing_key_names_file_episode_and_key(tmp_path: Path
                                                                          ) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(5, 0), _episode(5, 1)])
    with h5py.File(path, "r+") as handle:
        del handle["data/demo_1/actions"]
    store = DemonstrationStore(path)
    assert len(store.episode(0)) == 5
    with pytest.raises(KeyError, match=rf"{path}: episode 1, key actions: missing"):
        store.episode(1)
    with h5py.File(path, "r+") as handle:
        del handle["data/demo_1"]
    with pytest.raises(KeyError, match="group data/demo_1 is missing"):
        store.episode(1)


def test_cli_check_reads_in_full_unless_quick(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(6, 0)])
    _damage_chunk(path, "data/demo_0/obs/agentview_image", 2)
    assert main(["data", "check", str(path)]) == 1
    out = capsys.readouterr().out
    assert "episode 0, key obs/agentview_image, samples 2-2: cannot be read" in out
    assert "1 problem(s)" in out
    assert main(["data", "check", "--quick", str(path)]) == 0
    assert main(["data", "info", "--quick", str(path)]) == 2


def test_checksums_catch_changed_bytes_in_uncompressed_arrays(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(40, 0)])
    with h5py.File(path, "r") as handle:
        assert handle["data/demo_0/actions"].fletcher32
        assert handle["data/demo_0/actions"].compression is None
    _damage_chunk(path, "data/demo_0/actions", 0)
    problems = "\n".join(check_store(path))
    assert "episode 0, key actions, samples 0-" in problems and "checksum" in problems


def test_append_checks_dtypes_and_shapes_and_leaves_the_file_unchanged(tmp_path: Path
                                                                       ) -> None:
    path = tmp_path / "demos.hdf5"
    store = DemonstrationStore.create(path, "Lift")
    store.append([_episode(4, 0)])
    before = _sha256(path)
    good = _episode(3, 1)
    observations = dict(good.observations)  # type: ignore[arg-type]
    floats = {**observations, "agentview_image": observations["agentview_image"] / 255.0}
    with pytest.raises(ValueError, match=r"new episode 1, key obs/agentview_image: 3-D "
                                         r"samples of float64; .* must be uint8"):
        store.append([good, Trajectory(floats, good.actions)])
    wide = {**observations, "agentview_image": np.zeros((4, 9, 8, 3), np.uint8)}
    with pytest.raises(ValueError, match=r"key obs/agentview_image: per-sample shape "
                                         r"\(9, 8, 3\), the store has \(8, 8, 3\)"):
        store.append([Trajectory(wide, good.actions)])
    with pytest.raises(ValueError, match=r"key actions: dtype int64, the store has float64"):
        store.append([Trajectory(observations, np.zeros((3, 7), np.int64))])
    with pytest.raises(ValueError, match=r"key actions: per-sample shape \(6,\)"):
        store.append([Trajectory(observations, np.zeros((3, 6)))])
    assert _sha256(path) == before and len(store) == 1
    # the same kind of float is written in the file's type
    store.append([Trajectory(observations, good.actions.astype(np.float32))])
    with h5py.File(path, "r") as handle:
        assert handle["data/demo_1/actions"].dtype == np.float64


def _append_and_hang(path: str, marker: str) -> None:
    import mimetic.data.store as module

    write = module._write_episode

    def hang(*args: object, **kwargs: object) -> None:
        write(*args, **kwargs)  # type: ignore[arg-type]
        Path(marker).touch()
        time.sleep(60)

    module._write_episode = hang  # type: ignore[assignment]
    DemonstrationStore(path).append([_episode(5, 3)])


def _kill_mid_append(path: Path, marker: Path) -> int:
    """Start a writer appending to ``path``, SIGKILL it in the middle; returns its pid."""
    writer = multiprocessing.get_context("fork").Process(
        target=_append_and_hang, args=(str(path), str(marker)))
    writer.start()
    deadline = time.monotonic() + 30
    while not marker.exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert marker.exists(), "the writer never reached the middle of its append"
    os.kill(writer.pid, signal.SIGKILL)  # type: ignore[arg-type]
    writer.join()
    return int(writer.pid)  # type: ignore[arg-type]


def test_a_writer_killed_mid_append_in_place_is_rolled_back_byte_for_byte(
        tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(5, 0)])
    before = _sha256(path)
    _kill_mid_append(path, tmp_path / "writing")
    journal = tmp_path / ".demos.hdf5.journal"
    assert journal.exists()  # it wrote in place (no reader had the file open)
    assert not list(tmp_path.glob(".demos.hdf5*.tmp"))
    store = DemonstrationStore(path)  # the first reader rolls the append back
    assert not journal.exists() and _sha256(path) == before
    assert check_store(path) == [] and len(store) == 1
    assert store.append([_episode(4, 1)]) == [1] and check_store(path) == []


def test_a_killed_writer_leaves_no_stray_copy_after_the_next_open(tmp_path: Path) -> None:
    path = tmp_path / "demos.hdf5"
    DemonstrationStore.create(path, "Lift").append([_episode(5, 0)])
    before = _sha256(path)
    with reading(path):  # a reader has the file open: the writer appends to a copy
        pid = _kill_mid_append(path, tmp_path / "writing")
    assert not (tmp_path / ".demos.hdf5.journal").exists()
    (stray,) = tmp_path.glob(".demos.hdf5*.tmp")
    assert str(pid) in stray.name and _sha256(path) == before
    # copies of live writers and recent unnamed ones stay; the dead writer's goes
    live = tmp_path / f".demos.hdf5~{socket.gethostname()}~{os.getpid()}~abc.tmp"
    live.touch()
    recent, old = tmp_path / ".demos.hdf5.recent.tmp", tmp_path / ".demos.hdf5.old.tmp"
    recent.touch()
    old.touch()
    os.utime(old, (time.time() - 7200, time.time() - 7200))
    store = DemonstrationStore(path)
    assert sorted(p.name for p in tmp_path.glob(".demos.hdf5*.tmp")) == sorted(
        [live.name, recent.name])
    assert check_store(path) == [] and len(store) == 1
