"""The scenario generalization report: its grid, results, renderers and the studies it runs."""
