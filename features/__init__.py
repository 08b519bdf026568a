"""pairvo features."""
