"""Demonstration datasets: validation, save/load round trip, bad files, Minari interop; roles,
confidence and unlabelled pools (issue 30)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from mixgail.data.demonstrations import (
    Demonstrations,
    EpisodeInfo,
    check_fits_env,
    load_demonstrations,
    save_demonstrations,
)
from mixgail.data.score_reference import ScoreReference
from mixgail.errors import MixgailError


def make_demos(
    lengths: tuple[int, ...] = (5, 3, 4),
    obs_dim: int = 3,
    act_dim: int = 1,
    label: str = "expert",
    cut_last: bool = True,
    seed: int = 0,
    env_id: str = "Pendulum-v1",
) -> Demonstrations:
    """A synthetic, valid dataset: episode e has lengths[e] pairs; the last one may be cut."""
    rng = np.random.default_rng(seed)
    obs_parts, next_parts, ids, term, trunc, episodes = [], [], [], [], [], []
    for e, n in enumerate(lengths):
        traj = rng.standard_normal((n + 1, obs_dim)).astype(np.float32)
        obs_parts.append(traj[:-1])
        next_parts.append(traj[1:])
        ids.append(np.full(n, e))
        cut = cut_last and e == len(lengths) - 1
        crashed = e % 2 == 0 and not cut
        t = np.zeros(n, bool)
        u = np.zeros(n, bool)
        (t if crashed else u)[-1] = True
        term.append(t)
        trunc.append(u)
        episodes.append(
            EpisodeInfo(
                label=label,
                episode_return=float(rng.normal()),
                length=n + (7 if cut else 0),
                crashed=crashed,
                source=f"scripted(noise={0.1 * e:.1f})",
                seed=seed,
                cut=cut,
                env_index=e % 2,
            )
        )
    total = sum(lengths)
    return Demonstrations(
        obs=np.concatenate(obs_parts),
        actions=rng.uniform(-2, 2, (total, act_dim)).astype(np.float32),
        next_obs=np.concatenate(next_parts),
        rewards=rng.standard_normal(total).astype(np.float32),
        terminated=np.concatenate(term),
        truncated=np.concatenate(trunc),
        episode_id=np.concatenate(ids),
        episodes=tuple(episodes),
        env_id=env_id,
        label=label,
        env_kwargs={"track": "oval", "speed": 1.5},
        created_by="mixgail test",
    )


def assert_same(a: Demonstrations, b: Demonstrations) -> None:
    for f in dataclasses.fields(Demonstrations):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


def test_properties() -> None:
    demos = make_demos(lengths=(5, 3, 4))
    assert demos.num_pairs == 12
    assert demos.num_episodes == 3
    assert demos.states.shape == (12, 3)
    assert demos.obs_shape == (3,) and demos.action_shape == (1,)
    # Episodes 0 and 2 crash in make_demos, but 2 is the cut one, so only episode 0 crashed.
    assert demos.crash_rate == pytest.approx(1 / 3)
    assert demos.mean_return == pytest.approx(np.mean([e.episode_return for e in demos.episodes]))
    assert demos.episode_slice(1) == slice(5, 8)
    assert demos.sources == ("scripted(noise=0.0)", "scripted(noise=0.1)", "scripted(noise=0.2)")


def test_round_trip_keeps_every_field(tmp_path: Path) -> None:
    demos = make_demos()
    path = save_demonstrations(demos, tmp_path / "expert")
    assert path.is_dir()
    assert_same(demos, load_demonstrations(path))


def test_round_trip_without_a_cut_episode_and_negative_label(tmp_path: Path) -> None:
    demos = make_demos(lengths=(2, 6), label="negative", cut_last=False, act_dim=2)
    assert_same(demos, load_demonstrations(save_demonstrations(demos, tmp_path / "neg")))


def test_readable_by_minari(tmp_path: Path) -> None:
    import minari

    demos = make_demos()
    path = save_demonstrations(demos, tmp_path / "expert")
    dataset = minari.MinariDataset(path)
    assert dataset.total_steps == demos.num_pairs
    assert dataset.total_episodes == demos.num_episodes
    first = next(dataset.iterate_episodes())
    np.testing.assert_array_equal(first.observations[:-1], demos.obs[:5])
    np.testing.assert_array_equal(first.actions, demos.actions[:5])


def test_existing_path_needs_force_and_is_not_touched(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(seed=1), tmp_path / "d")
    before = (path / "main_data.hdf5").read_bytes()
    with pytest.raises(MixgailError, match="already exists"):
        save_demonstrations(make_demos(seed=2), path)
    assert (path / "main_data.hdf5").read_bytes() == before
    replacement = make_demos(seed=2, lengths=(4,))
    save_demonstrations(replacement, path, force=True)
    assert_same(replacement, load_demonstrations(path))
    # No temporary or backup directories are left next to the target.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_failed_save_leaves_nothing_behind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mixgail.data import demonstrations as module

    def boom(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(module, "_replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_demonstrations(make_demos(), tmp_path / "d")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(actions=np.zeros((11, 1), np.float32)), "actions has 11 entries"),
        (dict(obs=np.full((12, 3), np.nan, np.float32)), "NaN or inf"),
        (dict(label="great"), "label"),
        (dict(episode_id=np.array([0] * 5 + [2] * 3 + [1] * 4)), "episode_id"),
        (dict(truncated=np.zeros(12, bool), terminated=np.zeros(12, bool)), "does not end"),
    ],
)
def test_invalid_arrays_are_rejected(change: dict, message: str) -> None:
    demos = make_demos()
    fields = {f.name: getattr(demos, f.name) for f in dataclasses.fields(Demonstrations)}
    with pytest.raises(MixgailError, match=message):
        Demonstrations(**{**fields, **change})


def test_next_obs_must_chain_inside_an_episode() -> None:
    demos = make_demos()
    fields = {f.name: getattr(demos, f.name) for f in dataclasses.fields(Demonstrations)}
    next_obs = demos.next_obs.copy()
    next_obs[0] += 1.0
    with pytest.raises(MixgailError, match="next_obs"):
        Demonstrations(**{**fields, "next_obs": next_obs})


def test_shapes_are_checked_against_the_env(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(obs_dim=3, act_dim=1), tmp_path / "d")
    assert load_demonstrations(path, env="Pendulum-v1").num_pairs == 12
    wrong_obs = save_demonstrations(make_demos(obs_dim=4), tmp_path / "obs4")
    with pytest.raises(MixgailError, match=r"observations have shape \(4,\) but Pendulum-v1 expects \(3,\)"):
        load_demonstrations(wrong_obs, env="Pendulum-v1")
    wrong_act = save_demonstrations(make_demos(act_dim=2), tmp_path / "act2")
    with pytest.raises(MixgailError, match="actions have shape"):
        load_demonstrations(wrong_act, env="Pendulum-v1")


def test_env_id_and_env_objects_are_checked() -> None:
    import gymnasium as gym

    demos = make_demos()
    with pytest.raises(MixgailError, match="collected on Pendulum-v1, not on MountainCarContinuous-v0"):
        check_fits_env(demos, "MountainCarContinuous-v0")
    vec = gym.make_vec("MountainCarContinuous-v0", 2)  # obs (2,), action (1,)
    with pytest.raises(MixgailError, match="observations have shape"):
        check_fits_env(demos, vec)
    vec.close()


def test_missing_and_foreign_paths(tmp_path: Path) -> None:
    with pytest.raises(MixgailError, match="dataset not found"):
        load_demonstrations(tmp_path / "nope")
    (tmp_path / "file.txt").write_text("hello")
    with pytest.raises(MixgailError, match="not a mixgail dataset"):
        load_demonstrations(tmp_path / "file.txt")
    other = tmp_path / "other"
    other.mkdir()
    (other / "metadata.json").write_text(json.dumps({"dataset_id": "x/y-v0"}))
    with pytest.raises(MixgailError, match="not a mixgail dataset"):
        load_demonstrations(other)


def test_corrupt_metadata(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    (path / "metadata.json").write_text("{not json")
    with pytest.raises(MixgailError, match="corrupt metadata.json"):
        load_demonstrations(path)


def test_newer_format_version_is_refused(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    meta = json.loads((path / "metadata.json").read_text())
    meta["mixgail"]["format_version"] = 99
    (path / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(MixgailError, match="format version 99 is not supported"):
        load_demonstrations(path)


@pytest.mark.parametrize("keep", [0.5, 0.1, 0.0])
def test_truncated_or_garbage_data_file(tmp_path: Path, keep: float) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    data = path / "main_data.hdf5"
    raw = data.read_bytes()
    data.write_bytes(raw[: int(len(raw) * keep)] if keep else b"\x00garbage" * 10)
    with pytest.raises(MixgailError, match=r"corrupt or truncated data file") as info:
        load_demonstrations(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_inconsistent_episode_inside_the_file(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    with h5py.File(path / "main_data.hdf5", "a") as handle:
        del handle["episode_1/actions"]
        handle["episode_1/actions"] = np.zeros((2, 1), np.float32)  # 3 expected
    with pytest.raises(MixgailError, match="episode_1 has 4 observations for 2 actions"):
        load_demonstrations(path)


def test_nan_inside_the_file(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    with h5py.File(path / "main_data.hdf5", "a") as handle:
        handle["episode_0/actions"][1, 0] = np.inf
    with pytest.raises(MixgailError, match="actions contains NaN or inf"):
        load_demonstrations(path)


def test_missing_episode_group(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    with h5py.File(path / "main_data.hdf5", "a") as handle:
        del handle["episode_2"]
    with pytest.raises(MixgailError, match="episode_2 is missing"):
        load_demonstrations(path)


def test_export_to_the_minari_store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import minari

    from mixgail.data.demonstrations import export_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "store"))
    demos = make_demos()
    path = save_demonstrations(demos, tmp_path / "d")
    export_minari(path, "mixgail/pendulum-expert-v0")
    dataset = minari.load_dataset("mixgail/pendulum-expert-v0")
    assert dataset.total_steps == demos.num_pairs
    with pytest.raises(MixgailError, match="already exists"):
        export_minari(path, "mixgail/pendulum-expert-v0")
    with pytest.raises(MixgailError, match="Malformed dataset ID"):
        export_minari(path, "bad id!")


def test_relative_paths(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    demos = make_demos()
    save_demonstrations(demos, "relative")
    save_demonstrations(demos, Path("relative"), force=True)
    assert_same(demos, load_demonstrations("relative"))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["relative"]


# -- roles and confidence (issue 30) -------------------------------------------------------------
def _one_line(excinfo: pytest.ExceptionInfo[MixgailError]) -> str:
    message = str(excinfo.value)
    assert "\n" not in message, message
    return message


def _reference(expert_return: float = 1.0) -> ScoreReference:
    return ScoreReference(expert_return, 0.1, (7, 8), "scripted(speed_scale=1)", (expert_return,) * 2, (0.1, 0.1))


def test_confidence_round_trips_per_episode_and_minari_ignores_it(tmp_path: Path) -> None:
    import minari

    confidence = np.linspace(0.0, 1.0, 12).astype(np.float32)
    demos = dataclasses.replace(make_demos(), confidence=confidence)
    path = save_demonstrations(demos, tmp_path / "weighted")
    loaded = load_demonstrations(path)
    assert_same(demos, loaded)
    assert loaded.confidence.dtype == np.float32
    with h5py.File(path / "main_data.hdf5", "r") as handle:  # stored per episode, (T,) float32
        np.testing.assert_array_equal(handle["episode_1/confidence"][()], confidence[5:8])
        assert handle["episode_1/confidence"].dtype == np.float32
    assert json.loads((path / "metadata.json").read_text())["mixgail"]["confidence"] is True
    assert minari.MinariDataset(path).total_steps == 12
    assert loaded.require_confidence("2IWIL") is loaded.confidence


def test_a_dataset_without_confidence_says_so_in_one_line(tmp_path: Path) -> None:
    demos = load_demonstrations(save_demonstrations(make_demos(), tmp_path / "plain"))
    assert demos.confidence is None
    assert "confidence" not in json.loads((tmp_path / "plain" / "metadata.json").read_text())["mixgail"]
    with pytest.raises(MixgailError) as excinfo:
        demos.require_confidence("2IWIL", where="data/plain")
    assert _one_line(excinfo).startswith("data/plain: 2IWIL needs a per-pair confidence")


@pytest.mark.parametrize(
    ("confidence", "message"),
    [
        (np.r_[np.zeros(3), 1.5, np.zeros(8)], r"confidence of pair 3 \(episode 0\) is 1.5, not in \[0, 1\]"),
        (np.r_[np.zeros(6), -0.25, np.zeros(5)], r"confidence of pair 6 \(episode 1\) is -0.25"),
        (np.r_[np.full(11, 0.5), np.nan], r"confidence of pair 11 \(episode 2\) is nan"),
        (np.full(11, 0.5), r"confidence has shape \(11,\), expected \(12,\)"),
        (np.full((12, 1), 0.5), r"confidence has shape \(12, 1\)"),
        (np.array(["high"] * 12), "not an array of numbers"),
    ],
)
def test_bad_confidence_is_one_line(confidence: np.ndarray, message: str) -> None:
    with pytest.raises(MixgailError, match=message) as excinfo:
        dataclasses.replace(make_demos(), confidence=confidence)
    _one_line(excinfo)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda h: h["episode_2/confidence"].__setitem__(0, 2.0), r"confidence of pair 8 \(episode 2\) is 2"),
        (lambda h: h["episode_0/confidence"].__setitem__(4, np.nan), r"confidence of pair 4 \(episode 0\) is nan"),
        (lambda h: h["episode_1"].__delitem__("confidence"), "episode_1 has no confidence"),
        (lambda h: (h["episode_1"].__delitem__("confidence"), h["episode_1"].create_dataset("confidence", data=np.ones(2))),
         r"episode_1 confidence has shape \(2,\), expected \(3,\)"),
    ],
)
def test_bad_confidence_in_the_file_is_one_line_naming_it(tmp_path: Path, edit, message: str) -> None:
    path = save_demonstrations(dataclasses.replace(make_demos(), confidence=np.full(12, 0.5)), tmp_path / "d")
    with h5py.File(path / "main_data.hdf5", "a") as handle:
        edit(handle)
    with pytest.raises(MixgailError, match=message) as excinfo:
        load_demonstrations(path)
    assert _one_line(excinfo).startswith(str(path))


def test_an_undeclared_confidence_in_the_file_is_refused(tmp_path: Path) -> None:
    path = save_demonstrations(make_demos(), tmp_path / "d")
    with h5py.File(path / "main_data.hdf5", "a") as handle:
        handle["episode_0"].create_dataset("confidence", data=np.ones(5, np.float32))
    with pytest.raises(MixgailError, match="episode_0 has a confidence that metadata.json does not declare"):
        load_demonstrations(path)


@pytest.mark.parametrize(
    ("label", "episode_label", "message"),
    [
        ("unlabelled", "great", "episode 0 is labelled 'great', not one of expert, negative, unlabelled"),
        ("expert", "unlabelled", "episode 0 is labelled 'unlabelled', the dataset 'expert'"),
        ("pool", "expert", "label 'pool' is not one of expert, negative, unlabelled"),
    ],
)
def test_unknown_labels_are_one_line(label: str, episode_label: str, message: str) -> None:
    demos = make_demos()
    episodes = (dataclasses.replace(demos.episodes[0], label=episode_label), *demos.episodes[1:])
    with pytest.raises(MixgailError, match=message) as excinfo:
        dataclasses.replace(demos, label=label, episodes=episodes)
    _one_line(excinfo)


def _pool(seed: int = 4, confidence: str = "keep") -> tuple[Demonstrations, Demonstrations, Demonstrations]:
    from mixgail.data.pool import mix_demonstrations

    expert = dataclasses.replace(make_demos(lengths=(5, 3, 4), seed=1), score_reference=_reference())
    negative = make_demos(lengths=(2, 6), label="negative", cut_last=False, seed=2)
    return expert, negative, mix_demonstrations([expert, negative], seed, paths=["e", "n"], confidence=confidence)


def test_a_mixed_pool_keeps_every_episode_and_its_ground_truth(tmp_path: Path) -> None:
    expert, negative, pool = _pool()
    assert pool.label == "unlabelled" and pool.num_pairs == 20 and pool.num_episodes == 5
    assert pool.ground_truth() == {"expert": {"episodes": 3, "pairs": 12}, "negative": {"episodes": 2, "pairs": 8}}
    assert sorted(pool.episodes, key=repr) == sorted(expert.episodes + negative.episodes, key=repr)
    assert [ep.label for ep in pool.episodes] != ["expert"] * 3 + ["negative"] * 2  # shuffled (seed 4)
    for index, episode in enumerate(pool.episodes):  # each episode's pairs come whole from its set
        origin = expert if episode.label == "expert" else negative
        e = origin.episodes.index(episode)
        np.testing.assert_array_equal(pool.obs[pool.episode_slice(index)], origin.obs[origin.episode_slice(e)])
        assert set(pool.pair_labels[pool.episode_slice(index)]) == {episode.label}
    assert pool.score_reference == expert.score_reference  # one score scale for the env
    assert pool.confidence is None
    assert pool.mixed_from == {"seed": 4, "confidence": "keep", "sets": [
        {"path": "e", "label": "expert", "pairs": 12, "episodes": 3},
        {"path": "n", "label": "negative", "pairs": 8, "episodes": 2}]}  # fmt: skip
    path = save_demonstrations(pool, tmp_path / "pool")
    loaded = load_demonstrations(path)
    assert_same(pool, loaded)
    meta = json.loads((path / "metadata.json").read_text())
    assert meta["mixgail"]["label"] == "unlabelled" and meta["mixgail"]["ground_truth"] == pool.ground_truth()
    assert meta["dataset_id"] == "mixgail/Pendulum-unlabelled-v0"
    with h5py.File(path / "main_data.hdf5", "r") as handle:  # the ground truth, per episode
        assert [handle[f"episode_{i}"].attrs["label"] for i in range(5)] == [ep.label for ep in pool.episodes]
    assert _pool()[2].episodes == pool.episodes and _pool(seed=5)[2].episodes != pool.episodes


def test_a_pool_confidence_from_the_labels_round_trips(tmp_path: Path) -> None:
    _, _, pool = _pool(confidence="labels")
    np.testing.assert_array_equal(pool.confidence, (pool.pair_labels == "expert").astype(np.float32))
    assert_same(pool, load_demonstrations(save_demonstrations(pool, tmp_path / "pool")))


def test_without_labels_hides_the_ground_truth() -> None:
    _, _, pool = _pool(confidence="labels")
    blind = pool.without_labels()
    assert blind.label == "unlabelled" and blind.mixed_from is None and not blind.infos and not blind.reset_infos
    assert {(ep.label, ep.source, ep.seed, ep.crashed, ep.episode_return, ep.env_index) for ep in blind.episodes} == {
        ("unlabelled", "hidden", None, False, 0.0, 0)}  # fmt: skip
    assert blind.ground_truth() == {"unlabelled": {"episodes": 5, "pairs": 20}}
    assert not np.any(blind.rewards)
    for name in ("obs", "actions", "next_obs", "terminated", "truncated", "episode_id", "confidence"):
        np.testing.assert_array_equal(getattr(blind, name), getattr(pool, name))
    assert blind.score_reference == pool.score_reference
    assert [ep.length for ep in blind.episodes] == [ep.length for ep in pool.episodes]


def test_mixing_bad_sets_is_one_line() -> None:
    from mixgail.data.pool import mix_demonstrations

    expert, negative, pool = _pool()
    cases = [
        ([], "no datasets given"),
        ([expert, pool], "set 1 is labelled 'unlabelled'; a pool is mixed from expert and negative sets"),
        ([expert, make_demos(label="negative", env_id="MountainCarContinuous-v0")], "set 1 holds MountainCarContinuous-v0"),
        ([expert, make_demos(label="negative", obs_dim=4)], r"set 1 has observations/actions of shape \(4,\)/\(1,\)"),
        ([expert, dataclasses.replace(negative, env_kwargs={})], "set 1 comes from an env made with {}"),
        ([dataclasses.replace(expert, confidence=np.ones(12)), negative], "set 1 has no per-pair confidence"),
        ([expert, dataclasses.replace(expert, score_reference=_reference(2.0))], "different score references"),
    ]
    for sets, message in cases:
        with pytest.raises(MixgailError, match=message) as excinfo:
            mix_demonstrations(sets, 0)
        _one_line(excinfo)
    with pytest.raises(MixgailError, match="--confidence must be one of keep, labels"):
        mix_demonstrations([expert, negative], 0, confidence="guess")


def test_any_dataset_can_store_a_score_reference(tmp_path: Path) -> None:
    from mixgail.data.demonstrations import store_score_reference

    _, negative, pool = _pool()
    for name, demos in (("pool", dataclasses.replace(pool, score_reference=None)), ("negative", negative)):
        path = save_demonstrations(demos, tmp_path / name)
        store_score_reference(path, _reference(3.0))
        assert load_demonstrations(path).score_reference == _reference(3.0)


PUBLISHED = Path(__file__).parents[2] / "docs/results/test/RCCar-v0/draw_0/data"


@pytest.mark.parametrize("name", ["expert_4510", "negative_2249"])
def test_a_published_dataset_loads_as_before(tmp_path: Path, name: str) -> None:
    demos = load_demonstrations(PUBLISHED / name)
    assert demos.label == name.split("_")[0] and demos.num_pairs == int(name.split("_")[1])
    assert demos.confidence is None and demos.mixed_from is None
    assert {ep.label for ep in demos.episodes} == {demos.label}
    assert demos.ground_truth() == {demos.label: {"episodes": demos.num_episodes, "pairs": demos.num_pairs}}
    with h5py.File(PUBLISHED / name / "main_data.hdf5", "r") as handle:
        np.testing.assert_array_equal(demos.actions[demos.episode_slice(0)], handle["episode_0/actions"][()])
        assert "confidence" not in handle["episode_0"]
    # Written again, its metadata is byte for byte the published one (no new keys by default).
    again = save_demonstrations(demos, tmp_path / name)
    assert (again / "metadata.json").read_bytes() == (PUBLISHED / name / "metadata.json").read_bytes()
