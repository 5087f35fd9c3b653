"""Recovery: climb the latent density back to the demonstrations, blended with BC by a gate.

``pi_R(s) = eta * g / ||g||`` with ``g = grad_z log rho(E(s) | o_0, g)`` (the authors' code,
the default) or ``eta * grad_z rho`` (the paper's text). The blend is
``a = rho_bar * pi_BC + (1 - rho_bar) * pi_R`` with
``rho_bar = sigmoid((log rho - eps) / tau)`` (the code, default) or
``sigmoid((rho + eps) / tau)`` (the paper's text).

:class:`Recovery` blends any base policy's action; :class:`AugmentedPolicy` is b2m's BC
plus a ``Recovery``, and :class:`RecoveryWrapper` puts one on your own policy.
"""

from __future__ import annotations

from b2m.recovery.policy import (
    AugmentedPolicy,
    BCAgent,
    Gate,
    GateConfig,
    Recovery,
    RecoveryConfig,
    RecoveryPolicy,
    RecoveryWrapper,
    load_policy,
    load_recovery,
)

__all__ = ["AugmentedPolicy", "BCAgent", "Gate", "GateConfig", "Recovery", "RecoveryConfig", "RecoveryPolicy",
           "RecoveryWrapper", "load_policy", "load_recovery"]
