"""Operator tools: CLI, launcher, scenarios, recorder, monitor, analysis."""
