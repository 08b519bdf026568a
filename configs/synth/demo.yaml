# The small built-in demo set: all three scenarios, a few hundred frames each, rendered in a few
# minutes on 2 cores. One `synthesize` call per entry (same --out), e.g.
#   synthesize --scenario park --sequences 1 --frames 300 --split train --seed 0 --out data/demo
out: data/demo
seed: 0
workers: 2
runs:
  - {scenario: open_road, split: train, sequences: 1, frames: 200}
  - {scenario: open_road, split: test, sequences: 1, frames: 100}
  - {scenario: park, split: train, sequences: 1, frames: 200}
  - {scenario: park, split: test, sequences: 1, frames: 100}
  - {scenario: night, split: train, sequences: 1, frames: 200}
  - {scenario: night, split: test, sequences: 1, frames: 100}
