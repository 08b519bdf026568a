"""pairvo pipelines."""
