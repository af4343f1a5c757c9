"""Policies behind one protocol (:class:`reload.policies.base.Policy`).

``get_policy(name)`` knows the built-in names below; any other string that is a
path to a checkpoint file (``.ckpt``) loads a trained policy. ``register_policy``
adds your own factory under a name.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from reload.policies.base import Policy

# the protocol and the simple policies, imported on first use (PEP 562): they pull in
# JAX, and the command line's ``reload --help`` lists policy_names() without it
_LAZY = {"CallablePolicy": "reload.policies.base", "ObsView": "reload.policies.base",
         "Policy": "reload.policies.base", "RandomPolicy": "reload.policies.base",
         "view": "reload.policies.base", "HandcraftedPolicy": "reload.policies.handcrafted"}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'reload.policies' has no attribute {name!r}")


# name -> "module:attribute" (imported lazily) or a factory
_REGISTRY: dict[str, str | Callable[..., Policy]] = {
    "random": "reload.policies.base:RandomPolicy",
    "handcrafted": "reload.policies.handcrafted:HandcraftedPolicy",
    "planner": "reload.policies.planner:PlannerPolicy",
    "oracle": "reload.policies.oracle:OraclePolicy",
    "pretrained": "reload.policies.trained:pretrained_policy",
    "pretrained-worlds": "reload.policies.trained:pretrained_worlds_policy",
    "search": "reload.policies.search:search_policy",
    "planner-search": "reload.policies.search:option_search_policy",
}


def register_policy(name: str, factory: Callable[..., Policy] | str) -> None:
    """Make ``get_policy(name)`` build a policy with ``factory()``."""
    _REGISTRY[name] = factory


def policy_names() -> list[str]:
    return sorted(_REGISTRY)


def _resolve(factory: str | Callable[..., Policy]) -> Callable[..., Policy]:
    if isinstance(factory, str):
        mod, attr = factory.split(":")
        return getattr(importlib.import_module(mod), attr)
    return factory


def get_policy(spec: str | Policy | Callable[..., Any], **kwargs: Any) -> Policy:
    """A policy from a registered name, a checkpoint path, a Policy, or a callable."""
    from reload.policies.base import CallablePolicy, Policy

    if isinstance(spec, Policy):
        return spec
    if callable(spec) and not isinstance(spec, str):
        return CallablePolicy(spec)
    if not isinstance(spec, str):
        raise TypeError(f"get_policy: expected a name, path or Policy, got {type(spec).__name__}")
    if spec in _REGISTRY:
        return _resolve(_REGISTRY[spec])(**kwargs)
    if spec.endswith(".ckpt") or os.path.isfile(spec) or os.path.isdir(spec):
        from reload.policies.trained import load_policy

        return load_policy(spec, **kwargs)
    raise ValueError(
        f"unknown policy {spec!r}: valid names are {policy_names()}, or a path to a "
        "checkpoint file written by `reload train`"
    )


__all__ = ["CallablePolicy", "HandcraftedPolicy", "ObsView", "Policy", "RandomPolicy",
           "get_policy", "policy_names", "register_policy", "view"]
