"""The report's document assembled from a collected sweep (:class:`reports.collect.SweepData`).

:class:`ReportBuilder` reads what the sections need from the runs' artifacts (models,
synthesised BVH, training features and takes, each read once), checks the claims
(:mod:`reports.claims`) and lays out the sections in :data:`SECTIONS` order (:mod:`reports.sections`).

Every number shown comes from the tracked runs (or, for claim 5 only, from a computation on
their model artifacts at build time, said so where it appears); tables are built from the
sorted run table, so the same runs always give the same report.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from reports.claims import all_claims
from reports.collect import SweepData
from reports.document import Report
from reports.sections.claims import claims_section
from reports.sections.fits import cost_section, density_section, learning_section, singularity_section
from reports.sections.motion import interpolation_section, penetration_section, skate_section
from reports.sections.paper_figures import paper_figures_section
from reports.sections.runs import runs_section, unreadable_artifacts
from reports.sections.setup import setup_section
from reports.sections.style_placement import style_placement_section
from reports.selection import judged_method, representative
from reports.tables import several_methods
from reports.verdicts import ClaimSources

#: The report's sections, in order: each a function of the :class:`ReportBuilder`.
SECTIONS = (claims_section, setup_section, singularity_section, skate_section, interpolation_section,
            style_placement_section, density_section, penetration_section, cost_section, learning_section,
            paper_figures_section, runs_section)


class ReportBuilder:
    """Builds the :class:`~reports.document.Report` of one sweep.

    Parameters
    ----------
    data : SweepData
    generated : str
        The timestamp line (the only part of the report that changes between builds).
    float64_checks : list of Float64Check, optional
        Claim 5's build-time comparison (:mod:`reports.float64_vs_mpmath`); computed from the
        representative models when None.
    control : pandas.DataFrame, optional
        Claim 1's control runs (:func:`reports.control.collect_control`).
    """

    def __init__(self, data: SweepData, generated: str, float64_checks=None, control=None):
        self.data = data
        self.runs = data.runs
        self.generated = generated
        self.rep = representative(data)
        # Figures draw one synthesis method (never two pooled in one bar), and fit counts count
        # each fit once: a sweep over synthesis.method repeats every fit once per method.
        self.judged = judged_method(self.runs)
        self.one = self.runs[self.runs["method"] == self.judged] if several_methods(self.runs) else self.runs
        self.one_note = (f" ({self.judged} synthesis runs only: each fit once, one synthesis method; claim 3 "
                         "compares the methods)" if several_methods(self.runs) else "")
        self._models = {}
        self.claims = all_claims(ClaimSources(data, self.model, float64_checks, control))

    # artifacts -------------------------------------------------------------------------------
    def model(self, run_id: str):
        """The run's fitted :class:`sdtg.model.StyleHMM` (artifact ``model/``), or None without one."""
        if run_id not in self._models:
            from sdtg.model import load_model

            path = self.data.artifact(run_id, "model")
            self._models[run_id] = None
            if path is not None and (path / "model.npz").is_file():
                self._models[run_id] = load_model(path / "model")
        return self._models[run_id]

    def synthesised(self, run_id: str):
        """(thetas, motions) of a run's ``synth/theta_<value>.bvh`` artifacts, sorted by theta."""
        from sdtg.motion import read_bvh

        folder = self.data.artifact(run_id, "synth")
        if folder is None:
            return [], []
        found = []
        for path in Path(folder).glob("theta_*.bvh"):
            try:
                found.append((float(path.stem[len("theta_"):]), path))
            except ValueError:
                continue       # a multi-dimensional style label: not on the 1-D grid
        found.sort()
        return [t for t, _ in found], [read_bvh(p) for _, p in found]

    def synthesised_plane(self, run_id: str):
        """(thetas (P,) each, motions) of a run's ``synth/theta_<a>,<b>,...bvh`` artifacts (P >= 2 grids),
        sorted by theta; empty for a run without them."""
        from sdtg.motion import read_bvh

        folder = self.data.artifact(run_id, "synth")
        if folder is None:
            return [], []
        found = []
        for path in Path(folder).glob("theta_*,*.bvh"):
            try:
                found.append((tuple(float(v) for v in path.stem[len("theta_"):].split(",")), path))
            except ValueError:
                continue
        found.sort()
        return [np.array(t) for t, _ in found], [read_bvh(p) for _, p in found]

    def training_features(self, run_id: str):
        """The run's ``features/train.npz`` (:func:`experiments.training_features.read_features`), or None
        for runs logged before the pipeline saved it."""
        from experiments.training_features import FEATURES_ARTIFACT, read_features

        path = self.data.artifact(run_id, FEATURES_ARTIFACT)
        return read_features(path) if path is not None and path.is_file() else None

    def training_take(self, run_id: str):
        """(name, motion) of the run's training take with the lowest theta, reloaded from its config.yaml
        (:func:`experiments.data.load_dataset`); None when that fails."""
        path = self.data.artifact(run_id, "config.yaml")
        if path is None:
            return None
        try:
            import yaml

            from experiments.data import load_dataset

            cfg = yaml.safe_load(Path(path).read_text())
            data = load_dataset(cfg["data"])
            take = min(data.train, key=lambda t: float(np.atleast_1d(t.theta)[0]))
            return take.name, take.motion
        except Exception:      # noqa: BLE001 -- a missing file or an older config: the figure says so
            return None

    # the report -----------------------------------------------------------------------------
    def build(self) -> Report:
        """The report: title, every section of :data:`SECTIONS`, then the artifacts that could not be read."""
        d = self.data
        where = f"sweep {d.sweep_id}" if d.sweep_id else f"every run of experiment {d.experiment_name!r}"
        report = Report("sdtg ablation report: the paper's claims, checked",
                        f"Wang, Liu & Zhou, HMM/Mix-SDTG: {where}", self.generated)
        report.sections = [section(self) for section in SECTIONS]
        report.sections[-1].add(*unreadable_artifacts(d))
        return report


def build_report(data: SweepData, generated: str, float64_checks=None, control=None) -> tuple[Report, list]:
    """The :class:`Report` of ``data`` and its claims (``control``: claim 1's control runs, :class:`ReportBuilder`)."""
    builder = ReportBuilder(data, generated, float64_checks, control)
    return builder.build(), builder.claims
