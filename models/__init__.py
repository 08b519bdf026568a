"""pairvo models."""
