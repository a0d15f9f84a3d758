"""The ablation report: tracked MLflow runs in, a self-contained HTML + Markdown report out.

``python -m reports.build`` (see :mod:`reports.build`) is the entry point.  One job per module:

- :mod:`reports.collect`: runs, parameters, metric histories and artifacts of a sweep, into pandas;
- :mod:`reports.claims`: the paper's claims, **one module per claim** (its rule, evidence table and
  figure); adding a claim is adding one file there;
- :mod:`reports.verdicts`: the claim record and the verdict rule every claim follows;
- :mod:`reports.selection`: which runs a number is taken from (configurations, synthesis method);
- :mod:`reports.stats`: intervals over seeds and the per-seed aggregation every table uses;
- :mod:`reports.float64_vs_mpmath`: claim 5's float64 log-space vs mpmath (and unscaled underflow)
  comparison, computed at build time;
- :mod:`reports.tables`, :mod:`reports.units`: table helpers and display units shared by sections and claims;
- :mod:`reports.figure_style`: the figures' style (palette, PNG bytes, panel grids, placeholders);
  :mod:`reports.run_figures` and :mod:`reports.motion_figures`: the fixed sections' figures;
- :mod:`reports.sections`: the report's fixed sections; :mod:`reports.assembly`: the document laid out
  from them and the claims;
- :mod:`reports.document`: the report's content as plain data (sections, tables, figures);
- :mod:`reports.html`, :mod:`reports.markdown`: the two writers.

The library ``sdtg`` never imports this package; this package reads run artifacts with
``sdtg`` (models, BVH files) and the stable tag/metric names of :mod:`experiments.tracking`
and :mod:`experiments.pipeline`.
"""
