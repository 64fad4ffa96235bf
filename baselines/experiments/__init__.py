"""Experiment scripts: what led to the shipped policies (docs/experiments.md), kept runnable and tested."""
