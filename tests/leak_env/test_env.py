"""The single env: Gymnasium's checker, spaces, seeding, rewards, infos, moves, rendering."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from scipy.stats import chisquare

import leak_env
from tests.leak_env.envs import ENV_ID, REPRESENTATIONS, SENSORS, assert_same, expected_move, make

# ---------------------------------------------------------------- checkers


@pytest.mark.parametrize("info", ["full", "lean"])
@pytest.mark.parametrize("representation", REPRESENTATIONS)
def test_gymnasium_env_checker(representation, info):
    for render_mode in (None, "rgb_array"):
        env = make(representation=representation, render_mode=render_mode, info=info)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            gym_check_env(env.unwrapped)
        assert not caught, [str(w.message) for w in caught]
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            # Only the "checked a wrapped env" advice is expected here.
            warnings.filterwarnings("ignore", message=".*different from the unwrapped version.*")
            gym_check_env(env)
        env.close()


def test_spaces():
    env = make(rows=2, cols=3, representation="ego_1")
    assert env.action_space == gym.spaces.Discrete(6)
    assert env.observation_space.shape == (26,)
    assert leak_env.ACTION_NAMES == ("north", "south", "east", "west", "sense", "report")


# ---------------------------------------------------------------- seeding


ACTIONS = [4, 1, 2, 4, 4, 0, 3, 3, 4, 5, 2, 2, 4, 1, 1, 5, 4, 4, 4, 5]


def rollout(env, seed, actions, episodes=3):
    """Observations, rewards and infos of ``episodes`` episodes: seeded reset, then unseeded."""
    out = []
    obs, info = env.reset(seed=seed)
    out.append((obs, info))
    ended = 0
    for a in actions * 10:
        obs, reward, terminated, truncated, info = env.step(a)
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            ended += 1
            if ended == episodes:
                return out
            obs, info = env.reset()
            out.append((obs, info))
    raise AssertionError("episodes did not end")


@pytest.mark.parametrize("representation", ["ego_1", "bins_4"])
def test_same_seed_same_trajectory(representation):
    a = rollout(make(representation=representation), 42, ACTIONS)
    b = rollout(make(representation=representation), 42, ACTIONS)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert len(x) == len(y)
        for u, v in zip(x, y, strict=True):
            assert_same(u, v)
    # And a different seed gives a different world.
    c = rollout(make(representation=representation), 43, ACTIONS)
    assert not np.array_equal(a[1][-1]["reading_counts"]["ion"], c[1][-1]["reading_counts"]["ion"])


def test_reseeding_restarts_the_sequence():
    env = make()
    first = rollout(env, 7, ACTIONS, episodes=2)
    again = rollout(env, 7, ACTIONS, episodes=2)
    for x, y in zip(first, again, strict=True):
        for u, v in zip(x, y, strict=True):
            assert_same(u, v)


def test_two_policies_face_the_same_world():
    """Common random numbers: the leak, the start and the fixed-sensor readings of step t do not
    depend on the actions taken."""
    policies = {
        "sense": [4] * 12,
        "wander": [1, 2, 2, 1, 0, 3, 4, 2, 1, 1, 3, 0],
        "bump": [0, 0, 3, 3, 0, 3, 0, 3, 4, 0, 0, 3],
    }
    for seed in range(5):
        runs = {}
        for name, actions in policies.items():
            env = make(rows=3, cols=4)
            _, info = env.reset(seed=seed)
            trace = [(info["position"], {s: info["reading_counts"][s].copy() for s in ("ion", "cond")})]
            for a in actions:
                _, _, terminated, _, info = env.step(a)
                assert not terminated
                trace.append({s: info["reading_counts"][s].copy() for s in ("ion", "cond")})
            _, _, terminated, _, info = env.step(5)
            assert terminated
            runs[name] = (trace, info["leak"])
        ref_trace, ref_leak = runs["sense"]
        for name, (trace, leak) in runs.items():
            assert leak == ref_leak, name
            assert trace[0][0] == ref_trace[0][0], name  # same start
            for counts, ref in zip([trace[0][1]] + trace[1:], [ref_trace[0][1]] + ref_trace[1:], strict=True):
                for s in ("ion", "cond"):
                    np.testing.assert_array_equal(counts[s], ref[s], err_msg=name)


# ---------------------------------------------------------------- rewards and episode end


def test_report_at_once_scores_minus_1000_times_one_minus_one_over_n():
    """With a uniform belief the declared cell is a uniform tie-break, right with probability 1/9."""
    n = 6000
    vec = gym.make_vec(ENV_ID, num_envs=n, rows=3, cols=3, representation="prob")
    _, info = vec.reset(seed=0)
    np.testing.assert_array_equal(info["leak_belief"], 1 / 9)
    _, rewards, terminated, truncated, info = vec.step(np.full(n, 5))
    assert terminated.all() and not truncated.any()
    assert set(np.unique(rewards)) <= {0.0, -1000.0}
    p_wrong = 8 / 9
    se = 1000 * np.sqrt(p_wrong * (1 - p_wrong) / n)  # binomial std of the mean, about 4.06
    assert abs(rewards.mean() - (-1000 * p_wrong)) < 4.5 * se, rewards.mean()
    final = info["final_info"]
    leak = final["leak"][:, 0] * 3 + final["leak"][:, 1]
    declared = final["declared"][:, 0] * 3 + final["declared"][:, 1]
    np.testing.assert_array_equal(rewards == 0.0, declared == leak)
    # Leak and declared cell uniform over the 9 cells, independently of each other.
    assert chisquare(np.bincount(leak, minlength=9)).pvalue > 1e-4
    assert chisquare(np.bincount(declared, minlength=9)).pvalue > 1e-4
    assert chisquare(np.bincount(leak * 9 + declared, minlength=81)).pvalue > 1e-4


def test_start_is_a_uniform_corner():
    n = 4000
    vec = gym.make_vec(ENV_ID, num_envs=n, rows=3, cols=4, representation="prob")
    _, info = vec.reset(seed=1)
    pos = info["position"]
    corner = {(0, 0): 0, (0, 3): 1, (2, 0): 2, (2, 3): 3}
    codes = np.array([corner[tuple(p)] for p in pos])  # KeyError if not a corner
    assert chisquare(np.bincount(codes, minlength=4)).pvalue > 1e-4


def test_aborted_episode_totals_minus_3000():
    env = make(max_steps=1000, representation="ego_0")
    env.reset(seed=3)
    rewards = []
    for step in range(1000):
        _, r, terminated, truncated, info = env.step(4 if step % 3 else 1)
        rewards.append(r)
        assert not truncated
        assert terminated == (step == 999)
    assert rewards[:-1] == [-1.0] * 999 and rewards[-1] == -2001.0
    assert sum(rewards) == -3000.0
    assert info["outcome"] == "abort" and info["declared"] is None and info["t"] == 1000
    with pytest.raises(RuntimeError):
        env.step(4)


def test_custom_reward_constants():
    kw = dict(step_reward=-2.5, wrong_report_reward=-40.0, correct_report_reward=9.0, abort_reward=-100.0)
    env = make(max_steps=4, **kw)
    env.reset(seed=0)
    total = sum(env.step(4)[1] for _ in range(4))
    assert total == 4 * -2.5 - 100.0
    outcomes = set()
    for seed in range(60):
        _, info = env.reset(seed=seed)
        _, r0, _, _, info = env.step(4)
        before = info["leak_belief"]
        _, r, terminated, _, info = env.step(5)
        assert r0 == -2.5 and terminated
        assert info["declared"] == np.unravel_index(before.argmax(), before.shape)
        correct = info["declared"] == info["leak"]
        assert info["outcome"] == ("correct" if correct else "wrong")
        assert r == (9.0 if correct else -40.0)
        outcomes.add(info["outcome"])
    assert outcomes == {"correct", "wrong"}


def test_report_declares_the_argmax():
    env = make(rows=3, cols=3)
    for seed in range(30):
        env.reset(seed=seed)
        for a in [4, 2, 4, 1, 4][: 1 + seed % 5]:
            _, _, _, _, info = env.step(a)
        b = info["leak_belief"]
        assert (b == b.max()).sum() == 1
        _, reward, terminated, truncated, end = env.step(5)
        assert terminated and not truncated
        assert end["declared"] == tuple(int(v) for v in np.unravel_index(b.argmax(), b.shape))
        np.testing.assert_array_equal(end["leak_belief"], b)  # a report draws no readings
        assert reward == (0.0 if end["declared"] == end["leak"] else -1000.0)


# ---------------------------------------------------------------- Mother Nature (SPEC section 2)


def _within(observed: float, expected: float, n: int, z: float = 5.0) -> bool:
    return abs(observed - expected) <= z * np.sqrt(expected * (1 - expected) / n)


def test_mother_nature_is_the_quasi_static_network():
    """Gas_c ~ B(rho**d), X_{c,s} ~ B(0.8 | 0.4) fixed per episode, readings i.i.d. given X.

    With 60 steps the 300 Ion (180 Cond, 60 MEMS) readings of a cell reveal its latent: their
    true-fraction sits near 0.6 or 0.4 (0.75 / 0.25, 0.9 / 0.1), never near the marginal.
    """
    n, steps, rows, cols = 3000, 60, 3, 3
    vec = gym.make_vec(ENV_ID, num_envs=n, rows=rows, cols=cols, representation="prob")
    _, info = vec.reset(seed=2024)
    start = info["position"][:, 0] * cols + info["position"][:, 1]
    for _ in range(steps):
        vec.step(np.full(n, 4))  # sense in the start corner
    _, _, terminated, _, info = vec.step(np.full(n, 5))
    assert terminated.all()
    final = info["final_info"]
    leak = final["leak"][:, 0] * cols + final["leak"][:, 1]
    rc = {s: final["reading_counts"][s].reshape(n, 2, rows * cols) for s in SENSORS}
    frac = {"ion": rc["ion"][:, 0] / (5 * steps), "cond": rc["cond"][:, 0] / (3 * steps)}
    high = {"ion": (0.6, 0.4), "cond": (0.75, 0.25)}
    latent = {s: frac[s] > 0.5 for s in frac}
    # Quasi-static: few cells' fractions lie between the two latent states' rates (about 1.7% of
    # cells within 0.04 of 1/2 for Ion, 2.1 standard deviations from either rate; ~0 for Cond).
    # Were the latent redrawn per reading, nearly all would (marginal rate 0.48 to 0.56).
    for s, band in (("ion", 0.04), ("cond", 0.1)):
        t, f = high[s]
        assert (np.abs(frac[s] - 0.5) < band).mean() < 0.05, s
        # Given the latent, readings are Bernoulli(t) or Bernoulli(f).
        n_t, n_f = latent[s].sum(), (~latent[s]).sum()
        readings = 5 * steps if s == "ion" else 3 * steps
        assert _within(frac[s][latent[s]].mean(), t, n_t * readings), s
        assert _within(frac[s][~latent[s]].mean(), f, n_f * readings), s
    y, x = np.divmod(np.arange(rows * cols), cols)
    d = np.abs(y[None] - (leak // cols)[:, None]) + np.abs(x[None] - (leak % cols)[:, None])
    for dist in (0, 1, 2):
        q = 0.2**dist  # p = 1, rho = 0.2
        mask = d == dist
        m = int(mask.sum())
        for s in latent:
            assert _within(latent[s][mask].mean(), 0.4 + 0.4 * q, m), (s, dist)
        # Ion and Cond share Gas: P(both T) = q 0.8**2 + (1 - q) 0.4**2, not the product of marginals.
        assert _within((latent["ion"] & latent["cond"])[mask].mean(), 0.16 + 0.48 * q, m), dist
    # MEMS: one reading per sense, in the helicopter's cell only.
    mems = rc["mems"][np.arange(n), :, start]
    assert mems.sum(axis=1).tolist() == [steps] * n and rc["mems"].sum() == steps * n
    mems_frac = mems[:, 0] / steps
    assert np.all((mems_frac > 0.7) | (mems_frac < 0.3))
    d_start = d[np.arange(n), start]
    expected = (0.4 + 0.4 * 0.2**d_start).mean()
    assert abs((mems_frac > 0.5).mean() - expected) < 5 * np.sqrt(0.25 / n)


# ---------------------------------------------------------------- infos, moves, rendering


def check_info(info, rows, cols, t, read_steps, mems_at, pos, scenario):
    assert info["t"] == t and isinstance(info["t"], int)
    assert info["position"] == pos
    for key in ("leak_belief", "soft_evidence"):
        assert info[key].dtype == np.float64 and info[key].shape == (rows, cols), key
    assert set(info["reading_counts"]) == set(SENSORS)
    for s in SENSORS:
        arr = info["reading_counts"][s]
        assert np.issubdtype(arr.dtype, np.integer) and arr.shape == (2, rows, cols)
        assert arr.min() >= 0
    counts = info["reading_counts"]
    np.testing.assert_array_equal(counts["ion"].sum(axis=0), 5 * read_steps)
    np.testing.assert_array_equal(counts["cond"].sum(axis=0), 3 * read_steps)
    np.testing.assert_array_equal(counts["mems"].sum(axis=0), mems_at)
    b = info["leak_belief"]
    assert np.all(np.isfinite(b)) and b.min() >= 0 and abs(b.sum() - 1) < 1e-12
    z = leak_env.soft_evidence(counts, scenario)
    np.testing.assert_allclose(info["soft_evidence"], z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b, leak_env.leak_belief(z), rtol=0, atol=1e-12)


@pytest.mark.parametrize("scenario", ["corr_corr", "wrong_soft"])
def test_info_after_every_step(scenario):
    rows, cols = 2, 3
    env = make(rows=rows, cols=cols, scenario=scenario, representation="prob", max_steps=25)
    rng = np.random.default_rng(4)
    for episode in range(6):
        obs, info = env.reset(seed=episode)
        pos = info["position"]
        assert pos in {(0, 0), (0, cols - 1), (rows - 1, 0), (rows - 1, cols - 1)}
        t, read_steps, mems_at = 0, 0, np.zeros((rows, cols), int)
        check_info(info, rows, cols, t, read_steps, mems_at, pos, scenario)
        assert not {"outcome", "declared", "leak"} & set(info)
        terminated = False
        while not terminated:
            a = int(rng.choice(6, p=[0.18, 0.18, 0.18, 0.18, 0.2, 0.08]))
            obs, reward, terminated, truncated, info = env.step(a)
            t += 1
            if a != 5:
                read_steps += 1
                pos = expected_move(pos, a, rows, cols)
                if a == 4:
                    mems_at[pos] += 1
            check_info(info, rows, cols, t, read_steps, mems_at, pos, scenario)
            expected_obs = np.zeros(2 * rows * cols, np.float32)
            expected_obs[pos[0] * cols + pos[1]] = 1
            expected_obs[rows * cols :] = info["leak_belief"].ravel()
            np.testing.assert_allclose(obs, expected_obs, rtol=0, atol=1e-7)
            assert not truncated
            if terminated:
                assert info["outcome"] in {"correct", "wrong", "abort"}
                if a != 5:
                    assert info["outcome"] == "abort"
                assert isinstance(info["leak"], tuple) and len(info["leak"]) == 2
                if info["outcome"] == "abort":
                    assert info["declared"] is None and t == 25
                else:
                    assert a == 5 and isinstance(info["declared"], tuple)
                    assert (info["outcome"] == "correct") == (info["declared"] == info["leak"])
            else:
                assert not {"outcome", "declared", "leak"} & set(info)


@pytest.mark.parametrize(("rows", "cols", "representation", "info", "latents"),
                         [(2, 3, "ego_1", "full", "episode"), (2, 3, "prob", "full", "step"),
                          (2, 3, "ego_0+t", "lean", "episode"), (2, 3, "bins_3", "full", "episode"),
                          (2, 3, "ego_1+argmax", "lean", "step"), (2, 3, "belief_state", "full", "step"),
                          (5, 5, "ego_2", "full", "episode"), (4, 1, "entropy+t", "full", "episode"),
                          (1, 1, "prob", "full", "step")])
def test_single_env_is_the_batch_core_of_one(rows, cols, representation, info, latents):
    """The single env's one compiled call per step (`_step_one`) against the batch path the
    vector env takes: `core.step`, `Representation.observe`, `batch_info` and `end_info`,
    array by array, with the Python types the docstring gives (float reward, int t, a tuple of
    ints), every array its own (5x5: the entropies' vectorised loop, 25 cells)."""
    from leak_env import core
    from leak_env.env import batch_info, end_info

    kwargs = dict(rows=rows, cols=cols, representation=representation, info=info, latents=latents, max_steps=9)
    env = leak_env.LeakDetectionEnv(**kwargs)
    rep, tables = env.representation, env.tables
    state = core.BatchState.empty(1, rows, cols)

    kept: list[tuple] = []  # every step's outputs with a copy: no later step may change them

    def same_as_batch(got: tuple, ended: bool) -> None:
        assert_same(got[0], rep.observe(state)[0])
        assert_same(got[1], batch_info_of_one(ended))
        if "position" in got[1]:
            assert all(type(v) is int for v in got[1]["position"])
        arrays = [got[0], *(v for v in got[1].values() if isinstance(v, np.ndarray))]
        arrays += [a for v in got[1].values() if isinstance(v, dict) for a in v.values()]
        for a in arrays:
            assert not any(np.shares_memory(a, v) for v in vars(env.state).values())
        kept.append((arrays, [a.copy() for a in arrays]))

    def batch_info_of_one(ended: bool) -> dict:
        if info == "lean":
            return end_info(tables, state, 0) if ended else {}
        full = batch_info(tables, state)
        expected = {k: v[0] for k, v in full.items() if not isinstance(v, dict)}
        expected["position"] = (int(state.pos[0, 0]), int(state.pos[0, 1]))
        expected["t"] = int(state.t[0])
        for key in ("reading_counts", "reading_histograms"):
            if key in full:
                expected[key] = {s: a[0] for s, a in full[key].items()}
        if ended:
            expected.update(end_info(tables, state, 0))
        return expected

    rng = np.random.default_rng(7)
    episodes = 0
    state.root_key[0] = core.root_key(11)
    core.reset(tables, state, np.ones(1, np.bool_))
    same_as_batch(env.reset(seed=11), False)
    for _ in range(120):
        action = int(rng.choice(6, p=[0.15, 0.15, 0.15, 0.15, 0.25, 0.15]))
        obs, reward, terminated, truncated, got = env.step(action)
        expected_reward = float(core.step(tables, state, np.array([action]))[0])
        ended = bool(state.outcome[0] != 0)
        assert type(reward) is float and reward == expected_reward
        assert terminated is ended and truncated is False
        same_as_batch((obs, got), ended)
        if ended:
            episodes += 1
            core.reset(tables, state, np.ones(1, np.bool_))
            same_as_batch(env.reset(), False)
    for arrays, copies in kept:
        for a, b in zip(arrays, copies, strict=True):
            np.testing.assert_array_equal(a, b)
    assert episodes >= 8, episodes


@pytest.mark.parametrize("rows,cols", [(3, 3), (1, 1), (1, 4), (4, 1)])
def test_moves_and_borders(rows, cols):
    env = make(rows=rows, cols=cols, max_steps=10_000)
    _, info = env.reset(seed=0)
    # Walk to each corner, pushing into the borders on the way.
    for towards, bumps in (((0, 3), (0, 3)), ((0, 2), (0, 2)), ((1, 2), (1, 2)), ((1, 3), (1, 3))):
        for a in towards * max(rows, cols):
            _, _, _, _, info = env.step(a)
        corner = info["position"]
        assert corner == (0 if 0 in towards else rows - 1, 0 if 3 in towards else cols - 1)
        for a in bumps:
            _, _, _, _, info = env.step(a)
            assert info["position"] == corner, (a, corner)
        for a in (4, 4):
            assert env.step(a)[4]["position"] == corner
    # A random walk follows the clamp rule exactly.
    rng = np.random.default_rng(1)
    pos = info["position"]
    for a in rng.integers(0, 5, size=200):
        _, _, _, _, info = env.step(int(a))
        pos = expected_move(pos, int(a), rows, cols)
        assert info["position"] == pos


def test_render_modes():
    env = make(render_mode="ansi")
    env.reset(seed=0)
    env.step(4)
    text = env.render()
    assert isinstance(text, str) and "H" in text
    env.step(5)
    assert isinstance(env.render(), str)
    env = make(rows=2, cols=3, render_mode="rgb_array")
    env.reset(seed=0)
    for a in (4, 2, 1):
        env.step(a)
    img = env.render()
    assert isinstance(img, np.ndarray) and img.dtype == np.uint8
    assert img.ndim == 3 and img.shape[2] == 3 and img.shape[0] > 0 and img.shape[1] > 0
    assert img.shape[1] / img.shape[0] == pytest.approx(3 / 2)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError):
        leak_env.LeakDetectionEnv(rows=2, cols=2).step(4)
