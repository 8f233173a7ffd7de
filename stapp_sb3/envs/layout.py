"""MUTAPP's observation layout, owned by the env (``raw_env.observation_layout``) and read by everything that takes
an observation apart: the encodings, the classical planner, the safety filter, the entity policy's MUTAPP layout.

UAV i's observation (``docs/environment.md``) is

    [own velocity (2), own position (2), targets relative to i (2 n_targets),
     other UAVs relative to i (2 (n_uavs - 1)), threat centres relative to i (2 n_threats)]

with entities in index order, other UAVs skipping i. Light on purpose: no PettingZoo, no torch.
"""

from __future__ import annotations

import dataclasses

import numpy as np

XY = 2  # columns of one vector: x, y


@dataclasses.dataclass(frozen=True)
class ObservationLayout:
    """Where each part of one UAV's observation lies; the ``*_of`` helpers read a part of rows of observations
    ``(..., obs_dim)`` as ``(..., count, 2)`` views.

    :param n_uavs: number of UAVs (>= 1)
    :param n_targets: number of targets (>= 1)
    :param n_threats: number of threat areas (>= 0)
    """

    n_uavs: int
    n_targets: int
    n_threats: int

    def __post_init__(self) -> None:
        for name, minimum in (("n_uavs", 1), ("n_targets", 1), ("n_threats", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
                raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
            object.__setattr__(self, name, int(value))

    @classmethod
    def with_threats_from(cls, obs_dim: int, n_uavs: int, n_targets: int) -> ObservationLayout:
        """The layout of ``n_uavs`` UAVs and ``n_targets`` targets whose threats fill the rest of ``obs_dim``."""
        rest = obs_dim - cls(n_uavs, n_targets, 0).obs_dim
        if rest < 0 or rest % XY:
            raise ValueError(
                f"obs_dim: an observation of size {obs_dim} is not MUTAPP's for {n_uavs} UAVs and {n_targets} targets"
            )
        return cls(n_uavs, n_targets, rest // XY)

    @property
    def obs_dim(self) -> int:
        return self.threats.stop

    @property
    def velocity(self) -> slice:
        return slice(0, XY)

    @property
    def position(self) -> slice:
        return slice(XY, 2 * XY)

    @property
    def own(self) -> slice:
        """Own velocity, then own position: the columns that are not relative to the UAV."""
        return slice(0, 2 * XY)

    @property
    def targets(self) -> slice:
        return slice(2 * XY, 2 * XY + XY * self.n_targets)

    @property
    def other_uavs(self) -> slice:
        return slice(self.targets.stop, self.targets.stop + XY * (self.n_uavs - 1))

    @property
    def threats(self) -> slice:
        return slice(self.other_uavs.stop, self.other_uavs.stop + XY * self.n_threats)

    @property
    def relative(self) -> slice:
        """Every entity relative to the UAV: targets, other UAVs, threats."""
        return slice(self.targets.start, self.threats.stop)

    @property
    def obstacles(self) -> slice:
        """What a UAV must keep clear of: other UAVs, then threats."""
        return slice(self.other_uavs.start, self.threats.stop)

    def targets_of(self, observations: np.ndarray) -> np.ndarray:
        """(..., obs_dim) -> (..., n_targets, 2)"""
        return _vectors(observations, self.targets)

    def other_uavs_of(self, observations: np.ndarray) -> np.ndarray:
        """(..., obs_dim) -> (..., n_uavs - 1, 2)"""
        return _vectors(observations, self.other_uavs)

    def threats_of(self, observations: np.ndarray) -> np.ndarray:
        """(..., obs_dim) -> (..., n_threats, 2)"""
        return _vectors(observations, self.threats)

    def obstacles_of(self, observations: np.ndarray) -> np.ndarray:
        """(..., obs_dim) -> (..., n_uavs - 1 + n_threats, 2): other UAVs, then threats."""
        return _vectors(observations, self.obstacles)


def _vectors(observations: np.ndarray, columns: slice) -> np.ndarray:
    part: np.ndarray = observations[..., columns]
    return part.reshape(*part.shape[:-1], (columns.stop - columns.start) // XY, XY)
