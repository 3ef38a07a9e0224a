# Embedded default parameters: `make repro` (dvc repro) runs on these.
# Each top-level section is one stage's config; unknown keys fail loudly.
collect:
  attempts: 1000        # grasp attempts in round 0 (random policy)
  seed: 0
  workers: 2
  shard_attempts: 500   # one MCAP file per shard
  policy: random
  cell:                 # sim_collect.config.CellConfig fields
    object_set: primitives
    num_objects: 20
