"""The scenarios pairvo renders, trains and reports on: one definition for every layer."""

from __future__ import annotations

from enum import Enum


class Scenario(str, Enum):
    """A rendered scenario of the paper: open road, closed park, night."""

    OPEN_ROAD = "open_road"
    PARK = "park"
    NIGHT = "night"


#: the rendered scenarios in the paper's (and the report's) order
SCENARIOS: tuple[str, ...] = tuple(s.value for s in Scenario)

#: the pooled training set: every rendered scenario's train split
ALL = "all"

#: what ``train-lstm --scenario`` and the report's rows take: each scenario, then the pooled one
TRAIN_SCENARIOS: tuple[str, ...] = SCENARIOS + (ALL,)
