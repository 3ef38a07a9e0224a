# The self-supervised loop (thesis sections 4.1, 5.1.3) unrolled into rounds:
# round 0 collects at random; round N collects with the model exported in round N-1, then
# converts, labels and retrains on everything collected so far. The last round's model is
# exported to data/models/grasp and evaluated in closed loop.
stages:
  collect_r0:
    cmd: python -m stages.collect --params params.yaml --section collect_r0 --out data/raw/r0 --metrics data/metrics/collect_r0.json
    deps: [sim_collect, pipeline/geometry.py, pipeline/messages.py, pipeline/grasp_height.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/collect.py]
    params: [collect_r0]
    outs: [data/raw/r0]
    metrics:
      - data/metrics/collect_r0.json: {cache: false}
  convert_r0:
    cmd: python -m stages.convert --params params.yaml --raw data/raw/r0 --out data/tuples/r0.parquet --report data/metrics/convert_r0.json -q
    deps: [data/raw/r0, pipeline/convert.py, pipeline/schema.py, pipeline/messages.py, pipeline/geometry.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/convert.py]
    params: [convert]
    outs: [data/tuples/r0.parquet]
    metrics:
      - data/metrics/convert_r0.json: {cache: false}
  label_grasp_r0:
    cmd: python -m stages.label_grasp --params params.yaml --tuples data/tuples/r0.parquet --out data/labels/grasp_r0.parquet
    deps: [data/tuples/r0.parquet, pipeline/labels, pipeline/schema.py, pipeline/messages.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/label_grasp.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r0.parquet]
  train_grasp_r0:
    cmd: python -m stages.train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r0.parquet --labels data/labels/grasp_r0.parquet --out data/train/grasp_r0
    deps: [data/tuples/r0.parquet, data/labels/grasp_r0.parquet, pipeline/training, pipeline/networks.py, pipeline/windows.py, pipeline/schema.py, pipeline/labels, pipeline/artifacts.py, pipeline/geometry.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r0]
  export_r0:
    cmd: python -m stages.export --model data/train/grasp_r0 --out data/models/grasp_r0
    deps: [data/train/grasp_r0, pipeline/export.py, pipeline/artifacts.py, pipeline/networks.py, stages/export.py]
    outs: [data/models/grasp_r0]

  collect_r1:
    cmd: python -m stages.collect --params params.yaml --section collect_r1 --out data/raw/r1 --metrics data/metrics/collect_r1.json
    deps: [sim_collect, pipeline/geometry.py, pipeline/messages.py, pipeline/grasp_height.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, pipeline/controller.py, pipeline/selection.py, pipeline/windows.py, pipeline/networks.py, pipeline/artifacts.py, pipeline/convert.py, stages/collect.py, data/models/grasp_r0]
    params: [collect_r1]
    outs: [data/raw/r1]
    metrics:
      - data/metrics/collect_r1.json: {cache: false}
  convert_r1:
    cmd: python -m stages.convert --params params.yaml --raw data/raw/r0 data/raw/r1 --out data/tuples/r1.parquet --report data/metrics/convert_r1.json -q
    deps: [data/raw/r0, data/raw/r1, pipeline/convert.py, pipeline/schema.py, pipeline/messages.py, pipeline/geometry.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/convert.py]
    params: [convert]
    outs: [data/tuples/r1.parquet]
    metrics:
      - data/metrics/convert_r1.json: {cache: false}
  label_grasp_r1:
    cmd: python -m stages.label_grasp --params params.yaml --tuples data/tuples/r1.parquet --out data/labels/grasp_r1.parquet
    deps: [data/tuples/r1.parquet, pipeline/labels, pipeline/schema.py, pipeline/messages.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/label_grasp.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r1.parquet]
  train_grasp_r1:
    cmd: python -m stages.train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r1.parquet --labels data/labels/grasp_r1.parquet --out data/train/grasp_r1
    deps: [data/tuples/r1.parquet, data/labels/grasp_r1.parquet, pipeline/training, pipeline/networks.py, pipeline/windows.py, pipeline/schema.py, pipeline/labels, pipeline/artifacts.py, pipeline/geometry.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r1]
  export_r1:
    cmd: python -m stages.export --model data/train/grasp_r1 --out data/models/grasp_r1
    deps: [data/train/grasp_r1, pipeline/export.py, pipeline/artifacts.py, pipeline/networks.py, stages/export.py]
    outs: [data/models/grasp_r1]

  collect_r2:
    cmd: python -m stages.collect --params params.yaml --section collect_r2 --out data/raw/r2 --metrics data/metrics/collect_r2.json
    deps: [sim_collect, pipeline/geometry.py, pipeline/messages.py, pipeline/grasp_height.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, pipeline/controller.py, pipeline/selection.py, pipeline/windows.py, pipeline/networks.py, pipeline/artifacts.py, pipeline/convert.py, stages/collect.py, data/models/grasp_r1]
    params: [collect_r2]
    outs: [data/raw/r2]
    metrics:
      - data/metrics/collect_r2.json: {cache: false}
  convert_r2:
    cmd: python -m stages.convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 --out data/tuples/r2.parquet --report data/metrics/convert_r2.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, pipeline/convert.py, pipeline/schema.py, pipeline/messages.py, pipeline/geometry.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/convert.py]
    params: [convert]
    outs: [data/tuples/r2.parquet]
    metrics:
      - data/metrics/convert_r2.json: {cache: false}
  label_grasp_r2:
    cmd: python -m stages.label_grasp --params params.yaml --tuples data/tuples/r2.parquet --out data/labels/grasp_r2.parquet
    deps: [data/tuples/r2.parquet, pipeline/labels, pipeline/schema.py, pipeline/messages.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/label_grasp.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r2.parquet]
  train_grasp_r2:
    cmd: python -m stages.train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r2.parquet --labels data/labels/grasp_r2.parquet --out data/train/grasp_r2
    deps: [data/tuples/r2.parquet, data/labels/grasp_r2.parquet, pipeline/training, pipeline/networks.py, pipeline/windows.py, pipeline/schema.py, pipeline/labels, pipeline/artifacts.py, pipeline/geometry.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r2]
  export_r2:
    cmd: python -m stages.export --model data/train/grasp_r2 --out data/models/grasp_r2
    deps: [data/train/grasp_r2, pipeline/export.py, pipeline/artifacts.py, pipeline/networks.py, stages/export.py]
    outs: [data/models/grasp_r2]

  collect_r3:
    cmd: python -m stages.collect --params params.yaml --section collect_r3 --out data/raw/r3 --metrics data/metrics/collect_r3.json
    deps: [sim_collect, pipeline/geometry.py, pipeline/messages.py, pipeline/grasp_height.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, pipeline/controller.py, pipeline/selection.py, pipeline/windows.py, pipeline/networks.py, pipeline/artifacts.py, pipeline/convert.py, stages/collect.py, data/models/grasp_r2]
    params: [collect_r3]
    outs: [data/raw/r3]
    metrics:
      - data/metrics/collect_r3.json: {cache: false}
  convert_r3:
    cmd: python -m stages.convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 data/raw/r3 --out data/tuples/r3.parquet --report data/metrics/convert_r3.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, data/raw/r3, pipeline/convert.py, pipeline/schema.py, pipeline/messages.py, pipeline/geometry.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/convert.py]
    params: [convert]
    outs: [data/tuples/r3.parquet]
    metrics:
      - data/metrics/convert_r3.json: {cache: false}
  label_grasp_r3:
    cmd: python -m stages.label_grasp --params params.yaml --tuples data/tuples/r3.parquet --out data/labels/grasp_r3.parquet
    deps: [data/tuples/r3.parquet, pipeline/labels, pipeline/schema.py, pipeline/messages.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/label_grasp.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r3.parquet]
  train_grasp_r3:
    cmd: python -m stages.train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r3.parquet --labels data/labels/grasp_r3.parquet --out data/train/grasp_r3
    deps: [data/tuples/r3.parquet, data/labels/grasp_r3.parquet, pipeline/training, pipeline/networks.py, pipeline/windows.py, pipeline/schema.py, pipeline/labels, pipeline/artifacts.py, pipeline/geometry.py, pipeline/provenance.py, pipeline/config.py, pipeline/atomic.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r3]
  export:
    cmd: python -m stages.export --model data/train/grasp_r3 --out data/models/grasp
    deps: [data/train/grasp_r3, pipeline/export.py, pipeline/artifacts.py, pipeline/networks.py, stages/export.py]
    outs: [data/models/grasp]

  evaluate_grasp:
    cmd: >-
      python -m stages.evaluate_grasp --params params.yaml --model data/models/grasp --out data/reports/grasp
      --rounds data/metrics/collect_r0.json:data/train/grasp_r0
      data/metrics/collect_r1.json:data/train/grasp_r1
      data/metrics/collect_r2.json:data/train/grasp_r2
      data/metrics/collect_r3.json:data/train/grasp_r3
      --tuples data/tuples/r3.parquet --labels data/labels/grasp_r3.parquet
    deps: [data/tuples/r3.parquet, data/labels/grasp_r3.parquet, data/models/grasp, sim_collect, pipeline, stages/evaluate_grasp.py, data/train/grasp_r0, data/train/grasp_r1, data/train/grasp_r2, data/train/grasp_r3, data/metrics/collect_r0.json, data/metrics/collect_r1.json, data/metrics/collect_r2.json, data/metrics/collect_r3.json]
    params: [evaluate_grasp]
    outs:
      - data/reports/grasp/report.md
      - data/reports/grasp/heatmaps.png
      - data/reports/grasp/resolution.png
      - data/reports/grasp/dataset_size.png
    metrics:
      - data/reports/grasp/metrics.json: {cache: false}
