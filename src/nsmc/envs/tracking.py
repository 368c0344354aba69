"""``nsmc/Tracking-v0``: joint-space tracking on any arm of nsmc, as a Gymnasium env.

An episode is one run of ``nsmc suite``'s grid (:func:`nsmc.studies.suite.run.suite_run`):
the arm (a registered arm such as ``"paper"`` or ``"panda"``, or a config file, e.g.
one naming a user's own plant with ``[plant] python = ...``) with its reference,
sample time and torque limits, under a suite scenario (``"nominal"``, ``"payload"``,
``"noise_levant"``, ``"delay"``, ...: sensors, faults, disturbances, a plant change),
on the simulator's sampled-data loop (:class:`nsmc.sim.stepper.SampleStepper`: sensing,
a one-sample delay, saturation at the torque limits, ``substeps`` integration steps per
sample). One env step is one sample period Ts.

Actions (a Box in [-1, 1], clipped):

``"torque"`` (m values)
    The joint torques, a * tau_max (N m).
``"residual"`` (m values)
    Added to a controller's own torque (``controller``, NSMC's recommended form by
    default): tau = tau_controller + a * residual_scale * tau_max. With a = 0 an
    episode is the controller's own ``simulate`` run, bit for bit.
``"gains"`` (2m values)
    NSMC's corrective gains K_jj (the first m) and position slopes G_jj (the last m),
    each mapped linearly from [-1, 1] onto [min, max] of the controller's bounds, written
    into its state before its step (its NN2 adaptation is off: the agent adapts them).

Observation (6m float64): [e, e', q, q', q_d, q_d'] at the sample, e = q_d - q from the
*measured* q, q' (what a controller sees), rad and rad/s, within the loop's state
bounds (``SimOptions.max_position``, ``max_velocity``; twice those for e, e').

Reward per step: -(sum_j (e_j(t_k+1) / error_scale)^2 / m + effort_weight * sum_j
(u_j / tau_max_j)^2 / m), with e the true error at the next sample and u the applied
torque; an episode that diverges (a non-finite or out-of-bounds state, a non-finite
torque) is *terminated* with a further ``-divergence_penalty``. It is *truncated* at
the episode's end (the suite run's length, or ``episode_seconds``).

Seeding: ``reset(seed=s)`` runs the suite's seed s (its initial error, sensor noise and
the controller's learned-state reset), so equal seeds give bit-identical episodes;
``reset()`` draws the run's seed from the env's generator (seeded by the first
``reset(seed=...)``).
"""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ..controllers.registry import preset
from ..errors import ConfigError
from ..sim.loop import STATUS_OK
from ..sim.stepper import SampleStepper
from ..studies.suite.run import suite_run

ACTIONS = ("torque", "residual", "gains")


class TrackingEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """Joint-space tracking of an arm's reference (module docstring).

    Parameters
    ----------
    arm : str
        A registered arm (:func:`nsmc.plants.arms`) or a config file (``.toml``).
    scenario : str
        A suite condition (:func:`nsmc.studies.suite.conditions.suite_conditions`).
    action : {"torque", "residual", "gains"}
        What the agent sets.
    controller : str
        The controller preset of ``residual`` and ``gains`` (an NSMC preset for
        ``gains``); default ``"nsmc_recommended"``.
    episode_seconds : float, optional
        Episode length, s (default: the suite's quick run on the arm).
    residual_scale : float
        The residual's full scale as a fraction of tau_max.
    error_scale : float
        Tracking error counted as 1 in the reward, rad.
    effort_weight : float
        Weight of the normalised effort in the reward.
    divergence_penalty : float
        Subtracted from the reward of the step that diverges.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, arm: str = "paper", scenario: str = "nominal", action: str = "torque",
                 controller: str = "nsmc_recommended", episode_seconds: float | None = None,
                 residual_scale: float = 0.2, error_scale: float = 0.01,
                 effort_weight: float = 0.01, divergence_penalty: float = 100.0) -> None:
        if action not in ACTIONS:
            raise ConfigError("action", action, f"one of {ACTIONS}")
        for name, v, ok in (("residual_scale", residual_scale, lambda x: x > 0),
                            ("error_scale", error_scale, lambda x: x > 0),
                            ("effort_weight", effort_weight, lambda x: x >= 0),
                            ("divergence_penalty", divergence_penalty, lambda x: x >= 0)):
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                    or not ok(v):
                raise ConfigError(name, v, "a finite number > 0" if name.endswith("scale")
                                  else "a finite number >= 0")
        self.arm, self.scenario, self.action_kind = arm, scenario, action
        self.controller_kind = controller
        self._hyper: dict[str, Any] = {"adapt_nn2": False} if action == "gains" else {}
        if action == "gains" and "adapt_nn2" not in inspect.signature(
                preset(controller).cls.__init__).parameters:
            raise ConfigError("controller", controller, "an NSMC preset (action 'gains' sets "
                                                        "its G and K)")
        sc = suite_run(arm, scenario, controller, 0, **self._hyper)
        self.m = m = int(sc.plant.n_joints)
        self.tau_max = np.asarray(sc.plant.tau_max, float).copy()
        if not np.all(np.isfinite(self.tau_max)):
            raise ConfigError("arm", arm, "an arm with finite torque limits (the action's "
                                          "scale)")
        if episode_seconds is not None and not (
                isinstance(episode_seconds, int | float) and not isinstance(episode_seconds, bool)
                and np.isfinite(episode_seconds) and episode_seconds >= sc.options.Ts):
            raise ConfigError("episode_seconds", episode_seconds,
                              f"a duration >= Ts = {sc.options.Ts} s")
        self.duration = float(episode_seconds if episode_seconds is not None
                              else sc.duration)
        self.Ts = float(sc.options.Ts)
        self.residual_scale, self.error_scale = float(residual_scale), float(error_scale)
        self.effort_weight = float(effort_weight)
        self.divergence_penalty = float(divergence_penalty)
        n_act = 2 * m if action == "gains" else m
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        # the loop's state bounds (beyond them the episode terminates)
        P, V = float(sc.options.max_position), float(sc.options.max_velocity)
        self._obs_high = np.repeat([2 * P, 2 * V, P, V, P, V], m).astype(np.float64)
        self.observation_space = spaces.Box(-self._obs_high, self._obs_high, (6 * m,),
                                            dtype=np.float64)
        self._loop: SampleStepper | None = None
        self.run_seed: int | None = None

    # --- episode ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        run_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        sc = suite_run(self.arm, self.scenario, self.controller_kind, run_seed, **self._hyper)
        self.scenario_run = sc
        self._loop = loop = SampleStepper(sc.plant, sc.controller, sc.reference,
                                          self.duration, options=sc.options,
                                          initial_error=sc.initial_error, seed=run_seed)
        self.run_seed = run_seed
        t_next = np.array([loop.t[-1] + self.Ts])
        self._qd_end = np.asarray(sc.reference.evaluate(t_next)[0][0], float)
        if self.action_kind == "gains":
            c = sc.controller
            p = c.get_params()
            idx = np.arange(self.m)
            self._K_lo = np.asarray(p["K_min"], float)[idx, idx]
            self._K_hi = np.asarray(p["K_max"], float)[idx, idx]
            self._G_lo = np.asarray(p["G_min"], float)[idx, idx]
            self._G_hi = np.asarray(p["G_max"], float)[idx, idx]
        return self._observation(), {"t": float(loop.t[0]), "seed": run_seed}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        loop = self._loop
        if loop is None or loop.done:
            raise RuntimeError("call reset() first (the episode has ended)")
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(-1), -1.0, 1.0)
        n_act = 2 * self.m if self.action_kind == "gains" else self.m
        if a.shape != (n_act,):
            raise ConfigError("action", np.asarray(action).tolist(),
                              f"{n_act} values in [-1, 1]")
        m = self.m
        if self.action_kind == "torque":
            tau = a * self.tau_max
        elif self.action_kind == "residual":
            tau = loop.controller_torque() + a * (self.residual_scale * self.tau_max)
        else:
            c = loop.controller
            assert c.state_ is not None  # reset by the stepper
            views = c.state_layout().views(c.state_)
            j = np.arange(m)
            views["K"][j, j] = self._K_lo + 0.5 * (a[:m] + 1.0) * (self._K_hi - self._K_lo)
            views["G"][j, j] = self._G_lo + 0.5 * (a[m:] + 1.0) * (self._G_hi - self._G_lo)
            tau = loop.controller_torque()
        k = loop.k
        status = loop.apply(tau)
        u = loop.u[k]
        terminated = status != STATUS_OK
        if terminated:
            reward = -self.divergence_penalty
        else:
            qd = loop.q_d[loop.k] if loop.k < loop.N else self._qd_end
            e = (qd - loop.x[:m]) / self.error_scale
            reward = -(float(e @ e) + self.effort_weight
                       * float(np.sum((u / self.tau_max) ** 2))) / m
        truncated = not terminated and loop.k >= loop.N
        info = {"t": float(loop.t[k]), "u": u.copy(), "status": int(status)}
        return self._observation(), reward, terminated, truncated, info

    def _observation(self) -> np.ndarray:
        loop = self._loop
        assert loop is not None
        m = self.m
        if loop.done:  # the final state, unsensed (no sample follows)
            k = loop.N - 1 if loop.k >= loop.N else loop.k - 1
            qm, dqm = loop.x[:m], loop.x[m:]
            qd, dqd = (self._qd_end, loop.dq_d[k]) if loop.k >= loop.N else \
                (loop.q_d[k], loop.dq_d[k])
        else:
            qm, dqm = loop.observe()
            qd, dqd = loop.q_d[loop.k], loop.dq_d[loop.k]
        obs = np.concatenate([qd - qm, dqd - dqm, qm, dqm, qd, dqd])
        return np.clip(np.nan_to_num(obs, nan=0.0), -self._obs_high, self._obs_high)
