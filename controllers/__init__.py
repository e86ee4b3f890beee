"""Policies for ``CarNav-v0`` behind SB3's ``predict`` interface (see :mod:`controllers.base`).

``potential_field`` (Ge & Cui forces, Eqns 5–10, 18), ``local_planner`` (Bemporad's
virtual work and driving law, Eqns 13–16), ``steering`` (Eqn 17 and the action mapping) and
``reference`` (:class:`~controllers.reference.PotentialFieldPolicy`) implement the paper's
controller; :func:`~controllers.registry.make_policy` builds any policy by name.
``evaluation`` runs episodes and the seeded evaluation suite (``statistics`` and ``reports``
summarise them); ``training`` trains the RL agents of ``rl`` (the ``rl`` extra).
Importing the package has no side effects beyond registering the built-in policy names,
and imports neither torch nor the planner's modules.
"""

from controllers.base import Policy, RandomPolicy
from controllers.registry import make_policy, policy_kind, policy_names, register_policy

__all__ = [
    "Policy",
    "RandomPolicy",
    "make_policy",
    "policy_kind",
    "policy_names",
    "register_policy",
]
