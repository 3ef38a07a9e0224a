# Thesis-scale profile (Fig. 5.5: about 25 000 grasp attempts). Run it with
#   make repro PROFILE=profiles/thesis.yaml
# which copies this file over params.yaml before `dvc repro` (restore with
# `git checkout params.yaml`). Same stages as the default, more attempts and trials.

cell: &cell                  # sim_collect.config.CellConfig fields shared by the rounds
  object_set: primitives
  num_objects: 20

# Self-supervised rounds (section 5.1.3): random first, then the previous round's model with
# Prob(n) and rising n, then epsilon-greedy Prob(2) / Top(25).
collect_r0:
  round: 0
  attempts: 5000
  seed: 0
  workers: 2
  shard_attempts: 500
  policy: random
  cell: *cell
collect_r1:
  round: 1
  attempts: 7500
  seed: 1
  workers: 2
  shard_attempts: 500
  policy: model
  model: data/models/grasp_r0
  strategy: prob:2
  cell: *cell
collect_r2:
  round: 2
  attempts: 7500
  seed: 2
  workers: 2
  shard_attempts: 500
  policy: model
  model: data/models/grasp_r1
  strategy: prob:4
  cell: *cell
collect_r3:
  round: 3
  attempts: 5000
  seed: 3
  workers: 2
  shard_attempts: 500
  policy: model
  model: data/models/grasp_r2
  strategy: egreedy:0.2:prob:2:top:25
  cell: *cell

convert:
  pixel_size_m: 0.003125   # network input: 0.10 m window = 32 px

label_grasp:
  collision_as_failure: false   # true: a force-stopped approach counts as a failure (5.3.3)

train_grasp:
  epochs: 40
  patience: 8
  learning_rate: 1.0e-3
  seed: 0
  channels: rgbd
  num_threads: 2

evaluate_grasp:
  seed: 0
  trials: 20
  backend: torch-bf16
  scenarios:
    - primitives/1_of_1
    - primitives/1_of_5
    - primitives/5_of_5
    - primitives/5_of_20
    - primitives/10_of_20
    - primitives/15_of_20
    - primitives/25_of_30
    - unknown_shapes/1_of_1
    - unknown_shapes/5_of_10
    - unknown_hulls/1_of_1
    - unknown_hulls/5_of_10
