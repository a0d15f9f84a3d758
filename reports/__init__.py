"""The ablation report: tracked MLflow runs in, a self-contained HTML + Markdown report out.

``python -m reports.build`` (see :mod:`reports.build`) is the entry point.  One job per module:

- :mod:`reports.collect`: runs, parameters, metric histories and artifacts of a sweep, into pandas;
- :mod:`reports.stats`: intervals over seeds and the per-seed aggregation every table uses;
- :mod:`reports.claims`: the paper's five claims, each with a documented verdict rule;
- :mod:`reports.precision`: the float64 log-space vs mpmath comparison computed at build time;
- :mod:`reports.figures`: matplotlib (Agg) figures as PNG/GIF bytes;
- :mod:`reports.document`: the report's content as plain data (sections, tables, figures);
- :mod:`reports.content`: the sections, built from the collected runs;
- :mod:`reports.html`, :mod:`reports.markdown`: the two writers.

The library ``sdtg`` never imports this package; this package reads run artifacts with
``sdtg`` (models, BVH files) and the stable tag/metric names of :mod:`experiments.tracking`
and :mod:`experiments.pipeline`.
"""
