"""Settled start states kept on disk. A start state is deterministic per (tier, seed, overrides, configs, code), so
a protocol re-run, a resumed log or a test suite loads it in milliseconds instead of dropping and settling the
cable again (10-20 s of physics each). The key covers everything that shapes the state, including the source of
the simulator and the MuJoCo and NumPy versions, so a changed physics never loads an old state."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import tempfile
import time
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from server.core import Arm, Grip, sample_spec
from server.sim import tiers, topology
from server.sim.world import World, WorldConfig, WorldState

log = logging.getLogger(__name__)
ENV_VAR = "SGTM_START_STATE_CACHE"  # a folder, or "off"; unset: ~/.cache/sgtm/start-states
FORMAT = 2  # bump when the file layout changes


@cache
def code_fingerprint() -> str:
    """A hash of the code that builds and steps start states: the simulator and core sources, MuJoCo, NumPy."""
    import numba

    versions = f"{FORMAT} mujoco {mujoco.__version__} numpy {np.__version__} numba {numba.__version__}"
    # the machine too: floating point may differ across CPUs, and a cache folder can be shared between nodes
    h = hashlib.sha256(f"{versions} {platform.machine()} {platform.processor()}".encode())
    here = Path(__file__).resolve().parent
    for folder in (here, here.parent / "core"):
        for src in sorted(folder.rglob("*.py")):
            h.update(str(src.relative_to(folder)).encode())
            h.update(src.read_bytes())
    return h.hexdigest()


@dataclass(frozen=True)
class StartStateCache:
    """A folder of start states, one ``.npz`` per key: the physics arrays and the rest as a JSON string, so one
    rename replaces a state whole."""

    root: Path

    @classmethod
    def from_env(cls) -> StartStateCache | None:
        """The cache ``SGTM_START_STATE_CACHE`` names (``off`` turns it off), by default the user's cache folder."""
        where = os.environ.get(ENV_VAR, "").strip()
        if where.lower() in ("off", "0", "false", "none"):
            return None
        if not where:
            base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
            where = str(Path(base) / "sgtm" / "start-states")
        return cls(Path(where))

    @staticmethod
    def key(
        tier: int, seed: int, overrides: dict[str, str | None], world_cfg: WorldConfig, cfg: tiers.TierConfig
    ) -> str:
        """The file stem of one start state: every input that shapes it, hashed."""
        text = json.dumps(
            {"tier": tier, "seed": seed, "overrides": overrides, "world": repr(world_cfg), "tier_cfg": repr(cfg)},
            sort_keys=True,
        )
        return hashlib.sha256((code_fingerprint() + text).encode()).hexdigest()[:32]

    def load(self, key: str, tier: int, seed: int, overrides: dict, world: World) -> tiers.StartState | None:
        """The stored start state put into ``world``, or None when there is none. A file that cannot be read or
        does not fit this world is a miss, and is removed so that the next run writes it again."""
        path = self.root / f"{key}.npz"
        if not path.is_file():
            return None
        t0 = time.perf_counter()
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
            meta = json.loads(str(arrays.pop("meta")))
            size = mujoco.mj_stateSize(world.model, World.STATE_SPEC)
            if meta.get("key") != key or arrays["physics"].shape != (size,):
                raise ValueError("the state does not fit this world")
            state = WorldState(
                physics=arrays["physics"],
                grips={Arm(a): Grip(g) for a, g in meta["grips"].items()},
                pinch_targets={
                    Arm(a): (int(t["body"]), arrays[f"eq_{a}"], int(t["joint"]), arrays[f"twist_eq_{a}"])
                    for a, t in meta["pinch_targets"].items()
                },
                steps=int(meta["steps"]),
                fast=bool(meta["fast"]),
                rings={Arm(a): bool(v) for a, v in meta["rings"].items()},
                twist_friction=arrays.get("twist_friction"),
            )
            topo = meta["topology"]
            found = topology.Topology(
                topo["knot_type"],
                int(topo["determinant"]),
                float(topo["alexander_omega"]),
                tuple((float(a), float(b), str(t)) for a, b, t in topo["intervals"]),
            )
            world.restore_state(state)
        except Exception as e:  # any damage (zip, JSON, shapes) is a miss, never a failed trial
            log.warning(
                "start-state cache: %s unreadable (%s: %s); generating the state again", path, type(e).__name__, e
            )
            path.unlink(missing_ok=True)
            world.reset()
            return None
        return tiers.StartState(
            spec=sample_spec(tier, seed, **overrides),
            world=world,
            points=arrays["points"],
            topology=found,
            attempts=int(meta["attempts"]),
            sim_time_s=float(meta["sim_time_s"]),
            wall_s=time.perf_counter() - t0,
            state=state,
            rejected=list(meta["rejected"]),
            cached=True,
        )

    def store(self, key: str, state: tiers.StartState) -> None:
        """Write the start state atomically (another process may be writing the same key: the last rename wins)."""
        s = state.state
        arrays: dict[str, np.ndarray] = {"physics": s.physics, "points": np.asarray(state.points)}
        if s.twist_friction is not None:
            arrays["twist_friction"] = s.twist_friction
        targets: dict[str, Any] = {}
        for arm, (body, eq, joint, twist_eq) in s.pinch_targets.items():
            targets[arm.value] = {"body": body, "joint": joint}
            arrays[f"eq_{arm.value}"], arrays[f"twist_eq_{arm.value}"] = np.asarray(eq), np.asarray(twist_eq)
        t = state.topology
        meta = {
            "key": key,
            "code": code_fingerprint(),
            "grips": {a.value: g.value for a, g in s.grips.items()},
            "pinch_targets": targets,
            "steps": s.steps,
            "fast": s.fast,
            "rings": {a.value: v for a, v in s.rings.items()},
            "topology": {
                "knot_type": t.knot_type,
                "determinant": t.determinant,
                "alexander_omega": t.alexander_omega,
                "intervals": [list(iv) for iv in t.intervals],
            },
            "attempts": state.attempts,
            "sim_time_s": state.sim_time_s,
            "rejected": state.rejected,
        }
        arrays["meta"] = np.array(json.dumps(meta))
        self.root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.root, prefix=f".{key}", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)  # type: ignore[arg-type]  # numeric and string arrays only: no pickles
            os.replace(tmp, self.root / f"{key}.npz")
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def generate(
    tier: int,
    seed: int,
    *,
    knot: str | None = None,
    tightness: str | None = None,
    position: str | None = None,
    separation: str | None = None,
    world_cfg: WorldConfig | None = None,
    cfg: tiers.TierConfig | None = None,
    cache: StartStateCache | None = None,
) -> tiers.StartState:
    """``tiers.generate`` through the cache: the stored state when there is one, otherwise generate and store it."""
    cfg = cfg or tiers.TierConfig()
    overrides = {"knot": knot, "tightness": tightness, "position": position, "separation": separation}
    world = World(world_cfg)
    key = cache.key(tier, seed, overrides, world.cfg, cfg) if cache is not None else ""
    hit = cache.load(key, tier, seed, overrides, world) if cache is not None else None
    if hit is not None:
        return hit
    state = tiers.generate(
        tier, seed, knot=knot, tightness=tightness, position=position, separation=separation, cfg=cfg, world=world
    )
    # Continue from the restored snapshot, as a cache hit does: the step after a restore sees the contacts of a
    # forward pass, not of the last step, so this keeps a trial's run the same whether or not the cache had it.
    world.restore_state(state.state)
    if cache is not None:
        try:
            cache.store(key, state)
        except OSError as e:  # a read-only or full cache costs the next run time, never this trial
            log.warning("start-state cache %s not written: %s", cache.root, e)
    return state
