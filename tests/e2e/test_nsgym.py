"""NS-Gym interop: the params and transitions our models read from NS-Gym's envs, and the agent at every level."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

ns_gym = pytest.importorskip("ns_gym", reason="ns-gym is an optional extra: pip install -e '.[nsgym]'")

import gymnasium as gym  # noqa: E402
from ns_gym.schedulers import ContinuousScheduler, PeriodicScheduler  # noqa: E402
from ns_gym.update_functions import DistributionDecrementUpdate, IncrementUpdate, RandomWalk  # noqa: E402
from ns_gym.wrappers import (  # noqa: E402
    NSBridgeWrapper,
    NSClassicControlWrapper,
    NSCliffWalkingWrapper,
    NSFrozenLakeWrapper,
)

from agent.envs import get  # noqa: E402
from agent.models.base import ParamError  # noqa: E402
from agent.models.bridge import MAP as BRIDGE_MAP  # noqa: E402
from agent.models.cartpole import step as cartpole_step  # noqa: E402
from agent.nsgym import get_agent, spec_for  # noqa: E402
from agent.search.types import Budget  # noqa: E402

LEVELS = {"full": (True, True), "flag": (True, False), "none": (False, False)}


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def lake(level: str = "full", k: float = 0.05, desc: list[str] | None = None):
    change, delta = LEVELS[level]
    base = gym.make("FrozenLake-v1", is_slippery=False, desc=desc)
    fn = DistributionDecrementUpdate(ContinuousScheduler(), k=k)
    return NSFrozenLakeWrapper(base, {"P": fn}, change_notification=change, delta_change_notification=delta,
                               initial_prob_dist=[1, 0, 0])


def cart(level: str = "full"):
    change, delta = LEVELS[level]
    params = {"masspole": IncrementUpdate(ContinuousScheduler(), k=0.1),
              "gravity": RandomWalk(PeriodicScheduler(period=3))}
    return NSClassicControlWrapper(gym.make("CartPole-v1"), params, change_notification=change,
                                   delta_change_notification=delta)


def cliff(level: str = "full", k: float = 0.05):
    change, delta = LEVELS[level]
    fn = DistributionDecrementUpdate(ContinuousScheduler(), k=k)
    return NSCliffWalkingWrapper(gym.make("CliffWalking-v1", max_episode_steps=50), {"P": fn},
                                 change_notification=change, delta_change_notification=delta,
                                 initial_prob_dist=[1, 0, 0, 0])


def bridge(level: str = "full", k: float = 0.05):
    change, delta = LEVELS[level]
    fn = DistributionDecrementUpdate(ContinuousScheduler(), k=k)
    return NSBridgeWrapper(gym.make("ns_gym/Bridge-v0"), {"P": fn}, change_notification=change,
                           delta_change_notification=delta, initial_prob_dist=[1, 0, 0])


ENVS = {"lake": ("FrozenLake-v1", lake), "cart": ("CartPole-v1", cart), "cliff": ("CliffWalking-v1", cliff),
        "bridge": ("ns_gym/Bridge-v0", bridge)}


def read(env_id: str, planning_env):
    spec = spec_for(env_id)
    return spec.params_from_dict(spec.nsgym.read(planning_env))


@pytest.mark.parametrize("k_steps", [0, 3, 7])
def test_lake_params_after_k_steps_equal_the_envs(k_steps):
    env = lake("full")
    env.reset(seed=1)
    for i in range(k_steps):
        env.step(i % 4)
    params = read("FrozenLake-v1", env.get_planning_env())
    assert params.desc == ("SFFF", "FHFH", "FFFH", "HFFG")
    assert params.slip == tuple(env.transition_prob)
    assert params.slip[0] == pytest.approx(max(0.0, 1 - 0.05 * k_steps))


def test_another_map_is_given_because_the_planning_env_loses_it():
    desc = ["SFFH", "FFFF", "HFFG"]
    env = lake("full", desc=desc)
    obs, _ = env.reset(seed=1)
    planning = env.get_planning_env()
    assert planning.unwrapped.desc.shape == (4, 4)  # NS-Gym's copy is rebuilt on the default map
    agent = get_agent("FrozenLake-v1", iterations=20, budget_ms=None, fixed={"map": desc})
    agent.get_action(obs, planning)
    assert agent.search.model.params.desc == tuple(desc)


def test_cartpole_params_after_k_steps_equal_the_envs():
    env = cart("full")
    env.reset(seed=3)
    for _ in range(5):
        env.step(0)
    u = env.unwrapped
    params = read("CartPole-v1", env.get_planning_env())
    for key in ("gravity", "masscart", "masspole", "length", "force_mag", "tau"):
        assert getattr(params, key) == getattr(u, key)
    assert params.masspole == pytest.approx(0.6)
    assert params.total_mass == u.total_mass and params.polemass_length == u.polemass_length


def test_without_notification_the_planning_env_reads_the_initial_params():
    env = cart("none")
    env.reset(seed=3)
    for _ in range(4):
        env.step(1)
    assert read("CartPole-v1", env.get_planning_env()).masspole == pytest.approx(0.1)


@pytest.mark.parametrize("which", ["lake", "cliff", "bridge"])
def test_tabular_transition_distribution_equals_the_envs(which):
    env_id, make = ENVS[which]
    env = make("full", k=0.1)
    env.reset(seed=0)
    env.step(2)
    env.step(1)  # the intended move now succeeds with p = 0.8
    planning = env.get_planning_env()
    spec = spec_for(env_id)
    params = read(env_id, planning)
    assert params.slip[0] == pytest.approx(0.8)
    assert params.slip == tuple(planning.unwrapped.P if which == "bridge" else planning.transition_prob)
    model = spec.make_model(params)
    table = planning.unwrapped.transition_matrix if which == "bridge" else planning.unwrapped.P
    # cells the episode ends on reaching are never planned from: the cliff's goal, the Bridge's holes and goals
    ends = {47} if which == "cliff" else set()
    if which == "bridge":
        ends = {c for c in range(model.tables.n_cells) if BRIDGE_MAP[c // 8][c % 8] in "HG"}
    for s in (c for c in range(model.tables.n_cells) if c not in ends):
        for a in range(4):
            # the next-cell distribution (with whether it ends the episode) and the expected reward; outcomes
            # into the same cell may pay differently (the cliff's wall bump and fall both land on the start)
            theirs: dict[tuple[int, bool], float] = {}
            for p, nxt, _, done in table[s][a]:
                theirs[(nxt, bool(done))] = theirs.get((nxt, bool(done)), 0.0) + p
            tb = model.tables
            ours: dict[tuple[int, bool], float] = {}
            for k in range(tb.probs.shape[2]):
                key = (int(tb.nxt[s, a, k]), bool(tb.done[s, a, k]))
                ours[key] = ours.get(key, 0.0) + float(tb.probs[s, a, k])
            assert {k for k, v in ours.items() if v > 0} == {k for k, v in theirs.items() if v > 0}
            for key, p in theirs.items():
                assert ours.get(key, 0.0) == pytest.approx(p, abs=1e-12)
            reward = sum(p * r for p, _, r, _ in table[s][a])
            assert float((tb.probs[s, a] * tb.rbase[s, a]).sum()) == pytest.approx(reward, abs=1e-12)


def test_cartpole_step_equals_the_envs_bit_for_bit():
    env = cart("full")
    env.reset(seed=5)
    for _ in range(6):
        env.step(1)
    planning = env.get_planning_env()
    spec = spec_for("CartPole-v1")
    params = read("CartPole-v1", planning)
    for action in (0, 1, 1, 0):
        state = spec.nsgym.state(planning, None)
        ours, _, term = cartpole_step(params, state, action)
        planning.step(action)  # a planning env does not drift
        assert tuple(planning.unwrapped.state) == tuple(ours)


@pytest.mark.parametrize("level", list(LEVELS))
@pytest.mark.parametrize("which", list(ENVS))
def test_agent_returns_valid_actions_at_every_level(which, level):
    env_id, make = ENVS[which]
    agent = get_agent(env_id, iterations=20, budget_ms=None)
    assert isinstance(agent, ns_gym.base.Agent)
    env = make(level)
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        for _ in range(25 if which == "cart" else 6):
            planning = env.get_planning_env()
            action = agent.get_action(obs, planning) if episode == 0 else agent.act(obs, planning)
            assert env.action_space.contains(action) and isinstance(action, int)
            obs, _, term, trunc, _ = env.step(action)
            if term or trunc:
                break
    if level != "full":  # the planning env holds the initial params: the agent planned on its drift estimate
        assert agent.estimator is not None and agent.estimator.t > 0
    else:
        assert agent.estimator is None


def test_cartpole_estimate_follows_the_heavier_pole():
    agent = get_agent("CartPole-v1", iterations=10, budget_ms=None, anticipate=0.0)
    env = cart("none")
    obs, _ = env.reset(seed=2)
    for _ in range(20):
        obs, _, term, _, _ = env.step(agent.get_action(obs, env.get_planning_env()))
        assert not term
    agent.get_action(obs, env.get_planning_env())
    # the last transition moved with masspole 0.1 * 21 (the update comes before the move)
    assert agent.search.model.params.masspole == pytest.approx(env.unwrapped.masspole, rel=0.05)


def test_bad_options_name_the_field():
    with pytest.raises(ParamError, match="env_id"):
        get_agent("Taxi-v3")
    with pytest.raises(ParamError, match="budget_ms"):
        get_agent("CartPole-v1", budget_ms=-1.0)
    with pytest.raises(ParamError, match="anticipat"):
        get_agent("CartPole-v1", anticipat=1)
    with pytest.raises(ParamError, match="estimate"):
        get_agent("CartPole-v1", estimate="sometimes")
    with pytest.raises(ParamError, match="alpha"):
        get_agent("CartPole-v1", alpha="sometimes")
    with pytest.raises(ParamError, match="leaf"):
        get_agent("FrozenLake-v1", leaf="oracle")


def test_options_left_out_are_the_best_presets():
    """The agent resolves its search, its α and its drift settings through the spec's best preset."""
    for env_id, name in (("FrozenLake-v1", "frozenlake"), ("CartPole-v1", "cartpole")):
        spec = get(name)
        best, agent = spec.preset(), get_agent(env_id)
        assert agent.fixed_alpha == best.drift.alpha and agent.reuse == best.reuse
        assert agent.iteration_cap == best.iteration_cap and agent.search.config.gamma == best.drift.gamma
    lake_agent = get_agent("FrozenLake-v1")
    assert lake_agent.search.leaf == get("frozenlake").preset().drift.leaf
    given = get_agent("FrozenLake-v1", alpha=0.5, reuse=False, leaf="discounted", gamma=0.9)
    assert (given.fixed_alpha, given.reuse, given.search.leaf, given.search.config.gamma) == (0.5, False,
                                                                                              "discounted", 0.9)


def test_rebind_equals_a_fresh_search():
    from agent.search.dp import BellmanSearch
    from agent.search.types import SearchConfig
    from agent.search.uct import UCTSearch

    lake_spec, cart_spec = get("frozenlake"), get("cartpole")
    a, b = (lake_spec.make_params({"map": "4x4", "p": p}) for p in ("0.9", "0.6"))
    cfg = SearchConfig(c=0.1, gamma=0.99)
    search = BellmanSearch(lake_spec.make_model(a), cfg, reuse=True)
    start = search.model.initial(None)
    search.search(start, 0, Budget(iterations=50), seed=1)
    search.rebind(lake_spec.make_model(b))
    fresh = BellmanSearch(lake_spec.make_model(b), cfg, reuse=True)
    np.testing.assert_array_equal(search.search(start, 1, Budget(iterations=50), seed=2).values,
                                  fresh.search(start, 1, Budget(iterations=50), seed=2).values)
    light, heavy = cart_spec.make_params({}), cart_spec.make_params({"masspole": "2.0"})
    uct = UCTSearch(cart_spec.make_model(light), SearchConfig(c=50.0))
    state = uct.model.initial(np.random.default_rng(0))
    uct.rebind(cart_spec.make_model(heavy))
    np.testing.assert_array_equal(uct.search(state, 0, Budget(iterations=30), seed=3).values,
                                  UCTSearch(cart_spec.make_model(heavy), SearchConfig(c=50.0))
                                  .search(state, 0, Budget(iterations=30), seed=3).values)


def test_a_timed_cartpole_decision_stops_at_the_presets_iteration_cap():
    """CartPole's best preset caps a 20 ms decision at 300 iterations; iteration_cap=0 lifts the cap."""
    env = cart("full")
    obs, _ = env.reset(seed=3)
    capped = get_agent("CartPole-v1", budget_ms=50.0)
    capped.get_action(obs, env.get_planning_env())
    assert capped.decisions[-1].iterations == 300
    free = get_agent("CartPole-v1", budget_ms=50.0, iteration_cap=0)
    free.get_action(obs, env.get_planning_env())
    assert free.decisions[-1].iterations > 300
    with pytest.raises(ParamError, match="iteration_cap"):
        get_agent("CartPole-v1", iteration_cap=-1)


FIRST_DECISIONS = """
import sys, warnings
warnings.simplefilter("ignore")
sys.path.insert(0, "tests/e2e")
import numba
from test_nsgym import ENVS
from agent.nsgym import get_agent

def compiled():
    return {id(d): len(d.signatures) for m in list(sys.modules.values()) if m and m.__name__.startswith("agent")
            for d in vars(m).values() if isinstance(d, numba.core.registry.CPUDispatcher)}

for which in ("lake", "cart"):
    for level in ("full", "none"):
        env_id, build = ENVS[which]
        agent = get_agent(env_id, iterations=20, budget_ms=None)
        before = compiled()
        env = build(level)
        obs, _ = env.reset(seed=1)
        for _ in range(3):
            obs, *_ = env.step(agent.get_action(obs, env.get_planning_env()))
        after = compiled()
        grew = [k for k in after if after[k] != before.get(k, 0)]
        print(which, level, "compiled during decisions:", len(grew))
        assert not grew, (which, level)
"""


@pytest.mark.slow
def test_no_decision_compiles_after_get_agent():
    """In a fresh process, ``get_agent`` compiles (or loads) every kernel its decisions call."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", FIRST_DECISIONS], cwd=root, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("compiled during decisions: 0") == 4, out.stdout


def _control(env_id: str, params: dict, level: str = "full"):
    change, delta = LEVELS[level]
    return NSClassicControlWrapper(gym.make(env_id), params, change_notification=change,
                                   delta_change_notification=delta)


@pytest.mark.parametrize("env_id,attr,key", [("Acrobot-v1", "LINK_MASS_2", "link_mass_2"),
                                             ("MountainCar-v0", "force", "force")])
def test_acrobot_and_mountaincar_read_nsgyms_drifting_attribute_and_state(env_id, attr, key):
    """NS-Gym's attribute names (``LINK_MASS_2``, ``force``) read into our params; the planning state is the
    env's own ``state``; a model step from it is the env's step."""
    env = _control(env_id, {attr: IncrementUpdate(ContinuousScheduler(), k=0.0001 if key == "force" else 0.1)})
    env.reset(seed=2)
    for _ in range(3):
        env.step(1)
    planning = env.get_planning_env()
    params = read(env_id, planning)
    assert getattr(params, key) == pytest.approx(getattr(env.unwrapped, attr))
    spec = spec_for(env_id)
    state = spec.nsgym.state(planning, None)
    model = spec.make_model(params)
    nxt, _, _ = model.step(state, 2, None)
    planning.step(2)
    np.testing.assert_allclose(nxt, planning.unwrapped.state, rtol=0, atol=1e-12)


@pytest.mark.slow  # compiles Acrobot's search (seconds)
@pytest.mark.parametrize("level", ["full", "none"])
def test_the_agent_plays_drifting_acrobot(level):
    env = _control("Acrobot-v1", {"LINK_MASS_2": IncrementUpdate(ContinuousScheduler(), k=0.01)}, level)
    agent = get_agent("Acrobot-v1", iterations=30, budget_ms=None)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action = agent.get_action(obs, env.get_planning_env())
        assert action in (0, 1, 2)
        obs, *_ = env.step(int(action))


@pytest.mark.parametrize("level", ["full", "none"])
def test_freeze_after_holds_the_believed_params(level):
    """The competition's resilience criterion: from step ``freeze_after`` on the agent plans on what it believed
    then, while the world keeps drifting; a new episode believes afresh."""
    agent = get_agent("CartPole-v1", iterations=10, budget_ms=None, freeze_after=3, anticipate=0.0)
    env = cart(level)
    for episode in range(2):
        obs, _ = env.reset(seed=episode)
        planned = []
        for _ in range(8):
            obs, _, term, trunc, _ = env.step(agent.get_action(obs, env.get_planning_env()))
            planned.append(agent.search.model.params)
            if term or trunc:
                break
        assert len(set(planned[3:])) == 1 and len(planned) == 8
        if level == "full":
            assert planned[2] != planned[1]  # before the freeze the plan followed the heavier pole
            assert planned[3].masspole == pytest.approx(0.1 + 0.1 * 3)
    with pytest.raises(ParamError, match="freeze_after"):
        get_agent("CartPole-v1", freeze_after=-1)


@pytest.mark.parametrize("env_id,key,rate", [("Pendulum-v1", "m", 0.01), ("MountainCarContinuous-v0", "power", -1e-6)])
def test_box_control_envs_read_nsgyms_drifting_attribute_and_state(env_id, key, rate):
    """Pendulum's and MountainCarContinuous's attributes read into our params, the planning state is the env's own
    ``state``, and a model step from it under a float action is the planning env's step."""
    env = _control(env_id, {key: IncrementUpdate(ContinuousScheduler(), k=rate)})
    env.reset(seed=2)
    for _ in range(3):
        env.step(np.array([0.5], dtype=np.float32))
    planning = env.get_planning_env()
    params = read(env_id, planning)
    assert getattr(params, key) == pytest.approx(getattr(env.unwrapped, key))
    spec = spec_for(env_id)
    model = spec.make_model(params)
    nxt, _, _ = model.step(spec.nsgym.state(planning, None), np.array([-0.7]))
    planning.step(np.array([-0.7], dtype=np.float32))
    np.testing.assert_allclose(nxt, planning.unwrapped.state, rtol=0, atol=1e-6)  # gymnasium's float32 terms


def test_the_ants_planning_state_steps_as_nsgyms_env():
    """NS-Gym's MuJoCo wrapper: the torso mass it moved is read; the model steps from the planning env's state as
    the planning env does, bit for bit."""
    from ns_gym.wrappers import MujocoWrapper

    env = MujocoWrapper(gym.make("Ant-v5"), {"torso_mass": IncrementUpdate(ContinuousScheduler(), k=0.05)},
                        change_notification=True, delta_change_notification=True)
    env.reset(seed=1)
    for _ in range(3):
        env.step(np.full(8, 0.3, dtype=np.float32))
    planning = env.get_planning_env()
    params = read("Ant-v5", planning)
    assert params.torso_mass == pytest.approx(float(env.unwrapped.model.body_mass[1]))
    spec = spec_for("Ant-v5")
    model = spec.make_model(params)
    action = np.linspace(-0.9, 0.9, 8, dtype=np.float32)
    nxt, reward, _ = model.step(spec.nsgym.state(planning, None), action)
    _, nsgym_reward, *_ = planning.step(action)
    assert reward == float(getattr(nsgym_reward, "reward", nsgym_reward))
    np.testing.assert_array_equal(nxt, spec.nsgym.state(planning, None))


@pytest.mark.slow  # compiles the box searches (seconds)
@pytest.mark.parametrize("env_id,key,rate", [("Pendulum-v1", "m", 0.01), ("MountainCarContinuous-v0", "power", -1e-6)])
@pytest.mark.parametrize("level", ["full", "none"])
def test_the_agent_plays_drifting_box_envs_with_actions_in_the_space(env_id, key, rate, level):
    env = _control(env_id, {key: IncrementUpdate(ContinuousScheduler(), k=rate)}, level)
    agent = get_agent(env_id, iterations=10, budget_ms=None)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action = agent.get_action(obs, env.get_planning_env())
        assert action.dtype == np.float32 and env.action_space.contains(action)
        obs, *_ = env.step(action)
