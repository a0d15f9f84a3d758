"""The report's fixed sections, each a function of the :class:`reports.assembly.ReportBuilder`.

- :mod:`reports.sections.claims`: the claims table and each claim's subsection (from :mod:`reports.claims`);
- :mod:`reports.sections.setup`: the store, sweep, training takes, configuration grid and environment;
- :mod:`reports.sections.fits`: singularity failures, held-out log-likelihood, cost, learning curves;
- :mod:`reports.sections.motion`: foot skate, interpolation accuracy and plausibility, penetration;
- :mod:`reports.sections.paper_figures`: the paper's figures from one representative run;
- :mod:`reports.sections.runs`: every run, and the artifacts that could not be read.

Their order in the report is :data:`reports.assembly.SECTIONS`.
"""
