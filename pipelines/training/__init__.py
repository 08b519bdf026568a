"""Training pairvo's LSTM motion model on a feature dataset: the scenario configs
(:mod:`.scenario`) and the run folders keyed by fingerprint (:mod:`.lstm`); ``train-lstm`` is the job."""
