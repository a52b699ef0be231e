"""The Gymnasium environment: the checker, reset determinism, no truth in what the agent
gets, and a vector of two in subprocesses."""

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def env():
    import jigsawbot.envs  # noqa: F401  (registers the id)

    e = gymnasium.make("jigsawbot/SeamInsertion-v0", cell_seeds=[1], max_ticks=40)
    yield e
    e.close()


def test_check_env_passes(env):
    from gymnasium.utils.env_checker import check_env

    check_env(env.unwrapped, skip_render_check=False)


def _rollout(env, seed, actions):
    obs, info = env.reset(seed=seed)
    seen = [(obs, info)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        seen.append((obs, info, r, term, trunc))
        if term or trunc:
            break
    return seen


def test_same_seed_same_episode(env):
    actions = np.random.default_rng(0).uniform(-1, 1, (25, 5))
    a, b = _rollout(env, 5, actions), _rollout(env, 5, actions)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for k in x[0]:
            assert np.array_equal(x[0][k], y[0][k]), k
        assert x[2:] == y[2:]
    # and the actions do move the arm
    assert not np.array_equal(a[0][0]["arm_pose"], a[-1][0]["arm_pose"])


def test_no_truth_in_observation_or_info(env):
    obs, info = env.reset(seed=2)
    assert info == {}
    assert set(obs) == {"forces", "arm_pose", "setpoint", "goal"}
    for _ in range(45):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        if term or trunc:
            assert set(info) == {"success"}
            break
        assert info == {}
    assert term or trunc  # max_ticks=40 ends it
    # The goal is vision's plan with the injected error, not the true mated pose.
    from jigsawbot.envs.expert import plan_from_observation
    from jigsawbot.sim.truth import Truth

    obs, _ = env.reset(seed=2)
    plan, _ = plan_from_observation(obs)
    mated = Truth(env.unwrapped.cell).mated_pose()
    gap = np.hypot(plan.handle_target_xy[0] - mated.x, plan.handle_target_xy[1] - mated.y)
    assert 1e-9 < gap < 2e-3  # vision's own error: near the truth, never on it


def test_a_restored_cell_keeps_its_grasp(env):
    """A reset restores the controls too (the finger motors' force): holding still, the
    next tick's finger forces are within noise of the reset's (before, the grasp let go
    and the pitch channels jumped by about 5 N)."""
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        nxt, *_ = env.step(np.zeros(5, np.float32))
        assert np.abs(nxt["forces"] - obs["forces"]).max() < 1.5


def test_render_gives_the_overview(env):
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 1.0


@pytest.mark.slow
def test_async_vector_env_of_two_runs():
    import jigsawbot.envs  # noqa: F401

    envs = gymnasium.vector.AsyncVectorEnv(
        [lambda: gymnasium.make("jigsawbot.envs:jigsawbot/SeamInsertion-v0", cell_seeds=[1], max_ticks=20)] * 2,
        context="spawn",  # a forked child of a process with an open GL context can hang
    )
    try:
        obs, _ = envs.reset(seed=[7, 7])
        assert obs["forces"].shape == (2, 6)
        np.testing.assert_array_equal(obs["arm_pose"][0], obs["arm_pose"][1])
        for _ in range(5):
            obs, r, term, trunc, info = envs.step(envs.action_space.sample())
        assert r.shape == (2,) and np.all(np.isfinite(r))
    finally:
        envs.close()


# --- the scripted expert through the env ------------------------------------------------


def _expert_episode(env, seed, options=None):
    """One episode of the scripted expert; returns (success, ticks, the expert)."""
    from jigsawbot.envs.expert import ScriptedExpert

    obs, _ = env.reset(seed=seed, options=options)
    expert = ScriptedExpert.for_env(env)
    expert.reset(obs)
    ticks, done, info = 0, False, {}
    while not done:
        obs, _, term, trunc, info = env.step(expert.act(obs))
        ticks += 1
        done = term or trunc
    return info["success"], ticks, expert


def test_expert_nests_seed_1_through_the_env(env):
    """The paper's strategy, as a policy of one action a tick, nests the piece of cell
    seed 1 (no injected error) within `assemble`'s tolerances, from the observation and
    the datasheet alone: it reaches neither the cell nor its truth. (The module's env,
    whose cell is built already, with room for the whole seam: about 1,500 ticks.)"""
    from test_layers import _forbidden, _reachable

    u = env.unwrapped
    u.max_ticks = 4000
    try:
        success, ticks, expert = _expert_episode(env, 0)
        assert success, (ticks, expert.failure, [p.name for p in expert.ctx.log.phases])
        assert expert.catch_up_ticks == 0  # every set-point it sent was inside the action bound
        phases = [str(p.name) for p in expert.ctx.log.phases]
        assert phases[:3] == ["edge1", "edge2", "edges34"]  # it started where raw positioning ended
        assert _reachable([expert], _forbidden()) == []
        from jigsawbot.envs.expert import ScriptedExpert
        from jigsawbot.errors import ConfigError

        with pytest.raises(ConfigError):
            ScriptedExpert.for_env(env).act(env.reset(seed=0)[0])  # no reset(obs) yet
    finally:
        u.max_ticks = 40


@pytest.mark.slow
def test_expert_nests_with_a_3_degree_error():
    """At 3 degrees of injected rotation error, on seeds that `assemble` nests (the sweep
    of docs/results/sweep), the expert nests them through the env too."""
    import jigsawbot.envs  # noqa: F401

    env = gymnasium.make("jigsawbot/SeamInsertion-v0", cell_seeds=[0, 2, 3], rot_error_deg=3.0, max_ticks=8000)
    try:
        for cell_seed in (0, 2, 3):
            success, ticks, expert = _expert_episode(env, 0, {"cell_seed": cell_seed})
            assert success, (cell_seed, ticks, expert.failure, [p.name for p in expert.ctx.log.phases])
    finally:
        env.close()

