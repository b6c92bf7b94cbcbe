"""Tools built on :func:`engine.render`, one job a module.

* :mod:`engine.tools.compare` — spectral against RGB rendering of one scene: images, ΔE maps,
  tables (``spectrashade compare``).
* :mod:`engine.tools.sweep` — error against run time over N and placements
  (``spectrashade sweep``).
* :mod:`engine.tools.autosample` — the smallest N meeting a ΔE target (``--samples auto``).
* :mod:`engine.tools.info` — what a scene uses and needs (``spectrashade info``).
* :mod:`engine.tools.batch` — a study's cases on Dask (``spectrashade batch``), with
  :mod:`engine.tools.study` (study files → cases), :mod:`engine.tools.batch_table` (the
  results journal and Parquet) and :mod:`engine.tools.batch_plot` (heatmap, ranking).
* :mod:`engine.tools.lecture` — the shading lecture's figures (``spectrashade lecture``), on
  :mod:`engine.tools.gallery` (figures, panels, the HTML page, the contact sheet).
"""
