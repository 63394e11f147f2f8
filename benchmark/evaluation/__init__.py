"""Measurements behind results/*.md: the learned controllers' evaluation, env speed, sweep
timing, and the tracer at a fixed style."""
