# Embedded default parameters: `make repro` (dvc repro) runs on these, sized for 2 CPU cores
# (the committed runs, 2 Zen 5 cores with native bf16: planar grasping 27 min, 6-DoF 49, the
# actor-critic 42, shifting with its three small-bin grasp rounds 40, semantic grasping 22,
# pick-and-place 37; on CPUs without bf16 about 2.5x that; docs/results.md#stage-times). Each top-level section is one stage's config; unknown keys fail loudly. profiles/thesis.yaml holds the thesis-scale variant (Fig. 5.5: ~25 000 attempts).

cell: &cell                  # sim_collect.config.CellConfig fields shared by the rounds
  object_set: primitives
  num_objects: 20

# Every collect_* section: `executor: ray` (and `address: auto` for a cluster) runs its shards
# as Ray tasks with the same logs (pip install '.[ray]'; README, "On Ray").
# Self-supervised rounds (section 5.1.3): random first, then the previous round's model with
# Prob(n) and rising n (2, 4), then epsilon-greedy: Prob(2) with probability 0.3, else Top(25).
collect_r0:
  round: 0
  attempts: 3000
  seed: 0
  workers: 2
  executor: local       # local | ray
  address: null         # a Ray cluster (auto, ray://HEAD:10001); null: local
  shard_attempts: 500
  policy: random
  cell: *cell
collect_r1:
  round: 1
  attempts: 2500
  seed: 1
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_r0
  strategy: prob:2
  collision_check: false  # as 5.1.3: collected with the check, the model needed it (docs/deviations.md)
  cell: *cell
collect_r2:
  round: 2
  attempts: 2500
  seed: 2
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_r1
  strategy: prob:4
  collision_check: false  # as 5.1.3: collected with the check, the model needed it (docs/deviations.md)
  cell: *cell
collect_r3:
  round: 3
  attempts: 3000
  seed: 3
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_r2
  strategy: egreedy:0.3:prob:2:top:25
  collision_check: false  # as 5.1.3: collected with the check, the model needed it (docs/deviations.md)
  cell: *cell

convert:
  pixel_size_m: 0.003125   # network input: 0.10 m window = 32 px

label_grasp:
  collision_as_failure: false   # true: a force-stopped approach counts as a failure (5.3.3)

train_grasp: &train_grasp
  epochs: 40
  patience: 8
  learning_rate: 1.0e-3
  seed: 0
  channels: rgbd
  num_threads: 2

evaluate_grasp:
  seed: 0
  trials: 5
  scenario_trials:             # the headline scenarios: >= 100 attempts each
    primitives/5_of_20: 20
    primitives/10_of_20: 10
  backend: auto
  oracle: lookahead            # the cell's ceiling on the same trials
  height_rule: centre
  compare_height_rule: [primitives/5_of_20, primitives/10_of_20]
  repeat_guard_m: 0.02         # not 5.1.3: no retry of a grasp that left the bin as it was
  collision_check: true        # not 5.1: 5.3.3's model-based check on the planar grasps
  compare_as_published:        # the same trials once more without either
    [primitives/5_of_20, primitives/10_of_20, primitives/15_of_20, primitives/25_of_30]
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

# 6-DoF grasping with model-based adaptive primitives (section 5.2.4): the cell with lateral
# hinges; every grasp is the planar network's choice, completed planar where the hand clears
# the depth image and tilted only where it does not (lateral: planar_first,
# pipeline/planar_first.py; 5.2.2's controller everywhere, lateral: adapted, cost 4-18 points in
# this cell: docs/deviations.md). Rounds as in 5.2.4 (random, then Prob(n) with rising n, then
# epsilon-greedy Top(25)) on the planar chain's strategies: Prob(2), Prob(4), then Prob(2) with
# probability 0.3 (5.2.4: Prob(1) rising, epsilon 0.1; docs/deviations.md); each round retrains the
# planar network on all completed grasps (train_grasp). Evaluated against the planar model of
# the grasp chain, with normal and short fingers (Table 5.2).
six_dof_cell: &six_dof_cell
  object_set: primitives
  num_objects: 20
  lateral_hinges: true
collect_6dof_r0:
  round: 0
  attempts: 3000
  seed: 30
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: random
  lateral: planar_first    # adapted: 5.2.2's controller on every grasp
  cell: *six_dof_cell
collect_6dof_r1:
  round: 1
  attempts: 2500
  seed: 31
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_6dof_r0
  strategy: prob:2
  collision_check: false  # as 5.1.3 and the planar rounds: no check while collecting (docs/deviations.md)
  lateral: planar_first    # adapted: 5.2.2's controller on every grasp
  cell: *six_dof_cell
collect_6dof_r2:
  round: 2
  attempts: 2500
  seed: 32
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_6dof_r1
  strategy: prob:4
  collision_check: false  # as 5.1.3 and the planar rounds: no check while collecting (docs/deviations.md)
  lateral: planar_first    # adapted: 5.2.2's controller on every grasp
  cell: *six_dof_cell
collect_6dof_r3:
  round: 3
  attempts: 3000
  seed: 33
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_6dof_r2
  strategy: egreedy:0.3:prob:2:top:25
  collision_check: false  # as 5.1.3 and the planar rounds: no check while collecting (docs/deviations.md)
  lateral: planar_first    # adapted: 5.2.2's controller on every grasp
  cell: *six_dof_cell
evaluate_6dof:
  seed: 0
  trials: 5
  scenario_trials:              # the headline scenarios: >= 100 attempts each
    primitives/5_of_20: 20
    primitives/20_of_30: 5
    primitives/1_of_1/corner: 20  # one object in a corner: where planar grasps meet the walls
  backend: auto
  oracle: lookahead             # the planar oracle on the same trials of each variant's cell
  repeat_guard_m: 0.02          # as evaluate_grasp: no retry of a grasp that changed nothing
  cell: {}
  variants:                     # every grasp checked against the depth image (5.3.3)
    - name: 6dof
      model: 6dof
      cell: {lateral_hinges: true}
      lateral: planar_first
      collision_check: true
      scenarios: [primitives/1_of_1, primitives/1_of_5, primitives/5_of_20, primitives/20_of_30, primitives/1_of_1/corner, unknown_shapes/1_of_1, unknown_shapes/5_of_20]
    - name: 6dof_planar_within    # the same, a tilted grasp waiting for a planar one within 0.2
      model: 6dof
      cell: {lateral_hinges: true}
      lateral: planar_first
      collision_check: true
      tilt_margin: 0.2
      scenarios: [primitives/5_of_20, primitives/20_of_30, primitives/1_of_1/corner]
    - name: 6dof_adapted          # the same network, every grasp completed by 5.2.2's controller
      model: 6dof
      cell: {lateral_hinges: true}
      collision_check: true
      scenarios: [primitives/5_of_20]
    - name: 6dof_as_published     # section 5.2 as published: the adapted grasp unchecked
      model: 6dof
      cell: {lateral_hinges: true}
      scenarios: [primitives/5_of_20]
    - name: planar
      model: planar
      collision_check: true
      scenarios: [primitives/5_of_20, primitives/20_of_30, primitives/1_of_1/corner]
    - name: planar_model
      model: planar
      cell: {lateral_hinges: true}
      collision_check: true
      scenarios: [primitives/20_of_30]
    - name: planar_first_model    # the planar network completed planar first on the 6-DoF cell
      model: planar
      cell: {lateral_hinges: true}
      lateral: planar_first
      collision_check: true
      scenarios: [primitives/5_of_20, primitives/20_of_30, primitives/1_of_1/corner]
    - name: short_6dof
      model: 6dof
      cell: {lateral_hinges: true, finger_length_m: 0.05}
      lateral: planar_first
      collision_check: true
      scenarios: [primitives/5_of_20, primitives/1_of_1/corner]
    - name: short_6dof_planar_within  # the same, a tilted grasp waiting for a planar one within 0.2
      model: 6dof
      cell: {lateral_hinges: true, finger_length_m: 0.05}
      lateral: planar_first
      collision_check: true
      tilt_margin: 0.2
      scenarios: [primitives/5_of_20]
    - name: short_6dof_adapted    # the same, every grasp completed by 5.2.2's controller
      model: 6dof
      cell: {lateral_hinges: true, finger_length_m: 0.05}
      collision_check: true
      scenarios: [primitives/5_of_20]
    - name: short_planar
      model: planar
      cell: {finger_length_m: 0.05}
      collision_check: true
      scenarios: [primitives/5_of_20, primitives/1_of_1/corner]

# 6-DoF grasping with the fully convolutional actor-critic (section 5.3): demonstrations
# first (the scripted demonstrator that knows the objects' poses stands in for 5.3.3's human
# demonstrations; a bin it cannot demonstrate in is left after 3 fruitless attempts), then
# self-supervised rounds with the actor-critic of the round before (Prob(n) and the action
# noise of eq. 5.8); w_b of eq. 5.7 falls from 1 (demonstrations only) to 0.
actor_critic_cell: &actor_critic_cell
  object_set: primitives
  num_objects: 20
  lateral_hinges: true
collect_ac_r0:
  round: 0
  attempts: 500                 # about 1.3 s per attempt on 2 cores (up to 8 tries each)
  seed: 40
  workers: 2
  executor: local
  address: null
  shard_attempts: 250
  policy: demonstrator
  cell:
    <<: *actor_critic_cell
    switch_after_failures: 3
collect_ac_r1:
  round: 1
  attempts: 2000
  seed: 41
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/actor_critic_r0
  strategy: prob:1
  action_noise: 2.0             # eq. 5.8's eps_a: b and c N(0, 0.2 rad), the spread round 1 needs (docs/results.md)
  cell: *actor_critic_cell
collect_ac_r2:
  round: 2
  attempts: 2000
  seed: 42
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/actor_critic_r1
  strategy: egreedy:0.1:prob:2:top:25
  action_noise: 0.5
  cell: *actor_critic_cell
label_actor_critic: &label_actor_critic
  collision_as_failure: true    # 5.3.3's default mode, with the pose where the approach stopped
  uniform_noise: 8              # eq. 5.6's negatives per demonstration, anywhere over the bin's floor
  pose_noise: 4                 # and at the demonstration's planar pose
  component_noise: 6            # and there with one of dz, b, c redrawn, 2 each (not in the thesis)
  seed: 0
label_actor_critic_ignore:      # Table 5.7's "ignore collisions"
  <<: *label_actor_critic
  collision_as_failure: false
train_actor_critic_r0: &train_actor_critic
  epochs: 40
  patience: 40                  # all 40 epochs, the step size annealed to 0: the validation
  learning_rate: 1.0e-3         # BCE jumps 0.23-0.55 from epoch to epoch at a constant one
  lr_schedule: cosine
  seed: 0
  channels: rgbd
  num_threads: 2
  actor_epochs: 20
  bc_weight: 1.0
train_actor_critic_r1:
  <<: *train_actor_critic
  bc_weight: 0.5
train_actor_critic_r2:               # eq. 5.7's w_b falls 1 -> 0.5 -> 0.25, not to 0: round 2's actor
  <<: *train_actor_critic           # at w_b 0 left the data for the tilt limit (docs/deviations.md)
  bc_weight: 0.25
evaluate_actor_critic:
  seed: 0
  trials: 5
  scenario_trials:
    primitives/10_of_20: 10
    primitives/1_of_1/corner: 20
  backend: auto
  oracle: lookahead
  cell: {lateral_hinges: true}
  variants:
    - name: actor_critic
      model: actor_critic
      scenarios: [primitives/1_of_1, primitives/5_of_5, primitives/5_of_20, primitives/10_of_20, primitives/15_of_20, primitives/1_of_1/corner, unknown_shapes/1_of_1, unknown_shapes/5_of_10]
    - name: model_based_check
      model: actor_critic
      collision_check: true
      scenarios: [primitives/10_of_20]
    - name: ignore_collisions
      model: ignore_collisions
      scenarios: [primitives/10_of_20]
    - name: bc_weight_0
      model: actor_critic
      bc_weight: 0.0
      scenarios: [primitives/10_of_20]
    - name: bc_weight_0.5
      model: actor_critic
      bc_weight: 0.5
      scenarios: [primitives/10_of_20]
    - name: bc_weight_1
      model: actor_critic
      bc_weight: 1.0
      scenarios: [primitives/10_of_20]
    - name: demonstrations
      model: demonstrations
      scenarios: [primitives/10_of_20]
    - name: planar
      model: planar
      cell: {lateral_hinges: false}
      scenarios: [primitives/1_of_1, primitives/10_of_20, primitives/1_of_1/corner, unknown_shapes/1_of_1, unknown_shapes/5_of_10]

# Pre-grasping manipulation (section 5.4): the small bin (18 x 28 cm), cubes and cylinders
# arranged against walls, in corners and packed together. Three grasp rounds there first
# (3000 attempts with the final grasp model, then 4000 and 4000 on-policy with the small-bin
# model of the round before; each model is retrained on all grasps, 22 000 in the end), then
# 8000 shifts with 1-10 objects per episode (the thesis recorded 2500; simulated shifts are
# cheap, and on 2500 the shift network stayed at the constant prediction): random shifts
# near objects first, then the combined model's shifts with the exploration of 5.4.1.
shift_cell: &shift_cell
  object_set: blocks
  num_objects: 10
  bin_inner_m: [0.28, 0.18, 0.09]
  shifts_per_episode: 10
collect_grasp_shift_r0:       # grasping in the small bin, objects in hard positions
  round: 4
  attempts: 3000
  seed: 12
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp
  strategy: egreedy:0.3:prob:2:top:25
  cell:
    <<: *shift_cell
    arrange_objects: true
collect_grasp_shift_r1:       # on-policy: the small-bin model corrects its own false positives
  round: 5
  attempts: 4000
  seed: 13
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_shift_r0
  strategy: egreedy:0.3:prob:2:top:25
  cell:
    <<: *shift_cell
    arrange_objects: true
collect_grasp_shift_r2:       # on-policy again, with the model of round 1
  round: 6
  attempts: 4000
  seed: 14
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/grasp_shift_r1
  strategy: egreedy:0.3:prob:2:top:25
  cell:
    <<: *shift_cell
    arrange_objects: true
train_grasp_shift: &train_grasp_shift  # the small-bin models of rounds 0 and 1, on all grasps so far
  <<: *train_grasp
  bin_size_m: [0.28, 0.18, 0.09]
train_grasp_shift_final:      # the last one, which labels the shifts and is deployed: 20 epochs
  <<: *train_grasp_shift      # annealed to 0; at a constant 1e-3 its validation BCE jumped
  epochs: 20                  # 0.36 -> 0.71 -> 0.46 between epochs and early stopping kept
  patience: 20                # epoch 1 of 9
  lr_schedule: cosine
collect_shift_r0:
  task: shift
  round: 0
  attempts: 4000
  seed: 10
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: random
  cell: *shift_cell
collect_shift_r1:
  task: shift
  round: 1
  attempts: 4000
  seed: 11
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: model
  model: data/models/shift_r0
  strategy: egreedy:0.2:prob:4:top:10
  cell: *shift_cell

label_shift:
  window_m: 0.13              # eq. 5.10: about 50 % larger than the gripper
  bin_inner_m: [0.28, 0.18, 0.09]
  backend: auto

train_shift:
  epochs: 30                  # annealed to 0 (cosine), all epochs run: at a constant 1e-3 the
  patience: 30                # validation MSE jumped 0.0025 <-> 0.0041 between epochs
  lr_schedule: cosine
  learning_rate: 1.0e-3
  weight_decay: 0.0           # the grasp training's 0.01 outweighs an MSE of about 1e-3
  seed: 0
  channels: rgbd
  num_threads: 2
  bin_size_m: [0.28, 0.18, 0.09]

evaluate_shift:
  seed: 0
  trials: 5
  backend: auto
  grasp_threshold: sweep      # psi_g of Fig. 5.29: the sweep's best (thesis: 0.75)
  shift_threshold: 0.6        # rho_s
  scenarios:
    - blocks/1_of_1
    - blocks/1_of_1/non_graspable
    - blocks/10_of_10
    - blocks/10_of_20
    - blocks/20_of_20
    - unknown_shapes/1_of_1/non_graspable
    - unknown_hulls/1_of_1/non_graspable
  sweep_scenario: blocks/10_of_10
  sweep_thresholds: [0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8]
  sweep_trials: 2
  repeat_guard_m: 0.02         # not Fig. 5.29: no retry of an action that left the bin as it was
  compare_without_guard: [blocks/10_of_10, blocks/20_of_20]
  oracle: lookahead            # the cell's ceiling on the same trials: grasps, and shifts of what it cannot grasp
  cell:
    bin_inner_m: [0.28, 0.18, 0.09]

# Semantic grasping (section 5.5): grasping with the final grasp model (Top(5), as the thesis
# collected) from a bin of the trained classes; every grasped object is set down on the
# object table and imaged. About 440 successful grasps (thesis: 400) with object images.
collect_semantic:
  task: semantic
  round: 5
  attempts: 2500
  seed: 20
  workers: 2
  executor: local
  address: null
  shard_attempts: 250
  policy: model
  model: data/models/grasp
  strategy: top:5
  cell:
    object_set: semantic
    num_objects: 12

label_contrastive:
  negatives_per_positive: 3   # eq. 5.12: window and object image of different grasps
  seed: 0

train_semantic:
  epochs: 20                  # annealed to 0 (cosine), all epochs run
  patience: 20
  lr_schedule: cosine
  learning_rate: 1.0e-3
  head_learning_rate: 1.0e-2  # the fresh object head takes larger steps than the trained branch
  monitor: object_bce         # the grasp BCE's jumps hid the object BCE from early stopping
  weight_decay: 0.0           # the grasp training's 0.01 keeps the object head from learning
  pretrain_epochs: 30
  seed: 0
  num_threads: 2

evaluate_semantic:
  seed: 0
  trials: 20
  scenario_trials:            # the headline scenario rests on >= 100 attempts (issue 15)
    semantic/1_of_6: 90        # 50 trials took 64 attempts
  backend: auto
  object_weight: 0.5          # omega_o of Fig. 5.35 (eq. 5.11 with omega = 1 - omega_o)
  scenarios:                  # Table 5.11
    - semantic/1_of_6
    - semantic/1_of_15
    - semantic/15_of_15
    - colored_cubes/1_of_6
    - semantic_unknown/1_of_6
  sweep_scenario: semantic/1_of_3   # Fig. 5.35
  sweep_weights: [0.0, 0.25, 0.5, 0.75, 1.0]
  sweep_trials: 10
  oracle: lookahead           # the cell's ceiling, same trials: grasps of the target class only

# Pick-and-place (chapter 6): place_blocks (cubes, cuboids and cylinders of 2.5-5 cm, section
# 6.7.1) in the grasp bin; the cell places them one by one into the other bin and the bins
# swap when one is empty. Round 0 grasps with the final grasp model and places at random
# (section 6.6); round 1 runs the pick-and-place model of round 0 with Prob(200).
place_cell: &place_cell
  object_set: place_blocks
  num_objects: 8
collect_place_r0:
  task: place
  round: 0
  attempts: 4000
  seed: 30
  workers: 2
  executor: local
  address: null
  shard_attempts: 500
  policy: grasp_model
  model: data/models/grasp
  strategy: egreedy:0.3:prob:2:top:25   # top:5 repeats failing grasps: 7.3 % of 4000
  cell: *place_cell
collect_place_r1:
  task: place
  round: 1
  attempts: 1000
  seed: 31
  workers: 2
  executor: local
  address: null
  shard_attempts: 250
  policy: model
  model: data/models/place_r0
  strategy: prob:200
  cell: *place_cell

label_hindsight:              # section 6.4
  further_hindsight_steps: 3
  augmented_per_place: 2
  other_per_place: 3          # other hindsight: another pick-and-place's pair (negative)
  jiggle_max_m: 0.01          # augmented hindsight: at least 1 mm or 3 degrees, at most 1 cm
  jiggle_max_rad: 1.5708      # and any turn: the object at its place, turned
  coarse_per_place: 2         # and 2 copies up to 5 cm and 90 degrees off: the object half in view
  coarse_jiggle_max_m: 0.05
  coarse_jiggle_max_rad: 1.5708
  seed: 0

train_place:                  # section 6.7.1
  epochs: 15
  batch_size: 64
  learning_rate: 2.0e-4
  channels: depth
  confident_learning_epoch: 8
  confident_threshold: 0.7
  augment: true               # mirror x and y of all windows of a sample together
  weight_decay: 0.0
  positive_weight: 1.0
  monitor: val_place_error_mm_median  # keep the epoch whose argmax lands nearest the executed place
  place_error_places: 100     # validation places the offline place error is measured on
  seed: 0
  num_threads: 2

evaluate_place:               # Figs. 6.8, 6.10, 6.11
  seed: 0
  trials: 5
  isolated_trials: 100        # isolated objects: the headline error rests on 100 trials per mode
  clutter: 5
  object_sets: [place_blocks, unknown_shapes]
  selection_trials: 10
  multi_step_trials: 3
  multi_step_objects: 3
  insertion_trials: 2         # Table 6.1: per shape, mode and setting
  proposals: 200
  max_grasp_attempts: 3
  backend: torch
  cell:
    object_set: place_blocks
