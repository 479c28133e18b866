"""Ablation runners: one function per ablation kind, called by `bench run` (benchmark/commands/run.py)."""
