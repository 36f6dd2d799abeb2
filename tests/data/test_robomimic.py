"""robomimic interop: robomimic 0.3.0's own SequenceDataset opens our stores with its default
settings; files in robomimic's own layout import; stores export to standalone files."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from mimetic.cli import main
from mimetic.core.types import Trajectory
from mimetic.data.robomimic import RobomimicFileError, export_robomimic, import_robomimic
from mimetic.data.store import DemonstrationStore, check_store

KEYS = ["robot0_eef_pos", "agentview_image"]


def _episode(length: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory(
        observations={"agentview_image": rng.integers(0, 255, (length + 1, 8, 8, 3),
                                                      dtype=np.uint8),
                      "robot0_eef_pos": rng.normal(size=(length + 1, 3))},
        actions=rng.normal(size=(length, 7)), rewards=rng.normal(size=length),
        terminated=seed % 2 == 0)


def _store(tmp_path: Path, episodes: int = 12) -> DemonstrationStore:
    store = DemonstrationStore.create(tmp_path / "demos.hdf5", "robosuite/Lift")
    store.append([_episode(5 + i, i) for i in range(episodes)])
    return store


def test_robomimic_sequence_dataset_reads_a_store_with_its_defaults(tmp_path: Path) -> None:
    pytest.importorskip("robomimic", reason="the README test command installs robomimic 0.3.0")
    import robomimic.utils.obs_utils as obs_utils
    from robomimic.config import config_factory
    from robomimic.envs.env_base import EnvType
    from robomimic.utils.dataset import SequenceDataset

    store = _store(tmp_path)
    obs_utils.initialize_obs_utils_with_obs_specs(
        {"obs": {"low_dim": ["robot0_eef_pos"], "rgb": ["agentview_image"]}})
    # SequenceDataset's own defaults (next_obs loaded, swmr, no cache), then BC's config
    plain = SequenceDataset(hdf5_path=str(store.path), obs_keys=KEYS,
                            dataset_keys=("actions", "rewards", "dones"))
    assert len(plain) == sum(5 + i for i in range(12))
    first = store.episode(1)
    item, last = plain[6], plain[10]  # episode 1 (6 steps) starts at 5
    np.testing.assert_allclose(item["obs"]["robot0_eef_pos"][0],
                               first.observations["robot0_eef_pos"][1])  # type: ignore[index]
    np.testing.assert_allclose(item["next_obs"]["robot0_eef_pos"][0],
                               first.observations["robot0_eef_pos"][2])  # type: ignore[index]
    np.testing.assert_array_equal(last["next_obs"]["agentview_image"][0],
                                  first.observations["agentview_image"][6])  # type: ignore[index]
    np.testing.assert_allclose(item["actions"][0], first.actions[1])
    train = config_factory("bc").train
    for split, expected in ((None, 12), ("train", 11), ("valid", 1)):
        dataset = SequenceDataset(
            hdf5_path=str(store.path), obs_keys=KEYS, dataset_keys=train.dataset_keys,
            load_next_obs=train.hdf5_load_next_obs, frame_stack=train.frame_stack,
            seq_length=train.seq_length, pad_frame_stack=train.pad_frame_stack,
            pad_seq_length=train.pad_seq_length, get_pad_mask=False, goal_mode=train.goal_mode,
            hdf5_cache_mode=train.hdf5_cache_mode, hdf5_use_swmr=train.hdf5_use_swmr,
            hdf5_normalize_obs=train.hdf5_normalize_obs, filter_by_attribute=split)
        assert len(dataset.demos) == expected
    assert dataset.demos == ["demo_9"]
    assert store.env_args["type"] == EnvType.ROBOSUITE_TYPE


def test_the_reads_robomimic_makes_find_what_they_expect(tmp_path: Path) -> None:
    """robomimic's reads, replayed without it (its SequenceDataset and get_env_metadata)."""
    store = _store(tmp_path, episodes=3)
    gym = DemonstrationStore.create(tmp_path / "gym.hdf5", "mimetic/CostMap-v0")
    assert gym.env_args["type"] == 2 and store.env_args["type"] == 1
    with h5py.File(store.path, "r") as handle:
        demos = list(handle["data"].keys())
        order = np.argsort([int(name[5:]) for name in demos])  # robomimic sorts this way
        assert [demos[i] for i in order] == ["demo_0", "demo_1", "demo_2"]
        for index, name in enumerate(["demo_0", "demo_1", "demo_2"]):
            group = handle[f"data/{name}"]
            length = group.attrs["num_samples"]
            episode = store.episode(index)
            for key in KEYS:
                np.testing.assert_array_equal(handle[f"data/{name}/next_obs/{key}"][()],
                                              episode.observations[key][1:])  # type: ignore[index]
                assert handle[f"data/{name}/obs/{key}"].shape[0] == length
            for key in ("actions", "rewards", "dones"):
                assert handle[f"data/{name}/{key}"].shape[0] == length
        assert [m.decode() for m in handle["mask/train"][()]] == demos
        assert handle["mask/valid"].shape == (0,)
        assert json.loads(handle["data"].attrs["env_args"])["env_name"] == "robosuite/Lift"


def _robomimic_file(path: Path) -> list[Trajectory]:
    """A file in robomimic's own layout (no mimetic attributes), demos 0, 2 and 10."""
    episodes = [_episode(4, 0), _episode(3, 1), _episode(5, 2)]
    with h5py.File(path, "w") as handle:
        data = handle.create_group("data")
        data.attrs["total"] = sum(len(e) for e in episodes)
        data.attrs["env_args"] = json.dumps({"env_name": "Lift", "type": 1,
                                             "env_kwargs": {"horizon": 50}})
        for name, episode in zip(("demo_10", "demo_0", "demo_2"), episodes, strict=True):
            group = data.create_group(name)
            group.attrs["num_samples"] = len(episode)
            for key, values in episode.observations.items():  # type: ignore[union-attr]
                group[f"obs/{key}"] = values[:-1]
                group[f"next_obs/{key}"] = values[1:]
            group["actions"] = episode.actions
            group["rewards"] = episode.rewards
            dones = np.zeros(len(episode))
            dones[-1] = episode.terminated
            group["dones"] = dones
        handle["mask/valid"] = np.array(["demo_2"], dtype="S")
        handle["mask/train"] = np.array(["demo_0", "demo_10"], dtype="S")
    return episodes


def test_import_reads_any_robomimic_file(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / "robomimic.hdf5"
    episodes = _robomimic_file(source)
    (problem,) = check_store(source)
    assert "mimetic data import" in problem
    assert main(["data", "import", str(source), str(tmp_path / "in.hdf5")]) == 0
    assert "3 episodes imported" in capsys.readouterr().out
    store = DemonstrationStore(tmp_path / "in.hdf5")
    # demo-number order: demo_0, demo_2, demo_10
    for loaded, original in zip(store, [episodes[1], episodes[2], episodes[0]], strict=True):
        for key in KEYS:
            np.testing.assert_array_equal(loaded.observations[key],  # type: ignore[index]
                                          original.observations[key])  # type: ignore[index]
        np.testing.assert_array_equal(loaded.actions, original.actions)
        assert loaded.terminated == original.terminated
    with h5py.File(store.path, "r") as handle:
        assert [m.decode() for m in handle["mask/valid"][()]] == ["demo_1"]
        assert [m.decode() for m in handle["mask/train"][()]] == ["demo_0", "demo_2"]
    assert store.env_args == {"env_name": "Lift", "type": 1, "env_kwargs": {"horizon": 50}}
    assert check_store(store.path) == []
    assert main(["data", "import", str(source), str(tmp_path / "in.hdf5")]) == 1
    assert "--overwrite" in capsys.readouterr().err


def test_import_refuses_a_damaged_demo_and_writes_nothing(tmp_path: Path) -> None:
    source = tmp_path / "robomimic.hdf5"
    _robomimic_file(source)
    with h5py.File(source, "r+") as handle:
        del handle["data/demo_2/obs/robot0_eef_pos"]
        handle["data/demo_2/obs/robot0_eef_pos"] = np.zeros((2, 3))
    with pytest.raises(RobomimicFileError, match=r"data/demo_2, key obs/robot0_eef_pos: 2 "
                                                 r"rows, expected num_samples = 5"):
        import_robomimic(source, tmp_path / "in.hdf5")
    assert list(tmp_path.iterdir()) == [source]


def test_export_writes_a_standalone_robomimic_file_that_imports_back(tmp_path: Path) -> None:
    store = _store(tmp_path, episodes=3)
    out = export_robomimic(store.path, tmp_path / "out.hdf5")
    with h5py.File(out, "r") as handle:
        assert "mimetic_format_version" not in handle["data"].attrs
        assert not handle["data/demo_1/next_obs/agentview_image"].is_virtual
        assert handle["data"].attrs["total"] == 5 + 6 + 7  # robomimic counts samples
        assert "final_obs" not in handle["data/demo_1"]
    back = import_robomimic(out, tmp_path / "back.hdf5")
    for loaded, original in zip(back, store, strict=True):
        for key in KEYS:
            np.testing.assert_array_equal(loaded.observations[key],  # type: ignore[index]
                                          original.observations[key])  # type: ignore[index]
        np.testing.assert_array_equal(loaded.rewards, original.rewards)  # type: ignore[arg-type]
    with pytest.raises(FileExistsError, match="overwrite"):
        export_robomimic(store.path, out)
