"""The paper's figures regenerated from one representative run: Figure 7b and 7c, walks, root paths, feet."""
from __future__ import annotations

from reports import motion_figures
from reports.document import Figure, Heading, Paragraph, Section
from reports.replication import UNIT_COLUMN
from reports.selection import PAPER_CONFIG
from reports.tables import run_groups, several_methods


def paper_figures_section(builder) -> Section:
    """Figure 7b and 7c, the walks animated, root paths and foot contact, from the representative run."""
    s = Section("paper-figures", "The paper's figures, regenerated")
    if builder.rep.empty:
        return s.add(Paragraph("No usable run: nothing to draw."))
    row = builder.rep.iloc[0]
    paper = (int(row["N"]), int(row["M"])) == PAPER_CONFIG and row["structure"] == "dtg"
    s.add(Paragraph(f"From run {row['run_name']} ({row['run_id']})"
                    + (", the paper's setting (DTG, N = 4, M = 2)." if paper else
                       f": the paper's setting (DTG, N = 4, M = 2) is not in this sweep; this is the closest "
                       f"usable configuration ({row['label']}, N = {int(row['N'])}, M = {int(row['M'])}).")
                    + f" Synthesis method: {row.get('method', 'keypose')}."
                    + " Drawn from its artifacts: the saved model (npz + json), the training features "
                      "(features/train.npz, where the run has them) and the synthesised BVH files."))
    model = builder.model(row["run_id"])
    if model is not None:
        frames = builder.training_features(row["run_id"])
        if frames is not None:
            dots = (f"the run's {len(frames.X)} training frames (artifact features/train.npz), each in "
                    "the panel of its Viterbi state, coloured by its style theta on the contours' scale")
        else:
            dots = ("draws from the model at theta = 0 and 1 (the run predates the training-features "
                    "artifact features/train.npz)")
        s.add(Figure("fig7b-state-densities",
                     "Figure 7b: each state's output density on its two principal (standardised) dimensions; "
                     "1- and 2-sigma contours of each component at theta = 0 and 1, the path of each component "
                     f"mean between them, and {dots}", motion_figures.state_densities(model, frames=frames),
                     alt="state output densities"))
    else:
        s.add(Paragraph("The run has no model artifact: Figure 7b cannot be drawn."))
    thetas, motions = builder.synthesised(row["run_id"])
    if motions:
        labels = [f"theta = {t:g}" for t in thetas]
        s.add(Figure("fig7c-filmstrips", "Figure 7c: stick figures synthesised at each theta of the grid, from "
                     "the side and from the front (where a raised or swung-out arm shows; right arm in red, "
                     "on the picture's left)", motion_figures.filmstrips(motions, labels), alt="filmstrips"))
        s.add(Figure("walk-animation", "Synthesised walks, animated (GIF)",
                     motion_figures.walk_animation(motions, labels), mime="image/gif", alt="animated walks"))
    else:
        s.add(Paragraph("The run has no synthesised BVH artifacts: Figure 7c cannot be drawn."))
    s.add(Heading("Root path, top view, per structure", "root-top-view"))
    s.add(root_top_views(builder))
    s.add(Heading("Foot height and contact over time", "foot-contact"))
    s.add(foot_contact(builder, row, thetas, motions))
    return s


def root_top_views(builder):
    """One panel per structure: the root's path on the floor of one usable run's synthesised
    motions (one line per theta), from its synth/ BVH artifacts; a walk that shuttles in place
    shows as a scribble.  Every panel is the same synthesis method (the judged one) and the same
    data unit (the one with usable runs of the most structures), so the panels differ in the
    structure alone; the lowest seed of each.  The run's own root_top_view.png (with the training
    takes) is named."""
    ok = builder.one[builder.one["ok"]]
    unit_note = ""
    if UNIT_COLUMN in ok and ok[UNIT_COLUMN].nunique() > 1:
        # a pair with every structure beats the first pair in name order: panels of one training set
        counts = ok.groupby(UNIT_COLUMN)["label"].nunique()
        unit = sorted(counts.index, key=lambda u: (-counts[u], str(u)))[0]
        ok = ok[ok[UNIT_COLUMN] == unit]
        unit_note = f", all trained on {unit}"
    method = builder.judged if several_methods(builder.runs) else None
    panels = []
    for (lab,), g in run_groups(ok, ["label"]):
        r = g.sort_values(["seed", "run_id"]).iloc[0]
        thetas, motions = builder.synthesised(r["run_id"])
        if motions:
            panels.append((f"{lab} (seed {int(r['seed'])})", thetas, motions))
    if not panels:
        return Paragraph("Figure omitted: no usable run has synthesised BVH artifacts (synth/theta_*.bvh).",
                         css="omitted")
    return Figure("root-top-view", "Root path on the floor (top view, m) of the synthesised motion at each theta, "
                  f"one usable run per structure (lowest seed{unit_note}"
                  + (f"; {method} synthesis" if method else "") + "), each path starting at the origin; the legend "
                  "gives the net forward speed. Each run's artifact root_top_view.png adds its training takes.",
                  motion_figures.root_paths(panels), alt="root top views")


def foot_contact(builder, row, thetas, motions):
    """Foot height above its own floor and detected contact over time: the representative run's
    motion synthesised at the lowest theta against the training take at that theta."""
    take = builder.training_take(row["run_id"])
    if not motions:
        return Paragraph("Figure omitted: the representative run has no synthesised BVH artifacts.", css="omitted")
    if take is None:
        return Paragraph("Figure omitted: the training takes could not be reloaded from the run's config.yaml "
                         "(the data files are not reachable from this machine).", css="omitted")
    name, motion = take
    return Figure("foot-contact", "Foot height above each foot's own floor (cm; its 10% height quantile) over "
                  "time, "
                  f"shaded where a contact is detected (sdtg.motion.styles.footfalls): synthesised at theta = "
                  f"{thetas[0]:g} (run {row['run_name']}) against the training take {name}",
                  motion_figures.foot_contact([(f"synthesised, theta = {thetas[0]:g}", motions[0]),
                                        (f"training take {name}", motion)]), alt="foot height and contact")
