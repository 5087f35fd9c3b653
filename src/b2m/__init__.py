"""b2m: density-guided recovery for image-based imitation-learning policies.

An implementation of "Back to the Manifold: Recovering from Out-of-Distribution States"
(Reichlin et al., IROS 2022), with a MuJoCo reproduction of its experiments.
"""

__version__ = "0.1.0"
