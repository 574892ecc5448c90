"""Offline analysis of recorded runs: metrics tables, JSON, figures, comparisons."""
