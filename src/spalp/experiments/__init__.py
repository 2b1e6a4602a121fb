"""Experiments: runs, sweeps, the paper's tables and figures."""
