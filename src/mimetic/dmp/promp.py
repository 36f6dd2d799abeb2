"""Probabilistic Movement Primitives (Paraschos, Daniel, Peters & Neumann 2013,
"Probabilistic Movement Primitives", NeurIPS).

A ProMP is a Gaussian distribution over trajectories, learned from several demonstrations of
one movement. Symbols and their names here (``D`` dimensions, ``N`` basis functions per
dimension, ``z`` the phase)::

    z_t = (t - t_0) / T                            phase, 0 -> 1 over the duration T
    b_i(z) = exp(-(z - c_i)^2 / (2 h))             Gaussian basis, c_i evenly spaced on
    phi_i(z) = b_i(z) / sum_j b_j(z)               [-2 sqrt(h), 1 + 2 sqrt(h)], normalised
    y_t = Psi_t^T w + eps_y,  eps_y ~ N(0, Sigma_y)   Psi_t = I_D (x) phi(z_t): (D N, D)
    p(w) = N(mu_w, Sigma_w)                        the distribution over weights
    p(y_t) = N(Psi_t^T mu_w, Psi_t^T Sigma_w Psi_t + Sigma_y)

    w -> weights of one demonstration ((D N,), dimension-major: w[d N + i]),
    mu_w -> mean, Sigma_w -> covariance, h -> width, Sigma_y -> observation_noise * I.

Learning: each demonstration's ``w`` by ridge regression on its own phase grid, then the mean
and covariance of the ``w`` (the maximum-likelihood estimate of Paraschos et al.), with
``regularization * I`` added to ``Sigma_w`` so that fewer demonstrations than weights (7 LASA
demonstrations, 2 N weights) still give a proper distribution.

Conditioning on a via-point ``y*`` at phase ``z`` with noise ``Sigma*`` (a Gaussian
observation, Paraschos et al. Sec. 2.2) is the Kalman update::

    L = Sigma_w Psi_z (Sigma* + Psi_z^T Sigma_w Psi_z)^{-1}
    mu_w'    = mu_w + L (y* - Psi_z^T mu_w)
    Sigma_w' = Sigma_w - L Psi_z^T Sigma_w

A new goal is a via-point at ``z = 1``; a new start one at ``z = 0``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mimetic.dmp.discrete import check_demonstration, check_finite


@dataclass(frozen=True)
class ProMPConfig:
    """Settings of a ProMP."""

    num_basis: int = 20
    """Gaussian basis functions N per dimension."""
    width: float | None = None
    """Basis width h (phase units squared); None: the squared spacing of the centres."""
    regularization: float = 1e-6
    """Ridge penalty of each demonstration's weight regression, and the floor added to
    Sigma_w (relative to the mean variance of the weights)."""
    observation_noise: float = 1e-8
    """Sigma_y = observation_noise * I (trajectory units squared)."""

    def __post_init__(self) -> None:
        if self.num_basis < 2:
            raise ValueError(f"num_basis: expected >= 2, got {self.num_basis}")
        if self.width is not None and not self.width > 0:
            raise ValueError(f"width: expected > 0 or None, got {self.width}")
        if self.regularization < 0 or self.observation_noise < 0:
            raise ValueError("regularization and observation_noise: expected >= 0, got "
                             f"{self.regularization}, {self.observation_noise}")


def promp_centres(config: ProMPConfig) -> tuple[np.ndarray, float]:
    """``(N,)`` centres ``c_i`` and the width ``h``: centres evenly spaced so that the bases
    cover ``[0, 1]`` with the same support at both ends."""
    spacing = 1.0 / (config.num_basis - 3) if config.num_basis > 3 else 1.0
    width = config.width if config.width is not None else spacing**2
    margin = 2.0 * np.sqrt(width)
    return np.linspace(-margin, 1.0 + margin, config.num_basis), float(width)


def promp_features(phase: np.ndarray, config: ProMPConfig) -> np.ndarray:
    """``(T, N)`` normalised basis ``phi_i(z_t)`` at phases ``z``."""
    centres, width = promp_centres(config)
    z = np.asarray(phase, dtype=np.float64)[:, None]
    basis = np.exp(-((z - centres) ** 2) / (2.0 * width))
    return basis / basis.sum(axis=1, keepdims=True)


def _psi(features: np.ndarray, dims: int) -> np.ndarray:
    """``(T, D, D N)`` ``Psi_t^T``: row ``d`` holds ``phi(z_t)`` in block ``d``."""
    steps, basis = features.shape
    out = np.zeros((steps, dims, dims * basis))
    for d in range(dims):
        out[:, d, d * basis:(d + 1) * basis] = features
    return out


@dataclass(frozen=True, eq=False)
class ProMP:
    """A learned ProMP: ``p(w) = N(mean, covariance)`` over ``D N`` weights.

    Attributes:
        mean: (D N,) mu_w; covariance: (D N, D N) Sigma_w; dims: D.
        duration: the demonstrations' mean duration T (seconds).
        config: its settings.
        demonstrations: how many demonstrations it was learned from (0 when built by hand).
    """

    mean: np.ndarray
    covariance: np.ndarray
    dims: int
    duration: float
    config: ProMPConfig = field(default_factory=ProMPConfig)
    demonstrations: int = 0

    def __post_init__(self) -> None:
        size = self.dims * self.config.num_basis
        mean = check_finite("mean", self.mean).copy()
        covariance = check_finite("covariance", self.covariance).copy()
        if mean.shape != (size,):
            raise ValueError(f"mean: expected shape ({size},) for {self.dims} dimensions x "
                             f"{self.config.num_basis} basis functions, got {mean.shape}")
        if covariance.shape != (size, size):
            raise ValueError(f"covariance: expected shape ({size}, {size}), got "
                             f"{covariance.shape}")
        if not np.allclose(covariance, covariance.T, atol=1e-9 * max(1.0, np.abs(
                covariance).max())):
            raise ValueError("covariance: expected a symmetric matrix")
        if not self.duration > 0:
            raise ValueError(f"duration: expected > 0, got {self.duration}")
        for array in (mean, covariance):
            array.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "covariance", covariance)
        object.__setattr__(self, "duration", float(self.duration))

    # ------------------------------------------------------------------ distributions
    def distribution(self, num_steps: int = 100) -> tuple[np.ndarray, np.ndarray]:
        """Mean ``(T, D)`` and covariance ``(T, D, D)`` of ``y_t`` on ``num_steps`` phases
        from 0 to 1 (observation noise included)."""
        psi = _psi(promp_features(np.linspace(0.0, 1.0, num_steps), self.config), self.dims)
        mean = psi @ self.mean
        covariance = psi @ self.covariance @ psi.transpose(0, 2, 1)
        covariance += self.config.observation_noise * np.eye(self.dims)
        return mean, covariance

    def mean_trajectory(self, num_steps: int = 100) -> np.ndarray:
        """``(T, D)`` the mean path ``Psi_t^T mu_w``."""
        return self.distribution(num_steps)[0]

    def sample(self, count: int, seed: int | np.random.Generator = 0,
               num_steps: int = 100) -> np.ndarray:
        """``(count, T, D)`` paths ``Psi_t^T w`` for ``w ~ p(w)`` (no observation noise)."""
        if count < 1:
            raise ValueError(f"count: expected >= 1, got {count}")
        generator = np.random.default_rng(seed)
        weights = generator.multivariate_normal(self.mean, self.covariance, size=count,
                                                method="eigh")
        psi = _psi(promp_features(np.linspace(0.0, 1.0, num_steps), self.config), self.dims)
        return np.einsum("tdk,nk->ntd", psi, weights)

    def times(self, num_steps: int = 100) -> np.ndarray:
        """``(T,)`` the time stamps of :meth:`distribution`'s phases."""
        return np.linspace(0.0, self.duration, num_steps)

    # ------------------------------------------------------------------- conditioning
    def condition(self, phase: float | Sequence[float], value: np.ndarray,
                  noise: float | np.ndarray = 1e-6) -> ProMP:
        """The ProMP conditioned on passing through ``value`` (``(D,)``, or ``(K, D)`` for
        ``K`` via-points) at ``phase`` (``z`` in [0, 1], one per via-point), with Gaussian
        observation noise ``noise`` (a variance, scalar or ``(D, D)``)."""
        phases = np.atleast_1d(check_finite("phase", phase))
        values = np.atleast_2d(check_finite("value", value))
        if values.shape != (phases.size, self.dims):
            raise ValueError(f"value: expected shape ({self.dims},) or ({phases.size}, "
                             f"{self.dims}) for {phases.size} via-point(s), got "
                             f"{np.shape(value)}")
        if np.any((phases < 0) | (phases > 1)):
            raise ValueError(f"phase: expected values in [0, 1] (0 = start, 1 = end), got "
                             f"{phases.tolist()}")
        noise_matrix = check_finite("noise", noise) * np.eye(self.dims) if np.ndim(noise) == 0 \
            else check_finite("noise", noise)
        if noise_matrix.shape != (self.dims, self.dims):
            raise ValueError(f"noise: expected a variance or a ({self.dims}, {self.dims}) "
                             f"matrix, got shape {noise_matrix.shape}")
        mean, covariance = self.mean.copy(), self.covariance.copy()
        psi = _psi(promp_features(phases, self.config), self.dims)  # (K, D, D N)
        for row, target in zip(psi, values, strict=True):
            innovation = noise_matrix + row @ covariance @ row.T
            gain = np.linalg.solve(innovation, row @ covariance).T  # Sigma_w Psi (..)^-1
            mean = mean + gain @ (target - row @ mean)
            covariance = covariance - gain @ row @ covariance
            covariance = 0.5 * (covariance + covariance.T)
        return ProMP(mean=mean, covariance=covariance, dims=self.dims, duration=self.duration,
                     config=self.config, demonstrations=self.demonstrations)

    def condition_goal(self, goal: np.ndarray, noise: float = 1e-6) -> ProMP:
        """The ProMP through ``goal`` at the end (``z = 1``)."""
        return self.condition(1.0, goal, noise)

    def condition_start(self, start: np.ndarray, noise: float = 1e-6) -> ProMP:
        """The ProMP through ``start`` at the beginning (``z = 0``)."""
        return self.condition(0.0, start, noise)


def demonstration_weights(positions: np.ndarray, times: np.ndarray,
                          config: ProMPConfig) -> np.ndarray:
    """``(D N,)`` ridge-regressed weights of one ``(T, D)`` demonstration at ``(T,)`` times."""
    positions, times = check_demonstration(positions, times, config.num_basis)
    phase = (times - times[0]) / (times[-1] - times[0])
    features = promp_features(phase, config)
    gram = features.T @ features
    ridge = config.regularization * float(np.trace(gram)) / config.num_basis
    weights = np.linalg.solve(gram + ridge * np.eye(config.num_basis), features.T @ positions)
    return weights.T.reshape(-1)  # dimension-major


def fit_promp(demonstrations: Sequence[tuple[np.ndarray, np.ndarray]],
              config: ProMPConfig | None = None) -> ProMP:
    """Learn a ProMP from ``(positions (T_i, D), times (T_i,))`` demonstrations (each on
    its own time grid; at least 2)."""
    config = config or ProMPConfig()
    if len(demonstrations) < 2:
        raise ValueError(f"demonstrations: a distribution needs at least 2, got "
                         f"{len(demonstrations)}")
    weights, durations, dims = [], [], None
    for index, (positions, times) in enumerate(demonstrations):
        try:
            w = demonstration_weights(positions, times, config)
        except ValueError as error:
            raise ValueError(f"demonstrations[{index}]: {error}") from error
        count = w.size // config.num_basis
        if dims is not None and count != dims:
            raise ValueError(f"demonstrations[{index}]: {count} dimensions, the first has "
                             f"{dims}")
        dims = count
        weights.append(w)
        durations.append(float(np.asarray(times)[-1] - np.asarray(times)[0]))
    stacked = np.stack(weights)
    mean = stacked.mean(axis=0)
    covariance = np.cov(stacked, rowvar=False, bias=False)
    floor = config.regularization * max(float(np.trace(covariance)) / covariance.shape[0],
                                        1e-12)
    covariance = covariance + floor * np.eye(covariance.shape[0])
    assert dims is not None
    return ProMP(mean=mean, covariance=covariance, dims=dims,
                 duration=float(np.mean(durations)), config=config,
                 demonstrations=len(demonstrations))


def save_promp_parts(promp: ProMP) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Arrays and JSON fields of a ProMP for :mod:`mimetic.dmp.io`."""
    from mimetic.reporting.runs import to_jsonable

    return ({"mean": promp.mean, "covariance": promp.covariance},
            {"dims": promp.dims, "duration": promp.duration,
             "demonstrations": promp.demonstrations, "config": to_jsonable(promp.config)})


def load_promp_parts(arrays: dict[str, np.ndarray], header: dict[str, object]) -> ProMP:
    from mimetic.core.configs import from_dict

    return ProMP(mean=arrays["mean"], covariance=arrays["covariance"],
                 dims=int(header["dims"]),  # type: ignore[call-overload]
                 duration=float(header["duration"]),  # type: ignore[arg-type]
                 config=from_dict(ProMPConfig, header["config"]),
                 demonstrations=int(header.get("demonstrations", 0)))  # type: ignore[call-overload]
