"""Hierarchical policies by name: (SL)^3 and the paper's baselines (`policy_class("sl3")`)."""

from sl3.policies import baselines, sl3  # noqa: F401  (registers the policies)
from sl3.policies.base import MODEL_NAMES, ExecutorLimits, Policy
from sl3.policies.registry import policy_class, policy_names, register_policy

__all__ = ["MODEL_NAMES", "ExecutorLimits", "Policy", "policy_class", "policy_names", "register_policy"]
