"""Policies for ``CarNav-v0`` behind SB3's ``predict`` interface (see :mod:`controllers.base`).

``potential_field`` (Ge & Cui forces, Eqns 5–10, 18), ``local_planner`` (Bemporad's
virtual work and driving law, Eqns 13–16), ``steering`` (Eqn 17 and the action mapping) and
``reference`` (:class:`~controllers.reference.PotentialFieldPolicy`) implement the paper's
controller; :func:`~controllers.base.make_policy` builds any policy by name.
Importing the package has no side effects beyond registering the built-in policy names.
"""

from controllers.base import Policy, RandomPolicy, make_policy, policy_names, register_policy

__all__ = ["Policy", "RandomPolicy", "make_policy", "policy_names", "register_policy"]
