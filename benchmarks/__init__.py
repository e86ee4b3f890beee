"""benchmarks: the ``carnav`` console script, baseline rollouts, training, evaluation and speed figures."""
