"""The start-state cache: a stored start state loads into a new world exactly, and the run that follows is the one
a freshly generated state gives; anything that shapes the state changes the key; a damaged file is a miss."""

import io
import json
from pathlib import Path

import numpy as np
import pytest

from server.sim import start_cache, tiers
from server.sim.cable import CableConfig
from server.sim.start_cache import StartStateCache
from server.sim.world import WorldConfig


def _run_on(state: tiers.StartState) -> np.ndarray:
    state.world.settle(0.3)
    return state.world.data.qpos.copy()


def test_a_cached_start_state_loads_exactly_and_runs_as_a_generated_one(tmp_path: Path) -> None:
    cache = StartStateCache(tmp_path)
    fresh = start_cache.generate(0, 4, cache=cache)
    assert not fresh.cached and len(list(tmp_path.glob("*.npz"))) == 1
    loaded = start_cache.generate(0, 4, cache=cache)
    assert loaded.cached and loaded.world is not fresh.world
    assert np.array_equal(loaded.points, fresh.points)
    assert np.array_equal(loaded.world.cable_points(), fresh.world.cable_points())
    assert loaded.topology == fresh.topology
    same = {k: v for k, v in fresh.summary().items() if k not in ("wall_s", "cached")}
    assert {k: v for k, v in loaded.summary().items() if k not in ("wall_s", "cached")} == same
    # the simulation that follows is bit for bit the same, whether the state was generated or loaded
    after = _run_on(fresh)
    assert np.array_equal(_run_on(loaded), after)
    assert np.array_equal(_run_on(start_cache.generate(0, 4, cache=None)), after)


def test_the_key_covers_every_input_that_shapes_the_state() -> None:
    base = dict(tier=1, seed=3, overrides={"knot": None, "tightness": None, "position": None, "separation": None})
    key = StartStateCache.key(**base, world_cfg=WorldConfig(), cfg=tiers.TierConfig())
    assert key == StartStateCache.key(**base, world_cfg=WorldConfig(), cfg=tiers.TierConfig())
    others = [
        StartStateCache.key(**{**base, "seed": 4}, world_cfg=WorldConfig(), cfg=tiers.TierConfig()),
        StartStateCache.key(**{**base, "tier": 2}, world_cfg=WorldConfig(), cfg=tiers.TierConfig()),
        StartStateCache.key(
            **{**base, "overrides": {**base["overrides"], "knot": "figure8"}},
            world_cfg=WorldConfig(),
            cfg=tiers.TierConfig(),
        ),
        StartStateCache.key(**base, world_cfg=WorldConfig(cable=CableConfig(n_vertices=151)), cfg=tiers.TierConfig()),
        StartStateCache.key(**base, world_cfg=WorldConfig(), cfg=tiers.TierConfig(settle_max_s=3.0)),
    ]
    assert len({key, *others}) == 1 + len(others)


def test_a_damaged_or_foreign_file_is_a_miss_and_is_written_again(tmp_path: Path) -> None:
    cache = StartStateCache(tmp_path)
    state = start_cache.generate(0, 4, cache=cache)
    (path,) = tmp_path.glob("*.npz")
    key, good = path.stem, path.read_bytes()
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    overrides = {"knot": None, "tightness": None, "position": None, "separation": None}

    def saved(**changes) -> bytes:
        buf = io.BytesIO()
        np.savez(buf, **{**arrays, **changes})
        return buf.getvalue()

    damaged = {
        "truncated zip": good[: len(good) // 2],
        "empty file": b"",
        "physics of another world": saved(physics=np.zeros(7)),
        "metadata without the topology": saved(
            meta=np.array(json.dumps({k: v for k, v in meta.items() if k != "topology"}))
        ),
        "metadata of another key": saved(meta=np.array(json.dumps({**meta, "key": "0" * 32}))),
    }
    for why, content in damaged.items():
        path.write_bytes(content)
        assert cache.load(key, 0, 4, overrides, state.world) is None, why
        assert not path.exists(), why  # removed, so the next run writes it again
    assert cache.load("0" * 32, 0, 4, overrides, state.world) is None
    again = start_cache.generate(0, 4, cache=cache)
    assert not again.cached and path.is_file()
    assert np.array_equal(again.points, state.points)


@pytest.mark.parametrize(("value", "expected"), [("off", None), ("/tmp/x", Path("/tmp/x"))])
def test_the_environment_names_or_turns_off_the_cache(monkeypatch, value, expected) -> None:
    monkeypatch.setenv(start_cache.ENV_VAR, value)
    got = StartStateCache.from_env()
    assert (got.root if got else None) == expected


def test_the_default_cache_is_in_the_users_cache_folder(monkeypatch, tmp_path: Path) -> None:
    monkeypatch.delenv(start_cache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert StartStateCache.from_env() == StartStateCache(tmp_path / "sgtm" / "start-states")
