"""Command-line entry points: simulate, analyze, experiment."""
