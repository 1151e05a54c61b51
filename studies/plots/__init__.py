"""Figures of the seed papers from the summary.json of several runs, one module per protocol."""
