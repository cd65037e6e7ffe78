"""tulip_gym.viz.rerun_log: an episode recording holds every entity it promises (read back)."""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import rerun as rr
from ppo_helpers import trained_run

import tulip_gym
from tulip_gym.envs.contacts import floor_contacts
from tulip_gym.rl.cli import eval_main
from tulip_gym.robot import params as P
from tulip_gym.viz.rerun_log import record_episode

STEPS = 25


def _rows(line: str) -> int:
    """The rows of an entity over all its chunks: the store's summary has a line per chunk,
    and how rerun's batcher splits a stream into chunks depends on timing (CPU load)."""
    return sum(int(part[5:]) for part in line.split() if part.startswith("rows="))


def _entities(path) -> dict[str, str]:
    """entity path -> its summary lines (one per chunk, joined), read back from the .rrd file."""
    store = rr.chunk.RrdReader(path).store()
    out: dict[str, str] = {}
    for line in store.summary().splitlines():
        entity = line.split()[0]
        out[entity] = out.get(entity, "") + line
    return out


def _expected_geoms(model: mujoco.MjModel) -> set[str]:
    out = set()
    for g in range(model.ngeom):
        b = model.geom_bodyid[g]
        if b == 0:
            continue
        kind = "collision" if model.geom_group[g] == 3 else "visual"
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        out.add(f"/world/bodies/{model.body(b).name}/{kind}/{name}")
    return out


@pytest.mark.parametrize("env_id", tulip_gym.ENV_IDS)
def test_recording_has_all_entities(env_id: str, tmp_path) -> None:
    env = gym.make(env_id)
    path = tmp_path / "ep.rrd"
    result = record_episode(env, None, path, seed=0, max_steps=STEPS)
    info_terms = set(result.reward_terms)
    model = env.unwrapped.model
    env.close()
    ents = _entities(path)
    assert _expected_geoms(model) <= set(ents)
    for b in range(1, model.nbody):
        if np.any(model.geom_bodyid == b):
            line = ents[f"/world/bodies/{model.body(b).name}"]
            assert "Transform3D" in line and _rows(line) == result.length
    for name in ("com", "com_ground", "cop", "support_polygon", "contacts"):
        assert f"/world/{name}" in ents, name
    for joint in P.JOINT_NAMES:
        assert _rows(ents[f"/plots/joints/{joint}/angle"]) == result.length
    for joint in P.DRIVEN_JOINTS:
        assert f"/plots/joints/{joint}/setpoint" in ents and f"/plots/torques/{joint}" in ents
    assert {f"/plots/rewards/{t}" for t in info_terms | {"total"}} <= set(ents)
    reader = rr.chunk.RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_walk_zmp_is_recorded(tmp_path) -> None:
    """TulipWalk measures a ZMP (zmp_world); the recording shows it while a foot is loaded."""
    env = gym.make("TulipWalk-v0")
    path = tmp_path / "zmp.rrd"
    record_episode(env, None, path, seed=0, max_steps=5)
    env.close()
    assert "/world/zmp" in _entities(path)


def test_contact_forces_carry_the_weight() -> None:
    """Standing still, the floor's contact forces on the robot add up to its weight."""
    env = gym.make(tulip_gym.ENV_IDS[0])
    env.reset(seed=0)
    base = env.unwrapped
    if env.spec.id != "TulipStand-v0":
        pytest.skip("needs a standing start")
    for _ in range(50):
        env.step(base.baseline_action())
    pos, force = floor_contacts(base.model, base.data, base.robot.floor_geom)
    weight = float(base.model.body_subtreemass[base.robot.torso_id] * -base.model.opt.gravity[2])
    env.close()
    assert len(pos) >= 3
    assert force[:, 2].sum() == pytest.approx(weight, rel=0.05)
    assert abs(force[:, :2].sum(0)).max() < 0.05 * weight


@pytest.mark.slow
def test_evaluate_writes_a_recording_of_the_policy(tmp_path_factory, tmp_path) -> None:
    env_id = tulip_gym.ENV_IDS[0]
    run = trained_run(env_id, tmp_path_factory)
    rrd = tmp_path / "policy.rrd"
    assert eval_main(["--policy", str(run), "--episodes", "1", "--out", str(tmp_path / "ev"),
                      "--rerun", str(rrd), "--no-progress"]) == 0
    ents = _entities(rrd)
    assert "/world/bodies/torso" in ents and "/plots/rewards/total" in ents
