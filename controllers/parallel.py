"""Fanning work out over Ray tasks: :func:`ray_map` (the ``ray`` extra).

``carnav evaluate`` (episodes) and ``carnav train --algo bc|dagger`` (expert rollouts) run
their chunks here or as Ray tasks; both go through this one helper, so a local cluster is
started the same way everywhere: on loopback, without a dashboard, with this checkout on
the workers' ``PYTHONPATH`` and ``OMP_NUM_THREADS=1``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import carnav_env
import controllers


def ray_map(
    fn: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    address: str,
    cpus: int | None = None,
    progress: bool = True,
    desc: str = "ray",
) -> list[Any]:
    """``[fn(*args) for args in calls]``, each call a Ray task of one CPU, in call order.

    Args:
        fn: A picklable function (module level).
        calls: The argument tuples.
        address: ``local`` for a fresh local Ray; otherwise an address for ``ray.init``
            (``auto``, ``ray://host:10001``, …), whose workers get this checkout's
            ``carnav_env`` and ``controllers`` packages.
        cpus: CPUs of a ``local`` Ray (all of this machine's if omitted).
        progress: Show a progress bar of finished tasks.
        desc: The bar's label.

    Raises:
        ModuleNotFoundError: if Ray is not installed.
    """
    import ray
    from tqdm import tqdm

    root = str(Path(controllers.__file__).resolve().parent.parent)
    started = False
    if not ray.is_initialized():
        if address == "local":
            # Ray raises its workers' niceness by 15 over the driver's by default; on a
            # shared machine other jobs then starve them. Run them at the driver's.
            os.environ.setdefault("RAY_worker_niceness", "0")
            env_vars = {"PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
            env_vars["OMP_NUM_THREADS"] = "1"
            ray.init(
                num_cpus=cpus,
                _node_ip_address="127.0.0.1",  # a local cluster stays on loopback
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": env_vars},
            )
        else:
            ray.init(
                address=address,
                log_to_driver=False,
                runtime_env={
                    "py_modules": [carnav_env, controllers],
                    "env_vars": {"OMP_NUM_THREADS": "1"},
                },
            )
        started = True
    try:
        remote = ray.remote(num_cpus=1)(fn)
        refs = [remote.remote(*args) for args in calls]
        index = {ref: i for i, ref in enumerate(refs)}
        out: list[Any] = [None] * len(refs)
        with tqdm(total=len(refs), unit="task", disable=not progress, desc=desc) as bar:
            pending = list(refs)
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    out[index[ref]] = ray.get(ref)
                bar.update(len(done))
        return out
    finally:
        if started:
            ray.shutdown()


__all__ = ["ray_map"]
