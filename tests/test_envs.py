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
    assert set(obs) == {"forces", "arm_pose", "goal"}
    for _ in range(45):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        if term or trunc:
            assert set(info) == {"success"}
            break
        assert info == {}
    assert term or trunc  # max_ticks=40 ends it
    # The goal is vision's plan with the injected error, not the true mated pose.
    from jigsawbot.sim.truth import Truth

    u = env.unwrapped
    truth = Truth(u._ep.cell)
    mated = truth.mated_pose()
    plan = u._seam.plan
    assert not np.allclose(plan.handle_target_xy, [mated.x, mated.y], atol=1e-9)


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
