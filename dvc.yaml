# Written by `python -m stages.graph` from stages/chains.py: edit that, not this file.
stages:
  # The self-supervised loop (thesis sections 4.1, 5.1.3) unrolled into rounds:
  # round 0 collects at random; round N collects with the model exported in round N-1, then
  # converts, labels and retrains on everything collected so far. The last round's model is
  # exported to data/models/grasp and evaluated in closed loop.
  collect_r0:
    cmd: python -m stages.timed collect_r0 collect --params params.yaml --section collect_r0 --out data/raw/r0 --metrics data/metrics/collect_r0.json
    deps: [pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_r0]
    outs: [data/raw/r0]
    metrics:
      - data/metrics/collect_r0.json: {cache: false}
      - data/metrics/times/collect_r0.json: {cache: false}
  convert_r0:
    cmd: python -m stages.timed convert_r0 convert --params params.yaml --raw data/raw/r0 --out data/tuples/r0.parquet --report data/metrics/convert_r0.json -q
    deps: [data/raw/r0, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/r0.parquet]
    metrics:
      - data/metrics/convert_r0.json: {cache: false}
      - data/metrics/times/convert_r0.json: {cache: false}
  label_grasp_r0:
    cmd: python -m stages.timed label_grasp_r0 label_grasp --params params.yaml --tuples data/tuples/r0.parquet --exclusions data/exclusions.json --out data/labels/grasp_r0.parquet
    deps: [data/tuples/r0.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r0.parquet]
    metrics:
      - data/metrics/times/label_grasp_r0.json: {cache: false}
  train_grasp_r0:
    cmd: python -m stages.timed train_grasp_r0 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r0.parquet --labels data/labels/grasp_r0.parquet --out data/train/grasp_r0
    deps: [data/tuples/r0.parquet, data/labels/grasp_r0.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r0]
    metrics:
      - data/metrics/times/train_grasp_r0.json: {cache: false}
  export_r0:
    cmd: python -m stages.timed export_r0 export --model data/train/grasp_r0 --out data/models/grasp_r0 --calibration data/tuples/r0.parquet
    deps: [data/train/grasp_r0, data/tuples/r0.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_r0]
    metrics:
      - data/metrics/times/export_r0.json: {cache: false}
  collect_r1:
    cmd: python -m stages.timed collect_r1 collect --params params.yaml --section collect_r1 --out data/raw/r1 --metrics data/metrics/collect_r1.json
    deps: [data/models/grasp_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_r1]
    outs: [data/raw/r1]
    metrics:
      - data/metrics/collect_r1.json: {cache: false}
      - data/metrics/times/collect_r1.json: {cache: false}
  convert_r1:
    cmd: python -m stages.timed convert_r1 convert --params params.yaml --raw data/raw/r0 data/raw/r1 --out data/tuples/r1.parquet --report data/metrics/convert_r1.json -q
    deps: [data/raw/r0, data/raw/r1, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/r1.parquet]
    metrics:
      - data/metrics/convert_r1.json: {cache: false}
      - data/metrics/times/convert_r1.json: {cache: false}
  label_grasp_r1:
    cmd: python -m stages.timed label_grasp_r1 label_grasp --params params.yaml --tuples data/tuples/r1.parquet --exclusions data/exclusions.json --out data/labels/grasp_r1.parquet
    deps: [data/tuples/r1.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r1.parquet]
    metrics:
      - data/metrics/times/label_grasp_r1.json: {cache: false}
  train_grasp_r1:
    cmd: python -m stages.timed train_grasp_r1 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r1.parquet --labels data/labels/grasp_r1.parquet --out data/train/grasp_r1
    deps: [data/tuples/r1.parquet, data/labels/grasp_r1.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r1]
    metrics:
      - data/metrics/times/train_grasp_r1.json: {cache: false}
  export_r1:
    cmd: python -m stages.timed export_r1 export --model data/train/grasp_r1 --out data/models/grasp_r1 --calibration data/tuples/r1.parquet
    deps: [data/train/grasp_r1, data/tuples/r1.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_r1]
    metrics:
      - data/metrics/times/export_r1.json: {cache: false}
  collect_r2:
    cmd: python -m stages.timed collect_r2 collect --params params.yaml --section collect_r2 --out data/raw/r2 --metrics data/metrics/collect_r2.json
    deps: [data/models/grasp_r1, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_r2]
    outs: [data/raw/r2]
    metrics:
      - data/metrics/collect_r2.json: {cache: false}
      - data/metrics/times/collect_r2.json: {cache: false}
  convert_r2:
    cmd: python -m stages.timed convert_r2 convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 --out data/tuples/r2.parquet --report data/metrics/convert_r2.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/r2.parquet]
    metrics:
      - data/metrics/convert_r2.json: {cache: false}
      - data/metrics/times/convert_r2.json: {cache: false}
  label_grasp_r2:
    cmd: python -m stages.timed label_grasp_r2 label_grasp --params params.yaml --tuples data/tuples/r2.parquet --exclusions data/exclusions.json --out data/labels/grasp_r2.parquet
    deps: [data/tuples/r2.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r2.parquet]
    metrics:
      - data/metrics/times/label_grasp_r2.json: {cache: false}
  train_grasp_r2:
    cmd: python -m stages.timed train_grasp_r2 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r2.parquet --labels data/labels/grasp_r2.parquet --out data/train/grasp_r2
    deps: [data/tuples/r2.parquet, data/labels/grasp_r2.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r2]
    metrics:
      - data/metrics/times/train_grasp_r2.json: {cache: false}
  export_r2:
    cmd: python -m stages.timed export_r2 export --model data/train/grasp_r2 --out data/models/grasp_r2 --calibration data/tuples/r2.parquet
    deps: [data/train/grasp_r2, data/tuples/r2.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_r2]
    metrics:
      - data/metrics/times/export_r2.json: {cache: false}
  collect_r3:
    cmd: python -m stages.timed collect_r3 collect --params params.yaml --section collect_r3 --out data/raw/r3 --metrics data/metrics/collect_r3.json
    deps: [data/models/grasp_r2, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_r3]
    outs: [data/raw/r3]
    metrics:
      - data/metrics/collect_r3.json: {cache: false}
      - data/metrics/times/collect_r3.json: {cache: false}
  convert_r3:
    cmd: python -m stages.timed convert_r3 convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 data/raw/r3 --out data/tuples/r3.parquet --report data/metrics/convert_r3.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, data/raw/r3, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/r3.parquet]
    metrics:
      - data/metrics/convert_r3.json: {cache: false}
      - data/metrics/times/convert_r3.json: {cache: false}
  label_grasp_r3:
    cmd: python -m stages.timed label_grasp_r3 label_grasp --params params.yaml --tuples data/tuples/r3.parquet --exclusions data/exclusions.json --out data/labels/grasp_r3.parquet
    deps: [data/tuples/r3.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_r3.parquet]
    metrics:
      - data/metrics/times/label_grasp_r3.json: {cache: false}
  train_grasp_r3:
    cmd: python -m stages.timed train_grasp_r3 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r3.parquet --labels data/labels/grasp_r3.parquet --out data/train/grasp_r3
    deps: [data/tuples/r3.parquet, data/labels/grasp_r3.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_r3]
    metrics:
      - data/metrics/times/train_grasp_r3.json: {cache: false}
  export:
    cmd: python -m stages.timed export export --model data/train/grasp_r3 --out data/models/grasp --calibration data/tuples/r3.parquet
    deps: [data/train/grasp_r3, data/tuples/r3.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp]
    metrics:
      - data/metrics/times/export.json: {cache: false}
  evaluate_grasp:
    cmd: python -m stages.timed evaluate_grasp evaluate_grasp --params params.yaml --model data/models/grasp --out data/reports/grasp --rounds data/metrics/collect_r0.json:data/train/grasp_r0 data/metrics/collect_r1.json:data/train/grasp_r1 data/metrics/collect_r2.json:data/train/grasp_r2 data/metrics/collect_r3.json:data/train/grasp_r3 --tuples data/tuples/r3.parquet --labels data/labels/grasp_r3.parquet
    deps: [data/tuples/r3.parquet, data/labels/grasp_r3.parquet, data/models/grasp, data/train/grasp_r0, data/train/grasp_r1, data/train/grasp_r2, data/train/grasp_r3, data/metrics/collect_r0.json, data/metrics/collect_r1.json, data/metrics/collect_r2.json, data/metrics/collect_r3.json, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/reports/__init__.py, pipeline/reports/common.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/evaluation.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/report.py, pipeline/training/__init__.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/config.py, sim_collect/evaluate.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/primitives.py, sim_collect/scene.py, stages/__init__.py, stages/evaluate_grasp.py, stages/params.py]
    params: [evaluate_grasp]
    outs:
      - data/reports/grasp/report.md: {cache: false}
    plots:
      - data/reports/grasp/heatmaps.png: {cache: false}
      - data/reports/grasp/resolution.png: {cache: false}
      - data/reports/grasp/dataset_size.png: {cache: false}
    metrics:
      - data/reports/grasp/metrics.json: {cache: false}
      - data/metrics/times/evaluate_grasp.json: {cache: false}

  # 6-DoF grasping with model-based adaptive primitives (section 5.2): the same rounds in the cell
  # with lateral hinges, every grasp the planar choice completed planar first (the planar pose
  # where the hand clears the depth image, else the least clearing tilt, 5.2.3), so the planar
  # network learns the rewards of completed grasps; the last round trains on the planar chain's
  # last tuples too. Evaluated against the planar model, with normal and short fingers
  # (Table 5.2).
  collect_6dof_r0:
    cmd: python -m stages.timed collect_6dof_r0 collect --params params.yaml --section collect_6dof_r0 --out data/raw/6dof_r0 --metrics data/metrics/collect_6dof_r0.json
    deps: [pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_6dof_r0]
    outs: [data/raw/6dof_r0]
    metrics:
      - data/metrics/collect_6dof_r0.json: {cache: false}
      - data/metrics/times/collect_6dof_r0.json: {cache: false}
  convert_6dof_r0:
    cmd: python -m stages.timed convert_6dof_r0 convert --params params.yaml --raw data/raw/6dof_r0 --out data/tuples/6dof_r0.parquet --report data/metrics/convert_6dof_r0.json -q
    deps: [data/raw/6dof_r0, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/6dof_r0.parquet]
    metrics:
      - data/metrics/convert_6dof_r0.json: {cache: false}
      - data/metrics/times/convert_6dof_r0.json: {cache: false}
  label_grasp_6dof_r0:
    cmd: python -m stages.timed label_grasp_6dof_r0 label_grasp --params params.yaml --tuples data/tuples/6dof_r0.parquet --exclusions data/exclusions.json --out data/labels/grasp_6dof_r0.parquet
    deps: [data/tuples/6dof_r0.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_6dof_r0.parquet]
    metrics:
      - data/metrics/times/label_grasp_6dof_r0.json: {cache: false}
  train_grasp_6dof_r0:
    cmd: python -m stages.timed train_grasp_6dof_r0 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/6dof_r0.parquet --labels data/labels/grasp_6dof_r0.parquet --out data/train/grasp_6dof_r0
    deps: [data/tuples/6dof_r0.parquet, data/labels/grasp_6dof_r0.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_6dof_r0]
    metrics:
      - data/metrics/times/train_grasp_6dof_r0.json: {cache: false}
  export_6dof_r0:
    cmd: python -m stages.timed export_6dof_r0 export --model data/train/grasp_6dof_r0 --out data/models/grasp_6dof_r0 --calibration data/tuples/6dof_r0.parquet
    deps: [data/train/grasp_6dof_r0, data/tuples/6dof_r0.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_6dof_r0]
    metrics:
      - data/metrics/times/export_6dof_r0.json: {cache: false}
  collect_6dof_r1:
    cmd: python -m stages.timed collect_6dof_r1 collect --params params.yaml --section collect_6dof_r1 --out data/raw/6dof_r1 --metrics data/metrics/collect_6dof_r1.json
    deps: [data/models/grasp_6dof_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_6dof_r1]
    outs: [data/raw/6dof_r1]
    metrics:
      - data/metrics/collect_6dof_r1.json: {cache: false}
      - data/metrics/times/collect_6dof_r1.json: {cache: false}
  convert_6dof_r1:
    cmd: python -m stages.timed convert_6dof_r1 convert --params params.yaml --raw data/raw/6dof_r0 data/raw/6dof_r1 --out data/tuples/6dof_r1.parquet --report data/metrics/convert_6dof_r1.json -q
    deps: [data/raw/6dof_r0, data/raw/6dof_r1, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/6dof_r1.parquet]
    metrics:
      - data/metrics/convert_6dof_r1.json: {cache: false}
      - data/metrics/times/convert_6dof_r1.json: {cache: false}
  label_grasp_6dof_r1:
    cmd: python -m stages.timed label_grasp_6dof_r1 label_grasp --params params.yaml --tuples data/tuples/6dof_r1.parquet --exclusions data/exclusions.json --out data/labels/grasp_6dof_r1.parquet
    deps: [data/tuples/6dof_r1.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_6dof_r1.parquet]
    metrics:
      - data/metrics/times/label_grasp_6dof_r1.json: {cache: false}
  train_grasp_6dof_r1:
    cmd: python -m stages.timed train_grasp_6dof_r1 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/6dof_r1.parquet --labels data/labels/grasp_6dof_r1.parquet --out data/train/grasp_6dof_r1
    deps: [data/tuples/6dof_r1.parquet, data/labels/grasp_6dof_r1.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_6dof_r1]
    metrics:
      - data/metrics/times/train_grasp_6dof_r1.json: {cache: false}
  export_6dof_r1:
    cmd: python -m stages.timed export_6dof_r1 export --model data/train/grasp_6dof_r1 --out data/models/grasp_6dof_r1 --calibration data/tuples/6dof_r1.parquet
    deps: [data/train/grasp_6dof_r1, data/tuples/6dof_r1.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_6dof_r1]
    metrics:
      - data/metrics/times/export_6dof_r1.json: {cache: false}
  collect_6dof_r2:
    cmd: python -m stages.timed collect_6dof_r2 collect --params params.yaml --section collect_6dof_r2 --out data/raw/6dof_r2 --metrics data/metrics/collect_6dof_r2.json
    deps: [data/models/grasp_6dof_r1, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_6dof_r2]
    outs: [data/raw/6dof_r2]
    metrics:
      - data/metrics/collect_6dof_r2.json: {cache: false}
      - data/metrics/times/collect_6dof_r2.json: {cache: false}
  convert_6dof_r2:
    cmd: python -m stages.timed convert_6dof_r2 convert --params params.yaml --raw data/raw/6dof_r0 data/raw/6dof_r1 data/raw/6dof_r2 --out data/tuples/6dof_r2.parquet --report data/metrics/convert_6dof_r2.json -q
    deps: [data/raw/6dof_r0, data/raw/6dof_r1, data/raw/6dof_r2, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/6dof_r2.parquet]
    metrics:
      - data/metrics/convert_6dof_r2.json: {cache: false}
      - data/metrics/times/convert_6dof_r2.json: {cache: false}
  label_grasp_6dof_r2:
    cmd: python -m stages.timed label_grasp_6dof_r2 label_grasp --params params.yaml --tuples data/tuples/6dof_r2.parquet --exclusions data/exclusions.json --out data/labels/grasp_6dof_r2.parquet
    deps: [data/tuples/6dof_r2.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_6dof_r2.parquet]
    metrics:
      - data/metrics/times/label_grasp_6dof_r2.json: {cache: false}
  train_grasp_6dof_r2:
    cmd: python -m stages.timed train_grasp_6dof_r2 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/6dof_r2.parquet --labels data/labels/grasp_6dof_r2.parquet --out data/train/grasp_6dof_r2
    deps: [data/tuples/6dof_r2.parquet, data/labels/grasp_6dof_r2.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_6dof_r2]
    metrics:
      - data/metrics/times/train_grasp_6dof_r2.json: {cache: false}
  export_6dof_r2:
    cmd: python -m stages.timed export_6dof_r2 export --model data/train/grasp_6dof_r2 --out data/models/grasp_6dof_r2 --calibration data/tuples/6dof_r2.parquet
    deps: [data/train/grasp_6dof_r2, data/tuples/6dof_r2.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_6dof_r2]
    metrics:
      - data/metrics/times/export_6dof_r2.json: {cache: false}
  collect_6dof_r3:
    cmd: python -m stages.timed collect_6dof_r3 collect --params params.yaml --section collect_6dof_r3 --out data/raw/6dof_r3 --metrics data/metrics/collect_6dof_r3.json
    deps: [data/models/grasp_6dof_r2, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_6dof_r3]
    outs: [data/raw/6dof_r3]
    metrics:
      - data/metrics/collect_6dof_r3.json: {cache: false}
      - data/metrics/times/collect_6dof_r3.json: {cache: false}
  convert_6dof_r3:
    cmd: python -m stages.timed convert_6dof_r3 convert --params params.yaml --raw data/raw/6dof_r0 data/raw/6dof_r1 data/raw/6dof_r2 data/raw/6dof_r3 --out data/tuples/6dof_r3.parquet --report data/metrics/convert_6dof_r3.json -q
    deps: [data/raw/6dof_r0, data/raw/6dof_r1, data/raw/6dof_r2, data/raw/6dof_r3, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/6dof_r3.parquet]
    metrics:
      - data/metrics/convert_6dof_r3.json: {cache: false}
      - data/metrics/times/convert_6dof_r3.json: {cache: false}
  label_grasp_6dof_r3:
    cmd: python -m stages.timed label_grasp_6dof_r3 label_grasp --params params.yaml --tuples data/tuples/6dof_r3.parquet --exclusions data/exclusions.json --out data/labels/grasp_6dof_r3.parquet
    deps: [data/tuples/6dof_r3.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_6dof_r3.parquet]
    metrics:
      - data/metrics/times/label_grasp_6dof_r3.json: {cache: false}
  train_grasp_6dof_r3:
    cmd: python -m stages.timed train_grasp_6dof_r3 train_grasp --params params.yaml --section train_grasp --tuples data/tuples/r3.parquet --labels data/labels/grasp_r3.parquet --tuples data/tuples/6dof_r3.parquet --labels data/labels/grasp_6dof_r3.parquet --out data/train/grasp_6dof_r3
    deps: [data/tuples/r3.parquet, data/labels/grasp_r3.parquet, data/tuples/6dof_r3.parquet, data/labels/grasp_6dof_r3.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp]
    outs: [data/train/grasp_6dof_r3]
    metrics:
      - data/metrics/times/train_grasp_6dof_r3.json: {cache: false}
  export_6dof:
    cmd: python -m stages.timed export_6dof export --model data/train/grasp_6dof_r3 --out data/models/grasp_6dof --calibration data/tuples/6dof_r3.parquet
    deps: [data/train/grasp_6dof_r3, data/tuples/6dof_r3.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_6dof]
    metrics:
      - data/metrics/times/export_6dof.json: {cache: false}
  evaluate_6dof:
    cmd: python -m stages.timed evaluate_6dof evaluate_6dof --params params.yaml --model data/models/grasp_6dof --planar-model data/models/grasp --tuples data/tuples/6dof_r3.parquet --out data/reports/six_dof
    deps: [data/models/grasp_6dof, data/models/grasp, data/tuples/6dof_r3.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/reports/__init__.py, pipeline/reports/common.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/evaluation.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/six_dof/__init__.py, pipeline/tasks/six_dof/report.py, pipeline/training/__init__.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/config.py, sim_collect/evaluate.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/primitives.py, sim_collect/scene.py, sim_collect/variants.py, stages/__init__.py, stages/evaluate_6dof.py, stages/params.py, stages/timed.py]
    params: [evaluate_6dof]
    outs:
      - data/reports/six_dof/report.md: {cache: false}
    plots:
      - data/reports/six_dof/tilt_histograms.png: {cache: false}
    metrics:
      - data/reports/six_dof/metrics.json: {cache: false}
      - data/metrics/times/evaluate_6dof.json: {cache: false}

  # 6-DoF grasping with the fully convolutional actor-critic (section 5.3): round 0 records the
  # scripted demonstrator's grasps in the cell with lateral hinges (standing in for the human
  # demonstrations); each round labels r_g and r_b (eq. 5.5, 5.6), trains the critic and then the
  # actor at a w_b annealed from 1 to 0 (eq. 5.7), and the next round collects with it (Prob(n),
  # the action noise of eq. 5.8). A twin of the last model learns without collisions as failures
  # (Table 5.7); evaluated against the planar model (Tables 5.5-5.7, Fig. 5.24).
  collect_ac_r0:
    cmd: python -m stages.timed collect_ac_r0 collect --params params.yaml --section collect_ac_r0 --out data/raw/ac_r0 --metrics data/metrics/collect_ac_r0.json
    deps: [pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_ac_r0]
    outs: [data/raw/ac_r0]
    metrics:
      - data/metrics/collect_ac_r0.json: {cache: false}
      - data/metrics/times/collect_ac_r0.json: {cache: false}
  convert_ac_r0:
    cmd: python -m stages.timed convert_ac_r0 convert --params params.yaml --raw data/raw/ac_r0 --out data/tuples/ac_r0.parquet --report data/metrics/convert_ac_r0.json -q
    deps: [data/raw/ac_r0, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/ac_r0.parquet]
    metrics:
      - data/metrics/convert_ac_r0.json: {cache: false}
      - data/metrics/times/convert_ac_r0.json: {cache: false}
  label_actor_critic_r0:
    cmd: python -m stages.timed label_actor_critic_r0 label_actor_critic --params params.yaml --section label_actor_critic --tuples data/tuples/ac_r0.parquet --exclusions data/exclusions.json --out data/labels/actor_critic_r0.parquet
    deps: [data/tuples/ac_r0.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, stages/__init__.py, stages/label_actor_critic.py, stages/params.py]
    params: [label_actor_critic]
    outs: [data/labels/actor_critic_r0.parquet]
    metrics:
      - data/metrics/times/label_actor_critic_r0.json: {cache: false}
  train_actor_critic_r0:
    cmd: python -m stages.timed train_actor_critic_r0 train_actor_critic --params params.yaml --section train_actor_critic_r0 --tuples data/tuples/ac_r0.parquet --labels data/labels/actor_critic_r0.parquet --out data/train/actor_critic_r0
    deps: [data/tuples/ac_r0.parquet, data/labels/actor_critic_r0.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/actor_critic/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_actor_critic.py]
    params: [train_actor_critic_r0]
    outs: [data/train/actor_critic_r0]
    metrics:
      - data/metrics/times/train_actor_critic_r0.json: {cache: false}
  export_actor_critic_r0:
    cmd: python -m stages.timed export_actor_critic_r0 export --model data/train/actor_critic_r0 --out data/models/actor_critic_r0
    deps: [data/train/actor_critic_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/actor_critic_r0]
    metrics:
      - data/metrics/times/export_actor_critic_r0.json: {cache: false}
  collect_ac_r1:
    cmd: python -m stages.timed collect_ac_r1 collect --params params.yaml --section collect_ac_r1 --out data/raw/ac_r1 --metrics data/metrics/collect_ac_r1.json
    deps: [data/models/actor_critic_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_ac_r1]
    outs: [data/raw/ac_r1]
    metrics:
      - data/metrics/collect_ac_r1.json: {cache: false}
      - data/metrics/times/collect_ac_r1.json: {cache: false}
  convert_ac_r1:
    cmd: python -m stages.timed convert_ac_r1 convert --params params.yaml --raw data/raw/ac_r0 data/raw/ac_r1 --out data/tuples/ac_r1.parquet --report data/metrics/convert_ac_r1.json -q
    deps: [data/raw/ac_r0, data/raw/ac_r1, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/ac_r1.parquet]
    metrics:
      - data/metrics/convert_ac_r1.json: {cache: false}
      - data/metrics/times/convert_ac_r1.json: {cache: false}
  label_actor_critic_r1:
    cmd: python -m stages.timed label_actor_critic_r1 label_actor_critic --params params.yaml --section label_actor_critic --tuples data/tuples/ac_r1.parquet --exclusions data/exclusions.json --out data/labels/actor_critic_r1.parquet
    deps: [data/tuples/ac_r1.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, stages/__init__.py, stages/label_actor_critic.py, stages/params.py]
    params: [label_actor_critic]
    outs: [data/labels/actor_critic_r1.parquet]
    metrics:
      - data/metrics/times/label_actor_critic_r1.json: {cache: false}
  train_actor_critic_r1:
    cmd: python -m stages.timed train_actor_critic_r1 train_actor_critic --params params.yaml --section train_actor_critic_r1 --tuples data/tuples/ac_r1.parquet --labels data/labels/actor_critic_r1.parquet --out data/train/actor_critic_r1
    deps: [data/tuples/ac_r1.parquet, data/labels/actor_critic_r1.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/actor_critic/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_actor_critic.py]
    params: [train_actor_critic_r1]
    outs: [data/train/actor_critic_r1]
    metrics:
      - data/metrics/times/train_actor_critic_r1.json: {cache: false}
  export_actor_critic_r1:
    cmd: python -m stages.timed export_actor_critic_r1 export --model data/train/actor_critic_r1 --out data/models/actor_critic_r1
    deps: [data/train/actor_critic_r1, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/actor_critic_r1]
    metrics:
      - data/metrics/times/export_actor_critic_r1.json: {cache: false}
  collect_ac_r2:
    cmd: python -m stages.timed collect_ac_r2 collect --params params.yaml --section collect_ac_r2 --out data/raw/ac_r2 --metrics data/metrics/collect_ac_r2.json
    deps: [data/models/actor_critic_r1, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_ac_r2]
    outs: [data/raw/ac_r2]
    metrics:
      - data/metrics/collect_ac_r2.json: {cache: false}
      - data/metrics/times/collect_ac_r2.json: {cache: false}
  convert_ac_r2:
    cmd: python -m stages.timed convert_ac_r2 convert --params params.yaml --raw data/raw/ac_r0 data/raw/ac_r1 data/raw/ac_r2 --out data/tuples/ac_r2.parquet --report data/metrics/convert_ac_r2.json -q
    deps: [data/raw/ac_r0, data/raw/ac_r1, data/raw/ac_r2, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/ac_r2.parquet]
    metrics:
      - data/metrics/convert_ac_r2.json: {cache: false}
      - data/metrics/times/convert_ac_r2.json: {cache: false}
  label_actor_critic_r2:
    cmd: python -m stages.timed label_actor_critic_r2 label_actor_critic --params params.yaml --section label_actor_critic --tuples data/tuples/ac_r2.parquet --exclusions data/exclusions.json --out data/labels/actor_critic_r2.parquet
    deps: [data/tuples/ac_r2.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, stages/__init__.py, stages/label_actor_critic.py, stages/params.py]
    params: [label_actor_critic]
    outs: [data/labels/actor_critic_r2.parquet]
    metrics:
      - data/metrics/times/label_actor_critic_r2.json: {cache: false}
  train_actor_critic_r2:
    cmd: python -m stages.timed train_actor_critic_r2 train_actor_critic --params params.yaml --section train_actor_critic_r2 --tuples data/tuples/ac_r2.parquet --labels data/labels/actor_critic_r2.parquet --out data/train/actor_critic_r2
    deps: [data/tuples/ac_r2.parquet, data/labels/actor_critic_r2.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/actor_critic/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_actor_critic.py]
    params: [train_actor_critic_r2]
    outs: [data/train/actor_critic_r2]
    metrics:
      - data/metrics/times/train_actor_critic_r2.json: {cache: false}
  export_actor_critic:
    cmd: python -m stages.timed export_actor_critic export --model data/train/actor_critic_r2 --out data/models/actor_critic
    deps: [data/train/actor_critic_r2, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/actor_critic]
    metrics:
      - data/metrics/times/export_actor_critic.json: {cache: false}
  label_actor_critic_ignore:
    cmd: python -m stages.timed label_actor_critic_ignore label_actor_critic --params params.yaml --section label_actor_critic_ignore --tuples data/tuples/ac_r2.parquet --exclusions data/exclusions.json --out data/labels/actor_critic_ignore.parquet
    deps: [data/tuples/ac_r2.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, stages/__init__.py, stages/label_actor_critic.py, stages/params.py]
    params: [label_actor_critic_ignore]
    outs: [data/labels/actor_critic_ignore.parquet]
    metrics:
      - data/metrics/times/label_actor_critic_ignore.json: {cache: false}
  train_actor_critic_ignore:
    cmd: python -m stages.timed train_actor_critic_ignore train_actor_critic --params params.yaml --section train_actor_critic_r2 --tuples data/tuples/ac_r2.parquet --labels data/labels/actor_critic_ignore.parquet --out data/train/actor_critic_ignore
    deps: [data/tuples/ac_r2.parquet, data/labels/actor_critic_ignore.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/labels.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/actor_critic/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_actor_critic.py]
    params: [train_actor_critic_r2]
    outs: [data/train/actor_critic_ignore]
    metrics:
      - data/metrics/times/train_actor_critic_ignore.json: {cache: false}
  export_actor_critic_ignore:
    cmd: python -m stages.timed export_actor_critic_ignore export --model data/train/actor_critic_ignore --out data/models/actor_critic_ignore
    deps: [data/train/actor_critic_ignore, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/actor_critic_ignore]
    metrics:
      - data/metrics/times/export_actor_critic_ignore.json: {cache: false}
  evaluate_actor_critic:
    cmd: python -m stages.timed evaluate_actor_critic evaluate_actor_critic --params params.yaml --model data/models/actor_critic --ignore-model data/models/actor_critic_ignore --demo-model data/models/actor_critic_r0 --planar-model data/models/grasp --rounds data/train/actor_critic_r0 data/train/actor_critic_r1 data/train/actor_critic_r2 --out data/reports/actor_critic
    deps: [data/models/actor_critic, data/models/actor_critic_ignore, data/models/actor_critic_r0, data/models/grasp, data/train/actor_critic_r0, data/train/actor_critic_r1, data/train/actor_critic_r2, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/reports/__init__.py, pipeline/reports/common.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/actor_critic/report.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/evaluation.py, pipeline/tasks/grasp/labels.py, pipeline/training/__init__.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/config.py, sim_collect/evaluate.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/primitives.py, sim_collect/scene.py, sim_collect/variants.py, stages/__init__.py, stages/evaluate_actor_critic.py, stages/params.py, stages/timed.py]
    params: [evaluate_actor_critic]
    outs:
      - data/reports/actor_critic/report.md: {cache: false}
    plots:
      - data/reports/actor_critic/bc_weight.png: {cache: false}
    metrics:
      - data/reports/actor_critic/metrics.json: {cache: false}
      - data/metrics/times/evaluate_actor_critic.json: {cache: false}

  # Shifting (section 5.4) happens in the small bin. First three more grasp rounds there, with the
  # objects arranged against walls and in corners: one with the final grasp model, two with the
  # small-bin model of the round before (on-policy, so the model tries and unlearns its own false
  # positives), each retrained on all grasps so far (data/models/grasp_shift: the thesis trains its grasp
  # model in the shifting setup, on 25 000 grasps, and asks for >= 15 000 for reliable rho). Then two
  # shift rounds: random shifts, then shifts chosen by the combined model with the exploration
  # of section 5.4.1. Every shift is labelled with that grasp model (eq. 5.10), so retraining
  # it relabels the shifts; the shift network is combined with it into data/models/shift and
  # evaluated with Fig. 5.29.
  collect_grasp_shift_r0:
    cmd: python -m stages.timed collect_grasp_shift_r0 collect --params params.yaml --section collect_grasp_shift_r0 --out data/raw/grasp_shift_r0 --metrics data/metrics/collect_grasp_shift_r0.json
    deps: [data/models/grasp, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_grasp_shift_r0]
    outs: [data/raw/grasp_shift_r0]
    metrics:
      - data/metrics/collect_grasp_shift_r0.json: {cache: false}
      - data/metrics/times/collect_grasp_shift_r0.json: {cache: false}
  convert_grasp_shift_r0:
    cmd: python -m stages.timed convert_grasp_shift_r0 convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 data/raw/r3 data/raw/grasp_shift_r0 --out data/tuples/grasp_shift_r0.parquet --report data/metrics/convert_grasp_shift_r0.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, data/raw/r3, data/raw/grasp_shift_r0, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/grasp_shift_r0.parquet]
    metrics:
      - data/metrics/convert_grasp_shift_r0.json: {cache: false}
      - data/metrics/times/convert_grasp_shift_r0.json: {cache: false}
  label_grasp_shift_r0:
    cmd: python -m stages.timed label_grasp_shift_r0 label_grasp --params params.yaml --tuples data/tuples/grasp_shift_r0.parquet --exclusions data/exclusions.json --out data/labels/grasp_shift_r0.parquet
    deps: [data/tuples/grasp_shift_r0.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_shift_r0.parquet]
    metrics:
      - data/metrics/times/label_grasp_shift_r0.json: {cache: false}
  train_grasp_shift_r0:
    cmd: python -m stages.timed train_grasp_shift_r0 train_grasp --params params.yaml --section train_grasp_shift --tuples data/tuples/grasp_shift_r0.parquet --labels data/labels/grasp_shift_r0.parquet --out data/train/grasp_shift_r0
    deps: [data/tuples/grasp_shift_r0.parquet, data/labels/grasp_shift_r0.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp_shift]
    outs: [data/train/grasp_shift_r0]
    metrics:
      - data/metrics/times/train_grasp_shift_r0.json: {cache: false}
  export_grasp_shift_r0:
    cmd: python -m stages.timed export_grasp_shift_r0 export --model data/train/grasp_shift_r0 --out data/models/grasp_shift_r0 --calibration data/tuples/grasp_shift_r0.parquet
    deps: [data/train/grasp_shift_r0, data/tuples/grasp_shift_r0.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_shift_r0]
    metrics:
      - data/metrics/times/export_grasp_shift_r0.json: {cache: false}
  collect_grasp_shift_r1:
    cmd: python -m stages.timed collect_grasp_shift_r1 collect --params params.yaml --section collect_grasp_shift_r1 --out data/raw/grasp_shift_r1 --metrics data/metrics/collect_grasp_shift_r1.json
    deps: [data/models/grasp_shift_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_grasp_shift_r1]
    outs: [data/raw/grasp_shift_r1]
    metrics:
      - data/metrics/collect_grasp_shift_r1.json: {cache: false}
      - data/metrics/times/collect_grasp_shift_r1.json: {cache: false}
  convert_grasp_shift_r1:
    cmd: python -m stages.timed convert_grasp_shift_r1 convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 data/raw/r3 data/raw/grasp_shift_r0 data/raw/grasp_shift_r1 --out data/tuples/grasp_shift_r1.parquet --report data/metrics/convert_grasp_shift_r1.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, data/raw/r3, data/raw/grasp_shift_r0, data/raw/grasp_shift_r1, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/grasp_shift_r1.parquet]
    metrics:
      - data/metrics/convert_grasp_shift_r1.json: {cache: false}
      - data/metrics/times/convert_grasp_shift_r1.json: {cache: false}
  label_grasp_shift_r1:
    cmd: python -m stages.timed label_grasp_shift_r1 label_grasp --params params.yaml --tuples data/tuples/grasp_shift_r1.parquet --exclusions data/exclusions.json --out data/labels/grasp_shift_r1.parquet
    deps: [data/tuples/grasp_shift_r1.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_shift_r1.parquet]
    metrics:
      - data/metrics/times/label_grasp_shift_r1.json: {cache: false}
  train_grasp_shift_r1:
    cmd: python -m stages.timed train_grasp_shift_r1 train_grasp --params params.yaml --section train_grasp_shift --tuples data/tuples/grasp_shift_r1.parquet --labels data/labels/grasp_shift_r1.parquet --out data/train/grasp_shift_r1
    deps: [data/tuples/grasp_shift_r1.parquet, data/labels/grasp_shift_r1.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp_shift]
    outs: [data/train/grasp_shift_r1]
    metrics:
      - data/metrics/times/train_grasp_shift_r1.json: {cache: false}
  export_grasp_shift_r1:
    cmd: python -m stages.timed export_grasp_shift_r1 export --model data/train/grasp_shift_r1 --out data/models/grasp_shift_r1 --calibration data/tuples/grasp_shift_r1.parquet
    deps: [data/train/grasp_shift_r1, data/tuples/grasp_shift_r1.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_shift_r1]
    metrics:
      - data/metrics/times/export_grasp_shift_r1.json: {cache: false}
  collect_grasp_shift_r2:
    cmd: python -m stages.timed collect_grasp_shift_r2 collect --params params.yaml --section collect_grasp_shift_r2 --out data/raw/grasp_shift_r2 --metrics data/metrics/collect_grasp_shift_r2.json
    deps: [data/models/grasp_shift_r1, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_grasp_shift_r2]
    outs: [data/raw/grasp_shift_r2]
    metrics:
      - data/metrics/collect_grasp_shift_r2.json: {cache: false}
      - data/metrics/times/collect_grasp_shift_r2.json: {cache: false}
  convert_grasp_shift:
    cmd: python -m stages.timed convert_grasp_shift convert --params params.yaml --raw data/raw/r0 data/raw/r1 data/raw/r2 data/raw/r3 data/raw/grasp_shift_r0 data/raw/grasp_shift_r1 data/raw/grasp_shift_r2 --out data/tuples/grasp_shift.parquet --report data/metrics/convert_grasp_shift.json -q
    deps: [data/raw/r0, data/raw/r1, data/raw/r2, data/raw/r3, data/raw/grasp_shift_r0, data/raw/grasp_shift_r1, data/raw/grasp_shift_r2, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/grasp_shift.parquet]
    metrics:
      - data/metrics/convert_grasp_shift.json: {cache: false}
      - data/metrics/times/convert_grasp_shift.json: {cache: false}
  label_grasp_shift:
    cmd: python -m stages.timed label_grasp_shift label_grasp --params params.yaml --tuples data/tuples/grasp_shift.parquet --exclusions data/exclusions.json --out data/labels/grasp_shift.parquet
    deps: [data/tuples/grasp_shift.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_shift.parquet]
    metrics:
      - data/metrics/times/label_grasp_shift.json: {cache: false}
  train_grasp_shift:
    cmd: python -m stages.timed train_grasp_shift train_grasp --params params.yaml --section train_grasp_shift_final --tuples data/tuples/grasp_shift.parquet --labels data/labels/grasp_shift.parquet --out data/train/grasp_shift
    deps: [data/tuples/grasp_shift.parquet, data/labels/grasp_shift.parquet, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/grasp/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_grasp.py]
    params: [train_grasp_shift_final]
    outs: [data/train/grasp_shift]
    metrics:
      - data/metrics/times/train_grasp_shift.json: {cache: false}
  export_grasp_shift:
    cmd: python -m stages.timed export_grasp_shift export --model data/train/grasp_shift --out data/models/grasp_shift --calibration data/tuples/grasp_shift.parquet
    deps: [data/train/grasp_shift, data/tuples/grasp_shift.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/grasp_shift]
    metrics:
      - data/metrics/times/export_grasp_shift.json: {cache: false}
  collect_shift_r0:
    cmd: python -m stages.timed collect_shift_r0 collect --params params.yaml --section collect_shift_r0 --out data/raw/shift_r0 --metrics data/metrics/collect_shift_r0.json
    deps: [pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/controller.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/shift/__init__.py, sim_collect/tasks/shift/loop.py, sim_collect/tasks/shift/policies.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_shift_r0]
    outs: [data/raw/shift_r0]
    metrics:
      - data/metrics/collect_shift_r0.json: {cache: false}
      - data/metrics/times/collect_shift_r0.json: {cache: false}
  convert_shift_r0:
    cmd: python -m stages.timed convert_shift_r0 convert --params params.yaml --raw data/raw/shift_r0 --out data/tuples/shift_r0.parquet --report data/metrics/convert_shift_r0.json -q
    deps: [data/raw/shift_r0, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/shift_r0.parquet]
    metrics:
      - data/metrics/convert_shift_r0.json: {cache: false}
      - data/metrics/times/convert_shift_r0.json: {cache: false}
  label_shift_r0:
    cmd: python -m stages.timed label_shift_r0 label_shift --params params.yaml --tuples data/tuples/shift_r0.parquet --grasp-model data/models/grasp_shift --exclusions data/exclusions.json --out data/labels/shift_r0.parquet
    deps: [data/tuples/shift_r0.parquet, data/models/grasp_shift, data/exclusions.json, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/labels.py, pipeline/windows.py, stages/__init__.py, stages/label_shift.py, stages/params.py]
    params: [label_shift]
    outs: [data/labels/shift_r0.parquet]
    metrics:
      - data/metrics/times/label_shift_r0.json: {cache: false}
  train_shift_r0:
    cmd: python -m stages.timed train_shift_r0 train_shift --params params.yaml --section train_shift --tuples data/tuples/shift_r0.parquet --labels data/labels/shift_r0.parquet --grasp-model data/models/grasp_shift --out data/train/shift_r0
    deps: [data/tuples/shift_r0.parquet, data/labels/shift_r0.parquet, data/models/grasp_shift, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/labels.py, pipeline/tasks/shift/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_shift.py]
    params: [train_shift]
    outs: [data/train/shift_r0]
    metrics:
      - data/metrics/times/train_shift_r0.json: {cache: false}
  export_shift_r0:
    cmd: python -m stages.timed export_shift_r0 export --model data/train/shift_r0 --out data/models/shift_r0 --calibration data/tuples/shift_r0.parquet
    deps: [data/train/shift_r0, data/tuples/shift_r0.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/shift_r0]
    metrics:
      - data/metrics/times/export_shift_r0.json: {cache: false}
  collect_shift_r1:
    cmd: python -m stages.timed collect_shift_r1 collect --params params.yaml --section collect_shift_r1 --out data/raw/shift_r1 --metrics data/metrics/collect_shift_r1.json
    deps: [data/models/shift_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/controller.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/shift/__init__.py, sim_collect/tasks/shift/loop.py, sim_collect/tasks/shift/policies.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_shift_r1]
    outs: [data/raw/shift_r1]
    metrics:
      - data/metrics/collect_shift_r1.json: {cache: false}
      - data/metrics/times/collect_shift_r1.json: {cache: false}
  convert_shift_r1:
    cmd: python -m stages.timed convert_shift_r1 convert --params params.yaml --raw data/raw/shift_r0 data/raw/shift_r1 --out data/tuples/shift_r1.parquet --report data/metrics/convert_shift_r1.json -q
    deps: [data/raw/shift_r0, data/raw/shift_r1, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/shift_r1.parquet]
    metrics:
      - data/metrics/convert_shift_r1.json: {cache: false}
      - data/metrics/times/convert_shift_r1.json: {cache: false}
  label_shift_r1:
    cmd: python -m stages.timed label_shift_r1 label_shift --params params.yaml --tuples data/tuples/shift_r1.parquet --grasp-model data/models/grasp_shift --exclusions data/exclusions.json --out data/labels/shift_r1.parquet
    deps: [data/tuples/shift_r1.parquet, data/models/grasp_shift, data/exclusions.json, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/labels.py, pipeline/windows.py, stages/__init__.py, stages/label_shift.py, stages/params.py]
    params: [label_shift]
    outs: [data/labels/shift_r1.parquet]
    metrics:
      - data/metrics/times/label_shift_r1.json: {cache: false}
  train_shift_r1:
    cmd: python -m stages.timed train_shift_r1 train_shift --params params.yaml --section train_shift --tuples data/tuples/shift_r1.parquet --labels data/labels/shift_r1.parquet --grasp-model data/models/grasp_shift --out data/train/shift_r1
    deps: [data/tuples/shift_r1.parquet, data/labels/shift_r1.parquet, data/models/grasp_shift, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/labels.py, pipeline/tasks/shift/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_shift.py]
    params: [train_shift]
    outs: [data/train/shift_r1]
    metrics:
      - data/metrics/times/train_shift_r1.json: {cache: false}
  export_shift:
    cmd: python -m stages.timed export_shift export --model data/train/shift_r1 --out data/models/shift --calibration data/tuples/shift_r1.parquet
    deps: [data/train/shift_r1, data/tuples/shift_r1.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/shift]
    metrics:
      - data/metrics/times/export_shift.json: {cache: false}
  evaluate_shift:
    cmd: python -m stages.timed evaluate_shift evaluate_shift --params params.yaml --model data/models/shift --out data/reports/shift --labels data/labels/shift_r1.parquet
    deps: [data/models/shift, data/labels/shift_r1.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/reports/__init__.py, pipeline/reports/common.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/evaluation.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/shift/__init__.py, pipeline/tasks/shift/controller.py, pipeline/tasks/shift/evaluation.py, pipeline/tasks/shift/labels.py, pipeline/tasks/shift/report.py, pipeline/training/__init__.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/config.py, sim_collect/evaluate.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/primitives.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/shift/__init__.py, sim_collect/tasks/shift/oracle.py, sim_collect/tasks/shift/trials.py, stages/__init__.py, stages/evaluate_shift.py, stages/params.py]
    params: [evaluate_shift]
    outs:
      - data/reports/shift/report.md: {cache: false}
    plots:
      - data/reports/shift/heatmaps.png: {cache: false}
      - data/reports/shift/threshold_sweep.png: {cache: false}
    metrics:
      - data/reports/shift/metrics.json: {cache: false}
      - data/metrics/times/evaluate_shift.json: {cache: false}

  # Semantic grasping (section 5.5) builds on the final grasp model: a collection round in which
  # every grasped object is imaged on the object table (no retraining in between, as in the
  # thesis), contrastive labels (eq. 5.12), the object network and the semantic grasp network
  # (data/models/semantic, with data/models/semantic/object), evaluated with Table 5.11.
  collect_semantic:
    cmd: python -m stages.timed collect_semantic collect --params params.yaml --section collect_semantic --out data/raw/semantic --metrics data/metrics/collect_semantic.json
    deps: [data/models/grasp, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/semantic/__init__.py, sim_collect/tasks/semantic/loop.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_semantic]
    outs: [data/raw/semantic]
    metrics:
      - data/metrics/collect_semantic.json: {cache: false}
      - data/metrics/times/collect_semantic.json: {cache: false}
  convert_semantic:
    cmd: python -m stages.timed convert_semantic convert --params params.yaml --raw data/raw/semantic --out data/tuples/semantic.parquet --report data/metrics/convert_semantic.json -q
    deps: [data/raw/semantic, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/semantic.parquet]
    metrics:
      - data/metrics/convert_semantic.json: {cache: false}
      - data/metrics/times/convert_semantic.json: {cache: false}
  label_grasp_semantic:
    cmd: python -m stages.timed label_grasp_semantic label_grasp --params params.yaml --tuples data/tuples/semantic.parquet --exclusions data/exclusions.json --out data/labels/grasp_semantic.parquet
    deps: [data/tuples/semantic.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_semantic.parquet]
    metrics:
      - data/metrics/times/label_grasp_semantic.json: {cache: false}
  label_contrastive:
    cmd: python -m stages.timed label_contrastive label_contrastive --params params.yaml --tuples data/tuples/semantic.parquet --exclusions data/exclusions.json --out data/labels/contrastive.parquet
    deps: [data/tuples/semantic.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/labels.py, stages/__init__.py, stages/label_contrastive.py, stages/params.py]
    params: [label_contrastive]
    outs: [data/labels/contrastive.parquet]
    metrics:
      - data/metrics/times/label_contrastive.json: {cache: false}
  train_semantic:
    cmd: python -m stages.timed train_semantic train_semantic --params params.yaml --tuples data/tuples/semantic.parquet --grasp-labels data/labels/grasp_semantic.parquet --contrastive-labels data/labels/contrastive.parquet --grasp-model data/models/grasp --out data/train/semantic
    deps: [data/tuples/semantic.parquet, data/labels/grasp_semantic.parquet, data/labels/contrastive.parquet, data/models/grasp, pipeline/__init__.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/config.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/labels.py, pipeline/tasks/semantic/object_pretraining.py, pipeline/tasks/semantic/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_semantic.py]
    params: [train_semantic]
    outs: [data/train/semantic]
    metrics:
      - data/metrics/times/train_semantic.json: {cache: false}
  export_semantic:
    cmd: python -m stages.timed export_semantic export --model data/train/semantic --out data/models/semantic --calibration data/tuples/semantic.parquet
    deps: [data/train/semantic, data/tuples/semantic.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export.py]
    outs: [data/models/semantic]
    metrics:
      - data/metrics/times/export_semantic.json: {cache: false}
  evaluate_semantic:
    cmd: python -m stages.timed evaluate_semantic evaluate_semantic --params params.yaml --model data/models/semantic --grasp-model data/models/grasp --out data/reports/semantic
    deps: [data/models/semantic, data/models/grasp, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/repeat_guard.py, pipeline/reports/__init__.py, pipeline/reports/common.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/evaluation.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/tasks/semantic/evaluation.py, pipeline/tasks/semantic/report.py, pipeline/training/__init__.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/config.py, sim_collect/evaluate.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/primitives.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/semantic/__init__.py, sim_collect/tasks/semantic/trials.py, stages/__init__.py, stages/evaluate_semantic.py, stages/params.py]
    params: [evaluate_semantic]
    outs:
      - data/reports/semantic/report.md: {cache: false}
    metrics:
      - data/reports/semantic/metrics.json: {cache: false}
      - data/metrics/times/evaluate_semantic.json: {cache: false}

  # Pick-and-place (chapter 6): a round of grasps by the final grasp model with random places
  # into the other bin, goals drawn from the goal database; labels (section 6.4) and the three
  # networks (Fig. 6.4); then a round with the pick-and-place model (Prob(N), section 6.6),
  # retrained on both rounds into data/models/place and evaluated (Figs. 6.8, 6.10, 6.11).
  collect_place_r0:
    cmd: python -m stages.timed collect_place_r0 collect --params params.yaml --section collect_place_r0 --out data/raw/place_r0 --metrics data/metrics/collect_place_r0.json
    deps: [data/models/grasp, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/controller.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/place/__init__.py, sim_collect/tasks/place/loop.py, sim_collect/tasks/place/policies.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_place_r0]
    outs: [data/raw/place_r0]
    metrics:
      - data/metrics/collect_place_r0.json: {cache: false}
      - data/metrics/times/collect_place_r0.json: {cache: false}
  convert_place_r0:
    cmd: python -m stages.timed convert_place_r0 convert --params params.yaml --raw data/raw/place_r0 --out data/tuples/place_r0.parquet --report data/metrics/convert_place_r0.json -q
    deps: [data/raw/place_r0, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/place_r0.parquet]
    metrics:
      - data/metrics/convert_place_r0.json: {cache: false}
      - data/metrics/times/convert_place_r0.json: {cache: false}
  label_grasp_place_r0:
    cmd: python -m stages.timed label_grasp_place_r0 label_grasp --params params.yaml --tuples data/tuples/place_r0.parquet --exclusions data/exclusions.json --out data/labels/grasp_place_r0.parquet
    deps: [data/tuples/place_r0.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_place_r0.parquet]
    metrics:
      - data/metrics/times/label_grasp_place_r0.json: {cache: false}
  label_hindsight_r0:
    cmd: python -m stages.timed label_hindsight_r0 label_hindsight --params params.yaml --tuples data/tuples/place_r0.parquet --exclusions data/exclusions.json --out data/labels/hindsight_r0.parquet
    deps: [data/tuples/place_r0.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/labels.py, stages/__init__.py, stages/label_hindsight.py, stages/params.py]
    params: [label_hindsight]
    outs: [data/labels/hindsight_r0.parquet]
    metrics:
      - data/metrics/times/label_hindsight_r0.json: {cache: false}
  train_place_r0:
    cmd: python -m stages.timed train_place_r0 train_place --params params.yaml --tuples data/tuples/place_r0.parquet --grasp-labels data/labels/grasp_place_r0.parquet --labels data/labels/hindsight_r0.parquet --out data/train/place_r0
    deps: [data/tuples/place_r0.parquet, data/labels/grasp_place_r0.parquet, data/labels/hindsight_r0.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/controller.py, pipeline/tasks/place/labels.py, pipeline/tasks/place/place_error.py, pipeline/tasks/place/samples.py, pipeline/tasks/place/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_place.py]
    params: [train_place]
    outs: [data/train/place_r0]
    metrics:
      - data/metrics/times/train_place_r0.json: {cache: false}
  export_place_r0:
    cmd: python -m stages.timed export_place_r0 export_place --model data/train/place_r0 --out data/models/place_r0
    deps: [data/train/place_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export_place.py]
    outs: [data/models/place_r0]
    metrics:
      - data/metrics/times/export_place_r0.json: {cache: false}
  collect_place_r1:
    cmd: python -m stages.timed collect_place_r1 collect --params params.yaml --section collect_place_r1 --out data/raw/place_r1 --metrics data/metrics/collect_place_r1.json
    deps: [data/models/place_r0, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/provenance.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/controller.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/collect.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/loop.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/ray_executor.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/place/__init__.py, sim_collect/tasks/place/loop.py, sim_collect/tasks/place/policies.py, stages/__init__.py, stages/collect.py, stages/params.py]
    params: [collect_place_r1]
    outs: [data/raw/place_r1]
    metrics:
      - data/metrics/collect_place_r1.json: {cache: false}
      - data/metrics/times/collect_place_r1.json: {cache: false}
  convert_place_r1:
    cmd: python -m stages.timed convert_place_r1 convert --params params.yaml --raw data/raw/place_r0 data/raw/place_r1 --out data/tuples/place_r1.parquet --report data/metrics/convert_place_r1.json -q
    deps: [data/raw/place_r0, data/raw/place_r1, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/convert/__init__.py, pipeline/convert/batch.py, pipeline/convert/cli.py, pipeline/convert/log.py, pipeline/convert/report.py, pipeline/convert/rows.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/object_image.py, pipeline/resample.py, pipeline/schema.py, stages/__init__.py, stages/convert.py, stages/params.py]
    params: [convert]
    outs: [data/tuples/place_r1.parquet]
    metrics:
      - data/metrics/convert_place_r1.json: {cache: false}
      - data/metrics/times/convert_place_r1.json: {cache: false}
  label_grasp_place_r1:
    cmd: python -m stages.timed label_grasp_place_r1 label_grasp --params params.yaml --tuples data/tuples/place_r1.parquet --exclusions data/exclusions.json --out data/labels/grasp_place_r1.parquet
    deps: [data/tuples/place_r1.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, stages/__init__.py, stages/label_grasp.py, stages/params.py]
    params: [label_grasp]
    outs: [data/labels/grasp_place_r1.parquet]
    metrics:
      - data/metrics/times/label_grasp_place_r1.json: {cache: false}
  label_hindsight_r1:
    cmd: python -m stages.timed label_hindsight_r1 label_hindsight --params params.yaml --tuples data/tuples/place_r1.parquet --exclusions data/exclusions.json --out data/labels/hindsight_r1.parquet
    deps: [data/tuples/place_r1.parquet, data/exclusions.json, pipeline/__init__.py, pipeline/atomic.py, pipeline/config.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/schema.py, pipeline/tasks/__init__.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/labels.py, stages/__init__.py, stages/label_hindsight.py, stages/params.py]
    params: [label_hindsight]
    outs: [data/labels/hindsight_r1.parquet]
    metrics:
      - data/metrics/times/label_hindsight_r1.json: {cache: false}
  train_place_r1:
    cmd: python -m stages.timed train_place_r1 train_place --params params.yaml --tuples data/tuples/place_r1.parquet --grasp-labels data/labels/grasp_place_r1.parquet --labels data/labels/hindsight_r1.parquet --out data/train/place_r1
    deps: [data/tuples/place_r1.parquet, data/labels/grasp_place_r1.parquet, data/labels/hindsight_r1.parquet, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/exclusions.py, pipeline/foxglove.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/labels/__init__.py, pipeline/messages/__init__.py, pipeline/messages/format.py, pipeline/messages/reader.py, pipeline/messages/schemas.py, pipeline/messages/writer.py, pipeline/networks.py, pipeline/object_image.py, pipeline/provenance.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/grasp/__init__.py, pipeline/tasks/grasp/labels.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/controller.py, pipeline/tasks/place/labels.py, pipeline/tasks/place/place_error.py, pipeline/tasks/place/samples.py, pipeline/tasks/place/training.py, pipeline/training/__init__.py, pipeline/training/common.py, pipeline/training/config.py, pipeline/training/dataset.py, pipeline/training/loop.py, pipeline/training/metrics.py, pipeline/training/plots.py, pipeline/windows.py, stages/__init__.py, stages/params.py, stages/train_place.py]
    params: [train_place]
    outs: [data/train/place_r1]
    metrics:
      - data/metrics/times/train_place_r1.json: {cache: false}
  export_place_r1:
    cmd: python -m stages.timed export_place_r1 export_place --model data/train/place_r1 --out data/models/place
    deps: [data/train/place_r1, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/export/__init__.py, pipeline/export/folders.py, pipeline/export/graphs.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/quantize.py, pipeline/resample.py, pipeline/schema.py, pipeline/selection.py, pipeline/tasks/__init__.py, pipeline/tasks/semantic/__init__.py, pipeline/tasks/semantic/controller.py, pipeline/windows.py, stages/__init__.py, stages/export_place.py]
    outs: [data/models/place]
    metrics:
      - data/metrics/times/export_place_r1.json: {cache: false}
  evaluate_place:
    cmd: python -m stages.timed evaluate_place evaluate_place --params params.yaml --model data/models/place --out data/reports/place
    deps: [data/models/place, pipeline/__init__.py, pipeline/adaptive.py, pipeline/artifacts.py, pipeline/atomic.py, pipeline/collision_check.py, pipeline/config.py, pipeline/controller.py, pipeline/cpu.py, pipeline/geometry.py, pipeline/grasp_height.py, pipeline/inference/__init__.py, pipeline/inference/backends.py, pipeline/inference/plan.py, pipeline/networks.py, pipeline/object_image.py, pipeline/planar_first.py, pipeline/reports/__init__.py, pipeline/reports/common.py, pipeline/resample.py, pipeline/selection.py, pipeline/service/__init__.py, pipeline/service/client.py, pipeline/service/protocol.py, pipeline/tasks/__init__.py, pipeline/tasks/actor_critic/__init__.py, pipeline/tasks/actor_critic/controller.py, pipeline/tasks/actor_critic/losses.py, pipeline/tasks/place/__init__.py, pipeline/tasks/place/controller.py, pipeline/tasks/place/evaluation.py, pipeline/tasks/place/report.py, pipeline/tasks/place/report_figures.py, pipeline/tasks/place/report_metrics.py, pipeline/windows.py, sim_collect/__init__.py, sim_collect/arrangement.py, sim_collect/cell.py, sim_collect/config.py, sim_collect/demonstrator.py, sim_collect/motion.py, sim_collect/objects.py, sim_collect/oracle.py, sim_collect/policies.py, sim_collect/primitives.py, sim_collect/scene.py, sim_collect/tasks/__init__.py, sim_collect/tasks/place/__init__.py, sim_collect/tasks/place/errors.py, sim_collect/tasks/place/policies.py, sim_collect/tasks/place/trials.py, stages/__init__.py, stages/evaluate_place.py, stages/params.py]
    params: [evaluate_place]
    outs:
      - data/reports/place/report.md: {cache: false}
    metrics:
      - data/reports/place/metrics.json: {cache: false}
      - data/metrics/times/evaluate_place.json: {cache: false}
