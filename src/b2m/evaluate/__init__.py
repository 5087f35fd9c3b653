"""Evaluation: seeded rollouts under the paper's conditions, off-manifold probes, and the full reproduction."""
