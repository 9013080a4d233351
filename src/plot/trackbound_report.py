"""One self-contained HTML page for a trackbound results file (study, tune or falsify).

Usage:  python3 trackbound_report.py FILE.h5 [-o REPORT.html] [--force]

The page works offline: its figures are inline SVG (the same figures as `trackbound plot`, drawn
by trackbound_plot.py beside this script), its style is inline, and it has no script and no
link to anything outside itself. It gives, from the top:
  - the verdict in one sentence (study: the classes, the Clopper-Pearson statement, the worst
    certified ratio and where it was reached; tune: the tuned design against the paper's;
    falsify: what the search found and whether it was confirmed);
  - for a study: the classes, the decision table, statistics per class group, the worst runs
    with the exact `trackbound replay` command for each, the sensitivity indices when the file
    has them;
  - every figure;
  - provenance: the study text as run, its seed, the versions, the wall time and the machine.
The page goes beside FILE.h5 as <stem>_report.html unless -o says where; an existing page is
replaced only with --force. It is written to a temporary file and moved into place, so a
failed report leaves nothing behind. Exit status: 0 on success, 2 when FILE.h5 is not a
results file this script can report on or the page exists, 130 or 143 when SIGINT or SIGTERM
stopped it (nothing written).
"""

import html
import io
import json
import math
import os
import re
import shlex
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # trackbound_signals, trackbound_plot
if __name__ == "__main__":  # until main() takes over (trackbound_signals.py)
    from trackbound_signals import end_at_once_on_signals
    end_at_once_on_signals("trackbound_report")

import trackbound_plot as tp  # noqa: E402  (beside this script)

import matplotlib  # noqa: E402
import numpy as np  # noqa: E402

# Text in the figures stays text (found by the browser's search, selectable, a tenth of the size
# of glyph outlines); the page's style names the same fonts matplotlib measured it with.
matplotlib.rcParams["svg.fonttype"] = "none"

RASTER_POINTS = 500   # a scatter layer with more points is drawn as an image inside its SVG
RASTER_DPI = 150      # and at this resolution

EXIT_BAD_INPUT = 2
REPORTED = ("trackbound/study", "trackbound/tune", "trackbound/falsify")

# What each figure shows, under it on the page.
CAPTIONS = {
    "envelope": "Envelope of the tracking error ||e(t)|| over the runs, against the bound (34): "
                "the runs the theorem covers in the first panel, the other class groups apart.",
    "ratio_hist": "Histograms of the certified ratio max ||e||/B over the whole horizon and "
                  "after the transient, one style per class group.",
    "ratio_vs_params": "The certified ratio against every uncertain parameter, coloured by class.",
    "sensitivity": "Global sensitivity of the certified ratio and of the error after the "
                   "transient to each uncertain quantity.",
    "grid": "The worst run per grid point of the design grid.",
    "convergence": "Tuning: the worst-case objective of every evaluation and the best feasible "
                   "value so far, with the paper's design as reference.",
    "falsification": "Falsification: the best measure so far against the number of simulations, "
                     "the search against random sampling at the same budget.",
}

STYLE = """
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; max-width: 1100px; margin: 2em auto;
       padding: 0 1em; color: #1a1a1a; line-height: 1.45; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; margin-top: 2em; }
p.sub { color: #555; margin-top: 0; }
#verdict { padding: 0.9em 1.1em; border-radius: 6px; font-size: 1.08em; border: 2px solid; }
#verdict.holds { background: #e8f4ea; border-color: #2e7d32; }
#verdict.violated { background: #fdeaea; border-color: #c62828; }
#verdict.undecided { background: #fff6e0; border-color: #b26a00; }
#verdict.tuned { background: #e8f0fa; border-color: #1f5fa8; }
#verdict.outside { background: #f0f0f0; border-color: #555555; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.55em; text-align: right; vertical-align: top;
         white-space: nowrap; }
td.l, th.l { white-space: normal; }
th { background: #f2f2f2; }
td.l, th.l { text-align: left; }
tr.zero td { color: #999; }
code, pre { font-family: "DejaVu Sans Mono", monospace; font-size: 0.88em; }
pre { background: #f7f7f7; border: 1px solid #e0e0e0; padding: 0.7em; overflow-x: auto; }
div.scroll { overflow-x: auto; }
code.replay { white-space: nowrap; }
figure { margin: 1.5em 0; }
figure svg { max-width: 100%; height: auto; display: block; }
figcaption { color: #444; font-size: 0.92em; margin-top: 0.3em; }
"""


class NotReported(Exception):
    """The file is not one this script reports on (said why)."""


def esc(value):
    return html.escape(str(value), quote=True)


# The summary's confirmation_method as the page names it (files before it was written: CVODE).
CONFIRMATION_NAMES = {"cvode": "CVODE", "ndf": "trackbound's NDF"}


def bound(x, upper):
    """A confidence bound as the page shows it (num(x, 3)), rounded outward, up for an upper
    bound and down for a lower one, so that "rate below B" stays true as written."""
    text = num(x, 3)
    if not isinstance(x, float) or not math.isfinite(x) or x == 0:
        return text
    shown = float(text)
    if (shown < x) if upper else (shown > x):
        step = 10.0 ** (math.floor(math.log10(abs(x))) - 2)
        text = num(shown + step if upper else shown - step, 3)
    return text


def num(x, digits=4):
    """A number as the page shows it: 4 significant digits, '-' for none."""
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return tp.count_text(x) if abs(x) >= 10000 else str(x)
    if isinstance(x, float):
        if not math.isfinite(x):
            return str(x)
        if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
            return f"{x:.{digits - 1}e}"
        return f"{x:.{digits}g}"
    return str(x)


def table(header, rows, left=1, row_class=None):
    """An HTML table; the first `left` columns are left-aligned."""
    out = ["<table>"]
    if any(header):
        out.append("<tr>" + "".join(f'<th class="l">{esc(h)}</th>' if i < left else f"<th>{esc(h)}</th>"
                                    for i, h in enumerate(header)) + "</tr>")
    for k, row in enumerate(rows):
        cls = f' class="{row_class(k)}"' if row_class and row_class(k) else ""
        cells = "".join(f'<td class="l">{c}</td>' if i < left else f"<td>{c}</td>"
                        for i, c in enumerate(row))
        out.append(f"<tr{cls}>{cells}</tr>")
    out.append("</table>")
    return "\n".join(out)


# ---------------------------------------------------------------- figures


def svg_of(fig, rect, index):
    """The figure as inline SVG text, its ids prefixed so that figures on one page never share
    one (clip paths and glyphs are referred to by id)."""
    if rect is None:
        fig.tight_layout()
    else:
        fig.tight_layout(rect=rect)
    # A scatter of thousands of points is megabytes of SVG paths: such layers are embedded as
    # images (inside the SVG, still inline); axes, text and curves stay vectors.
    for ax in fig.axes:
        for artist in ax.collections:
            offsets = artist.get_offsets()
            if offsets is not None and len(offsets) > RASTER_POINTS:
                artist.set_rasterized(True)
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None}, dpi=RASTER_DPI)
    tp.plt.close(fig)
    svg = buf.getvalue()
    svg = svg[svg.index("<svg"):]  # no XML prolog or DOCTYPE inside HTML
    prefix = f"f{index}-"
    svg = re.sub(r'\bid="([^"]+)"', lambda m: f'id="{prefix}{m.group(1)}"', svg)
    svg = re.sub(r'url\(#([^)]+)\)', lambda m: f"url(#{prefix}{m.group(1)})", svg)
    # href="#..." and xlink:href="#..." (markers are <use> of a path in <defs>), each once.
    svg = re.sub(r'((?:xlink:)?href)="#([^"]+)"', lambda m: f'{m.group(1)}="#{prefix}{m.group(2)}"', svg)
    return svg


def figures_html(h5, h5_path, fmt):
    """Every figure of the file, each in a <figure id="fig-NAME"> with its caption."""
    parts = []
    for index, (name, fig, rect) in enumerate(tp.FIGURES[fmt](h5, h5_path)):
        caption = CAPTIONS.get(name, "")
        parts.append(f'<figure class="result-figure" id="fig-{esc(name)}" data-name="{esc(name)}">\n'
                     f"{svg_of(fig, rect, index)}\n<figcaption>{esc(caption)}</figcaption>\n</figure>")
    return "\n".join(parts)


# ---------------------------------------------------------------- studies

GROUP_TEXT = {key: label for key, label, _, _ in tp.CLASS_GROUPS}
CLASS_NAMES = [name for name, _, _ in tp.STUDY_CLASSES]


def replay_command(h5_path, sample):
    return f"trackbound replay {shlex.quote(h5_path)} --sample {int(sample)}"


def sample_value(study, name, sample):
    """samples/<name> of one sample (by index), or None."""
    col = study.column(name)
    if col is None or not 0 <= sample < study.total:
        return None
    row = int(study.row_of_sample[sample])
    if row < 0:
        return None
    value = float(col[row])
    return value if math.isfinite(value) else None


def study_verdict(s, study):
    """(css class, sentence) of a study."""
    name = s.get("study", study.name)
    conclusive = int(s.get("conclusive_runs", 0))
    classes = s.get("classes", {})
    excluded = s.get("excluded", {})
    n_excluded = sum(int(v) for v in excluded.values())
    cert = s.get("violations", {}).get("certified", {})
    emp_only = int(classes.get("violates_empirical_only", 0))
    n_cert = int(cert.get("count", classes.get("violates_certified", 0)))
    total = int(s.get("samples", study.total))
    excluded_text = (f"{tp.count_text(n_excluded)} of {tp.count_text(total)} runs excluded: "
                     + ", ".join(f"{tp.count_text(v)} {k.replace('_', ' ')}"
                                 for k, v in excluded.items() if int(v))
                     if n_excluded else "no run excluded")
    upper = cert.get("clopper_pearson_upper_95")
    worst = (s.get("worst") or [None])[0]
    where = ""
    if worst is not None:
        sample = int(worst["sample"])
        t_max = sample_value(study, "ratio_certified_argmax_t", sample)
        after = worst.get("ratio_certified_after_transient")
        where = (f" The worst certified ratio max ||e(t)||/B(t) is {num(worst.get('ratio_certified'))}"
                 f" (sample {sample}" + (f", reached at t = {num(t_max)} s" if t_max is not None else "")
                 + (f"; {num(after)} after the transient)." if after is not None
                    else "; the run ended before the transient)."))
    outside = s.get("outside_theorem") or {}
    outside_text = ""
    if outside.get("runs"):
        div, within = outside.get("diverged", {}), outside.get("within_bound", {})
        outside_text = (f" {tp.count_text(int(outside['runs']))} runs have an implementation "
                        f"({outside.get('implementation', '')}), which Theorem 1 does not cover: "
                        f"{tp.count_text(int(div.get('count', 0)))} diverged (rate below "
                        f"{bound(div.get('clopper_pearson_upper_95'), True)} with 95% confidence), and "
                        f"{tp.count_text(int(within.get('count', 0)))} stayed within the bound (34) of the "
                        f"continuous loop (rate above {bound(within.get('clopper_pearson_lower_95'), False)} with 95% "
                        "confidence, exact one-sided Clopper-Pearson).")
    if conclusive == 0 and outside_text:
        return "outside", (f"No run of study {name} is a test of Theorem 1." + outside_text +
                           where.replace("The worst certified ratio", "For comparison, the largest ratio"))
    if conclusive == 0:
        return "undecided", (f"No run of study {name} was conclusive ({excluded_text}): the study "
                             "says nothing about Theorem 1's bound (34).")
    if n_cert > 0:
        sentence = (f"Theorem 1's bound (34) with the certified d0 is violated in "
                    f"{tp.count_text(n_cert)} of {tp.count_text(conclusive)} conclusive runs of study "
                    f"{name}, each reproduced by a second, independent integration "
                    f"({CONFIRMATION_NAMES.get(s.get('confirmation_method', 'cvode'), 'CVODE')} at 100x "
                    f"tighter tolerances) before it was counted ({excluded_text}).")
        if cert.get("rate") is not None:
            sentence += f" Observed rate {num(float(cert['rate']))}."
        return "violated", sentence + where
    sentence = (f"Theorem 1's bound (34) held in all {tp.count_text(conclusive)} conclusive runs of "
                f"study {name} ({excluded_text})")
    if upper is not None:
        sentence += (f": the rate of violations of the certified bound is below {bound(float(upper), True)}"
                     " with 95% confidence (exact one-sided Clopper-Pearson).")
    else:
        sentence += "."
    if emp_only:
        sentence += (f" {tp.count_text(emp_only)} runs break only the empirical reading (d0 measured "
                     "along the run): suspected violations, not counterexamples.")
    css = "holds" if not emp_only and n_excluded == 0 else ("violated" if emp_only else "undecided")
    return css, sentence + where + outside_text


def classes_html(s):
    first = s.get("first_run_classes", {})
    final = s.get("classes", {})
    rows = []
    for key, label, codes, _ in tp.CLASS_GROUPS:
        for code in codes:
            cname = CLASS_NAMES[code]
            rows.append([esc(label), f"<code>{esc(cname)}</code>", num(int(final.get(cname, 0))),
                         num(int(first.get(cname, 0)))])
    zero = [r[2] == "0" for r in rows]
    return table(["group", "class", "runs (final)", "first run alone"], rows, left=2,
                 row_class=lambda k: "zero" if zero[k] else "")


def decision_html(s):
    rows = [[str(r.get("row")), esc(r.get("first")), esc(r.get("rerun")), f"<code>{esc(r.get('final'))}</code>",
             esc(r.get("counted", "")), num(int(r.get("count", 0)))] for r in s.get("decision_table", [])]
    zero = [r[5] == "0" for r in rows]
    return (f"<p>Reruns at 100x tighter tolerances: {num(int(s.get('reruns', 0)))}; third runs: "
            f"{num(int(s.get('third_runs', 0)))}.</p>\n"
            + table(["row", "first run", "rerun", "class", "counted as", "runs"], rows, left=5,
                    row_class=lambda k: "zero" if zero[k] else ""))


def statements_html(s):
    out = []
    for key, what in (("certified", "Certified reading (the paper's d0 of (34))"),
                      ("empirical", "Empirical reading (d0 measured along the run)")):
        v = s.get("violations", {}).get(key)
        if v:
            out.append(f"<li><b>{esc(what)}:</b> {esc(short_numbers(v.get('statement', '')))}</li>")
    inv = s.get("invariants", {})
    out.append(f"<li><b>Invariants</b> (checked on every first run the theorem covers): "
               f"{num(int(s.get('first_runs_with_invariant_break', 0)))} runs break one; "
               f"{num(int(s.get('first_runs_with_d0_empirical_above_certified', 0)))} have d0 measured "
               f"above the certified d0; largest deviation over its band "
               f"{num(inv.get('deviation_excess_over_band_max'))} (relative), largest drop of "
               f"theta_hat {num(inv.get('theta_hat_drop_max'))}.</li>")
    return "<ul>\n" + "\n".join(out) + "\n</ul>"


def short_numbers(sentence):
    """0.0002995283597766119 -> 0.0002995 (4 significant digits) inside a sentence."""
    return re.sub(r"\d+\.\d{5,}(?:e[-+]?\d+)?", lambda m: num(float(m.group(0))), sentence)


QUANTILES = (("min", "min"), ("q05", "5%"), ("q50", "50%"), ("q95", "95%"), ("max", "max"))


def statistics_html(s):
    out = []
    for key, group in s.get("groups", {}).items():
        count = int(group.get("count", 0))
        label = GROUP_TEXT.get(key, key.replace("_", " "))
        classes = ", ".join(group.get("classes", []))
        out.append(f"<h3>{esc(label)}: {num(count)} runs <small>({esc(classes)})</small></h3>")
        if count == 0:
            continue
        rows = [[f"<code>{esc(metric)}</code>"] + [num(q.get(k)) for k, _ in QUANTILES]
                for metric, q in group.get("quantiles", {}).items()]
        out.append(table(["metric"] + [h for _, h in QUANTILES], rows))
    return "\n".join(out)


def worst_html(s, study, h5_path):
    worst = s.get("worst") or []
    if not worst:
        return "<p>No run in the group the theorem covers.</p>"
    params = sorted({p for w in worst for p in w.get("parameters", {})})
    rows = []
    for w in worst:
        sample = int(w["sample"])
        t_max = sample_value(study, "ratio_certified_argmax_t", sample)
        rows.append([str(sample), f"<code>{esc(w.get('class'))}</code>",
                     f"<code class=\"replay\">{esc(replay_command(h5_path, sample))}</code>",
                     num(w.get("ratio_certified")), num(t_max), num(w.get("ratio_certified_after_transient")),
                     num(w.get("ratio_empirical"))]
                    + [num(w.get("parameters", {}).get(p)) for p in params])
    header = (["sample", "class", "replay", "ratio_certified", "at t [s]", "after transient",
               "ratio_empirical"] + params)
    nominal = s.get("nominal") or {}
    nom = ""
    if nominal:
        nom = (f"<p>The nominal point: class <code>{esc(nominal.get('class'))}</code>, certified ratio "
               f"{num(nominal.get('ratio_certified'))}, after the transient "
               f"{num(nominal.get('ratio_certified_after_transient'))}.</p>")
    among = ("the runs outside the theorem (an implementation; the ratio is a comparison with (34))"
             if all(w.get("class") == "outside_theorem" for w in worst) else "those the theorem covers")
    return (f"<p>The {len(worst)} runs with the largest certified ratio among {among}. "
            "Each replay command re-runs its sample exactly, with full traces.</p>\n"
            '<div class="scroll">' + table(header, rows, left=3) + "</div>\n" + nom)


def sensitivity_html(h5):
    if not isinstance(tp.child(h5, "sensitivity"), tp.h5py.Group):
        return ""
    attrs, params, metrics = tp.read_sensitivity(h5)
    method = tp.text(attrs.get("method", ""))
    out = [f"<h2 id=\"sensitivity\">Sensitivity ({esc(method)})</h2>"]
    if method == "morris":
        out.append(f"<p>Morris elementary effects: {esc(attrs.get('trajectories', ''))} trajectories; "
                   "mu* ranks the inputs, sigma shows interaction or nonlinearity.</p>")
        cols = (("mu", "mu"), ("mu_star", "mu*"), ("sigma", "sigma"))
    else:
        conf = attrs.get("confidence", 0.95)
        out.append(f"<p>First-order (S1, Saltelli 2010) and total (ST, Jansen) Sobol' indices from "
                   f"{esc(attrs.get('base_samples', ''))} base samples, with "
                   f"{num(float(conf) * 100, 3)}% bootstrap intervals "
                   f"({esc(attrs.get('bootstrap_resamples', ''))} resamples).</p>")
        cols = (("first", "S1"), ("first_lo", "S1 low"), ("first_hi", "S1 high"),
                ("total", "ST"), ("total_lo", "ST low"), ("total_hi", "ST high"))
    for metric in ("ratio_certified", "ratio_certified_after_transient", "e_norm_max_after_transient"):
        if metric not in metrics:
            continue
        data, mattrs = metrics[metric]
        key = data.get("total" if method != "morris" else "mu_star")
        order = tp.ranking(key) if key is not None else range(len(params))
        rows = [[f"<code>{esc(params[i])}</code>"]
                + [num(float(data[c][i])) if c in data and i < data[c].size else "-" for c, _ in cols]
                for i in order]
        note = ""
        if mattrs.get("rows_dropped") not in (None, 0, "0"):
            note = f" ({esc(mattrs.get('rows_dropped'))} rows dropped: runs that did not finish)"
        out.append(f"<h3><code>{esc(metric)}</code>{note}</h3>")
        out.append(table(["parameter"] + [h for _, h in cols], rows))
    return "\n".join(out)


def grid_points_html(s):
    """Per grid point of a grid study with an implementation: runs, diverged, within (34)."""
    o = s.get("outside_theorem") or {}
    cells, axes = o.get("grid_points"), o.get("grid_axes")
    if not cells or not axes:
        return ""
    rows = [[num(c["at"].get(a)) for a in axes] +
            [num(int(c["runs"])), num(int(c["diverged"])), num(int(c["within_bound"])),
             bound(c.get("within_bound_clopper_pearson_lower_95"), False)] for c in cells]
    return ("<h2 id=\"grid-points\">Per grid point (outside the theorem)</h2>\n"
            "<p>Runs that stayed within the bound (34) of the continuous loop and did not diverge, with "
            "the exact one-sided 95% Clopper-Pearson lower bound on their share.</p>\n" +
            table(list(axes) +
                  ["runs", "diverged", "within (34)", "lower bound"], rows, left=len(axes)))


def study_body(h5, h5_path):
    study = tp.Study(h5, h5_path)
    s = study.summary
    if not s:
        raise NotReported("the study in this file did not finish (no summary yet)")
    css, sentence = study_verdict(s, study)
    parts = [f'<div id="verdict" class="{css}">{esc(sentence)}</div>',
             "<h2 id=\"classes\">Classes</h2>", classes_html(s), statements_html(s), grid_points_html(s),
             "<h2 id=\"decision-table\">Decision table</h2>", decision_html(s),
             "<h2 id=\"statistics\">Statistics per class group</h2>", statistics_html(s),
             "<h2 id=\"worst-runs\">Worst runs</h2>", worst_html(s, study, h5_path),
             sensitivity_html(h5)]
    subtitle = (f"Monte Carlo study, {num(int(s.get('samples', 0)))} runs, design "
                f"{esc(s.get('design', ''))}, seed {esc(s.get('seed', ''))}")
    run_facts = [("threads", s.get("threads")), ("wall time [s]", s.get("wall_s")),
                 ("runs per second", s.get("runs_per_s"))]
    return study.name, subtitle, "\n".join(p for p in parts if p), run_facts


# ---------------------------------------------------------------- tuning


def tune_body(h5, h5_path):
    s = json.loads(tp.text(h5.attrs["summary_json"]))
    paper, tuned = s.get("paper", {}), s.get("tuned", {})
    ins, oos = s.get("in_sample_worst", {}), s.get("out_of_sample", {})
    objective = s.get("objective", "objective")
    design = ", ".join(f"{k} = {num(v)}" for k, v in tuned.items())
    if not s.get("feasible", True):
        css = "undecided"
        sentence = (f"Tuning study {s.get('study')} found no feasible design in "
                    f"{s.get('evaluations')} evaluations: every candidate broke a hard limit or had a "
                    "failed scenario.")
    else:
        better = (oos.get("tuned_worst") is not None and oos.get("paper_worst") is not None
                  and oos["tuned_worst"] < oos["paper_worst"])
        css = "tuned" if better else "undecided"
        sentence = (f"Tuning study {s.get('study')} chose {design}: worst {objective} "
                    f"{num(ins.get('tuned'))} over the {s.get('scenarios')} tuning scenarios against "
                    f"{num(ins.get('paper'))} for the paper's design")
        if oos.get("tuned_worst") is not None:
            sentence += (f", and {num(oos.get('tuned_worst'))} against {num(oos.get('paper_worst'))} "
                         f"on {oos.get('scenarios')} fresh scenarios (ratio "
                         f"{num(oos.get('ratio_tuned_to_paper'))}).")
        else:
            sentence += "."
    names = sorted(set(paper) | set(tuned))
    rows = [[f"<code>{esc(n)}</code>", num(paper.get(n)), num(tuned.get(n))] for n in names]
    rows.append([f"worst {esc(objective)}, tuning scenarios", num(ins.get("paper")), num(ins.get("tuned"))])
    if oos:
        rows.append([f"worst {esc(objective)}, {esc(oos.get('scenarios'))} fresh scenarios",
                     num(oos.get("paper_worst")), num(oos.get("tuned_worst"))])
    search = table(["", ""], [[esc(k), esc(s.get(k))] for k in
                                 ("algorithm", "local", "global_result", "local_result", "evaluations",
                                  "budget_evaluations", "scenarios", "simulations", "effort")])
    body = "\n".join([f'<div id="verdict" class="{css}">{esc(sentence)}</div>',
                      "<h2 id=\"design\">Designs</h2>", table(["", "paper", "tuned"], rows),
                      "<h2 id=\"search\">Search</h2>", search])
    name = tp.text(h5.attrs.get("study_name", s.get("study", "")))
    return (name, f"Tuning, {esc(s.get('evaluations'))} evaluations x {esc(s.get('scenarios'))} scenarios",
            body, [("wall time [s]", s.get("wall_s"))])


# ---------------------------------------------------------------- falsification

KIND_TEXT = {
    "counterexample": "a counterexample to Theorem 1 (the paper's bound (34) with the certified d0)",
    "suspected": "a suspected violation (the empirical reading of (34), not the theorem's)",
    "falsified": "a falsified point of a scaled, planted bound (not a counterexample to the paper)",
    "threshold": "a point beyond the threshold (not a counterexample to the paper)",
    "outside_theorem": "a point where the implemented loop, outside Theorem 1, exceeds the threshold "
                       "or diverges (not a counterexample to the paper)",
}


def falsify_body(h5, h5_path):
    s = json.loads(tp.text(h5.attrs["summary_json"]))
    best = s.get("best", {})
    measure = s.get("measure", "measure")
    scale = float(s.get("bound_scale", 1.0))
    threshold = s.get("threshold", 1.0)
    what = f"{measure}" + (f" / {num(scale)}" if scale != 1.0 else "")
    where = ", ".join(f"{k} = {num(v)}" for k, v in best.get("parameters", {}).items())
    outside = s.get("outside_theorem")
    diverged = " (the loop diverged)" if best.get("diverged") else ""
    if s.get("best_confirmed"):
        css = "violated"
        second = s.get("confirmation_method", "CVODE")
        kind = s.get("falsified_kind")
        if kind == "falsified" and scale == 1.0:
            kind = "threshold"  # (35), (36) or a run metric's threshold, not a planted bound
        sentence = (f"The search over the box of study {s.get('study')} found {KIND_TEXT.get(kind, 'a point above the threshold')}: "
                    f"{what} = {num(best.get('measure'))}{diverged} > {num(threshold)}, reproduced by a second, "
                    f"independent integration ({second} at 100x tighter tolerances: "
                    f"{num(best.get('confirm_measure'))}), at {where}.")
    else:
        css = "holds"
        sentence = (f"No confirmed point with {what} above {num(threshold)} in {tp.count_text(int(s.get('simulations', 0)))} "
                    f"simulations over the box of study {s.get('study')}: the largest found is "
                    f"{num(best.get('measure'))}{diverged} (class {best.get('class')}), at {where}.")
    if outside:
        sentence += (f" Every run of this study is outside Theorem 1 (implementation: {outside}): "
                     "the bound (34) is a yardstick here, not the theorem's claim.")
    rows = []
    for method in ("search", "random"):
        m = s.get(method)
        if not m:
            continue
        rows.append([esc(method), f"{m.get('falsified')}/{m.get('runs')}", num(m.get("falsification_rate")),
                     num(m.get("mean_simulations_to_falsify")), num(m.get("median_simulations_to_falsify")),
                     num(m.get("best_measure"))])
    methods = table(["method", "runs falsified", "rate", "mean simulations to falsify",
                     "median", f"best {what}"], rows)
    box = table(["parameter", "low", "high", "scale", "best point"],
                [[f"<code>{esc(b['name'])}</code>", num(b.get("lo")), num(b.get("hi")),
                  "log" if b.get("log_scale") else "linear", num(best.get("parameters", {}).get(b["name"]))]
                 for b in s.get("box", [])])
    files = []
    for key, text_ in (("worst_file", "the best point found"), ("falsified_file", "the confirmed point")):
        if s.get(key):
            files.append(f"<li>{esc(text_)}: <code>{esc(s[key])}</code>, reproduced by "
                         f"<code>trackbound simulate {esc(shlex.quote(s[key]))}</code></li>")
    body = "\n".join([f'<div id="verdict" class="{css}">{esc(sentence)}</div>',
                      "<h2 id=\"methods\">Search against random sampling</h2>", methods,
                      f"<p>Budget {esc(s.get('budget'))} simulations per run, {esc(s.get('repeat'))} runs per "
                      f"method, {esc(s.get('confirmation_simulations'))} confirmation reruns.</p>",
                      "<h2 id=\"box\">The box</h2>", box,
                      "<ul>" + "".join(files) + "</ul>" if files else ""])
    name = tp.text(h5.attrs.get("study_name", s.get("study", "")))
    return (name, f"Falsification with {esc(s.get('algorithm'))} + {esc(s.get('local'))}, measure "
                  f"{esc(measure)}", body, [("wall time [s]", s.get("wall_s"))])


# ---------------------------------------------------------------- the page

PROVENANCE = (("study_name", "study"), ("study_hash", "study hash"), ("seed", "seed"),
              ("samples", "samples"), ("design", "design"), ("tool_version", "trackbound"),
              ("git_revision", "git revision"), ("library_versions", "libraries"),
              ("hdf5_version", "HDF5"), ("sundials_version", "SUNDIALS"), ("machine", "machine"),
              ("created_utc", "written (UTC)"), ("format", "format"), ("format_version", "format version"))


def provenance_html(h5, h5_path, run_facts):
    a = h5.attrs
    rows = [[esc(label), f"<code>{esc(tp.text(a[key]))}</code>"] for key, label in PROVENANCE if key in a]
    rows += [[esc(label), esc(num(value))] for label, value in run_facts if value is not None]
    rows.append(["results file", f"<code>{esc(h5_path)}</code>"])
    rows.append(["report drawn with", f"matplotlib {esc(matplotlib.__version__)}, numpy {esc(np.__version__)}"])
    out = [table(["", ""], rows, left=2)]
    if "study_text" in a:
        out.append("<h3>The study as run</h3>")
        out.append(f'<pre id="study-text">{esc(tp.text(a["study_text"]))}</pre>')
    return "\n".join(out)


BODIES = {"trackbound/study": study_body, "trackbound/tune": tune_body, "trackbound/falsify": falsify_body}


def report_html(h5_path):
    h5, fmt = tp.open_results(h5_path)
    with h5, tp.reading():
        if fmt not in REPORTED:
            raise NotReported(f"format '{fmt}' has no report (a report covers {', '.join(REPORTED)}; "
                              "use `trackbound plot` for its figures)")
        try:
            name, subtitle, body, run_facts = BODIES[fmt](h5, h5_path)
        except (KeyError, ValueError) as err:
            if tp.raised_by_h5py(err):
                raise  # damage, which tp.reading() reports as such
            raise NotReported(f"its summary is not what trackbound writes ({err})") from err
        figures = figures_html(h5, h5_path, fmt)
        provenance = provenance_html(h5, h5_path, run_facts)
    title = f"trackbound report: {name}"
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{esc(title)}</title>
<style>{STYLE}</style>
</head>
<body>
<h1>{esc(title)}</h1>
<p class="sub">{subtitle}</p>
{body}
<h2 id="figures">Figures</h2>
{figures}
<h2 id="provenance">Provenance</h2>
{provenance}
</body>
</html>
"""


def write_atomically(path, text_):
    directory = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(directory, exist_ok=True)  # as every other output of trackbound
        fd, tmp = tempfile.mkstemp(prefix=".trackbound_report.", suffix=".html", dir=directory)
    except OSError as err:  # name the page asked for, not the temporary file beside it
        # makedirs says "File exists" where a file stands in the place of the directory.
        reason = "Not a directory" if isinstance(err, FileExistsError) else err.strerror
        raise OSError(err.errno, f"cannot write the page: {reason}", path) from err
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text_)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def main(argv):
    parser = tp.Parser("trackbound_report", prog=os.path.basename(argv[0]),
                       description="HTML report of a trackbound results file")
    parser.add_argument("file")
    parser.add_argument("-o", "--output", default=None, help="the page (default: beside FILE, <stem>_report.html)")
    parser.add_argument("--force", action="store_true", help="replace an existing page")
    args = parser.parse_args(argv[1:])
    out = args.output or os.path.join(os.path.dirname(args.file),
                                      os.path.splitext(os.path.basename(args.file))[0] + "_report.html")
    if os.path.exists(out) and not args.force:
        print(f"trackbound_report: error: '{out}' exists (use --force to replace it; nothing was "
              "written)", file=sys.stderr)
        return EXIT_BAD_INPUT
    tp.stop_on_signals()
    try:
        page = report_html(args.file)
        with tp.final_write("trackbound_report"):
            write_atomically(out, page)
    except tp.Interrupted as err:
        print(f"trackbound_report: interrupted ({err.name}) before it ended; nothing was written",
              file=sys.stderr)
        return 128 + err.signum
    except (tp.NotOurs, NotReported) as err:
        print(f"trackbound_report: error: '{args.file}': {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as err:
        where = f" '{err.filename}'" if getattr(err, "filename", None) else ""
        print(f"trackbound_report: error:{where} {err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
