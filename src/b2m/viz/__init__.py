"""Plots, contact sheets and videos. Matplotlib is used with the headless Agg backend."""
