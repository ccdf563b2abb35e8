"""Operator tools: CLI, launcher, scenarios, recorder, monitor, analysis (DESIGN §9-10)."""
