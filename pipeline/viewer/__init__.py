"""The dataset viewer (thesis section 4.4, Fig. 4.11): ``python -m pipeline.viewer DATA``.

A local web page over a tuple dataset: a grid of actions or episodes with their images before
and after, the executed pose and jaw width drawn on them, their label values and, with a model
folder, the model's heatmap; filters on primitive, reward, label, round, object set and policy;
paging that never loads the dataset into memory; the collection statistics and the grasp rate
over time; a live mode that picks up new tuple files; and marking episodes as excluded, written
to the exclusion list that every labelling stage honours (:mod:`pipeline.exclusions`).

Parts: :mod:`~pipeline.viewer.dataset` (lazy polars queries), :mod:`~pipeline.viewer.images`
(the pictures), :mod:`~pipeline.viewer.heatmaps` (a model's heatmaps),
:mod:`~pipeline.viewer.app` (the FastAPI application) and ``static/`` (the page).
"""
