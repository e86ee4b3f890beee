"""benchmarks: the ``carnav`` console script, rollouts, training, evaluation and speed figures."""
