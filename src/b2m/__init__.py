"""b2m: density-guided recovery for image-based imitation-learning policies.

An implementation of "Back to the Manifold: Recovering from Out-of-Distribution States"
(Reichlin et al., IROS 2022), with a MuJoCo reproduction of its experiments.
"""

__version__ = "0.1.0"


def load_policy(run_dir, encoder=None, density=None, **kwargs):
    """Load a BC run as a policy; with ``encoder`` and ``density`` runs, BC+recovery.

    See :func:`b2m.recovery.load_policy`.
    """
    from b2m.recovery import load_policy as _load

    return _load(run_dir, encoder=encoder, density=density, **kwargs)


def load_recovery(encoder, density, **kwargs):
    """Density-guided recovery from an encoder run and a density run, for any base policy.

    See :class:`b2m.recovery.Recovery` and :class:`b2m.recovery.RecoveryWrapper`.
    """
    from b2m.recovery import load_recovery as _load

    return _load(encoder, density, **kwargs)
