"""Scenario schema and loader, the runner that wires both sides, the CLI, and scenario files."""
