# make demo: the whole chain on the built-in default, in a few minutes on 2 cores.
#   render a small set of all three scenarios -> extract features -> train the scenario models
#   briefly -> write the scenario generalization report.
out: outputs/demo                 # synth/, features/, report/ go here; models go to report.yaml's runs
seed: 0
workers: 2
preset: sift                      # configs/extract/<preset>.yaml
synth:                            # one synthesize call per entry (disjoint trajectory windows and seeds per split)
  # open_road train: each sequence draws its motion from its seed (pipelines/synth/config.py motion_mix):
  # a stop at a junction with cars crossing ahead, a junction turn from standstill, a creeping queue, or
  # the plain drive (seed 0: sequence 00 drives, 01 stops and pulls away)
  - {scenario: open_road, split: train, sequences: 2, frames: 120, overrides: {trajectory: {motion_mix: [[stop_and_go, 0.25], [drive, 0.55], [junction_turn, 0.1], [creep, 0.1]]}, scene: {crossing_cars_per_stop: 2.0}}}
  - {scenario: open_road, split: val,   sequences: 1, frames: 60}
  - {scenario: open_road, split: test,  sequences: 1, frames: 120}
  - {scenario: park,      split: train, sequences: 2, frames: 120}
  - {scenario: park,      split: val,   sequences: 1, frames: 60}
  - {scenario: park,      split: test,  sequences: 1, frames: 120}
  - {scenario: night,     split: train, sequences: 2, frames: 120}
  - {scenario: night,     split: val,   sequences: 1, frames: 60}
  - {scenario: night,     split: test,  sequences: 1, frames: 120}
  # paired night (night_route: true): scenario open_road_night, test split, sequence 00 drives open_road/test/00
  # (same seed, frames, split): the same poses, times, camera mount, layout and traffic under the night
  # preset's lighting (headlights, its street lamps, gain, noise, blur); the demo passes
  # paired_routes: {open_road_night: open_road} into the report config
  - {scenario: open_road, split: test,  sequences: 1, frames: 120, night_route: true}
report: report                    # the report config (a name, or a YAML path relative to the checkout); its
                                  # features and runs are replaced by this demo's folders
report_overrides: {}              # e.g. {methods: [pairvo_lstm, geometric_mean_speed], lstm: {max_epochs: 5}}
