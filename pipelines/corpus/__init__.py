"""The chain ``make demo`` and ``make models`` run: render → extract → train and score (the scenario
report), and, for ``make models``, the shipping stage that writes ``models/pretrained/``."""
