stages:
  collect:
    cmd: python -m stages.collect --params params.yaml --out data/raw
    deps:
      - sim_collect
      - pipeline/messages.py
      - pipeline/geometry.py
      - pipeline/grasp_height.py
      - stages/collect.py
    params:
      - collect
    outs:
      - data/raw
    metrics:
      - data/metrics/collect.json:
          cache: false
