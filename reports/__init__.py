"""Comparison reports: one command turns an evaluation's results into an HTML + Markdown report.

``python -m reports build results/NAME --out reports/out/NAME`` reads
``results/NAME/episodes.parquet`` (one row per episode), ``manifest.json`` and each agent's run
folder, and writes a self-contained folder (``index.html``, ``report.md``, ``figures/*.png``,
``tables/*.csv``).
"""
