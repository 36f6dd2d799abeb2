"""diffusion_policy replay buffers: stores round-trip exactly, buffers in diffusion_policy's own
layout (written here with zarr directly) import, bad buffers are refused before anything is
written, and the CLI converts both ways."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import numcodecs
import numpy as np
import pytest
import zarr

from mimetic.cli import main
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, check_store
from mimetic.data.zarr_replay import ZarrReplayError, export_zarr, import_zarr

LENGTH, EPISODES = 5, 3


def _episode(seed: int, rewards: bool = True) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory(
        observations={"img": rng.integers(0, 256, (LENGTH + 1, 16, 16, 3), dtype=np.uint8),
                      "state": rng.normal(size=(LENGTH + 1, 4))},
        actions=rng.normal(size=(LENGTH, 2)).astype(np.float32),
        rewards=rng.normal(size=LENGTH) if rewards else None, terminated=seed == 1,
        labels={"modes": rng.integers(0, 3, LENGTH)})


def _store(path: Path) -> DemonstrationStore:
    store = DemonstrationStore.create(path, "mimetic/PushT-v0", {"size": 16})
    store.append([_episode(seed) for seed in range(EPISODES)])
    return store


def _observations(episode: Trajectory) -> dict[str, np.ndarray]:
    if isinstance(episode.observations, np.ndarray):
        return {"": episode.observations}
    return dict(episode.observations)


def _assert_same(loaded: DemonstrationStore, original: DemonstrationStore) -> None:
    assert len(loaded) == len(original)
    for back, episode in zip(loaded, original, strict=True):
        assert sorted(back.observation_keys or ()) == sorted(episode.observation_keys or ())
        for key, values in _observations(episode).items():
            np.testing.assert_array_equal(_observations(back)[key], values)
            assert _observations(back)[key].dtype == values.dtype
        np.testing.assert_array_equal(back.actions, episode.actions)
        assert back.actions.dtype == episode.actions.dtype
        if episode.rewards is None:
            assert back.rewards is None
        else:
            np.testing.assert_array_equal(back.rewards, episode.rewards)
        assert back.terminated == episode.terminated
        assert sorted(back.labels or {}) == sorted(episode.labels or {})
        for key, values in (episode.labels or {}).items():
            np.testing.assert_array_equal(back.labels[key], values)  # type: ignore[index]


@pytest.mark.parametrize("name", ["demos.zarr", "demos.zarr.zip"])
def test_a_store_round_trips_through_a_replay_buffer_exactly(tmp_path: Path, name: str) -> None:
    store = _store(tmp_path / "demos.hdf5")
    out = export_zarr(store.path, tmp_path / name)
    back = import_zarr(out, tmp_path / "back.hdf5")
    _assert_same(back, store)
    assert back.env_args == store.env_args
    assert check_store(back.path) == []
    with pytest.raises(FileExistsError, match="overwrite"):
        export_zarr(store.path, out)
    export_zarr(store.path, out, overwrite=True)
    _assert_same(import_zarr(out, tmp_path / "back.hdf5", overwrite=True), store)


def test_array_observations_without_rewards_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "mimetic/Chain-v0")
    store.append([Trajectory(observations=rng.normal(size=(LENGTH + 1, 3)),
                             actions=rng.integers(0, 4, LENGTH)) for _ in range(EPISODES)])
    back = import_zarr(export_zarr(store.path, tmp_path / "a.zarr"), tmp_path / "back.hdf5")
    _assert_same(back, store)
    assert isinstance(back.episode(0).observations, np.ndarray)


def test_the_export_is_a_zarr_2_replay_buffer_as_diffusion_policy_reads_it(
        tmp_path: Path) -> None:
    store = _store(tmp_path / "demos.hdf5")
    out = export_zarr(store.path, tmp_path / "demos.zarr")
    assert (out / ".zgroup").is_file() and not (out / "zarr.json").exists()
    root: Any = zarr.open_group(out, mode="r")
    assert root.metadata.zarr_format == 2
    ends = root["meta/episode_ends"][...]
    assert ends.dtype == np.int64 and ends.tolist() == [5, 10, 15]
    assert sorted(root["data"].keys()) == ["action", "img", "modes", "reward", "state"]
    for key in root["data"].keys():  # ReplayBuffer.__init__'s check
        assert root["data"][key].shape[0] == ends[-1]
        assert root["data"][key].compressors[0].cname == "lz4"
    first = store.episode(0)
    np.testing.assert_array_equal(root["data/img"][:LENGTH],
                                  first.observations["img"][:-1])
    np.testing.assert_array_equal(root["meta/final_state"][0],
                                  first.observations["state"][-1])
    assert root["meta/terminated"][...].tolist() == [False, True, False]
    assert json.loads(json.dumps(root.attrs["mimetic"]))["reward_key"] == "reward"


def _diffusion_policy_buffer(path: Path) -> dict[str, np.ndarray]:
    """A buffer as diffusion_policy's Push-T files are: float32 0..255 images, no final
    observation, no rewards, no mimetic attribute."""
    rng = np.random.default_rng(7)
    arrays = {"img": np.round(rng.uniform(0, 255, (12, 16, 16, 3))).astype(np.float32),
              "state": rng.normal(size=(12, 5)).astype(np.float32),
              "action": rng.normal(size=(12, 2)).astype(np.float32)}
    root: Any = zarr.open_group(path, mode="w", zarr_format=2)
    data, meta = root.create_group("data"), root.create_group("meta")
    blosc = numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.NOSHUFFLE)
    for key, values in arrays.items():
        data.create_array(key, data=values, chunks=(4, *values.shape[1:]), compressors=blosc)
    meta.create_array("episode_ends", data=np.array([4, 9, 12], dtype=np.int64),
                      compressors=None)
    return arrays


def test_a_buffer_in_diffusion_policys_own_layout_imports(tmp_path: Path) -> None:
    arrays = _diffusion_policy_buffer(tmp_path / "pusht.zarr")
    store = import_zarr(tmp_path / "pusht.zarr", tmp_path / "pusht.hdf5")
    assert [len(e) for e in store] == [4, 5, 3]
    second = store.episode(1)
    images = second.observations["img"]
    assert images.dtype == np.uint8 and images.shape == (6, 16, 16, 3)
    np.testing.assert_array_equal(images[:5], arrays["img"][4:9])
    np.testing.assert_array_equal(images[5], images[4])  # no o_T in the file: repeated
    np.testing.assert_array_equal(second.actions, arrays["action"][4:9])
    assert second.rewards is None and not second.terminated
    assert store.env_args["env_name"] == "pusht"
    assert check_store(store.path) == []


def _write(path: Path, change: str) -> None:
    _diffusion_policy_buffer(path)
    root: Any = zarr.open_group(path, mode="a")
    if change == "no episode_ends":
        del root["meta/episode_ends"]
    elif change == "decreasing episode_ends":
        root["meta/episode_ends"][...] = np.array([4, 3, 12])
    elif change == "short key":
        del root["data/state"]
        root["data"].create_array("state", data=np.zeros((11, 5), dtype=np.float32))
    elif change == "no action":
        del root["data/action"]
    elif change == "nan":
        state = root["data/state"][...]
        state[10, 2] = np.nan
        root["data/state"][...] = state
    elif change == "fractional image":
        root["data/img"][5] = 0.5


@pytest.mark.parametrize(("change", "message"), [
    ("no episode_ends", r"missing key meta/episode_ends"),
    ("decreasing episode_ends", r"episode 1, key meta/episode_ends: 3 after 4; episode_ends "
                                r"must be strictly increasing"),
    ("short key", r"key data/state: 11 rows, expected meta/episode_ends\[-1\] = 12"),
    ("no action", r"missing key data/action .*pass action_key="),
    ("nan", r"episode 2, key data/state: contains NaN"),
    ("fractional image", r"episode 1, key data/img: camera images of dtype float32 with values "
                         r"that are not integers in 0..255"),
])
def test_a_bad_buffer_is_refused_before_anything_is_written(tmp_path: Path, change: str,
                                                            message: str) -> None:
    source = tmp_path / "bad.zarr"
    _write(source, change)
    with pytest.raises(ZarrReplayError, match=rf"{source}: .*{message}"):
        import_zarr(source, tmp_path / "out.hdf5")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.zarr"]


def test_export_refuses_to_replace_a_directory_that_is_not_a_buffer(tmp_path: Path) -> None:
    store = _store(tmp_path / "demos.hdf5")
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="not a zarr group"):
        export_zarr(store.path, tmp_path / "notes", overwrite=True)
    assert (tmp_path / "notes" / "keep.txt").read_text() == "mine"


def test_a_failed_export_leaves_the_previous_buffer_and_no_temporary(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    store = _store(tmp_path / "demos.hdf5")
    out = export_zarr(store.path, tmp_path / "demos.zarr")
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    reads = DemonstrationStore.episode

    def failing(self: DemonstrationStore, index: int) -> Trajectory:
        if index == 2:
            raise OSError("disk gone")
        return reads(self, index)

    monkeypatch.setattr(DemonstrationStore, "episode", failing)
    for name in ("demos.zarr", "demos.zarr.zip", "new.zarr"):
        with pytest.raises(OSError, match="disk gone"):
            export_zarr(store.path, tmp_path / name, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".demos.hdf5.lock", "demos.hdf5",
                                                          "demos.zarr"]  # the writers' lock
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before


def test_without_zarr_the_error_names_the_extra(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    store = _store(tmp_path / "demos.hdf5")
    monkeypatch.setitem(sys.modules, "zarr", None)
    with pytest.raises(ModuleNotFoundError, match=r'pip install "mimetic\[zarr\]"'):
        export_zarr(store.path, tmp_path / "out.zarr")
    assert not (tmp_path / "out.zarr").exists()


def test_the_cli_converts_both_ways_and_detects_a_buffer(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = _store(tmp_path / "demos.hdf5")
    out, back = tmp_path / "demos.zarr", tmp_path / "back.hdf5"
    assert main(["data", "export", "--format", "zarr", str(store.path), str(out)]) == 0
    assert "zarr dataset written" in capsys.readouterr().out
    assert main(["data", "import", str(out), str(back)]) == 0  # detected by its layout
    assert "3 episodes imported" in capsys.readouterr().out
    _assert_same(DemonstrationStore(back), store)
    assert main(["data", "import", "--format=zarr", str(out), str(back)]) == 1
    err = capsys.readouterr().err
    assert "--overwrite" in err and err.count("\n") == 1
    _write(tmp_path / "bad.zarr", "no episode_ends")
    assert main(["data", "import", str(tmp_path / "bad.zarr"), str(tmp_path / "x.hdf5")]) == 1
    assert "meta/episode_ends" in capsys.readouterr().err
    assert main(["data", "export", "--format", "parquet", str(store.path), str(out)]) == 2


def test_a_killed_exporters_temporary_directory_is_removed_by_the_next_export(
        tmp_path: Path) -> None:
    import socket

    store = _store(tmp_path / "demos.hdf5")
    target = tmp_path / "out.zarr"
    dead = 2**22 + 12345  # above the kernel's default pid_max: no such process
    stray = tmp_path / f".out.zarr~{socket.gethostname()}~{dead}~abc.tmpdir"
    (stray / "data").mkdir(parents=True)
    live = tmp_path / f".out.zarr~{socket.gethostname()}~{os.getpid()}~x.tmpdir"
    live.mkdir()
    export_zarr(store.path, target)
    assert not stray.exists() and live.exists() and target.is_dir()
