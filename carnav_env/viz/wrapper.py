"""``RecordEpisode``: a Gymnasium wrapper that records every episode of a CarNav env."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym

from carnav_env.viz.recorder import EpisodeRecorder, RecorderConfig, open_recorder

__all__ = ["RecordEpisode"]


class RecordEpisode(gym.Wrapper):
    """Record every episode of a CarNav env (possibly wrapped) into one rerun recording.

    Wrap the env returned by ``gymnasium.make`` (so the observation still has its
    ``grid``) and drive it as usual; the baseline controller and RL agents are then
    recorded identically. Each ``reset`` starts an episode in the recording; each
    ``step`` logs when its index is a multiple of ``record_every``, and the last step of
    an episode is always logged.

    Policy diagnostics (the ``last_diagnostics`` side channel of :mod:`controllers.base`)
    are attached to the step whose observation the policy decided on. Either pass
    ``diagnostics=lambda: policy.last_diagnostics`` (read at the start of each ``step``,
    i.e. right after ``predict``), or call :meth:`log_diagnostics` after ``predict`` and
    before ``step``.

    Example::

        env = RecordEpisode(gym.make("CarNav-v0", scenario="paper"), "paper.rrd",
                            diagnostics=lambda: policy.last_diagnostics)
        obs, info = env.reset(seed=0)
        done = False
        while not done:
            action, _ = policy.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(action)
            done = term or trunc
        env.close()                               # completes paper.rrd

    One recorder serves one env: give each env of a vector env its own path.

    Args:
        env: A CarNav env; ``env.unwrapped`` must have ``layout`` and ``config`` (and may
            have ``perception`` and ``last_scan_points``, logged when present).
        recorder: An :class:`EpisodeRecorder` (e.g. from :func:`open_recorder`) or a path
            to open one at (then ``spawn``, ``application_id``, ``recording_id`` and
            ``config`` apply).
        record_every: Log every Nth step (≥ 1).
        grid_every: Overrides ``config.grid_every`` of a recorder opened here.
        diagnostics: Optional callable returning the policy's current diagnostics or None.
        close_recorder: Close the recorder in :meth:`close` (default: always; pass False to
            keep recording other envs into it).
        spawn: See :func:`open_recorder`.
        application_id: See :func:`open_recorder`.
        recording_id: See :func:`open_recorder`.
        config: See :func:`open_recorder`.
    """

    def __init__(
        self,
        env: gym.Env,
        recorder: EpisodeRecorder | str | os.PathLike[str],
        *,
        record_every: int = 1,
        grid_every: int | None = None,
        diagnostics: Callable[[], Mapping[str, Any] | None] | None = None,
        close_recorder: bool = True,
        spawn: bool = False,
        application_id: str = "carnav",
        recording_id: str | None = None,
        config: RecorderConfig | None = None,
    ) -> None:
        super().__init__(env)
        if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
            raise ValueError(f"record_every={record_every!r} must be an integer >= 1")
        if diagnostics is not None and not callable(diagnostics):
            raise ValueError(f"diagnostics={diagnostics!r} must be a callable or None")
        base = env.unwrapped
        for attr in ("layout", "config"):
            if not hasattr(base, attr):
                raise TypeError(
                    f"RecordEpisode needs a CarNav env: {type(base).__name__} has no {attr!r}"
                )
        if isinstance(recorder, EpisodeRecorder):
            if config is not None or grid_every is not None:
                raise ValueError(
                    "config and grid_every apply only when RecordEpisode opens the recorder"
                )
            self.recorder = recorder
        else:
            cfg = config or RecorderConfig()
            if grid_every is not None:
                cfg = dataclasses.replace(cfg, grid_every=grid_every)
            self.recorder = open_recorder(
                recorder,
                spawn=spawn,
                application_id=application_id,
                recording_id=recording_id,
                config=cfg,
            )
        self.record_every = record_every
        self.diagnostics = diagnostics
        self.close_recorder = close_recorder
        self._step = -1  # env step index within the episode; -1 before reset
        self._logged_step = -1  # episode step index of the last logged step
        self._done = False

    def _safely(self, fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except BaseException:
            if not self.recorder.closed:
                try:
                    self.recorder.flush()
                except Exception:  # noqa: BLE001 - never mask the original error
                    pass
            raise

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        """Reset the env and start an episode in the recording (logged as step 0)."""
        obs, info = self._safely(lambda: self.env.reset(seed=seed, options=options))
        base = self.env.unwrapped
        perception = getattr(base, "perception", None)
        spec = getattr(getattr(perception, "grid", None), "spec", None)
        title = f"scenario `{getattr(base, 'scenario_name', '?')}`, seed {seed}"
        self._safely(
            lambda: self.recorder.begin_episode(base.layout, base.config, spec, title=title)
        )
        self._step = 0
        self._logged_step = -1
        self._done = False
        self._safely(lambda: self._log(obs, None, info, final=False))
        return obs, info

    def step(self, action: Any) -> Any:
        """Step the env and log the step when it is due."""
        if self.diagnostics is not None:
            report = self.diagnostics
            self._safely(lambda: self.log_diagnostics(report()))
        obs, reward, terminated, truncated, info = self._safely(lambda: self.env.step(action))
        self._step += 1
        final = bool(terminated or truncated)
        if final or self._step % self.record_every == 0:
            self._safely(lambda: self._log(obs, float(reward), info, final=final))
        if final:
            self._done = True
            self._safely(self.recorder.flush)
        return obs, reward, terminated, truncated, info

    def log_diagnostics(self, diagnostics: Mapping[str, Any] | None) -> None:
        """Attach a policy's diagnostics to the current observation's step.

        Call it after ``predict`` and before ``step``. Dropped when the current step was
        not logged (``record_every``) or the episode is over.
        """
        if self._step < 0 or self._done or self._logged_step != self._step:
            return
        self.recorder.log_diagnostics(diagnostics, step=self._step)

    def _log(self, obs: Any, reward: float | None, info: Mapping[str, Any], final: bool) -> None:
        base = self.env.unwrapped
        perception = getattr(base, "perception", None)
        grid_obj = getattr(perception, "grid", None)
        crop = obs.get("grid") if isinstance(obs, Mapping) else None
        pose = info.get("pose")
        if pose is None:
            raise ValueError("RecordEpisode needs info['pose'] from the env")
        dt = getattr(base.config, "dt", 0.0)
        self.recorder.log_step(
            self._step,
            float(info.get("sim_time", self._step * dt)),
            pose,
            estimated_pose=info.get("estimated_pose"),
            steer=info.get("steer"),
            speed=info.get("speed"),
            distance_to_goal=info.get("distance_to_goal"),
            reward=reward,
            reward_terms=info.get("reward_terms") if reward is not None else None,
            scan_points=getattr(base, "last_scan_points", None),
            crop=crop,
            grid=grid_obj.probability if grid_obj is not None else None,
            force_grid=final,
        )
        self._logged_step = self._step

    def close(self) -> None:
        """Close the recorder (if owned, see ``close_recorder``) and the env."""
        try:
            if self.close_recorder:
                self.recorder.close()
        finally:
            super().close()
