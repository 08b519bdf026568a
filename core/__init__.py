"""pairvo core: what every layer shares (errors, SE(3) geometry, atomic writes, trajectory I/O, metrics,
config building and fingerprints). Imports only the standard library, numpy and scipy's rotations."""
