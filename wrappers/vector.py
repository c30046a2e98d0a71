"""Vector-env helpers."""

from __future__ import annotations

import signal
from typing import Any

import gymnasium as gym


class WorkerDiedError(RuntimeError):
    """A sub-env's worker process of an async vector env has died."""


class ReportDeadWorkers(gym.vector.VectorWrapper, gym.utils.RecordConstructorArgs):
    """Turn a dead worker of a ``gymnasium.vector.AsyncVectorEnv`` into a clear error.

    gymnasium reports a worker process that was killed (out of memory, a signal, a crash in
    native code) only as a ``BrokenPipeError`` or ``EOFError`` from the pipe. This wrapper
    names which sub-envs died and how (exit code or signal)::

        envs = ReportDeadWorkers(gym.make_vec("SimpleRoom-v0", 8, vectorization_mode="async"))
    """

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        if not hasattr(env.unwrapped, "processes"):
            raise TypeError("ReportDeadWorkers wraps an AsyncVectorEnv (it watches its processes)")

    def _dead(self) -> str:
        reports = []
        for index, process in enumerate(self.env.unwrapped.processes):
            process.join(timeout=0.2)  # reaps a dead process so its exit code is known
            if process.is_alive():
                continue
            code = process.exitcode
            how = (
                f"killed by {signal.Signals(-code).name}"
                if code is not None and code < 0
                else f"exited with code {code}"
            )
            reports.append(f"sub-env {index} (pid {process.pid}) {how}")
        return "; ".join(reports)

    def _guard(self, call, *args: Any, **kwargs: Any):
        try:
            return call(*args, **kwargs)
        except (BrokenPipeError, EOFError, ConnectionResetError) as error:
            dead = self._dead()
            if not dead:
                raise
            raise WorkerDiedError(f"a worker of the vector env died: {dead}") from error

    def reset(self, **kwargs: Any):
        return self._guard(self.env.reset, **kwargs)

    def step(self, actions):
        return self._guard(self.env.step, actions)
