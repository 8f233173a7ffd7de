"""
# MUTAPP: multi-UAV target assignment and path planning

```python
from stapp_sb3 import mutapp_v0
env = mutapp_v0.parallel_env(n_uavs=3, n_threats=2, sigma=0.1)
```

|                    |                                                        |
|--------------------|--------------------------------------------------------|
| Actions            | Continuous, `Box(-1, 1, (2,), float32)`                |
| Parallel API       | Yes (AEC through `mutapp_v0.env`)                      |
| Agents             | `agents = ["uav_0", ..., "uav_{n_uavs-1}"]`            |
| Observation shape  | `(4 + 2 n_targets + 2 (n_uavs - 1) + 2 n_threats,)`    |
| Observation values | `(-inf, inf)`, float32                                 |

## Description
The task of Qie et al., "Joint Optimization of Multi-UAV Target Assignment and Path Planning Based on Multi-Agent
Reinforcement Learning" (IEEE Access 2019), as the task definition below this card in `docs/environment.md` (spec
v1) states it. `n_uavs` UAVs (radius 0.05) must cover `n_targets` targets (radius 0.10), one UAV per target, with the
shortest total flight, while avoiding each other and `n_threats` threat areas (radius 0.15). The UAVs decide from
locations only.

## Action Space
UAV i's action `a_i` is a velocity command (paper eq. 6): `v_i = max_speed * a_i`, scaled down so that
`|v_i| <= max_speed` (the norm cap alone bounds the speed, so no component-wise clipping happens), then
`p_i += v_i * dt + noise`, noise ~ N(0, action_noise^2) per axis drawn from the env's `np_random`.
Actions of the wrong shape, a missing agent or a non-finite number raise `ValueError` naming the agent.

## Observation Space
`[own velocity (2), own position (2), target positions relative to i (2 n_targets),
other UAVs relative to i (2 (n_uavs - 1)), threat centres relative to i (2 n_threats)]`; entities in index order,
other UAVs skipping i. The velocity is the last commanded (capped) velocity, zero after `reset`.
`env.observation_layout` (`stapp_sb3.envs.layout.ObservationLayout`) says where each part lies.

## Rewards
Per UAV, on the positions after the step's move (paper Algorithms 1-3):
- `r1 = -sum_j min_i d(U_i, T_j)` (shared),
- `r2_i = -sum_{j != i} max(0, 0.05 + 0.05 + sigma - d(U_i, U_j))`,
- `r3_i = -sum_k max(0, 0.05 + 0.15 + sigma - d(U_i, D_k))`.
UAV i's reward is `r1 + r2_i + r3_i`.

## Starting State
A new random layout every episode from the env's seeded `np_random`, by rejection sampling in this order: threats in
`[-0.8, 0.8]^2` (>= 0.35 apart), targets in `[-0.9, 0.9]^2` (>= 0.30 from threats, >= 0.20 apart), UAVs in
`[-1, 1]^2` (>= 0.25 from threats, >= 0.20 apart, >= 0.15 from targets); then each target's heading, uniform, at
`target_speed`. `reset(options={"scenario": entry})` takes an explicit layout instead: one entry of a
`stapp-scenarios/1` file (a dict) or a `Layout`.
Moving targets reflect off the border of `[-1, 1]^2`: a velocity component is turned inwards once the target is past
the border on that axis. Threats are static.

## Episode End
- Termination (all agents) when every target is covered by a *distinct* UAV (UAV centre within the target radius).
- Truncation after `max_steps` steps otherwise, with `infos[a]["TimeLimit.truncated"] = True`.
Collisions are counted, never episode-ending. After the last step `env.agents` is empty.

## Infos
Every `infos[a]` of `step` holds: `r1`, `r2`, `r3` (UAV a's reward terms), `uav_collisions` and `threat_collisions`
(UAV a's real collisions this step), `path_length` (UAV a's distance flown this episode), and the step's
`agent_agent_collisions` (unordered pairs), `agent_threat_collisions`, `covered_by` (per target, the covering UAV
or -1; one-to-one when the task is complete), `task_complete` and `TimeLimit.truncated`.
`reset` infos hold `scenario_id`.

## Arguments
`n_uavs=3, n_targets=None (= n_uavs), n_threats=2, sigma=0.1, max_steps=50, target_speed=0.0, max_speed=1.0,
dt=0.1, action_noise=0.0, render_mode=None, uav_radius=0.05, target_radius=0.10, threat_radius=0.15`.
Invalid values raise `ValueError` naming the argument, among them more
UAVs or threats than the area `[-1, 1]^2` holds (`stapp_sb3.envs.scenario.check_entity_counts`); counts too crowded
for random spawning fail at `reset` with a message.

## Version History
- v0: first release (spec v1).
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import EzPickle, seeding
from pettingzoo import ParallelEnv

from stapp_sb3.envs.core import (
    TARGET_RADIUS,
    THREAT_RADIUS,
    UAV_RADIUS,
    StepRules,
    StepTerms,
    cap_speed,
    move_targets,
)
from stapp_sb3.envs.layout import ObservationLayout
from stapp_sb3.envs.scenario import Layout, ScenarioError, check_entity_counts, parse_layout, random_layout

# Arguments of earlier versions, with the one value each may still carry: the value the env now always has.
# A recorded env config (a model's zip, a manifest entry, a run's config) holding one at that value still loads.
RETIRED_ARGUMENTS = {
    "reward_mode": ("mixed", "every UAV paid all UAVs' penalties ('global') did not collide less"),
    "uav_penalty_weight": (1.0, "it changed the paper's reward; the critics' UAV-UAV head, reward_term_head, keeps it"),
}


def current_arguments(recorded: Mapping[str, Any], source: str) -> dict[str, Any]:
    """``recorded`` env arguments less the retired ones (``RETIRED_ARGUMENTS``) at the value the env now always
    has; a retired argument at another value is a ValueError naming ``source``, as it would fly another env."""
    arguments = dict(recorded)
    for name, (value, finding) in RETIRED_ARGUMENTS.items():
        if name in arguments and arguments.pop(name) != value:
            raise ValueError(
                f"{source}: env argument {name!r} was retired ({finding}); only {value!r}, what the env now always"
                f" does, is accepted, got {recorded[name]!r}"
            )
    return arguments


def _check_count(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_number(name: str, value: Any, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if value < 0 or (positive and value == 0):
        raise ValueError(f"{name}: expected a {'positive' if positive else 'non-negative'} number, got {value!r}")
    return float(value)


class raw_env(ParallelEnv, EzPickle):
    """The MUTAPP parallel environment; see the module docstring for the card."""

    metadata: dict[str, Any] = {
        "name": "mutapp_v0",
        "render_modes": ["rgb_array"],
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        n_uavs: int = 3,
        n_targets: int | None = None,
        n_threats: int = 2,
        sigma: float = 0.1,
        max_steps: int = 50,
        target_speed: float = 0.0,
        max_speed: float = 1.0,
        dt: float = 0.1,
        action_noise: float = 0.0,
        render_mode: str | None = None,
        uav_radius: float = UAV_RADIUS,
        target_radius: float = TARGET_RADIUS,
        threat_radius: float = THREAT_RADIUS,
    ) -> None:
        EzPickle.__init__(
            self,
            n_uavs=n_uavs,
            n_targets=n_targets,
            n_threats=n_threats,
            sigma=sigma,
            max_steps=max_steps,
            target_speed=target_speed,
            max_speed=max_speed,
            dt=dt,
            action_noise=action_noise,
            render_mode=render_mode,
            uav_radius=uav_radius,
            target_radius=target_radius,
            threat_radius=threat_radius,
        )
        self.n_uavs = _check_count("n_uavs", n_uavs, 1)
        self.n_targets = self.n_uavs if n_targets is None else _check_count("n_targets", n_targets, 1)
        if self.n_targets > self.n_uavs:
            raise ValueError(f"n_targets: {self.n_targets} targets need at least as many UAVs, got n_uavs={n_uavs}")
        self.n_threats = _check_count("n_threats", n_threats, 0)
        self.sigma = _check_number("sigma", sigma)
        self.max_steps = _check_count("max_steps", max_steps, 1)
        self.target_speed = _check_number("target_speed", target_speed)
        self.max_speed = _check_number("max_speed", max_speed, positive=True)
        self.dt = _check_number("dt", dt, positive=True)
        self.action_noise = _check_number("action_noise", action_noise)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            modes = self.metadata["render_modes"]
            raise ValueError(f"render_mode: expected None or one of {modes}, got {render_mode!r}")
        self.render_mode = render_mode
        self.sizes = {
            "agent": _check_number("uav_radius", uav_radius, positive=True),
            "target": _check_number("target_radius", target_radius, positive=True),
            "threat": _check_number("threat_radius", threat_radius, positive=True),
        }
        check_entity_counts(self.n_uavs, self.n_threats, self.sizes)

        self.possible_agents = [f"uav_{i}" for i in range(self.n_uavs)]
        self.agents: list[str] = []
        self.observation_layout = layout = ObservationLayout(self.n_uavs, self.n_targets, self.n_threats)
        self.observation_spaces = {
            agent: spaces.Box(-np.inf, np.inf, shape=(layout.obs_dim,), dtype=np.float32)
            for agent in self.possible_agents
        }
        self.action_spaces = {
            agent: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for agent in self.possible_agents
        }
        n_entities = self.n_targets + self.n_uavs + self.n_threats
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(2 * n_entities + 2 * self.n_uavs,), dtype=np.float32)
        radii = (self.sizes["agent"], self.sizes["target"], self.sizes["threat"])
        self._rules = StepRules(self.n_uavs, self.n_targets, self.n_threats, self.sigma, *radii)
        self._uav_slice = slice(self.n_targets, self.n_targets + self.n_uavs)
        self._threat_slice = slice(self.n_targets + self.n_uavs, n_entities)

        # The whole state is one flat float64 array: the entities ([targets, UAVs, threats], x and y each), the
        # UAV velocities, then a 0. Observation row i is _state[_minuend[i]] - _state[_subtrahend[i]]: UAV i's
        # velocity and position minus the 0, then every other entity minus UAV i's position. One gather.
        self._state = np.zeros(2 * n_entities + 2 * self.n_uavs + 1)
        self._entities = self._state[: 2 * n_entities].reshape(n_entities, 2)
        self._uavs = self._entities[self._uav_slice]
        self._velocities = self._state[2 * n_entities : -1].reshape(self.n_uavs, 2)
        self._minuend, self._subtrahend = self._observation_gather(len(self._state) - 1)
        # Where the x and the y of each offset lie in the flattened observation, as two (n_uavs, n_entities - 1)
        # planes: np.hypot of two contiguous planes is twice as fast as of two strided column views.
        relative = np.arange(layout.relative.start, layout.relative.stop, 2)
        offsets = relative + layout.obs_dim * np.arange(self.n_uavs)[:, None]
        self._offset_planes = np.stack([offsets, offsets + 1])

        self.np_random, self.np_random_seed = seeding.np_random(None)
        self._target_velocities = np.zeros((self.n_targets, 2))
        self._targets_move = False
        self._path_length = np.zeros(self.n_uavs)
        self._steps = 0
        self._layout: Layout | None = None
        self._trail: list[np.ndarray] = []
        self._last_terms: Any = None
        self._figure: Any = None

    def _observation_gather(self, zero: int) -> tuple[np.ndarray, np.ndarray]:
        """The state indices (n_uavs, obs_dim) whose difference is the observations, filled part by part of the
        observation layout; ``zero``: the index of the state's 0."""
        layout, n_entities = self.observation_layout, len(self._entities)
        xy = 2 * np.arange(n_entities)[:, None] + np.arange(2)  # (n_entities, 2): each entity's x and y in the state
        targets, uavs, threats = xy[: self.n_targets], xy[self._uav_slice], xy[self._threat_slice]
        velocities = 2 * n_entities + 2 * np.arange(self.n_uavs)[:, None] + np.arange(2)
        minuend = np.empty((self.n_uavs, layout.obs_dim), dtype=np.intp)
        subtrahend = np.empty_like(minuend)
        for i in range(self.n_uavs):
            minuend[i, layout.velocity] = velocities[i]
            minuend[i, layout.position] = uavs[i]
            minuend[i, layout.targets] = targets.ravel()
            minuend[i, layout.other_uavs] = np.delete(uavs, i, axis=0).ravel()
            minuend[i, layout.threats] = threats.ravel()
            subtrahend[i, layout.own] = zero
            subtrahend[i, layout.relative] = np.tile(uavs[i], n_entities - 1)
        return minuend, subtrahend

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[agent]

    # Positions are views of the state array: the public properties hand out copies.
    @property
    def uav_positions(self) -> np.ndarray:
        return self._uavs.copy()

    @property
    def target_positions(self) -> np.ndarray:
        return self._entities[: self.n_targets].copy()

    @property
    def threat_positions(self) -> np.ndarray:
        return self._entities[self._threat_slice].copy()

    @property
    def target_velocities(self) -> np.ndarray:
        return self._target_velocities.copy()

    @property
    def config(self) -> dict[str, Any]:
        """The constructor's keyword arguments (what ``raw_env(**env.config)`` rebuilds)."""
        return dict(self._ezpickle_kwargs)

    @property
    def layout(self) -> Layout | None:
        """The layout the current episode started from."""
        return self._layout

    @property
    def steps(self) -> int:
        return self._steps

    def state(self) -> np.ndarray:
        """Global state: all entity positions ([targets, UAVs, threats]) then the UAV velocities, float32."""
        return self._state[:-1].astype(np.float32)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        if seed is not None:
            self.np_random, self.np_random_seed = seeding.np_random(seed)
        options = options or {}
        if options.get("scenario") is not None:
            layout = self._check_layout(parse_layout(options["scenario"], "options['scenario']", self.sizes))
        else:
            layout = random_layout(
                self.np_random, self.n_uavs, self.n_targets, self.n_threats, self.target_speed, self.sizes
            )
        self._layout = layout
        self._entities[: self.n_targets] = layout.targets
        self._uavs[:] = layout.agents
        self._entities[self._threat_slice] = layout.threats
        self._velocities[:] = 0.0
        self._target_velocities = np.array(layout.target_velocities, dtype=np.float64)
        # Reflection only flips signs, so targets that move at the start move all episode.
        self._targets_move = bool(self._target_velocities.any())
        self._path_length = np.zeros(self.n_uavs)
        self._steps = 0
        self._last_terms = None
        self.agents = self.possible_agents[:]
        if self.render_mode is not None:
            self._trail = [self._uavs.copy()]
        observations, _ = self._observe()
        infos = {agent: {"scenario_id": layout.id} for agent in self.agents}
        return dict(zip(self.agents, observations)), infos

    def _check_layout(self, layout: Layout) -> Layout:
        counts = {"agents": self.n_uavs, "targets": self.n_targets, "threats": self.n_threats}
        for name, expected in counts.items():
            got = len(getattr(layout, name))
            if got != expected:
                raise ScenarioError(f"options['scenario'].{name}: {got} entries, but this env has {expected}")
        if layout.sizes != self.sizes:
            raise ScenarioError(f"options['scenario'] sizes {layout.sizes} differ from this env's {self.sizes}")
        return layout

    def _observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Observations (n_uavs, obs_dim), a new array each call, and the distances StepRules takes."""
        frame = self._state[self._minuend] - self._state[self._subtrahend]  # (n_uavs, obs_dim) float64
        # The relative columns are the offsets to [targets, other UAVs, threats]: (n_uavs, n_entities - 1) distances.
        dx, dy = frame.ravel()[self._offset_planes]
        return frame.astype(np.float32), np.hypot(dx, dy)

    def _action_array(self, actions: dict[str, Any]) -> np.ndarray:
        """The agents' actions as one (n_agents, 2) float64 array, checked all at once."""
        if not isinstance(actions, dict):
            raise ValueError(f"actions: expected a dict of agent name -> action, got {type(actions).__name__}")
        if len(actions) > len(self.agents):
            unknown = [agent for agent in actions if agent not in self.agents]
            raise ValueError(f"actions: unknown agent {unknown[0]!r} (the env's agents: {', '.join(self.agents)})")
        try:
            stacked = np.array([actions[agent] for agent in self.agents], dtype=np.float64)
        except KeyError as missing:
            raise ValueError(f"actions: no action for agent {missing.args[0]!r}") from None
        except (ValueError, TypeError):
            raise ValueError(self._action_problem(actions)) from None
        # One sum is finite when every action is (it can also overflow: then look closer).
        if stacked.shape != (len(self.agents), 2) or (
            not math.isfinite(np.add.reduce(stacked, axis=None)) and not np.isfinite(stacked).all()
        ):
            raise ValueError(self._action_problem(actions))
        return stacked

    def _action_problem(self, actions: dict[str, Any]) -> str:
        """What is wrong with the first bad action, naming its agent (only called once an action is known bad)."""
        for agent in self.agents:
            try:
                action = np.asarray(actions[agent], dtype=np.float64)
            except (ValueError, TypeError) as error:
                return f"actions[{agent!r}]: expected an array of shape (2,) ({error})"
            if action.shape != (2,):
                return f"actions[{agent!r}]: expected shape (2,), got {action.shape}"
            if not np.isfinite(action).all():
                return f"actions[{agent!r}]: non-finite value"
        return "actions: expected one array of shape (2,) per agent"

    def _move(self, actions: dict[str, Any]) -> None:
        """Paper eq. 6 for the UAVs, constant velocity with reflection for the targets."""
        velocities = cap_speed(self._action_array(actions), self.max_speed, out=self._velocities)
        displacement = velocities * self.dt
        if self.action_noise > 0:
            displacement += self.np_random.normal(0.0, self.action_noise, size=displacement.shape)
        self._uavs += displacement
        self._path_length += np.hypot(displacement[:, 0], displacement[:, 1])
        if self._targets_move:
            targets, self._target_velocities = move_targets(
                self._entities[: self.n_targets], self._target_velocities, self.dt
            )
            self._entities[: self.n_targets] = targets
        self._steps += 1
        if self.render_mode is not None:
            self._trail.append(self._uavs.copy())

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        self._move(actions)
        observations, distances = self._observe()
        terms = self._rules.terms(distances)
        self._last_terms = terms
        rewards = [terms.r1 + (r2 + r3) for r2, r3 in zip(terms.r2, terms.r3)]
        truncated = not terms.task_complete and self._steps >= self.max_steps
        agents = self.agents
        step_result = (
            dict(zip(agents, observations)),
            dict(zip(agents, rewards)),
            dict.fromkeys(agents, terms.task_complete),
            dict.fromkeys(agents, truncated),
            self._step_infos(terms, truncated),
        )
        if terms.task_complete or truncated:
            self.agents = []
        return step_result

    def _step_infos(self, terms: StepTerms, truncated: bool) -> dict[str, dict[str, Any]]:
        r1, n_aa, n_ad, covered_by, complete = (
            terms.r1,
            terms.agent_agent_collisions,
            terms.agent_threat_collisions,
            terms.covered_by,
            terms.task_complete,
        )
        per_uav = zip(
            self.agents,
            terms.r2,
            terms.r3,
            terms.uav_collisions,
            terms.threat_collisions,
            self._path_length.tolist(),
        )
        # One dict display per agent: cheaper than merging a dict of the shared keys into each.
        return {
            agent: {
                "r1": r1,
                "r2": r2,
                "r3": r3,
                "uav_collisions": n_uu,
                "threat_collisions": n_ud,
                "path_length": flown,
                "agent_agent_collisions": n_aa,
                "agent_threat_collisions": n_ad,
                "covered_by": covered_by,
                "task_complete": complete,
                "TimeLimit.truncated": truncated,
            }
            for agent, r2, r3, n_uu, n_ud, flown in per_uav
        }

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        from stapp_sb3.envs.rendering import render_frame

        self._figure, frame = render_frame(self, self._figure)
        return frame

    def close(self) -> None:
        if self._figure is not None:
            from stapp_sb3.envs.rendering import close_figure

            close_figure(self._figure)
            self._figure = None


# The constructor's defaults, the one statement of the env's defaults (what evaluation and recording fly when
# nothing else is given); TrainConfig's env options agree with them (tests/test_defaults.py).
DEFAULTS = {
    name: parameter.default
    for name, parameter in inspect.signature(raw_env.__init__).parameters.items()
    if parameter.default is not inspect.Parameter.empty
}
