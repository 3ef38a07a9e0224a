# Thesis-scale profile (Fig. 5.5: about 25 000 grasp attempts; 20 trials per scenario). An
# overlay: only the values that differ from params.yaml; everything else is the default's.
#   make repro PROFILE=profiles/thesis.yaml
# merges it over params.yaml into the run folder runs/thesis (a git worktree of HEAD that
# shares the DVC cache) and runs `dvc repro` there; params.yaml is never written.

collect_r0: {attempts: 5000}
collect_r1: {attempts: 7500}
collect_r2: {attempts: 7500}
collect_r3: {attempts: 5000, strategy: "egreedy:0.2:prob:2:top:25"}
evaluate_grasp:                 # the headline scenarios on about 200 attempts each
  trials: 20
  scenario_trials: {primitives/5_of_20: 40, primitives/10_of_20: 20}

collect_6dof_r0: {attempts: 4000}       # section 5.2.4: 27 000 attempts, random for 4000
collect_6dof_r1: {attempts: 7000}
collect_6dof_r2: {attempts: 7000}
collect_6dof_r3: {attempts: 9000}
evaluate_6dof:
  trials: 20
  scenario_trials: {primitives/5_of_20: 40, primitives/20_of_30: 10, primitives/1_of_1/corner: 40}

collect_ac_r0: {attempts: 5000}          # section 5.3.3: 2000 demonstrations, then 38 000
collect_ac_r1: {attempts: 18000}         # self-supervised attempts
collect_ac_r2: {attempts: 20000}
evaluate_actor_critic:
  trials: 20
  scenario_trials: {primitives/10_of_20: 20, primitives/1_of_1/corner: 40}

collect_grasp_shift_r0: {attempts: 5000}
collect_grasp_shift_r1: {attempts: 5000}
collect_grasp_shift_r2: {attempts: 5000}
collect_shift_r0: {attempts: 1250, shard_attempts: 250}
collect_shift_r1: {attempts: 1250, shard_attempts: 250}
evaluate_shift: {trials: 20, sweep_trials: 5}

train_semantic: {epochs: 40, patience: 8}
evaluate_semantic: {trials: 52, sweep_trials: 20}   # 52-66 attempts per row of Table 5.11

collect_place_r0: {attempts: 12000}
collect_place_r1: {attempts: 8000, shard_attempts: 500}
train_place: {epochs: 150, confident_learning_epoch: 100}
evaluate_place: {trials: 25, selection_trials: 50, multi_step_trials: 10, insertion_trials: 10}
