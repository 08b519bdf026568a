"""pairvo benchmarks: `make bench` runs every bench_*.py here and writes results/*.json."""
