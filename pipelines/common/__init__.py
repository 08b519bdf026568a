"""What the jobs share: the CLI shell (logging, one-line errors), guards (signals, disk space) and plots."""
