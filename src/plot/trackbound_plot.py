"""Draw the paper's Section 4 figures from a trackbound HDF5 results file.

Usage:  python3 trackbound_plot.py FILE.h5 [-o DIR] [--format png|svg|pdf] [--dpi N]
                                   [--size W,H] [--force]

Figures go beside FILE.h5 (or into DIR) as <stem>_<what>.<format>; an existing one is replaced
only with --force, and nothing is written unless every figure could be drawn.

A "trackbound/hysteresis" file gives Fig. 1 (the loop u against v of (2)).
A "trackbound/simulate" file gives five figures: state against reference,
tracking error (linear and log scale, the log one with the bound (34) and
where ratio_certified and ratio_certified_after_transient are reached),
parameter estimate theta_hat, and the control v / actuator output u.
They are numbered as in the paper (example1: 2-5, example2: 6-9; any
other run: a-e). Each PNG is written next to FILE.h5 as
<stem>_fig<N>_<what>.png and its path is printed on its own line. With a
hysteresis or dead-zone actuator it also gives <stem>_deviation.png: the
deviation u - c v (Lemma 1) or N(v) - m v (Lemma 2) against its band.
A "trackbound/study" file (Monte Carlo study) gives three figures, written
as <stem>_<what>.png, each keeping the class groups apart (theorem applies =
holds, violates_certified, violates_empirical_only; assumptions not met;
undecided = numerical_failure, inaccurate, inconclusive) and stating their
counts in the title: the envelope of ||e(t)|| of the runs the theorem covers
against the bound (34), with the other groups' envelopes in a second panel
(envelope); histograms of ratio_certified (whole horizon) and of
ratio_certified_after_transient, one group per style (ratio_hist); and
ratio_certified against every uncertain parameter, coloured by the seven
classes (ratio_vs_params). A sensitivity study (design "saltelli" or "morris",
with a /sensitivity group) also gives <stem>_sensitivity.png: for ratio_certified
and e_norm_max_after_transient, a panel each, the first-order and total Sobol'
indices per parameter with their bootstrap intervals, ranked by the total index
(Saltelli), or mu* and sigma of the elementary effects, ranked by mu* (Morris);
with an [implementation], a third panel for the divergence indicator.
A grid study (design "grid") also gives <stem>_grid.png: the worst (largest)
ratio_certified and e_norm_max_after_transient per grid point, as heat maps over
the first two grid axes (the maximum over any further axes) or, with one axis,
as lines against it; points with a run that is not conclusive are hatched (x the
count), points with a violating run outlined in red.
A "trackbound/tune" file gives <stem>_convergence.png: the worst-case
objective of every evaluation and the best feasible value so far against the
evaluation number (failed candidates marked at the top), with the paper's
design and the tuned design's out-of-sample worst case as reference lines,
and the design variables of every evaluation below it.
A "trackbound/falsify" file gives <stem>_falsification.png: the best measure
so far against the number of simulations for every repeat of the search and
of random sampling at the same budget, with the threshold and each run's first
confirmed point above it marked. Such a point is called a counterexample only
when the file's falsified_kind is "counterexample" (the paper's bound (34) with
the certified d0); otherwise it is a falsified point (a scaled, planted bound)
or a suspected violation (the empirical reading).
Exit status: 0 on success, 2 when FILE.h5 is not a trackbound result, 130 or 143 when SIGINT or
SIGTERM stopped it (nothing written).
"""

import os
import signal
import sys


if __name__ == "__main__":  # only when run as a script: a test that imports this keeps its handlers
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # trackbound_signals beside it
    from trackbound_signals import end_at_once_on_signals
    end_at_once_on_signals("trackbound_plot")

import argparse
import contextlib
import json
import math
import pathlib
import re
import shutil
import tempfile
import tomllib
import warnings

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
import matplotlib.colors  # noqa: E402
import matplotlib.container  # noqa: E402
import matplotlib.lines  # noqa: E402
import matplotlib.patheffects  # noqa: E402
import matplotlib.patches  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402

FORMAT_PREFIX = "trackbound/"
DPI = 120
FIGSIZE = (8.0, 5.0)
EXIT_BAD_INPUT = 2

# Figure numbers per run name, in the order state, error, error_log, theta_hat, control.
PAPER_NUMBERS = {
    "example1": ("2", "3", "3", "4", "5"),
    "example2": ("6", "7", "7", "8", "9"),
}
OTHER_NUMBERS = ("a", "b", "c", "d", "e")


class NotOurs(Exception):
    """The input file is not a trackbound result this script can draw."""


class Interrupted(BaseException):
    """SIGINT or SIGTERM (a BaseException, as KeyboardInterrupt: no `except Exception` takes it)."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum
        self.name = signal.Signals(signum).name


_SIGNALS = {"holding": False, "held": None}


def stop_on_signals():
    """SIGINT and SIGTERM raise Interrupted, once: a repeat (the terminal's Ctrl-C reaches this
    script and trackbound, which forwards it too) is ignored, so the cleanup runs to its end.
    Inside final_write() the signal waits until the write is done."""
    def handler(signum, frame):
        if _SIGNALS["holding"]:
            _SIGNALS["held"] = signum
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
        raise Interrupted(signum)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)


@contextlib.contextmanager
def final_write(prog):
    """The moves into place: a signal that comes now is held until they are done, and said."""
    _SIGNALS["holding"] = True
    try:
        yield
    finally:
        _SIGNALS["holding"] = False
    if _SIGNALS["held"] is not None:
        name = signal.Signals(_SIGNALS["held"]).name
        print(f"{prog}: {name} came during the final write, which was finished first: the output is "
              "complete", file=sys.stderr)


def raised_by_h5py(err):
    """Whether err came from inside h5py: HDF5 could not read an object or a chunk of the file (a
    failed checksum, a missing object), as opposed to an error of this script or of matplotlib."""
    tb, filename = err.__traceback__, None
    while tb is not None:
        filename, tb = tb.tb_frame.f_code.co_filename, tb.tb_next
    return filename is not None and "h5py" in pathlib.PurePath(filename).parts


@contextlib.contextmanager
def reading():
    """Inside, what h5py cannot read is reported as NotOurs("damaged or incomplete results
    file: ..."): the file opened and has our format, so a part of it that does not read back is
    damage (a flipped byte fails HDF5's metadata checksums or a chunk's Fletcher-32), never a
    traceback and never figures from what could be read."""
    try:
        yield
    except Exception as err:
        if not raised_by_h5py(err):
            raise
        detail = err.args[0] if isinstance(err, KeyError) and err.args else str(err)
        raise NotOurs(f"damaged or incomplete results file: HDF5 cannot read part of it ({detail})") from err


# ---------------------------------------------------------------- reading


def text(value):
    """An HDF5 string attribute as str (h5py may hand back bytes)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return text(value[()])
    return str(value)


def child(group, name):
    """group[name], or None where the group has no link `name`. h5py's get() also answers None
    for a link whose object does not open (a damaged object header); that is damage, so here
    it raises, and reading() reports it."""
    return group[name] if name in group else None


def children(group):
    """(name, object) for every link of the group. items() gives None for an object that does
    not open; here that raises (see child)."""
    return [(name, group[name]) for name in group]


def float_values(ds):
    """A dataset's values as floats. Code, flag and count columns of /samples are integers whose
    -1 means none (no rerun, not written yet): NaN here, as in the float columns."""
    values = np.asarray(ds[()])
    if values.dtype.kind in "iu":
        out = values.astype(float)
        out[values == -1] = np.nan
        return out
    return np.asarray(values, dtype=float)


def read_format(h5):
    """The root 'format' attribute, or None when it is missing."""
    return text(h5.attrs["format"]) if "format" in h5.attrs else None


def read_traces(group):
    """All datasets of a traces group: name -> (array, units)."""
    traces = {}
    for name, ds in children(group):
        if isinstance(ds, h5py.Dataset):
            units = text(ds.attrs.get("units", ""))
            traces[name] = (np.asarray(ds[()], dtype=float), units)
    return traces


def attrs_dict(group):
    """A group's attributes with strings decoded."""
    return {k: (text(v) if isinstance(v, (bytes, str)) else v) for k, v in group.attrs.items()}


def as_columns(array):
    """A [T] or [T x n] trace as a [T x n] array."""
    return array.reshape(-1, 1) if array.ndim == 1 else array


def component_units(units, n):
    """Split a units string like "x, x', ..." into one unit per state component."""
    parts = [p.strip() for p in units.split(",") if p.strip() and p.strip() != "..."]
    return [parts[i] if i < len(parts) else f"x^({i})" for i in range(n)]


# ---------------------------------------------------------------- labels


def state_symbol(i, n, sub=""):
    """Mathtext symbol of state component i: x, x-dot, x-ddot, x^(i)."""
    if n == 1 or i == 0:
        body = "x"
    elif i == 1:
        body = r"\dot{x}"
    elif i == 2:
        body = r"\ddot{x}"
    else:
        body = "x^{(%d)}" % i
    return f"${body}_{{{sub}}}$" if sub else f"${body}$"


# Signals of the paper's loops have no physical units: their datasets say whose units they carry
# ("x": the state's, "v": the control's). Those are written out, "1" (a pure number) is left off,
# and real units (s) are shown in brackets.
RELATIVE_UNITS = {"x": "units of x", "x, x', ...": "units of x", "u": "units of u",
                  "v": "units of v", "v/s": "units of v per s", "x^(n)": "units of x per s^n"}


def with_units(label, units):
    if not units or units == "1":
        return label
    if units in RELATIVE_UNITS:
        return f"{label} ({RELATIVE_UNITS[units]})"
    primes = re.fullmatch(r"x('+)", units)  # x', x'', ...: the k-th derivative of the state
    if primes:
        k = len(primes.group(1))
        return f"{label} (units of x per s{'' if k == 1 else f'^{k}'})"
    return f"{label} [{units}]"


def time_axis(ax, t, units):
    """Time axis over the whole horizon, with a grid."""
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel(with_units("time t", units))
    ax.grid(True, alpha=0.4)


def headroom(ax, fraction=0.25):
    """Extend the y range upwards so an upper legend does not sit on the curves."""
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + fraction * (high - low))


class Options:
    """How figures are written (the command line of main): directory (None: beside the results
    file), format, dpi, size in inches (None: each figure's own) and whether existing files may
    be replaced."""
    directory = None
    format = "png"
    dpi = DPI
    size = None
    force = False


# Figures are drawn into a staging directory and moved into place together once all are drawn,
# so a failed or refused plot leaves no figure half-written and replaces none.
STAGED = []          # (staged path, final path)
STAGING_DIR = {}     # output directory -> its staging directory
CREATED_DIRS = []    # output directories made by save(), outermost first


def figure_path(h5_path, name):
    """<directory>/<stem of h5_path>_<name>.<format>."""
    directory = Options.directory or os.path.dirname(h5_path)
    stem = os.path.splitext(os.path.basename(h5_path))[0]
    return os.path.join(directory, f"{stem}_{name}.{Options.format}")  # no "./" when beside it


def save(fig, path, rect=None):
    """Lay out, draw into the staging directory and close fig. rect: area kept for the axes."""
    if Options.size is not None:
        fig.set_size_inches(*Options.size)
    if rect is None:
        fig.tight_layout()
    else:
        fig.tight_layout(rect=rect)
    directory = os.path.dirname(path) or "."
    if directory not in STAGING_DIR:
        missing, d = [], os.path.abspath(directory)
        while not os.path.exists(d):  # the directories made here: removed again if nothing lands
            missing.append(d)
            d = os.path.dirname(d)
        CREATED_DIRS.extend(reversed(missing))
        os.makedirs(directory, exist_ok=True)
        STAGING_DIR[directory] = tempfile.mkdtemp(prefix=".trackbound_plot.", dir=directory)
    staged = os.path.join(STAGING_DIR[directory], os.path.basename(path))
    # Vector formats carry no date, so the same file gives the same bytes.
    metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(Options.format)
    fig.savefig(staged, dpi=Options.dpi, format=Options.format, metadata=metadata)
    plt.close(fig)
    STAGED.append((staged, path))
    return path


def discard_staged():
    for staging in STAGING_DIR.values():
        shutil.rmtree(staging, ignore_errors=True)
    for d in reversed(CREATED_DIRS):  # made for figures that never came: empty, so removed
        try:
            os.rmdir(d)
        except OSError:
            pass
    STAGED.clear()
    STAGING_DIR.clear()
    CREATED_DIRS.clear()


def commit_staged():
    """Move every drawn figure into place and print its path; refuse (NotOurs-like Exists) if
    one exists and Options.force is not set."""
    existing = [final for _, final in STAGED if os.path.exists(final)]
    if existing and not Options.force:
        discard_staged()
        raise Exists(", ".join(existing))
    with final_write("trackbound_plot"):
        for staged, final in STAGED:
            os.replace(staged, final)
            print(final)
    discard_staged()


class Exists(Exception):
    """A figure file that would be replaced without --force."""


def out_path(h5_path, number, what):
    return figure_path(h5_path, f"fig{number}_{what}")


# ---------------------------------------------------------------- Fig. 1


def hysteresis_figures(h5, h5_path):
    """Fig. 1: the backlash-like hysteresis loop u(v) with the lines u = c v."""
    a = attrs_dict(h5)
    traces = read_traces(h5["traces"])
    v, v_units = traces["v"]
    u, u_units = traces["u"]
    c = float(a["c"])
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(v, u, lw=1.2, label="u(v), (2)")
    vv = np.array([v.min(), v.max()])
    ax.plot(vv, c * vv, "k--", lw=0.9, label=f"u = c v (c = {c:g})")
    ax.set_xlabel(with_units("input v", v_units))
    ax.set_ylabel(with_units("output u", u_units))
    ax.set_title("Fig. 1: backlash-like hysteresis (2), "
                 f"alpha={float(a['alpha']):g}, c={c:g}, B1={float(a['B1']):g}")
    ax.grid(True, alpha=0.4)
    ax.legend(loc="upper left")
    yield "fig1_hysteresis", fig, None


# ---------------------------------------------------------------- Figs. 2-9


def fig_state(run, number):
    """State components against their references, one subplot each."""
    t, t_units = run["t"]
    X, units = run["X"]
    Xd, _ = run["X_d"]
    X, Xd = as_columns(X), as_columns(Xd)
    n = X.shape[1]
    comp = component_units(units, n)
    height = max(FIGSIZE[1], 2.6 * n)
    fig, axes = plt.subplots(n, 1, figsize=(FIGSIZE[0], height), sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(t, X[:, i], lw=1.2, label=state_symbol(i, n))
        ax.plot(t, Xd[:, i], "--", lw=1.2, label=state_symbol(i, n, "d"))
        ax.set_ylabel(with_units(f"{state_symbol(i, n)}, {state_symbol(i, n, 'd')}", comp[i]))
        if n > 1:
            ax.set_title(f"({chr(ord('a') + i)}) {state_symbol(i, n)} and {state_symbol(i, n, 'd')}",
                         fontsize="medium")
        headroom(ax)
        ax.legend(loc="upper right", ncol=2)
        time_axis(ax, t, t_units)
        if i < n - 1:
            ax.set_xlabel("")
    what = "plant state x and reference x_d" if n == 1 else "plant states and reference signals"
    fig.suptitle(f"{figure_prefix(number, run)}{what}")
    return fig


ZOOM_FRACTION = 0.05  # the error figure zooms in once |e| stays below this share of its maximum


def zoom_start(t, e):
    """The first time after which every |e_i| stays below ZOOM_FRACTION of the largest |e_i|,
    when that leaves at least a fifth of the horizon to show; else None."""
    size = np.nanmax(np.abs(e), axis=1) if e.size else np.array([])
    if size.size < 3 or not np.isfinite(size).any() or np.nanmax(size) <= 0:
        return None
    tail = np.maximum.accumulate(np.nan_to_num(size, nan=np.inf)[::-1])[::-1]  # max over [k, end]
    below = np.flatnonzero(tail < ZOOM_FRACTION * np.nanmax(size))
    if below.size == 0 or t[below[0]] > t[0] + 0.8 * (t[-1] - t[0]):
        return None
    return below[0]


def fig_error(run, number):
    """Tracking error components e_i(t) on a linear scale; when the error falls to a few percent
    of its start early on (Example 1: within 0.3 s), a second panel shows the rest at its own
    scale, where the linear plot of the whole horizon is a flat line."""
    t, t_units = run["t"]
    e, units = run["e"]
    e = as_columns(e)
    n = e.shape[1]
    comp = component_units(units, n)
    k = zoom_start(t, e)
    panels = 1 if k is None else 2
    fig, axes = plt.subplots(panels, 1, figsize=(FIGSIZE[0], FIGSIZE[1] * (1.0 if panels == 1 else 1.6)),
                             squeeze=False)
    for p, ax in enumerate(axes[:, 0]):
        sel = slice(None) if p == 0 else slice(k, None)
        for i in range(n):
            name = "$e$" if n == 1 else f"$e_{i + 1}$"
            ax.plot(t[sel], e[sel, i], lw=1.2, label=with_units(name, comp[i]))
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(with_units("tracking error e", comp[0]) if n == 1 else "tracking errors $e_i$")
        time_axis(ax, t[sel], t_units)
        ax.legend(loc="upper right")
        if panels == 2:
            ax.set_title("(a) the whole horizon" if p == 0 else
                         f"(b) from t = {t[k]:.3g} s on, where |e| stays below "
                         f"{ZOOM_FRACTION:.0%} of its largest value", fontsize="medium")
    title = f"{figure_prefix(number, run)}tracking error{'s' if n > 1 else ''}"
    if panels == 1:
        axes[0, 0].set_title(title)
    else:
        fig.suptitle(title)
    return fig


def log_limits(values, bound):
    """Y range of the log plot: from the smallest positive error to above the bound."""
    pos = np.concatenate([values[values > 0], bound[bound > 0]])
    if pos.size == 0:
        return None
    low = max(pos.min(), pos.max() * 1e-14)
    return low / 2.0, pos.max() * 2.0


def number_attr(summary, key):
    """A finite float summary attribute, or None."""
    try:
        value = float(summary[key])
    except (KeyError, TypeError, ValueError):
        return None
    return value if math.isfinite(value) else None


def fig_error_log(run, number, summary):
    """||e(t)|| on a log scale with the exponential bound (34), and where the largest
    ||e||/B(t) is reached over the whole horizon and after the transient."""
    t, t_units = run["t"]
    en, units = run["e_norm"]
    bound, _ = run["B"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.semilogy(t, np.where(en > 0, en, np.nan), lw=1.0, label="||e(t)||")
    ax.semilogy(t, np.where(bound > 0, bound, np.nan), "r--", lw=1.4,
                label="bound (34), certified d0")
    ratio = number_attr(summary, "ratio_certified")
    after = number_attr(summary, "ratio_certified_after_transient")
    for key, value, marker, what in (
            ("ratio_certified_argmax_t", ratio, "o", "max ||e||/B"),
            ("ratio_certified_after_transient_argmax_t", after, "s", "max ||e||/B after the transient")):
        at = number_attr(summary, key)
        if at is None or value is None:
            continue
        if not t[0] <= at <= t[-1]:   # reached between the last output point and the stop
            ax.plot([], [], ls="", label=f"{what} = {value:.3g} (t = {at:.4g} s, after the last "
                                        "output point)")
            continue
        e_at = float(np.interp(at, t, en))
        if e_at > 0:
            ax.semilogy([at], [e_at], ls="", marker=marker, ms=7, mfc="none", mec="black",
                        mew=1.2, label=f"{what} = {value:.3g} (t = {at:.3g} s)")
    limits = log_limits(en, bound)
    if limits:
        ax.set_ylim(*limits)
    ax.set_ylabel(with_units("||e(t)||", units))
    time_axis(ax, t, t_units)
    ax.grid(True, which="minor", alpha=0.15)
    ax.legend(loc="lower left", fontsize="small")
    facts = []
    if ratio is not None:
        facts.append(f"ratio_certified {ratio:.3g}")
    if after is not None:
        facts.append(f"after the transient {after:.3g}")
    cls = summary.get("class")
    if isinstance(cls, str) and cls:
        facts.append(f"class {cls}")
    title = f"{figure_prefix(number, run)}tracking error, log scale"
    if facts:
        title += "\n" + ", ".join(facts)
    ax.set_title(title, fontsize="medium")
    return fig


def fig_theta_hat(run, number):
    """The adaptive estimate theta_hat(t) of (22)."""
    t, t_units = run["t"]
    th, units = run["theta_hat"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, th, lw=1.4, label=r"$\hat{\theta}(t)$, adaptive law (22)")
    theta_star = run.get("_theta_star")
    if theta_star is not None and np.isfinite(theta_star):
        # theta* of (20), which (35) compares theta_hat with: by (22) theta_hat only grows, so it
        # may end above or below it; the line shows where.
        ax.axhline(theta_star, color="black", ls="--", lw=1.0,
                   label=rf"$\theta^* = \theta/\rho = {theta_star:.4g}$ of (19)-(20), certified $d_0$")
        ax.legend(loc="best", fontsize="small")
    ax.set_ylabel(with_units(r"$\hat{\theta}$", units))
    time_axis(ax, t, t_units)
    ax.set_title(f"{figure_prefix(number, run)}parameter estimate")
    return fig


def control_hysteresis(run, number):
    """v and u against t, and the loop u against v."""
    t, t_units = run["t"]
    v, v_units = run["v"]
    u, u_units = run["u"]
    fig, (ax_t, ax_l) = plt.subplots(1, 2, figsize=(FIGSIZE[0] * 1.25, FIGSIZE[1]),
                                     gridspec_kw={"width_ratios": [3, 2]})
    ax_t.plot(t, u, lw=0.9, label="actual input u")
    ax_t.plot(t, v, lw=0.9, label="designed input v")
    ax_t.set_ylabel(f"{with_units('v', v_units)}, {with_units('u', u_units)}")
    time_axis(ax_t, t, t_units)
    headroom(ax_t)
    ax_t.legend(loc="upper right", ncol=2)
    ax_t.set_title("(a) v(t) and u(t)", fontsize="medium")
    ax_l.plot(v, u, lw=0.7)
    ax_l.set_xlabel(with_units("designed input v", v_units))
    ax_l.set_ylabel(with_units("actual input u", u_units))
    ax_l.grid(True, alpha=0.4)
    ax_l.set_title("(b) u against v", fontsize="medium")
    fig.suptitle(f"{figure_prefix(number, run)}designed input v and actual input u")
    return fig


DEADZONE_VISIBLE = 0.03  # a dead-zone band narrower than this share of v's range gets a zoomed panel


def control_deadzone(run, number, params):
    """v with the dead-zone band b_l < v < b_r, and u against t."""
    t, t_units = run["t"]
    v, v_units = run["v"]
    u, u_units = run["u"]
    b_l, b_r = float(params["b_l"]), float(params["b_r"])
    fig, (ax_v, ax_u) = plt.subplots(2, 1, figsize=(FIGSIZE[0], FIGSIZE[1] * 1.3), sharex=True)
    ax_v.axhspan(b_l, b_r, color="tab:orange", alpha=0.25,
                 label=f"dead zone {b_l:g} < v < {b_r:g}")
    for edge in (b_l, b_r):
        ax_v.axhline(edge, color="tab:orange", lw=0.9)
    ax_v.plot(t, v, lw=0.9, label="designed input v")
    ax_v.set_ylabel(with_units("v", v_units))
    time_axis(ax_v, t, t_units)
    ax_v.set_xlabel("")
    headroom(ax_v)
    ax_v.legend(loc="upper right", ncol=2)
    ax_v.set_title("(a) designed input v against the dead zone b_l < v < b_r", fontsize="medium")
    ax_u.plot(t, u, lw=0.9, color="tab:green", label="actual input u = N(v), (3)")
    ax_u.set_ylabel(with_units("u", u_units))
    time_axis(ax_u, t, t_units)
    headroom(ax_u)
    ax_u.legend(loc="upper right")
    ax_u.set_title("(b) actuator output u", fontsize="medium")
    finite = v[np.isfinite(v)]
    span = float(finite.max() - finite.min()) if finite.size else 0.0
    if span > 0 and (b_r - b_l) < DEADZONE_VISIBLE * span:
        # The band is a hairline at the scale of v (a user's plant: +-0.2 against |v| up to 90):
        # a third panel shows v near it, at a scale where it can be seen.
        fig.set_size_inches(FIGSIZE[0], FIGSIZE[1] * 1.9)
        gs = fig.add_gridspec(3, 1)
        for ax, row in ((ax_v, 0), (ax_u, 1)):
            ax.set_subplotspec(gs[row, 0])
        ax_z = fig.add_subplot(gs[2, 0], sharex=ax_v)
        half = 4.0 * max(abs(b_l), abs(b_r))
        ax_z.axhspan(b_l, b_r, color="tab:orange", alpha=0.25, label=f"dead zone {b_l:g} < v < {b_r:g}")
        for edge in (b_l, b_r):
            ax_z.axhline(edge, color="tab:orange", lw=0.9)
        ax_z.plot(t, v, lw=0.9, label="designed input v")
        ax_z.set_ylim(-half, half)
        ax_z.set_ylabel(with_units("v", v_units))
        time_axis(ax_z, t, t_units)
        ax_u.set_xlabel("")
        ax_z.legend(loc="upper right", ncol=2)
        ax_z.set_title(f"(c) v near the dead zone (|v| < {half:g}; (a) spans {span:.3g})", fontsize="medium")
    fig.suptitle(f"{figure_prefix(number, run)}designed input v and dead-zone region")
    return fig


def control_plain(run, number):
    """v against t (no actuator nonlinearity)."""
    t, t_units = run["t"]
    v, v_units = run["v"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, v, lw=0.9)
    ax.set_ylabel(with_units("designed input v", v_units))
    time_axis(ax, t, t_units)
    ax.set_title(f"{figure_prefix(number, run)}designed input v")
    return fig


def fig_control(run, number, params):
    actuator = params.get("actuator", "none")
    if actuator == "hysteresis":
        return control_hysteresis(run, number)
    if actuator == "deadzone":
        return control_deadzone(run, number, params)
    return control_plain(run, number)


LEMMA_BANDS = {   # actuator: (deviation, lemma, band formula)
    "hysteresis": ("u - c v", "Lemma 1", "max(|u0 - c v0|, (c - B1)/alpha)"),
    "deadzone": ("N(v) - m v", "Lemma 2", "m max(b_r, -b_l)"),
}


def fig_deviation(run, params, summary):
    """The actuator's deviation from its linear part, u - c v (hysteresis) or N(v) - m v (dead
    zone), against the band that Lemma 1 / Lemma 2 put on it; None when the file has no
    deviation trace or no finite band (no actuator nonlinearity)."""
    actuator = params.get("actuator", "none")
    band = number_attr(summary, "deviation_band")
    if "deviation" not in run or actuator not in LEMMA_BANDS or band is None:
        return None
    t, t_units = run["t"]
    dev, units = run["deviation"]
    what, lemma, formula = LEMMA_BANDS[actuator]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.axhspan(-band, band, color="tab:green", alpha=0.12, lw=0)
    for edge in (-band, band):
        ax.axhline(edge, color="tab:green", ls="--", lw=1.2)
    ax.plot(t, dev, lw=0.9, color="tab:blue", label=f"deviation {what}")
    ax.plot([], [], color="tab:green", ls="--", lw=1.2,
            label=f"{lemma}'s band: |{what}| \u2264 {formula} = {band:.5g}")
    largest = number_attr(summary, "deviation_max")
    if largest is not None:
        broken = summary.get("invariant_break") in ("hysteresis_band", "dead_zone_band")
        at = number_attr(summary, "t_invariant_break")
        if broken:
            verdict = "outside the band" + (f" from t = {at:.4g} s" if at is not None else "")
        elif largest > band * (1.0 + 1e-12):   # more than rounding
            verdict = f"{largest - band:.2g} over, within the checked tolerance"
        else:
            verdict = "within the band"
        ax.plot([], [], ls="", label=f"max |{what}| = {largest:.8g} ({verdict})")
    ax.set_ylabel(with_units(f"deviation {what}", units))
    time_axis(ax, t, t_units)
    low, high = ax.get_ylim()
    reach = max(abs(low), abs(high), 1.15 * band)
    ax.set_ylim(-reach, reach)
    headroom(ax, 0.3)
    ax.legend(loc="upper right", fontsize="small")
    ax.set_title(f"{run['_label']}: actuator deviation {what} against {lemma}'s band",
                 fontsize="medium")
    return fig


def figure_prefix(number, run):
    """'Fig. 7: Example 2: ' for the paper's examples (their figure numbers), else 'NAME: '."""
    if str(number).isdigit():
        return f"Fig. {number}: {run['_label']}: "
    return f"{run['_label']}: "


def run_label(name):
    """'example1' -> 'Example 1'; other names as they are."""
    if name.startswith("example") and name[7:].isdigit():
        return f"Example {name[7:]}"
    return name or "run"


def simulate_figures(h5, h5_path):
    """Figs. 2-5 / 6-9 / a-e of a closed-loop run, and the actuator's deviation."""
    params = attrs_dict(h5["parameters"])
    summary = attrs_dict(h5["summary"]) if "summary" in h5 else {}
    run = read_traces(h5["traces"])
    name = params.get("name", "")
    run["_label"] = run_label(name)
    if "theorem" in h5 and "theta_star" in h5["theorem"].attrs:
        run["_theta_star"] = float(h5["theorem"].attrs["theta_star"])
    if params.get("control_sign") == "printed":
        run["_label"] += " (sign of (21) as printed)"
    numbers = PAPER_NUMBERS.get(name, OTHER_NUMBERS)
    makers = [
        ("state", lambda nr: fig_state(run, nr)),
        ("error", lambda nr: fig_error(run, nr)),
        ("error_log", lambda nr: fig_error_log(run, nr, summary)),
        ("theta_hat", lambda nr: fig_theta_hat(run, nr)),
        ("control", lambda nr: fig_control(run, nr, params)),
    ]
    for (what, make), nr in zip(makers, numbers):
        yield f"fig{nr}_{what}", make(nr), None
    fig = fig_deviation(run, params, summary)
    if fig is not None:
        yield "deviation", fig, None
    else:
        print(f"trackbound_plot: note: '{h5_path}' has no actuator deviation with a band, "
              "no deviation figure", file=sys.stderr)


# ---------------------------------------------------------------- studies

# Class codes of samples/class, in code order, with their colours and markers.
STUDY_CLASSES = (
    ("holds", "#6f8fb5", "o"),
    ("violates_certified", "#d62728", "o"),
    ("violates_empirical_only", "#d62728", "^"),
    ("assumption_not_met", "#ff7f0e", "s"),
    ("numerical_failure", "black", "X"),
    ("inaccurate", "#9467bd", "p"),
    ("inconclusive", "#8c564b", "h"),
    ("outside_theorem", "#7f7f7f", "D"),
)
# The class groups of the summary's "groups": key, text, class codes, colour. Theorem 1 speaks
# only of the first; the others are kept apart in every study figure.
CLASS_GROUPS = (
    ("theorem_applies", "theorem applies", (0, 1, 2), "tab:blue"),
    ("assumptions_not_met", "assumptions not met", (3,), "tab:orange"),
    ("undecided", "undecided", (4, 5, 6), "tab:purple"),
    ("outside_theorem", "outside the theorem (implementation)", (7,), "tab:gray"),
)
DEFAULT_TRANSIENT = 1.0     # s: [simulation] transient when the study does not set it
SCATTER_MAX_POINTS = 5000   # points per scatter panel; every run not in class 0 is always drawn
SCATTER_SEED = 0            # fixed seed of the subsample of class-0 runs (deterministic)


def count_text(n):
    """9873 -> '9 873' (thousands apart, as in the titles)."""
    return f"{int(n):,}".replace(",", " ")


def class_text(code):
    return STUDY_CLASSES[code][0].replace("_", " ")


class Study:
    """What the study figures need from a trackbound/study file, read once."""

    def __init__(self, h5, h5_path):
        self.h5 = h5
        self.path = h5_path
        a = h5.attrs
        self.name = text(a["study_name"]) if "study_name" in a else os.path.basename(h5_path)
        self.complete = int(a["complete"]) == 1 if "complete" in a else True
        try:
            self.summary = json.loads(text(a["summary_json"])) if "summary_json" in a else {}
        except ValueError:
            self.summary = {}
        try:
            self.spec = tomllib.loads(text(a["study_text"])) if "study_text" in a else {}
        except (tomllib.TOMLDecodeError, ValueError):
            self.spec = {}
        if "samples" not in h5 or not isinstance(h5["samples"], h5py.Group):
            raise NotOurs("study file without a 'samples' group")
        self.samples = h5["samples"]
        if not isinstance(child(self.samples, "class"), h5py.Dataset):
            raise NotOurs("study file without samples/class")
        cls = float_values(self.samples["class"]).reshape(-1)
        self.total = cls.size
        # Rows of an unfinished study that no run has reached yet are NaN: leave them out.
        self.rows = np.isfinite(cls) if not self.complete else np.ones(cls.size, dtype=bool)
        self.row_of_sample = np.full(cls.size, -1)
        self.row_of_sample[self.rows] = np.arange(int(self.rows.sum()))
        self.cls = cls[self.rows]
        self.n = self.cls.size
        self.params = [name for name, ds in children(self.samples)
                       if isinstance(ds, h5py.Dataset) and ds.ndim == 1
                       and text(ds.attrs.get("description", "")).startswith("sampled ")]
        self.ranked = self.read_ranked()

    def column(self, name):
        """samples/<name> of the rows in use as a float array, or None when missing."""
        ds = child(self.samples, name)
        if not isinstance(ds, h5py.Dataset) or ds.ndim != 1 or ds.shape[0] != self.total:
            return None
        return float_values(ds)[self.rows]

    def row(self, group):
        """Row (in column()) of the run a nominal/worst group describes, or -1."""
        sample = int(group.attrs.get("sample", -1))
        return int(self.row_of_sample[sample]) if 0 <= sample < self.total else -1

    def distribution(self, name):
        """'uniform [0.5, 1.5]' from the description 'sampled uniform [0.5, 1.5]'."""
        return text(self.samples[name].attrs.get("description", ""))[len("sampled "):].strip()

    def transient(self):
        """Where the "after the transient" maxima start: [simulation] transient of the study."""
        value = self.spec.get("simulation", {}).get("transient", DEFAULT_TRANSIENT)
        return float(value) if isinstance(value, (int, float)) else DEFAULT_TRANSIENT

    def read_ranked(self):
        """[(label, group)] of the nominal run and the worst runs rank_1, rank_2, ..."""
        ranked = []
        if isinstance(child(self.h5, "nominal"), h5py.Group):
            ranked.append(("nominal", self.h5["nominal"]))
        worst = child(self.h5, "worst")
        if isinstance(worst, h5py.Group):
            keys = [k for k in worst if k.startswith("rank_") and k[5:].isdigit()]
            for k in sorted(keys, key=lambda k: int(k[5:])):
                ranked.append((k, worst[k]))
        return ranked

    def worst_runs(self):
        """The K worst runs of the theorem_applies group, rank 1 first."""
        return [(label, g) for label, g in self.ranked if label.startswith("rank_")]

    def nominal(self):
        return next((g for label, g in self.ranked if label == "nominal"), None)

    def group_rows(self, codes):
        """Rows (in column()) whose class is one of codes."""
        return np.flatnonzero(np.isin(self.cls, codes))

    def groups(self):
        """[(key, text, rows, colour)] of the three class groups, in order."""
        return [(key, label, self.group_rows(codes), colour)
                for key, label, codes, colour in CLASS_GROUPS]

    def stray_rows(self):
        """Rows with no class (NaN) or a code outside 0-6: in no group, but never hidden."""
        return np.flatnonzero(~np.isin(self.cls, np.arange(len(STUDY_CLASSES))))

    def group_parts(self):
        """'theorem applies 313 (holds 311, violates certified 2)', ... per group, plus the
        rows in no group."""
        parts = []
        for _, label, codes, _ in CLASS_GROUPS:
            counts = [(code, int(np.sum(self.cls == code))) for code in codes]
            total = sum(c for _, c in counts)
            part = f"{label} {count_text(total)}"
            inner = [f"{class_text(code)} {count_text(c)}" for code, c in counts if c]
            if len(codes) > 1 and inner and not (len(inner) == 1 and codes[0] == 0
                                                 and counts[0][1] == total):
                part += f" ({', '.join(inner)})"
            parts.append(part)
        stray = self.stray_rows()
        if stray.size:
            parts.append(f"no class or unknown class {count_text(stray.size)}")
        return parts

    def group_line(self, width=95, extra=""):
        """The group counts, wrapped at about width characters."""
        parts = self.group_parts()
        if extra:
            parts[-1] += extra
        lines = [""]
        for part in parts:
            candidate = f"{lines[-1]}, {part}" if lines[-1] else part
            if len(candidate) > width and lines[-1]:
                lines[-1] += ","
                lines.append(part)
            else:
                lines[-1] = candidate
        return "\n".join(lines)

    def heading(self):
        """'Study <name> (N = ...)', with a note when the study did not finish."""
        if self.complete:
            return f"Study {self.name} (N = {count_text(self.n)})"
        return (f"Study {self.name} (incomplete: N = {count_text(self.n)} of "
                f"{count_text(self.total)} finished)")

    def out(self, what):
        return figure_path(self.path, what)


def title_width(fig):
    """About how many characters a medium-size title line holds on fig."""
    return int(13.5 * fig.get_figwidth())


def positive(values):
    """values with the non-positive ones as NaN, for a log axis."""
    values = np.asarray(values, dtype=float)
    return np.where(values > 0, values, np.nan)


def spans_decades(values, decades=1.0):
    """True when the finite positive values (always including 1) span more than `decades`."""
    v = np.concatenate([np.asarray(values, dtype=float).reshape(-1), [1.0]])
    v = v[np.isfinite(v) & (v > 0)]
    return v.max() / v.min() > 10.0 ** decades


def ratio_limits(values, log):
    """Axis range that shows every finite ratio and the line ratio = 1."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & ((v > 0) if log else True)]
    low, high = min(v.min(), 1.0) if v.size else 1.0, max(v.max(), 1.0) if v.size else 1.0
    if log:
        return low / 1.6, high * 1.6
    pad = 0.06 * (high - low if high > low else 1.0)
    return min(low, 0.0) - pad if low >= 0 else low - pad, high + pad


def below(limits, log, fraction):
    """limits extended downwards by fraction of their span (a strip for the NaN markers)."""
    low, high = limits
    if log:
        return low * (low / high) ** (fraction / (1.0 - fraction)), high
    return low - (high - low) * fraction / (1.0 - fraction), high


ENVELOPE_QUANTILES = {"min": 0.0, "q05": 0.05, "q50": 0.5, "q95": 0.95, "max": 1.0}


def envelope_of_rows(study, ds, rows):
    """Quantiles over the given rows (in column()) of envelope/e_norm_samples, per grid time:
    {name: curve}, NaN where none of the rows has a value (a run ended before). Read a few
    columns at a time."""
    file_rows = np.flatnonzero(study.rows)[rows]
    g = ds.shape[1]
    out = {name: np.full(g, np.nan) for name in ENVELOPE_QUANTILES}
    out["runs"] = np.zeros(g, dtype=int)
    if file_rows.size == 0:
        return out
    step = max(1, min(g, 4_000_000 // max(study.total, 1)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)   # columns that no run reached
        for j in range(0, g, step):
            block = np.asarray(ds[:, j:j + step], dtype=float)[file_rows]
            out["runs"][j:j + step] = np.sum(np.isfinite(block), axis=0)
            for name, q in ENVELOPE_QUANTILES.items():
                out[name][j:j + step] = np.nanquantile(block, q, axis=0)
    return out


def smallest_bound(study, rows, t):
    """min over the rows of B(t) = B(0) exp(-sigma1 t) with the certified B(0), or None."""
    b0 = study.column("bound0_certified")
    sigma1 = study.column("sigma1")   # sampled, or else the same for every run:
    if sigma1 is None:
        fixed = study.summary.get("sigma1")
        nominal = study.nominal()
        if not isinstance(fixed, (int, float)) and nominal is not None \
                and isinstance(child(nominal, "parameters"), h5py.Group):
            fixed = nominal["parameters"].attrs.get("sigma1")
        if isinstance(fixed, (int, float, np.floating)):
            sigma1 = np.full(study.n, float(fixed))
    if b0 is None or sigma1 is None or rows.size == 0:
        return None
    b0, s1 = b0[rows], sigma1[rows]
    ok = np.isfinite(b0) & np.isfinite(s1) & (b0 > 0)
    if not ok.any():
        return None
    return np.min(b0[ok][:, None] * np.exp(-s1[ok][:, None] * t[None, :]), axis=0)


def draw_envelope(ax, t, curves, colour, label, band=True, minmax=True, lw=1.5):
    """Median, 5-95 % band and min/max of one group's envelope on ax (log scale)."""
    drawn = []
    if band:
        ax.fill_between(t, positive(curves["q05"]), positive(curves["q95"]), color=colour,
                        alpha=0.25, lw=0, label=f"{label}: 5-95 % of the runs")
        drawn += [curves["q05"], curves["q95"]]
    ax.semilogy(t, positive(curves["q50"]), color=colour, lw=lw, label=f"{label}: median")
    drawn.append(curves["q50"])
    if minmax:
        ax.semilogy(t, positive(curves["max"]), color=colour, lw=0.7, alpha=0.9,
                    label=f"{label}: min / max")
        ax.semilogy(t, positive(curves["min"]), color=colour, lw=0.7, alpha=0.9)
        drawn += [curves["max"], curves["min"]]
    return drawn


def set_log_range(ax, drawn):
    """Y range of a log axis from every positive value drawn."""
    if drawn:
        flat = np.concatenate([np.nan_to_num(np.asarray(d, dtype=float).reshape(-1), nan=0.0)
                               for d in drawn])
        limits = log_limits(flat, np.zeros(1))
        if limits:
            ax.set_ylim(*limits)


def ended_early(study, rows, horizon):
    """(rows of runs that stopped before the horizon, their t_reached, their ||e|| there)."""
    t_reached, e_final = study.column("t_reached"), study.column("e_norm_final")
    if t_reached is None or e_final is None or rows.size == 0:
        return rows[:0], np.zeros(0), np.zeros(0)
    tr = t_reached[rows]
    early = np.isfinite(tr) & (tr < horizon * (1.0 - 1e-9))
    return rows[early], tr[early], e_final[rows][early]


def fig_study_envelope(study):
    """||e(t)|| across the runs, one class group at a time: (a) the runs Theorem 1 covers,
    with the worst run and the bound (34); (b) when there are any, the runs it does not cover
    (assumptions not met) and the undecided ones, each in its colour, with (a)'s largest
    ||e(t)|| and smallest bound for comparison."""
    env = study.h5["envelope"]
    t = np.asarray(env["t"][()], dtype=float)
    t_units = text(env["t"].attrs.get("units", ""))
    ds = child(env, "e_norm_samples")
    per_sample = (isinstance(ds, h5py.Dataset) and ds.ndim == 2 and ds.shape[0] == study.total
                  and ds.shape[1] == t.size)
    units_of = ds if per_sample else child(env, "e_norm_q50")
    e_units = text(units_of.attrs.get("units", "")) if units_of is not None else ""
    groups = study.groups()
    theorem = groups[0]
    # A study whose runs all have an implementation: those runs take panel (a), against the bound
    # (34) of the continuous loop, for comparison only (the worst runs traced are theirs).
    implementation = not theorem[2].size and any(g[0] == "outside_theorem" and g[2].size for g in groups)
    if implementation:
        theorem = next(g for g in groups if g[0] == "outside_theorem")
    outside = [g for g in groups if g is not theorem and g[2].size] if per_sample else []
    stray = study.stray_rows()
    two = bool(outside) or (per_sample and stray.size > 0)
    height = FIGSIZE[1] * (1.85 if two else 1.0)
    fig, axes = plt.subplots(2 if two else 1, 1, figsize=(FIGSIZE[0] * 1.5, height), sharex=True,
                             sharey=True, squeeze=False)
    ax = axes[0, 0]
    drawn = []
    theorem_max = None
    if per_sample:
        _, label, rows, colour = theorem
        if rows.size:
            curves = envelope_of_rows(study, ds, rows)
            drawn += draw_envelope(ax, t, curves, colour, f"{label} ({count_text(rows.size)})")
            theorem_max = curves["max"]
        else:
            ax.text(0.5, 0.5, f"no run in the group '{label}'", transform=ax.transAxes,
                    ha="center", va="center")
        bound = smallest_bound(study, rows, t) if rows.size else np.full(t.size, np.nan)
        bound_label = "bound (34): smallest over these runs"
    else:   # an old file without per-sample rows: the file's quantiles over every run
        curves = {k: np.asarray(env[f"e_norm_{k}"][()], dtype=float) for k in ENVELOPE_QUANTILES
                  if f"e_norm_{k}" in env}
        if "q50" in curves:
            drawn += draw_envelope(ax, t, curves, "tab:blue", "every run (groups not separable)",
                                   band="q05" in curves and "q95" in curves,
                                   minmax="min" in curves and "max" in curves)
        bound = None
        bound_label = ""
    if bound is None and "B_min" in env:
        bound = np.asarray(env["B_min"][()], dtype=float)
        bound_label = "bound (34): smallest over every run, B_min"
    worst = study.worst_runs()
    if worst and "traces" in worst[0][1] and "e_norm" in worst[0][1]["traces"]:
        wlabel, group = worst[0]
        tr = group["traces"]
        en = positive(tr["e_norm"][()])
        ratio = group.attrs.get("ratio_certified")
        ratio_text = f", ratio_certified {float(ratio):.3g}" if ratio is not None else ""
        ax.semilogy(np.asarray(tr["t"][()], dtype=float), en, color="black", lw=0.7,
                    label=f"worst run ({wlabel.replace('_', ' ')}: sample "
                          f"{int(group.attrs.get('sample', -1))}{ratio_text})")
        drawn.append(en)
    if bound is not None and not np.any(np.isfinite(bound) & (bound > 0)):
        bound = None   # no run with a bound (34): nothing to draw, nothing in the legend
    if bound is not None:
        ax.semilogy(t, positive(bound), "--", color="tab:red", lw=1.4, label=bound_label)
        drawn.append(bound)
    b_nominal = np.asarray(env["B_nominal"][()], dtype=float) if "B_nominal" in env else None
    if b_nominal is not None and np.any(np.isfinite(b_nominal) & (b_nominal > 0)):
        ax.semilogy(t, positive(b_nominal), "--", color="grey", lw=1.2,
                    label="bound (34): nominal run, B_nominal")
        drawn.append(b_nominal)
    ax.set_ylabel(with_units("||e(t)||", e_units))
    ax.grid(True, which="minor", alpha=0.15)
    if implementation and not two:
        ax.set_title(f"{theorem[1]}: against the bound (34) of the continuous loop, for comparison only",
                     fontsize="medium")
    if two:
        ax.set_title(f"(a) {theorem[1]}: " + ("against the bound (34) of the continuous loop, for comparison only"
                                                if implementation else "the runs Theorem 1 speaks of"),
                     fontsize="medium")
        ax2 = axes[1, 0]
        horizon = t[-1]
        for _, label, rows, colour in outside:
            curves = envelope_of_rows(study, ds, rows)
            name = f"{label} ({count_text(rows.size)})"
            drawn += draw_envelope(ax2, t, curves, colour, name, band=rows.size >= 5,
                                   minmax=True)
            early, t_end, e_end = ended_early(study, rows, horizon)
            if early.size:
                ax2.semilogy(t_end, positive(e_end), ls="", marker="x", ms=5, mew=1.0,
                             color=colour, alpha=0.8,
                             label=f"{label}: ||e|| where a run stopped early "
                                   f"({count_text(early.size)} runs, t \u2264 {t_end.max():.3g} s)")
                drawn.append(e_end)
        if stray.size:
            curves = envelope_of_rows(study, ds, stray)
            drawn += draw_envelope(ax2, t, curves, "magenta",
                                   f"no or unknown class ({count_text(stray.size)})",
                                   band=False, minmax=True)
        if theorem_max is not None:
            ax2.semilogy(t, positive(theorem_max), color="tab:blue", lw=1.0, ls=":",
                         label=f"{theorem[1]}: max, as in (a)")
        if bound is not None:
            ax2.semilogy(t, positive(bound), "--", color="tab:red", lw=1.2,
                         label=f"{bound_label.replace('these runs', theorem[1])}, as in (a)")
        ax2.set_ylabel(with_units("||e(t)||", e_units))
        ax2.grid(True, which="minor", alpha=0.15)
        ax2.set_title("(b) the other groups" if implementation else
                      "(b) outside the theorem: assumptions not met, undecided runs, implementations",
                      fontsize="medium")
    set_log_range(ax, drawn)
    for i, a in enumerate(axes[:, 0]):
        time_axis(a, t, t_units)
        if i < axes.shape[0] - 1:
            a.set_xlabel("")
        if a.get_legend_handles_labels()[0]:
            # Beside the axes, where it can hide no curve (the min curve runs along the bottom).
            a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="x-small" if two else "small")
    applies = theorem[2]
    title = f"{study.heading()}: ||e(t)|| across the runs"
    r = study.column("ratio_certified")
    ra = study.column("ratio_certified_after_transient")
    facts = []
    for values, what in ((r, "max ratio_certified"),
                         (ra, f"after the transient (t \u2265 {study.transient():g} s)")):
        if values is not None and applies.size and np.isfinite(values[applies]).any():
            facts.append(f"{what} {np.nanmax(values[applies]):.3g}")
    title += f"\n{study.group_line(title_width(fig))}"
    if facts:
        title += f"\n{theorem[1]}: {'; '.join(facts)}"
    fig.suptitle(title, fontsize="medium")
    return fig


def ratio_bins(main, everything, log, n):
    """Bin edges shared by all ratio histograms: about 0.6 sqrt(n) bins (8 to 50) across
    the range of main (ratio_certified of the theorem_applies runs), at the same width
    across the range of every ratio drawn."""
    finite = everything[np.isfinite(everything)]
    scale = np.log if log else (lambda v: v)
    unscale = np.exp if log else (lambda v: v)
    low, high = scale(finite.min()), scale(finite.max())
    if high <= low:
        return unscale(np.linspace(low - 0.5, high + 0.5, 11)) if log else \
            np.linspace(low - 0.5 * abs(low or 1.0), high + 0.5 * abs(high or 1.0), 11)
    main = main[np.isfinite(main)]
    span = high - low
    if main.size and main.max() > main.min():
        span = scale(main.max()) - scale(main.min())
    per_span = bins_per_span(n)
    count = int(np.clip(math.ceil((high - low) / span * per_span), 8, 150))
    return unscale(np.linspace(low, high, count + 1))


def ratio_ticks(axis):
    """Labels 0.02, 0.05, 0.1, 0.2, ... on a logarithmic ratio axis."""
    axis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(matplotlib.ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(matplotlib.ticker.NullFormatter())


def bins_per_span(n):
    """About 0.6 sqrt(n) bins, 8 to 50, across the range of n values."""
    return float(np.clip(0.6 * math.sqrt(max(n, 1)), 8, 50))


def stairs_where_used(ax, values, bins, scale=1.0, merge=1, **style):
    """Histogram of values (times scale) as stairs, only between the first and last used bin.
    merge > 1: bins merge at a time, each drawn at its mean height per original bin (so the
    heights compare with a histogram on the original bins)."""
    if merge > 1:
        cuts = np.append(np.arange(0, bins.size - 1, merge), bins.size - 1)
        bins = bins[cuts]
        counts, _ = np.histogram(values, bins=bins)
        counts = counts / np.diff(cuts)
    else:
        counts, _ = np.histogram(values, bins=bins)
    used = np.flatnonzero(counts)
    if used.size == 0:
        return
    first, last = used[0], used[-1] + 1
    ax.stairs(counts[first:last] * scale, bins[first:last + 1], **style)


def fig_study_ratio_hist(study):
    """Histograms of the per-run max of ||e||/B(t): (a) over the whole horizon, (b) after the
    transient, where (34) can be tight. Each class group as the share of its own runs per
    bin (a group of 100 runs is as visible as one of 10 000; the counts are in the legend):
    the runs the theorem covers as bars (certified d0) and a dashed line (empirical d0), the
    other groups as outlines in their colour. Runs of theorem applies above ratio 1 are
    also ticked one by one, since one run in a large group makes no visible bar."""
    transient = study.transient()
    panels = [("ratio_certified", "ratio_empirical",
               "(a) whole horizon: ratio_certified = max$_t$ ||e(t)|| / B(t)"),
              ("ratio_certified_after_transient", "ratio_empirical_after_transient",
               "(b) after the transient: ratio_certified_after_transient = "
               f"max$_{{t \\geq {transient:g}\\,s}}$ ||e(t)|| / B(t)")]
    missing = [p[0] for p in panels if study.column(p[0]) is None]
    if missing:
        print(f"trackbound_plot: note: '{study.path}' has no samples/{', '.join(missing)}, "
              "its histogram panel is left out", file=sys.stderr)
    panels = [p for p in panels if study.column(p[0]) is not None]
    groups = study.groups()
    stray = study.stray_rows()
    applies = groups[0][2]
    everything = np.concatenate([study.column(name) for p in panels for name in p[:2]
                                 if study.column(name) is not None])
    finite = everything[np.isfinite(everything)]
    log = bool(finite.size) and finite.min() > 0 and spans_decades(finite)
    bins = None
    if finite.size:
        main = study.column(panels[0][0])[applies]
        bins = ratio_bins(main if main.size else finite, everything, log, max(applies.size, 1))
    fig, axes = plt.subplots(len(panels), 1, figsize=(FIGSIZE[0], 1.2 + 3.6 * len(panels)),
                             sharex=True, squeeze=False)
    sets = [(key, label, rows, colour) for key, label, rows, colour in groups]
    if stray.size:
        sets.append(("stray", "no or unknown class", stray, "magenta"))
    handles = {}
    above_total = 0
    for ax, (name, empirical_name, panel_title) in zip(axes[:, 0], panels):
        values = study.column(name)
        empirical = study.column(empirical_name)
        for key, label, rows, colour in sets:
            ok = values[rows][np.isfinite(values[rows])]
            share = 100.0 / rows.size if rows.size else 0.0
            # A small group on the bars' bins is mostly noise: wider bins, the same scale.
            merge = max(1, math.ceil(bins_per_span(applies.size) / bins_per_span(ok.size) - 0.01))
            if key == "theorem_applies":
                merge = 1
            if bins is not None and ok.size:
                if key == "theorem_applies":
                    stairs_where_used(ax, ok, bins, share, fill=True, color=colour, alpha=0.55)
                else:
                    stairs_where_used(ax, ok, bins, share, merge, color=colour, lw=1.8,
                                      ls=":" if key == "stray" else "-")
            if key not in handles:
                nan = rows.size - ok.size
                words = f"{label}: {count_text(rows.size)} run{'s' if rows.size != 1 else ''}"
                if rows.size and ok.size == 0:
                    words += ", no finite ratio"
                    if key == "assumptions_not_met":
                        words += " (no bound (34) without its assumptions)"
                elif nan:
                    words += f", {count_text(nan)} of them without a finite ratio"
                if key == "theorem_applies":
                    words += ", certified d0"
                    handle = matplotlib.patches.Patch(color=colour, alpha=0.55)
                elif ok.size == 0:   # nothing drawn: no line in the legend either
                    handle = matplotlib.patches.Patch(fill=False, edgecolor="none")
                else:
                    if merge > 1:
                        words += f" (outline on {merge}x wider bins, height per bar width)"
                    handle = matplotlib.lines.Line2D([], [], color=colour, lw=1.8,
                                                     ls=":" if key == "stray" else "-")
                handles[key] = (handle, words)
            above = ok[ok > 1.0]
            if above.size:
                ax.plot(above, np.zeros(above.size), ls="", marker="|", ms=14, mew=1.5,
                        color="tab:red" if key == "theorem_applies" else colour,
                        clip_on=False, zorder=4)
                if key == "theorem_applies" and name == panels[0][0]:
                    above_total = above.size
        if empirical is not None and applies.size and bins is not None:
            certified = values[applies]
            # Equal d0 give ratios equal up to the rounding of two evaluations of (34).
            same = bool(np.allclose(np.nan_to_num(empirical[applies], nan=-1.0),
                                    np.nan_to_num(certified, nan=-1.0), rtol=1e-9, atol=0.0))
            if same:
                # d0_empirical = d0_certified in every run: one histogram, said so, not two on top
                # of each other.
                handles.setdefault("empirical", (
                    matplotlib.patches.Patch(facecolor="none", edgecolor="none"),
                    f"{groups[0][1]}: empirical d0 = certified d0 in every run\n"
                    "(ratios equal within 1e-9), so the bars show both readings"))
            else:
                ok = empirical[applies][np.isfinite(empirical[applies])]
                if ok.size:
                    stairs_where_used(ax, ok, bins, 100.0 / applies.size, color="tab:green", lw=1.4,
                                      ls="--")
                handles.setdefault("empirical", (
                    matplotlib.lines.Line2D([], [], color="tab:green", lw=1.4, ls="--"),
                    f"{groups[0][1]}: empirical d0 (dashed)"))
        ax.axvline(1.0, color="k", lw=1.2)
        if bins is None:
            ax.text(0.5, 0.5, "no finite ratio in any run", transform=ax.transAxes,
                    ha="center", va="center")
        elif not np.isfinite(values).any():
            # The other panel has ratios, this one none: an empty panel would look like a fault.
            words = "no finite ratio in any run here"
            if name == panels[-1][0] and len(panels) > 1:
                words += f"\n(no run reached t = {transient:g} s, where the transient ends)"
            ax.text(0.5, 0.5, words, transform=ax.transAxes, ha="center", va="center")
        ax.set_ylim(bottom=0)
        headroom(ax, 0.1)
        ax.set_ylabel("share of the group's runs\nper bin [%]")
        ax.grid(True, alpha=0.4)
        ax.set_title(panel_title, fontsize="medium")
    ax = axes[-1, 0]
    if log:
        ax.set_xscale("log")
        ratio_ticks(ax.xaxis)
    ax.set_xlim(*ratio_limits(finite, log))
    ax.set_xlabel("max of ||e(t)|| / B(t) per run" + ("  (log-spaced bins)" if log else ""))
    order = [k for k in ("theorem_applies", "empirical", "assumptions_not_met", "undecided",
                         "stray") if k in handles]
    legend = [handles[k] for k in order]
    above_text = (f"{count_text(above_total)} run{'s' if above_total != 1 else ''} of "
                  f"{groups[0][1]} above it, a red tick each" if above_total else
                  f"no run of {groups[0][1]} above it")
    legend.append((matplotlib.lines.Line2D([], [], color="k", lw=1.2),
                   f"bound (34): ratio = 1 ({above_text})"))
    fig.legend(*zip(*legend), loc="lower left", bbox_to_anchor=(0.02, 0.0), ncol=1,
               fontsize="small", frameon=False, borderaxespad=0.3)
    fig.suptitle(f"{study.heading()}: max over t of ||e(t)|| / bound (34), by class group\n"
                 f"{study.group_line(title_width(fig))}", fontsize="medium")
    return fig, (0, (0.15 + 0.2 * len(legend)) / fig.get_figheight(), 1, 1)


def scatter_selection(cls, keep=()):
    """Indices drawn in the scatter plots: every run not in class 0, the runs in keep,
    and a fixed-seed random subset of the other class-0 runs so that at most
    SCATTER_MAX_POINTS are drawn (at least a fifth of that when the other classes
    alone exceed it). A random subset, not every k-th run: in a Sobol design the
    even-numbered points cover only half the range of some parameters."""
    holds = np.flatnonzero(cls == 0)
    others = np.flatnonzero(cls != 0)   # NaN class counts as "not 0"
    keep = np.intersect1d(np.asarray(keep, dtype=int), holds)
    budget = max(SCATTER_MAX_POINTS - others.size, SCATTER_MAX_POINTS // 5)
    if holds.size > budget:
        rng = np.random.default_rng(SCATTER_SEED)
        rest = np.setdiff1d(holds, keep)
        pick = rng.choice(rest, size=max(budget - keep.size, 0), replace=False)
        holds = np.union1d(pick, keep)
    return holds, others


def class_sets(study, holds, others):
    """[(class code or None, indices, colour, marker, size)] per class in code order (empty
    ones too, for the legend), then the rows with no class or an unknown one."""
    sets = []
    big = study.n > 2000
    for code, (_, colour, marker) in enumerate(STUDY_CLASSES):
        idx = holds if code == 0 else others[study.cls[others] == code]
        size = (3 if big else 12) if code == 0 else 18
        sets.append((code, idx, colour, marker, size))
    stray = others[~np.isin(study.cls[others], np.arange(len(STUDY_CLASSES)))]
    if stray.size:
        sets.append((None, stray, "magenta", "*", 30))
    return sets


def legend_proxy(marker, colour, size, **style):
    return matplotlib.lines.Line2D([], [], ls="", marker=marker, color=colour,
                                   markersize=size, **style)


def fig_study_ratio_vs_params(study):
    """ratio_certified against each uncertain parameter, coloured by class (all seven, the
    legend grouped by class group), with the worst runs of the theorem_applies group (open
    diamonds) and the nominal run (green plus). Runs without a finite ratio sit in a grey
    strip at the bottom of each panel."""
    ratio = study.column("ratio_certified")
    params = study.params
    n = len(params)
    ncols = n if n <= 3 else (3 if n <= 6 else 4)
    nrows = max(1, math.ceil(n / ncols))
    # At least FIGSIZE wide: the title and the four legends need it with one or two panels.
    fig, axes = plt.subplots(nrows, ncols, figsize=(max(3.3 * ncols + 0.6, FIGSIZE[0]),
                                                    2.6 * nrows + 1.9),
                             sharey=True, squeeze=False)
    worst = [g for _, g in study.worst_runs() if "ratio_certified" in g.attrs]
    keep = [r for r in (study.row(g) for g in worst) if r >= 0]
    holds, others = scatter_selection(study.cls, keep)
    sets = class_sets(study, holds, others)
    nominal = study.nominal()
    if nominal is not None and not math.isfinite(float(nominal.attrs.get("ratio_certified",
                                                                          math.nan))):
        nominal = None   # no ratio to draw it at (e.g. outside the assumptions)
    extra = [float(g.attrs["ratio_certified"]) for g in worst]
    if nominal is not None:
        extra.append(float(nominal.attrs["ratio_certified"]))
    shown = np.concatenate([ratio[np.concatenate([holds, others])], extra])
    finite = ratio[np.isfinite(ratio)]
    log = bool(finite.size) and finite.min() > 0 and spans_decades(finite, 0.5)
    nan_rows = np.concatenate([idx[~np.isfinite(ratio[idx])] for _, idx, _, _, _ in sets])
    strip = 0.08 if nan_rows.size else 0.0
    y_limits = ratio_limits(shown, log)
    if strip:
        y_limits = below(y_limits, log, strip)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        p = params[k]
        x = study.column(p)
        if strip:
            ax.add_patch(matplotlib.patches.Rectangle((0.0, 0.0), 1.0, strip, color="0.88",
                                                      lw=0, zorder=0, transform=ax.transAxes))
        for _, idx, colour, marker, size in sets:
            if idx.size == 0:
                continue
            y = ratio[idx]
            good = np.isfinite(y)
            ax.scatter(x[idx[good]], y[good], s=size, c=colour, marker=marker, lw=0,
                       alpha=0.45 if size <= 3 else 0.85)
            if (~good).any():   # no finite ratio: drawn in the strip at the bottom
                ax.scatter(x[idx[~good]], np.full(int((~good).sum()), strip / 2), s=14,
                           c=colour, marker=marker, lw=0, alpha=0.8,
                           transform=ax.get_xaxis_transform(), zorder=3)
        w = [(float(g.attrs[p]), float(g.attrs["ratio_certified"])) for g in worst if p in g.attrs]
        if w:
            ax.scatter(*zip(*w), s=60, facecolors="none", edgecolors="black", lw=1.0,
                       marker="D", zorder=3)
        if nominal is not None and p in nominal.attrs:
            ax.scatter([float(nominal.attrs[p])], [float(nominal.attrs["ratio_certified"])],
                       s=80, c="tab:green", marker="P", edgecolors="white", lw=0.6, zorder=4)
        ax.axhline(1.0, color="k", ls="--", lw=1.0)
        if log:
            ax.set_yscale("log")
            ratio_ticks(ax.yaxis)
        ax.set_ylim(*y_limits)
        drawn = x[np.concatenate([holds, others])]
        drawn = drawn[np.isfinite(drawn)]
        if drawn.size:   # the strip's points do not widen the x range by themselves
            low, high = drawn.min(), drawn.max()
            pad = 0.05 * (high - low) if high > low else 0.5 * max(abs(low), 1.0)
            ax.set_xlim(min(ax.get_xlim()[0], low - pad) if finite.size else low - pad,
                        max(ax.get_xlim()[1], high + pad) if finite.size else high + pad)
        ax.set_xlabel(f"{p}  ({study.distribution(p)})", fontsize="small")
        ax.tick_params(labelsize="small")
        ax.grid(True, alpha=0.4)
        if k % ncols == 0:
            ax.set_ylabel("ratio_certified")
    # One legend column per class group, titled with its count, and one for the markers.
    legends = []
    for key, label, codes, _ in CLASS_GROUPS:
        entries = []
        for code in codes:
            _, colour, marker = STUDY_CLASSES[code]
            total = int(np.sum(study.cls == code))
            size = 6 if code != 0 or study.n <= 2000 else 5
            entries.append((legend_proxy(marker, colour, size), f"{class_text(code)} ({count_text(total)})"))
        count = int(np.sum(np.isin(study.cls, codes)))
        legends.append((f"{label}: {count_text(count)}", entries))
    marks = []
    stray = next((s for s in sets if s[0] is None), None)
    if stray is not None:
        marks.append((legend_proxy("*", "magenta", 7), f"no or unknown class ({count_text(stray[1].size)})"))
    if nan_rows.size:
        marks.append((matplotlib.patches.Patch(color="0.88"),
                      f"no finite ratio, in the grey strip ({count_text(nan_rows.size)} runs)"))
    if worst:
        marks.append((legend_proxy("D", "black", 7, markerfacecolor="none"),
                      f"{len(worst)} worst runs ({CLASS_GROUPS[0][1]})"))
    if nominal is not None:
        marks.append((legend_proxy("P", "tab:green", 8), "nominal run"))
    marks.append((matplotlib.lines.Line2D([], [], color="k", ls="--", lw=1.0),
                  "bound (34): ratio = 1"))
    legends.append(("", marks))
    width = fig.get_figwidth()
    tallest = max(len(e) + (1 if t else 0) for t, e in legends)
    row_h = 0.2   # inches per legend row
    if ncols >= 3:   # the four legends side by side
        spots = [(0.02 + 0.235 * i, 1) for i in range(4)]
        levels = 1
    else:            # two by two
        spots = [(0.02, 2), (0.52, 2), (0.02, 1), (0.52, 1)]
        levels = 2
    for (title, entries), (x, level) in zip(legends, spots):
        top = (0.1 + row_h * tallest * level) / fig.get_figheight()
        fig.legend(*zip(*entries), title=title or None, loc="upper left",
                   bbox_to_anchor=(x, top), fontsize="small", title_fontsize="small",
                   frameon=False, borderaxespad=0.0, alignment="left")
    n_holds = int(np.sum(study.cls == 0))
    subset = "" if holds.size == n_holds else \
        f"; holds: {count_text(holds.size)} of {count_text(n_holds)} drawn (random)"
    fig.suptitle(f"{study.heading()}: ratio_certified = max$_t$ ||e||/B(t) against the "
                 f"uncertain parameters\n"
                 f"{study.group_line(int(13.5 * width), subset)}", fontsize="medium")
    return fig, (0, (0.2 + row_h * tallest * levels) / fig.get_figheight(), 1, 1)


# ---------------------------------------------------------------- sensitivity and grid studies

# The two metrics of the sensitivity and grid figures, the two that matter most for Theorem 1's
# bound (34): how close a run comes to it, and how large the error is once (34) can be tight.
# Name, and what it is.
KEY_METRICS = (
    ("ratio_certified", "max$_t$ ||e(t)|| / B(t)"),
    ("e_norm_max_after_transient", "max$_{t \\geq T}$ ||e(t)||"),
)
# The divergence indicator of a study with an [implementation] (outside the theorem).
DIVERGED_TEXT = "1 if the loop diverged, else 0"
SOBOL_COLOURS = ("#8fb8de", "#1f4e79")    # S1 (light), ST (dark)
MORRIS_COLOURS = ("#1f4e79", "#f2a65a")   # mu* , sigma
GRID_ANNOTATE_MAX_CELLS = 144             # cells of a heat map that get their value written in
NOT_CONCLUSIVE_WORDS = "assumption not met, numerical failure, inaccurate or inconclusive"


def metric_label(study, name, units=True):
    """'ratio_certified = max_t ||e(t)|| / B(t)' (and its units from samples/<name>)."""
    what = dict(KEY_METRICS).get(name, "")
    if "{t \\geq T}" in what:
        what = what.replace("T}", f"{study.transient():g}\\,s}}")
    label = f"{name} = {what}" if what else name
    ds = child(study.samples, name)
    unit = text(ds.attrs.get("units", "")) if isinstance(ds, h5py.Dataset) else ""
    return f"{label} [{unit}]" if units and unit and unit != "1" else label


def split_names(value):
    """'a,b, c' -> ['a', 'b', 'c']."""
    return [p.strip() for p in text(value).split(",") if p.strip()]


def entries(data, key, d):
    """data[key] as a float vector of length d (NaN where missing)."""
    out = np.full(d, np.nan)
    values = data.get(key)
    if values is not None:
        values = np.asarray(values, dtype=float).reshape(-1)[:d]
        out[:values.size] = values
    return out


def read_sensitivity(h5):
    """(attributes of /sensitivity, parameter names, {metric: (datasets, attributes)})."""
    g = h5["sensitivity"]
    attrs = attrs_dict(g)
    params = split_names(attrs.get("parameters", ""))
    metrics = {}
    for name, sub in children(g):
        if isinstance(sub, h5py.Group):
            data = {k: np.asarray(ds[()], dtype=float).reshape(-1) for k, ds in children(sub)
                    if isinstance(ds, h5py.Dataset)}
            metrics[name] = (data, attrs_dict(sub))
    d = max([len(params)] + [v.size for data, _ in metrics.values() for v in data.values()])
    params += [f"parameter {i + 1}" for i in range(len(params), d)]
    return attrs, params, metrics


def ranking(key):
    """Indices by key, largest first; NaN last (in parameter order)."""
    key = np.asarray(key, dtype=float)
    return np.array(sorted(range(key.size),
                           key=lambda i: (0, -key[i]) if math.isfinite(key[i]) else (1, i)),
                    dtype=int)


def int_attr(attrs, key, default=None):
    try:
        return int(attrs[key])
    except (KeyError, TypeError, ValueError):
        return default


def interval_lines(ax, y, lo, hi, xlim, colour="black"):
    """Horizontal interval lines lo-hi at heights y with end caps; an end beyond xlim becomes
    a small arrow head at the axis edge. Returns True when one was cut."""
    cut = False
    for yy, a, b in zip(y, lo, hi):
        if not (math.isfinite(a) and math.isfinite(b)):
            continue
        a_in, b_in = max(a, xlim[0]), min(b, xlim[1])
        ax.plot([a_in, b_in], [yy, yy], color=colour, lw=1.1, solid_capstyle="butt", zorder=3)
        for value, inside, cap in ((a, a_in, "<"), (b, b_in, ">")):
            if value == inside:
                ax.plot([inside], [yy], marker="|", ms=6, mew=1.1, color=colour, zorder=3)
            else:
                ax.plot([inside], [yy], marker=cap, ms=5, color=colour, zorder=3, clip_on=False)
                cut = True
    return cut


def mark_missing(ax, y, values, xlim):
    """'n/a' at 0 for every parameter whose index is NaN."""
    for yy, v in zip(y, values):
        if not math.isfinite(v):
            ax.text(max(0.0, xlim[0]), yy, " n/a", va="center", ha="left", fontsize="x-small",
                    color="0.3")


def bars_first(ax):
    """The panel's legend entries in the order drawn, bars before lines (matplotlib's own
    order puts lines first)."""
    handles, labels = ax.get_legend_handles_labels()
    bars = [i for i, h in enumerate(handles) if isinstance(h, matplotlib.container.BarContainer)]
    order = bars + [i for i in range(len(handles)) if i not in bars]
    return [(handles[i], labels[i]) for i in order]


def sobol_panel(ax, params, data, mattrs, interval_text):
    """Horizontal bars of S1 and ST per parameter, ranked by ST, with their intervals."""
    d = len(params)
    s1, st = entries(data, "first", d), entries(data, "total", d)
    lo1, hi1 = entries(data, "first_lo", d), entries(data, "first_hi", d)
    lot, hit = entries(data, "total_lo", d), entries(data, "total_hi", d)
    order = ranking(st)
    y = np.arange(d, dtype=float)
    h = 0.38
    shown = np.concatenate([s1, st, lo1, hi1, lot, hit])
    shown = shown[np.isfinite(shown)]
    low = float(np.clip((shown.min() if shown.size else 0.0) - 0.03, -0.35, -0.03))
    high = float(np.clip((shown.max() if shown.size else 1.0) + 0.03, 1.05, 1.35))
    xlim = (low, high)
    ax.barh(y - h / 2, np.nan_to_num(s1[order]), height=h, color=SOBOL_COLOURS[0],
            label="first-order index S1")
    ax.barh(y + h / 2, np.nan_to_num(st[order]), height=h, color=SOBOL_COLOURS[1],
            label="total index ST")
    cut = interval_lines(ax, y - h / 2, lo1[order], hi1[order], xlim)
    cut |= interval_lines(ax, y + h / 2, lot[order], hit[order], xlim)
    ax.plot([], [], color="black", lw=1.1, marker="|", ms=6, label=interval_text)
    if cut:
        ax.plot([], [], ls="", color="black", marker=">", ms=5, label="interval goes on beyond the axis")
    mark_missing(ax, y - h / 2, s1[order], xlim)
    mark_missing(ax, y + h / 2, st[order], xlim)
    ax.axvline(0.0, color="black", lw=0.8)
    ax.axvline(1.0, color="0.5", lw=0.8, ls=":")
    ax.set_xlim(*xlim)
    ax.set_yticks(y)
    ax.set_yticklabels([params[i] for i in order])
    ax.set_ylim(d - 0.4, -0.6)   # rank 1 at the top
    ax.set_xlabel("Sobol' index (share of the metric's variance)")
    ax.grid(True, axis="x", alpha=0.4)
    used, dropped = int_attr(mattrs, "rows_used"), int_attr(mattrs, "rows_dropped")
    note = ""
    if used is not None:
        note = f"{count_text(used)} base rows used, {count_text(dropped or 0)} dropped"
        if dropped:
            note += " (a run of the row without a finite value)"
        finite_s1 = s1[np.isfinite(s1)]
        if finite_s1.size:
            note += f"; sum of S1 {finite_s1.sum():.2f}"
    valid = int_attr(mattrs, "valid", 1)
    if valid == 0 or not np.isfinite(np.concatenate([s1, st])).any():
        message = text(mattrs.get("message", "")) or "no finite index"
        ax.text(0.5, 0.5, f"not valid: {message}", transform=ax.transAxes, ha="center",
                va="center", color="tab:red", fontsize="small", wrap=True,
                bbox=dict(facecolor="white", edgecolor="tab:red", alpha=0.9))
    return note


def morris_panel(ax, params, data, units):
    """Horizontal bars of mu* and sigma per parameter, ranked by mu*, with mu as a marker."""
    d = len(params)
    mu_star, sigma, mu = entries(data, "mu_star", d), entries(data, "sigma", d), entries(data, "mu", d)
    order = ranking(mu_star)
    y = np.arange(d, dtype=float)
    h = 0.38
    ax.barh(y - h / 2, np.nan_to_num(mu_star[order]), height=h, color=MORRIS_COLOURS[0],
            label="$\\mu^*$: mean |elementary effect|")
    ax.barh(y + h / 2, np.nan_to_num(sigma[order]), height=h, color=MORRIS_COLOURS[1],
            label="$\\sigma$: spread of the effects (interactions, nonlinearity)")
    ax.plot(mu[order], y - h / 2, ls="", marker="D", ms=4, color="black",
            label="$\\mu$: signed mean effect")
    shown = np.concatenate([mu_star, sigma, mu])
    shown = shown[np.isfinite(shown)]
    span = (shown.max() - min(shown.min(), 0.0)) if shown.size else 1.0
    span = span if span > 0 else 1.0
    xlim = (min(shown.min(), 0.0) - 0.04 * span if shown.size else -0.04,
            (shown.max() if shown.size else 1.0) + 0.06 * span)
    mark_missing(ax, y - h / 2, mu_star[order], xlim)
    ax.axvline(0.0, color="black", lw=0.8)
    ax.set_xlim(*xlim)
    ax.set_yticks(y)
    ax.set_yticklabels([params[i] for i in order])
    ax.set_ylim(d - 0.4, -0.6)
    unit_text = f" [{units}]" if units and units != "1" else ""
    ax.set_xlabel(f"elementary effect{unit_text}\n(change of the metric per unit of the design "
                  "coordinate u \u2208 (0, 1))")
    ax.grid(True, axis="x", alpha=0.4)
    if not np.isfinite(mu_star).any():
        ax.text(0.5, 0.5, "no finite elementary effect", transform=ax.transAxes, ha="center",
                va="center", color="tab:red", fontsize="small",
                bbox=dict(facecolor="white", edgecolor="tab:red", alpha=0.9))


def fig_study_sensitivity(study):
    """Global sensitivity of ratio_certified and of e_norm_max_after_transient, a panel each:
    Saltelli: first-order and total Sobol' indices per parameter, ranked by the total index,
    with their bootstrap intervals; Morris: mu* and sigma of the elementary effects, ranked by
    mu*. Returns (figure, the area kept for the axes)."""
    attrs, params, metrics = read_sensitivity(study.h5)
    method = text(attrs.get("method", ""))
    d = len(params)
    # With an [implementation], the divergence indicator too: often the one metric every run has.
    panels = list(KEY_METRICS) + ([("diverged", DIVERGED_TEXT)] if "diverged" in metrics else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 2.6 + 0.42 * max(d, 3)),
                             squeeze=False)
    confidence = attrs.get("confidence")
    resamples = int_attr(attrs, "bootstrap_resamples")
    try:
        level = f"{100.0 * float(confidence):g} %"
    except (TypeError, ValueError):
        level = ""
    interval_text = f"{level} bootstrap interval".strip()
    if resamples:
        interval_text += f" ({count_text(resamples)} resamples)"
    legend = {}
    for k, (ax, (name, _)) in enumerate(zip(axes[0], panels)):
        title = f"({chr(ord('a') + k)}) {metric_label(study, name)}"
        if name == "diverged":
            title = f"({chr(ord('a') + k)}) diverged: {DIVERGED_TEXT}"
        if name not in metrics:
            ax.text(0.5, 0.5, f"no sensitivity/{name} in the file", transform=ax.transAxes,
                    ha="center", va="center")
            ax.set_axis_off()
            ax.set_title(title, fontsize="medium")
            continue
        data, mattrs = metrics[name]
        if method == "morris":
            ds = child(study.samples, name)
            units = text(ds.attrs.get("units", "")) if isinstance(ds, h5py.Dataset) else ""
            morris_panel(ax, params, data, units)
            used = int_attr(mattrs, "trajectories_used")
            dropped = int_attr(mattrs, "trajectories_dropped", 0)
            note = (f"{count_text(used)} trajectories used, {count_text(dropped)} dropped"
                    if used is not None else "")
        else:
            note = sobol_panel(ax, params, data, mattrs, interval_text)
        for handle, label in bars_first(ax):
            legend.setdefault(label, handle)
        ax.set_title(title + (f"\n{note}" if note else ""), fontsize="medium")
    base = int_attr(attrs, "base_samples")
    runs = int_attr(attrs, "runs", study.total)
    excluded = int_attr(attrs, "runs_excluded")
    if method == "morris":
        levels = int_attr(attrs, "levels")
        what = (f"Morris elementary effects{f' on {levels} levels' if levels else ''}, "
                f"ranked by $\\mu^*$")
        size = f"r = {count_text(base)} trajectories" if base is not None else ""
    else:
        what = "first-order and total Sobol' indices (Saltelli design), ranked by ST"
        size = f"N = {count_text(base)} base rows" if base is not None else ""
    counts = f"{count_text(runs)} runs"
    if excluded is not None:
        counts += (f", {count_text(excluded)} of them excluded (not at the horizon, or "
                   "numerical failure)")
        if "diverged" in metrics:
            counts += "; a diverged run counts for its indicator"
    if not study.complete:
        counts += f"; incomplete: {count_text(study.n)} of {count_text(study.total)} finished"
    fig.suptitle(f"Study {study.name}: global sensitivity, {what}\n"
                 f"{', '.join(p for p in (size, counts) if p)}", fontsize="medium")
    if not legend:
        return fig, None
    fig.legend([h for h in legend.values()], list(legend), loc="lower center", ncol=len(legend),
               fontsize="small", frameon=False, borderaxespad=0.4)
    return fig, (0, 0.45 / fig.get_figheight(), 1, 1)


# Grid studies: run i belongs to grid point i // design_samples; the point's number is the
# mixed-radix number of its level indices, the last axis varying fastest.

class GridLayout:
    """The grid of a design = "grid" study: its axes, their levels and which run is where."""

    def __init__(self, study):
        a = study.h5.attrs
        self.axes = split_names(a["grid_axes"])
        self.levels = [int(v) for v in split_names(a["grid_levels"])]
        self.per_point = int(a["design_samples"]) if "design_samples" in a else 1
        if (not self.axes or len(self.axes) != len(self.levels) or min(self.levels) < 1
                or self.per_point < 1):
            raise ValueError(f"grid_axes '{text(a['grid_axes'])}' and grid_levels "
                             f"'{text(a['grid_levels'])}' do not fit together")
        points = int(np.prod(self.levels))
        if points * self.per_point != study.total:
            raise ValueError(f"{points} grid points x {self.per_point} runs is not the "
                             f"{study.total} rows of samples/class")
        missing = [p for p in self.axes if not isinstance(child(study.samples, p), h5py.Dataset)]
        if missing:
            raise ValueError(f"no samples/{', samples/'.join(missing)} for the grid axes")
        point = np.arange(study.total) // self.per_point
        self.index = np.zeros((len(self.axes), study.total), dtype=int)   # level per axis, run
        for j in range(len(self.axes) - 1, -1, -1):
            self.index[j] = point % self.levels[j]
            point //= self.levels[j]
        self.values, self.log = [], []
        for j, name in enumerate(self.axes):
            ds = study.samples[name]
            column = float_values(ds).reshape(-1)
            described = grid_description(text(ds.attrs.get("description", "")))
            values = np.full(self.levels[j], np.nan)
            for level in range(self.levels[j]):
                at = column[self.index[j] == level]
                at = at[np.isfinite(at)]
                if at.size:
                    values[level] = float(np.median(at))
            if described is not None and not np.isfinite(values).all():
                lo, hi, log = described
                fill = (np.geomspace(lo, hi, self.levels[j]) if log
                        else np.linspace(lo, hi, self.levels[j]))
                values = np.where(np.isfinite(values), values, fill)
            log = described[2] if described is not None else geometric(values)
            self.values.append(values)
            self.log.append(bool(log) and bool(np.all(values > 0)))

    def label(self, j, study):
        return f"{self.axes[j]}  ({study.distribution(self.axes[j])})"

    def cell_of_run(self, shown):
        """The cell of every run in a map over the axes `shown` (a list of axis numbers)."""
        cell = np.zeros(self.index.shape[1], dtype=int)
        for j in shown:
            cell = cell * self.levels[j] + self.index[j]
        return cell


def grid_description(description):
    """(lo, hi, log) from 'sampled grid [0.02, 2], 8 levels, log', or None."""
    m = re.search(r"grid \[([^,\]]+),\s*([^\]]+)\],\s*\d+ levels(, log)?", description)
    if not m:
        return None
    try:
        return float(m.group(1)), float(m.group(2)), bool(m.group(3))
    except ValueError:
        return None


def geometric(values):
    """True for three or more positive values equally spaced in log but not linearly."""
    v = np.asarray(values, dtype=float)
    if v.size < 3 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        return False
    lin, lg = np.diff(v), np.diff(np.log(v))
    return bool(np.allclose(lg, lg[0], rtol=1e-6) and not np.allclose(lin, lin[0], rtol=1e-6))


def level_edges(values, log):
    """Cell edges around level values: midpoints (geometric on a log axis), the outer edges
    half a step beyond the ends."""
    v = np.log(values) if log else np.asarray(values, dtype=float)
    if v.size == 1:
        mids = np.array([v[0] - 0.5, v[0] + 0.5]) if not log else np.array([v[0] - 0.35, v[0] + 0.35])
    else:
        inner = 0.5 * (v[1:] + v[:-1])
        mids = np.concatenate([[v[0] - (inner[0] - v[0])], inner, [v[-1] + (v[-1] - inner[-1])]])
    return np.exp(mids) if log else mids


def implementation_study(study):
    """True when every finished run has an implementation (class outside_theorem): its grid
    shows the worst error after the transient and the share of diverged runs instead."""
    cls = float_values(study.samples["class"]).reshape(-1)
    done = cls[np.isfinite(cls)]
    return bool(done.size) and bool(np.all(done == OUTSIDE_CODE))


OUTSIDE_CODE = 7  # samples/class of a run outside the theorem
IMPLEMENTATION_METRICS = (
    ("e_norm_max_after_transient", "max$_{t \\geq T}$ ||e(t)||"),
    ("diverged", "share of the point's runs that diverged"),
)


def grid_cells(study, layout, shown, metric):
    """Per cell of the map over the axes `shown`: the max of samples/<metric> over its
    conclusive runs (class 0-2) with a finite value (NaN if none: a run that failed or was not
    decided has no value to trust, only a mark), runs finished, runs not conclusive (class not
    0-2), runs that violate (class 1 or 2). Arrays of the map's shape.
    In a study of implementations (every run outside_theorem) every finished run counts, the
    metric "diverged" is the share of diverged runs, and the runs "not conclusive" are the
    diverged ones (hatched)."""
    shape = tuple(layout.levels[j] for j in shown)
    cell = layout.cell_of_run(shown)
    size = int(np.prod(shape))
    cls = float_values(study.samples["class"]).reshape(-1)
    done = np.isfinite(cls)
    implementation = implementation_study(study)
    usable = (OUTSIDE_CODE,) if implementation else (0, 1, 2)
    worst = np.full(size, np.nan)
    ds = child(study.samples, metric)
    finished = np.bincount(cell[done], minlength=size)
    if isinstance(ds, h5py.Dataset) and ds.shape == (study.total,):
        values = float_values(ds)
        ok = np.isfinite(values) & np.isin(cls, usable)
        if implementation and metric == "diverged":
            hits = np.bincount(cell[ok], weights=values[ok], minlength=size)
            counted = np.bincount(cell[ok], minlength=size)
            worst = np.where(counted > 0, hits / np.maximum(counted, 1), np.nan)
        else:
            np.fmax.at(worst, cell[ok], values[ok])
    if implementation:
        div = child(study.samples, "diverged")
        diverged = (float_values(div) == 1.0) if isinstance(div, h5py.Dataset) else np.zeros(cls.size, bool)
        not_conclusive = np.bincount(cell[done & diverged], minlength=size)
        violating = np.zeros(size, dtype=int)
    else:
        not_conclusive = np.bincount(cell[done & ~np.isin(cls, (0, 1, 2))], minlength=size)
        violating = np.bincount(cell[np.isin(cls, (1, 2))], minlength=size)
    return (worst.reshape(shape), finished.reshape(shape), not_conclusive.reshape(shape),
            violating.reshape(shape))


def colour_norm(values):
    """A log colour scale when the finite positive values span more than a decade."""
    v = values[np.isfinite(values)]
    if v.size and v.min() > 0 and v.max() / v.min() > 10.0:
        return matplotlib.colors.LogNorm(vmin=v.min(), vmax=v.max())
    if v.size:
        low, high = v.min(), v.max()
        if high <= low:
            low, high = low - 0.5 * abs(low or 1.0), high + 0.5 * abs(high or 1.0)
        return matplotlib.colors.Normalize(vmin=low, vmax=high)
    return matplotlib.colors.Normalize(vmin=0.0, vmax=1.0)


def level_text(value):
    """A level value to 3 digits, without an exponent below 1e6: 1000, 31.6, 0.02."""
    return f"{float(f'{value:.3g}'):g}"


def level_ticks(axis, values, log):
    """Ticks at the level values (every k-th when there are many), written with 3 digits."""
    step = max(1, math.ceil(len(values) / 10))
    axis.set_major_locator(matplotlib.ticker.FixedLocator(values[::step]))
    axis.set_major_formatter(matplotlib.ticker.FixedFormatter([level_text(v) for v in values[::step]]))
    if log:
        axis.set_minor_locator(matplotlib.ticker.NullLocator())


def grid_heat_panel(ax, fig, study, layout, shown, metric):
    """Heat map of the worst value per cell over the first two axes, with the markings."""
    worst, finished, not_conclusive, violating = grid_cells(study, layout, shown, metric)
    jy, jx = shown
    ex = level_edges(layout.values[jx], layout.log[jx])
    ey = level_edges(layout.values[jy], layout.log[jy])
    norm = matplotlib.colors.Normalize(0.0, 1.0) if metric == "diverged" else colour_norm(worst)
    cmap = plt.get_cmap("viridis").copy()
    cmap.set_bad("0.85")
    mesh = ax.pcolormesh(ex, ey, np.ma.masked_invalid(worst), cmap=cmap, norm=norm,
                         shading="flat")
    if layout.log[jx]:
        ax.set_xscale("log")
    if layout.log[jy]:
        ax.set_yscale("log")
    ax.set_xlim(ex[0], ex[-1])
    ax.set_ylim(ey[0], ey[-1])
    level_ticks(ax.xaxis, layout.values[jx], layout.log[jx])
    level_ticks(ax.yaxis, layout.values[jy], layout.log[jy])
    ax.tick_params(axis="x", labelrotation=45 if len(layout.values[jx]) > 6 else 0)
    annotate = worst.size <= GRID_ANNOTATE_MAX_CELLS
    for iy in range(worst.shape[0]):
        for ix in range(worst.shape[1]):
            box = (ex[ix], ey[iy]), ex[ix + 1] - ex[ix], ey[iy + 1] - ey[iy]
            if not_conclusive[iy, ix]:
                ax.add_patch(matplotlib.patches.Rectangle(*box, fill=False, hatch="///",
                                                          edgecolor="0.45", lw=0, zorder=2))
            if violating[iy, ix]:
                ax.add_patch(matplotlib.patches.Rectangle(*box, fill=False, edgecolor="red",
                                                          lw=2.4, zorder=4))
            if not annotate:
                continue
            x = math.sqrt(ex[ix] * ex[ix + 1]) if layout.log[jx] else 0.5 * (ex[ix] + ex[ix + 1])
            y = math.sqrt(ey[iy] * ey[iy + 1]) if layout.log[jy] else 0.5 * (ey[iy] + ey[iy + 1])
            value = worst[iy, ix]
            words = f"{value:.3g}" if math.isfinite(value) else "n/a"
            if not_conclusive[iy, ix]:
                words += f"\n\u00d7{not_conclusive[iy, ix]}"
            if finished[iy, ix] == 0:
                words = "not run"
            dark = math.isfinite(value) and norm(value) < 0.55
            ax.text(x, y, words, ha="center", va="center", fontsize="small", zorder=5,
                    color="white" if dark else "black", linespacing=1.1,
                    fontweight="bold" if violating[iy, ix] else "normal",
                    path_effects=[matplotlib.patheffects.withStroke(   # legible on hatching
                        linewidth=2.5, foreground="black" if dark else "white")]
                    if not_conclusive[iy, ix] else None)
    bar = fig.colorbar(mesh, ax=ax, pad=0.02)
    if isinstance(norm, matplotlib.colors.LogNorm):
        ratio_ticks(bar.ax.yaxis)
    if not np.isfinite(worst).any():   # nothing to scale: keep the panel's width, say so
        bar.ax.set_visible(False)
        ax.text(0.5, 0.5, f"no run with a finite {metric}", transform=ax.transAxes, ha="center",
                va="center", zorder=6, bbox=dict(facecolor="white", edgecolor="0.5", alpha=0.9))
    bar.set_label("share of the point's runs that diverged" if metric == "diverged"
                  else f"worst over the point's runs: {metric}", fontsize="small")
    if metric == "ratio_certified" and norm.vmin <= 1.0 <= norm.vmax:
        bar.ax.axhline(1.0, color="red", lw=2.0)
    ax.set_xlabel(layout.label(jx, study), fontsize="small")
    ax.set_ylabel(layout.label(jy, study), fontsize="small")
    return mesh, (not_conclusive > 0).any(), (violating > 0).any(), (~np.isfinite(worst)).any()


def grid_line_panel(ax, study, layout, metric):
    """The worst value per level of the one axis against the axis value, every run's value as a
    dot behind it, with the markings. Returns the legend entries [(handle, label)]."""
    worst, finished, not_conclusive, violating = grid_cells(study, layout, [0], metric)
    x = layout.values[0]
    ds = child(study.samples, metric)
    runs = (float_values(ds) if isinstance(ds, h5py.Dataset)
            and ds.shape == (study.total,) else np.full(study.total, np.nan))
    cls = float_values(study.samples["class"]).reshape(-1)
    xr = x[layout.index[0]]
    ok = np.isfinite(runs)
    conclusive = np.isin(cls, (0, 1, 2))
    ax.plot(xr[ok & conclusive], runs[ok & conclusive], ls="", marker="o", ms=3.5, color="0.55",
            alpha=0.8, label=f"a run ({layout.per_point} per point)")
    odd = ok & np.isfinite(cls) & ~conclusive
    if odd.any():
        ax.plot(xr[odd], runs[odd], ls="", marker="x", ms=5, mew=1.2, color="black",
                label="a run not conclusive (its first run's value)")
    ax.plot(x, worst, "-o", color="tab:blue", ms=5, lw=1.4, label="worst conclusive run per point (max)")
    finite = np.concatenate([runs[ok], worst[np.isfinite(worst)]])
    if metric == "ratio_certified":
        ax.axhline(1.0, color="black", ls="--", lw=1.0, label="bound (34): ratio = 1")
        finite = np.append(finite, 1.0)
    log = bool(finite.size) and finite.min() > 0 and finite.max() / finite.min() > 30
    if log:
        ax.set_yscale("log")
        if metric.startswith("ratio"):
            ratio_ticks(ax.yaxis)
    nc = not_conclusive > 0
    missing = ~np.isfinite(worst)
    strip = 0.07 if missing.any() else 0.0
    if nc.any():
        at = np.isfinite(worst) & nc
        ax.plot(x[at], worst[at], ls="", marker="X", ms=11, color="black", mec="white", mew=0.6,
                zorder=4, label=f"\u00d7k: k runs of the point not conclusive ({NOT_CONCLUSIVE_WORDS})")
        for xi, yi, k in zip(x[at], worst[at], not_conclusive[at]):
            ax.annotate(f"\u00d7{k}", (xi, yi), textcoords="offset points", xytext=(8, 5),
                        fontsize="small", fontweight="bold")
    if missing.any():
        ax.add_patch(matplotlib.patches.Rectangle((0.0, 0.0), 1.0, strip, color="0.88", lw=0,
                                                  zorder=0, transform=ax.transAxes))
        ax.plot(x[missing], np.full(int(missing.sum()), strip / 2), ls="", marker="X", ms=9,
                color="0.35", transform=ax.get_xaxis_transform(), zorder=4,
                label="no run of the point with a finite value (grey strip)")
        for xi, k, f in zip(x[missing], not_conclusive[missing], finished[missing]):
            if k or not f:
                ax.annotate(f"\u00d7{k}" if f else "not run", (xi, strip / 2),
                            xycoords=ax.get_xaxis_transform(), textcoords="offset points",
                            xytext=(8, -3), fontsize="small", fontweight="bold")
    vi = violating > 0
    if vi.any():
        ring = dict(ls="", marker="o", ms=14, mfc="none", mec="red", mew=2.0, zorder=5)
        ax.plot(x[vi & ~missing], worst[vi & ~missing], **ring,
                label="red ring: a run violates (34) (violates certified or empirical only)")
        if (vi & missing).any():
            ax.plot(x[vi & missing], np.full(int((vi & missing).sum()), strip / 2), **ring,
                    transform=ax.get_xaxis_transform())
    if not np.isfinite(worst).any():
        ax.text(0.5, 0.5, f"no run with a finite {metric}", transform=ax.transAxes, ha="center",
                va="center", bbox=dict(facecolor="white", edgecolor="0.5", alpha=0.9))
        ax.yaxis.set_major_locator(matplotlib.ticker.NullLocator())
        ax.yaxis.set_minor_locator(matplotlib.ticker.NullLocator())
    if finite.size:
        low, high = finite.min(), finite.max()
        if log:
            low, high = low / 1.5, high * 1.5
        else:
            pad = 0.08 * (high - low if high > low else abs(high) or 1.0)
            low, high = low - pad, high + pad
        ax.set_ylim(*(below((low, high), log, strip) if strip else (low, high)))
    if layout.log[0]:
        ax.set_xscale("log")
    ex = level_edges(x, layout.log[0])
    ax.set_xlim(ex[0], ex[-1])
    level_ticks(ax.xaxis, x, layout.log[0])
    ax.set_xlabel(layout.label(0, study), fontsize="small")
    ax.set_ylabel(metric_label(study, metric), fontsize="small")
    ax.grid(True, alpha=0.4)
    handles, labels = ax.get_legend_handles_labels()
    return list(zip(handles, labels))


def fig_study_grid(study):
    """The worst ratio_certified and the worst e_norm_max_after_transient per grid point, a
    panel each: a heat map over the first two grid axes (the max also over any further axes),
    or line plots against the one axis. Points with a run that is not conclusive are hatched
    (x count), points with a violating run outlined in red. Returns (figure, the area kept for
    the axes)."""
    layout = GridLayout(study)
    two = len(layout.axes) >= 2
    implementation = implementation_study(study)
    metrics = IMPLEMENTATION_METRICS if implementation else KEY_METRICS
    fig, axes = plt.subplots(1, len(metrics), figsize=(13.5 if two else 13.0, 6.0 if two else 5.2),
                             squeeze=False)
    flags = [False, False, False]
    lines = {}
    for k, (ax, (metric, _)) in enumerate(zip(axes[0], metrics)):
        if two:
            _, nc, vi, missing = grid_heat_panel(ax, fig, study, layout, [0, 1], metric)
            flags = [flags[0] or nc, flags[1] or vi, flags[2] or missing]
            title = (f"({chr(ord('a') + k)}) share of runs that diverged" if metric == "diverged"
                     else f"({chr(ord('a') + k)}) worst {metric_label(study, metric)}")
        else:
            for handle, label in grid_line_panel(ax, study, layout, metric):
                lines.setdefault(label, handle)
            title = f"({chr(ord('a') + k)}) worst {metric} per grid point"
        ax.set_title(title, fontsize="medium")
    names = " \u00d7 ".join(f"{p} ({n} levels)" for p, n in zip(layout.axes, layout.levels))
    title = (f"{study.heading()}: grid over {names}, {layout.per_point} run"
             f"{'s' if layout.per_point != 1 else ''} per point")
    if len(layout.axes) > 2:
        rest = ", ".join(f"{p} ({n} levels)" for p, n in zip(layout.axes[2:], layout.levels[2:]))
        title += (f"\nmap over {layout.axes[0]} \u00d7 {layout.axes[1]}; each cell the maximum "
                  f"over {rest} as well")
    title += f"\n{study.group_line(title_width(fig))}"
    fig.suptitle(title, fontsize="medium")
    if not two:
        fig.legend(list(lines.values()), list(lines), loc="lower left", ncol=2,
                   bbox_to_anchor=(0.01, 0.0), fontsize="small", frameon=False, borderaxespad=0.3)
        rows = math.ceil(len(lines) / 2)
        return fig, (0, (0.15 + 0.22 * rows) / fig.get_figheight(), 1, 1)
    if implementation:
        legend = [(matplotlib.patches.Patch(facecolor="white", edgecolor="0.45", hatch="///"),
                   "hatched, \u00d7k: k runs of the point diverged" + ("" if flags[0] else ": none")),
                  (matplotlib.patches.Patch(facecolor="0.85", edgecolor="none"),
                   "every run has an implementation: outside Theorem 1, (34) is not a verdict here")]
        fig.legend(*zip(*legend), loc="lower left", bbox_to_anchor=(0.01, 0.0), fontsize="small",
                   frameon=False, ncol=1, borderaxespad=0.3)
        return fig, (0, (0.15 + 0.22 * len(legend)) / fig.get_figheight(), 1, 1)
    legend = [(matplotlib.patches.Patch(facecolor="white", edgecolor="0.45", hatch="///"),
               f"hatched, \u00d7k: k runs of the point not conclusive ({NOT_CONCLUSIVE_WORDS})"
               + ("; the max is over the conclusive runs only" if flags[0] else ": none")),
              (matplotlib.patches.Patch(facecolor="white", edgecolor="red", lw=2.4),
               "red outline: a run violates (34) (violates certified or empirical only)"
               + ("" if flags[1] else ": none")),
              (matplotlib.patches.Patch(facecolor="0.85", edgecolor="none"),
               "grey, n/a: no conclusive run of the point (not run: none finished yet)")]
    if not flags[2]:
        legend = legend[:2]
    fig.legend(*zip(*legend), loc="lower left", bbox_to_anchor=(0.01, 0.0), fontsize="small",
               frameon=False, ncol=1, borderaxespad=0.3)
    return fig, (0, (0.15 + 0.22 * len(legend)) / fig.get_figheight(), 1, 1)


def study_figures(h5, h5_path):
    """Envelope, ratio histograms and ratio against the parameters of a Monte Carlo study;
    sensitivity and grid figures when the study has them."""
    study = Study(h5, h5_path)
    if isinstance(child(h5, "envelope"), h5py.Group) and "t" in h5["envelope"]:
        yield "envelope", fig_study_envelope(study), None
    else:
        print(f"trackbound_plot: note: '{h5_path}' has no envelope group, "
              "no envelope figure", file=sys.stderr)
    if study.column("ratio_certified") is not None:
        fig, rect = fig_study_ratio_hist(study)
        yield "ratio_hist", fig, rect
        if study.params:
            fig, rect = fig_study_ratio_vs_params(study)
            yield "ratio_vs_params", fig, rect
        else:
            print(f"trackbound_plot: note: '{h5_path}' has no sampled parameters, "
                  "no ratio_vs_params figure", file=sys.stderr)
    else:
        print(f"trackbound_plot: note: '{h5_path}' has no samples/ratio_certified, "
              "no ratio figures", file=sys.stderr)
    if isinstance(child(h5, "sensitivity"), h5py.Group):
        fig, rect = fig_study_sensitivity(study)
        yield "sensitivity", fig, rect
    if text(h5.attrs.get("design", "")) == "grid":
        if "grid_axes" in h5.attrs and "grid_levels" in h5.attrs:
            try:
                fig, rect = fig_study_grid(study)
            except ValueError as err:
                print(f"trackbound_plot: note: '{h5_path}': {err}, no grid figure",
                      file=sys.stderr)
            else:
                yield "grid", fig, rect
        else:
            print(f"trackbound_plot: note: '{h5_path}' is a grid study without grid_axes and "
                  "grid_levels, no grid figure", file=sys.stderr)


# ---------------------------------------------------------------- tuning


def fig_tune_convergence(h5):
    """Objective and best-so-far against the evaluation; the design variables below."""
    summary = json.loads(text(h5.attrs["summary_json"]))
    hist = h5["history"]
    n = hist["objective"].shape[0]
    k = np.arange(1, n + 1)
    objective = np.asarray(hist["objective"][:], dtype=float)
    feasible = np.asarray(hist["feasible"][:], dtype=float) > 0.5
    phase = np.asarray(hist["phase"][:], dtype=float)
    finite = np.isfinite(objective)
    best = np.full(n, np.nan)
    running = math.inf
    for i in range(n):
        if feasible[i] and objective[i] < running:
            running = objective[i]
        best[i] = running if math.isfinite(running) else np.nan
    names = [v for v in ("sigma1", "sigma2_gap", "l", "gamma") if v in hist]
    fig, axes = plt.subplots(2, 1, figsize=(FIGSIZE[0] * 1.45, FIGSIZE[1] * 1.5), sharex=True,
                             gridspec_kw={"height_ratios": [3, 2]})
    ax = axes[0]
    ok = feasible & finite
    limit = finite & ~feasible
    ax.plot(k[ok & (phase == 0)], objective[ok & (phase == 0)], "o", ms=3.5, color="tab:blue",
            alpha=0.6, label="evaluation, global search")
    ax.plot(k[ok & (phase == 1)], objective[ok & (phase == 1)], "s", ms=3.5, color="tab:green",
            alpha=0.7, label="evaluation, local polish")
    ax.step(k, best, where="post", color="black", lw=1.6, label="best feasible so far")
    paper = summary.get("in_sample_worst", {}).get("paper")
    if paper is not None:
        ax.axhline(paper, color="tab:red", ls="--", lw=1.2, label=f"paper's design, in sample ({paper:.4g})")
    oos = summary.get("out_of_sample", {})
    if oos.get("paper_worst") is not None:
        ax.axhline(oos["paper_worst"], color="tab:red", ls=":", lw=1.4,
                   label=f"paper's design, {oos.get('scenarios')} fresh scenarios ({oos['paper_worst']:.4g})")
    if oos.get("tuned_worst") is not None:
        ax.axhline(oos["tuned_worst"], color="tab:purple", ls=":", lw=1.4,
                   label=f"tuned design, {oos.get('scenarios')} fresh scenarios ({oos['tuned_worst']:.4g})")
    # The axis is scaled to the feasible candidates and the reference lines: an infeasible one
    # far above them (a design that breaks a hard limit) would flatten the real progress.
    refs = [v for v in (paper, oos.get("paper_worst"), oos.get("tuned_worst")) if v is not None]
    shown = np.concatenate([objective[ok], np.asarray(refs, dtype=float)])
    shown = shown[np.isfinite(shown)]
    if not shown.size:
        shown = objective[finite]
    positive_values = shown[shown > 0]
    log = bool(positive_values.size and positive_values.max() / positive_values.min() > 30)
    if log:
        ax.set_yscale("log")
    if shown.size:
        lo, hi = float(shown.min()), float(shown.max())
        if log:
            ax.set_ylim(lo / 1.3, hi * 1.3)
        else:
            pad = 0.08 * (hi - lo) if hi > lo else 0.05 * (abs(hi) or 1.0)
            ax.set_ylim(lo - pad, hi + pad)
    if limit.any():
        top = ax.get_ylim()[1]
        inside = limit & (objective <= top)
        above = limit & (objective > top)
        if inside.any():
            ax.plot(k[inside], objective[inside], "x", ms=5, color="tab:orange",
                    label="breaks a hard limit (infeasible)")
        if above.any():
            ax.plot(k[above], np.full(above.sum(), top), "^", ms=6, color="tab:orange", clip_on=False,
                    label=f"breaks a hard limit, above the range shown ({above.sum()}, up to "
                          f"{objective[above].max():.3g})")
    failed = ~finite
    if failed.any():
        low, high = ax.get_ylim()
        ax.plot(k[failed], np.full(failed.sum(), high), "v", ms=6, color="tab:red", clip_on=False,
                label=f"a scenario failed ({failed.sum()} candidates, infeasible)")
        ax.set_ylim(low, high)
    ax.set_ylabel(f"worst case of {summary.get('objective', 'objective')}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2 = axes[1]
    for name in names:
        values = np.asarray(hist[name][:], dtype=float)
        lo, hi = np.nanmin(values), np.nanmax(values)
        scaled = (values - lo) / (hi - lo) if hi > lo else np.zeros_like(values)
        ax2.plot(k, scaled, ".-", ms=3, lw=0.6, label=f"{name} [{lo:.3g}, {hi:.3g}]")
    ax2.set_ylabel("design variable,\nscaled to its range in the history")
    ax2.set_xlabel("evaluation")
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"{summary.get('study', '')}: tuning with {summary.get('algorithm')}"
                 f" + {summary.get('local')}, {n} evaluations x {summary.get('scenarios')} scenarios",
                 fontsize="medium")
    return fig


def tune_figures(h5, h5_path):
    """The convergence figure of a tuning run."""
    if "history" not in h5 or "objective" not in h5["history"] or "summary_json" not in h5.attrs:
        raise NotOurs("trackbound/tune file without history/objective or summary_json")
    yield "convergence", fig_tune_convergence(h5), None


# ---------------------------------------------------------------- falsification


# What a confirmed point above the threshold is, by the summary's falsified_kind: only a
# violation of the paper's own bound is a counterexample.
FALSIFIED_KINDS = {
    "counterexample": "first confirmed counterexample",
    "suspected": "first confirmed suspected violation",
    "falsified": "first confirmed falsified point",
    "outside_theorem": "first confirmed point of the implemented loop (outside Theorem 1)",
}


def fig_falsification(h5):
    """Best-so-far against simulations, search and random sampling side by side."""
    summary = json.loads(text(h5.attrs["summary_json"]))
    kind = summary.get("falsified_kind")
    hit_label = FALSIFIED_KINDS.get(kind, FALSIFIED_KINDS["falsified"])
    fig, ax = plt.subplots(figsize=(FIGSIZE[0] * 1.2, FIGSIZE[1]))
    styles = {"search": ("tab:blue", "search"), "random": ("tab:orange", "random sampling")}
    starred = False   # the legend names the star once, whichever run has it first
    warm_marked = False
    for method in ("search", "random"):
        if method not in h5:
            continue
        g = h5[method]
        colour, label = styles[method]
        repeat = np.asarray(g["repeat"][:])
        sim = np.asarray(g["simulation"][:])
        best = np.asarray(g["best_so_far"][:])
        confirmed = np.asarray(g["confirmed"][:]) > 0.5
        stats = summary.get(method, {})
        first = True
        for r in np.unique(repeat):
            sel = repeat == r
            lab = None
            if first:
                lab = (f"{label}: falsified {stats.get('falsified', 0)}/{stats.get('runs', 0)} runs")
                if stats.get("median_simulations_to_falsify") is not None:
                    lab += f", median {stats['median_simulations_to_falsify']:g} simulations"
            ax.step(sim[sel], best[sel], where="post", color=colour, lw=1.2, alpha=0.75, label=lab)
            if "phase" in g and "measure" in g:
                # Warm starts (phase 0: the worst samples of --from) come first in every search.
                warm = sel & (np.asarray(g["phase"][:]) == 0)
                if warm.any():
                    ax.plot(sim[warm], np.asarray(g["measure"][:])[warm], "D", ms=4.5, mfc="none",
                            color=colour, mew=1.0,
                            label=None if warm_marked else
                            f"warm start: one of the {int(warm.sum())} worst samples of --from, evaluated first")
                    warm_marked = True
            hit = np.flatnonzero(confirmed[sel])
            if hit.size:
                i = hit[0]
                ax.plot(sim[sel][i], best[sel][i], "*", ms=11, color=colour, mec="black", mew=0.6,
                        label=None if starred else f"{hit_label} (one per run)")
                starred = True
            first = False
    threshold = summary.get("threshold", 1.0)
    scale = summary.get("bound_scale", 1.0)
    what = summary.get("measure", "measure")
    tlabel = f"threshold {threshold:g}"
    if scale != 1.0:
        tlabel += f" (bound scaled by {scale:g}: a planted violation)"
    ax.axhline(threshold, color="tab:red", ls="--", lw=1.2, label=tlabel)
    ax.set_xscale("log")
    ax.set_xlabel("simulations")
    ylabel = f"best {what} so far"
    if scale != 1.0:
        ylabel = f"best {what} / {scale:g} so far"
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    fig.suptitle(f"{summary.get('study', '')}: falsification with {summary.get('algorithm')} + "
                 f"{summary.get('local')} against random sampling, budget {summary.get('budget')} "
                 f"simulations per run"
                 + ("\nevery run outside Theorem 1: " + summary["outside_theorem"] if summary.get("outside_theorem") else ""),
                 fontsize="medium")
    return fig


def falsify_figures(h5, h5_path):
    """The best-so-far figure of a falsification run."""
    if "search" not in h5 or "summary_json" not in h5.attrs:
        raise NotOurs("trackbound/falsify file without /search or summary_json")
    yield "falsification", fig_falsification(h5), None


# ---------------------------------------------------------------- main

# Per file format: a generator of (name, figure, rect) for every figure the file gives, name the
# suffix of its file name (figure_path) and rect the area tight_layout keeps for the axes.
FIGURES = {
    "trackbound/hysteresis": hysteresis_figures,
    "trackbound/simulate": simulate_figures,
    "trackbound/study": study_figures,
    "trackbound/tune": tune_figures,
    "trackbound/falsify": falsify_figures,
}


# The newest layout these scripts read (the root attribute format_version, docs/hdf5-schema.md).
FORMAT_VERSION = 2


def open_results(h5_path):
    """(open h5py file, its format) of a trackbound results file with figures, else NotOurs."""
    try:
        h5 = h5py.File(h5_path, "r")
    except OSError as err:
        raise NotOurs(f"damaged or incomplete results file: h5py cannot open it ({err})") from err
    fmt = read_format(h5)
    if fmt is None or not fmt.startswith(FORMAT_PREFIX):
        h5.close()
        raise NotOurs("not a trackbound result (no root attribute format = trackbound/...)")
    if fmt not in FIGURES:
        h5.close()
        raise NotOurs(f"format '{fmt}' has no figures (known: {', '.join(FIGURES)})")
    # A newer trackbound may lay the file out otherwise: refused, not misread (hdf5-schema.md).
    version = h5.attrs.get("format_version", 1)
    if not isinstance(version, (int, np.integer)) or not 1 <= int(version) <= FORMAT_VERSION:
        h5.close()
        raise NotOurs(f"written by a newer trackbound (format_version {version}); this one reads format "
                      f"versions 1 to {FORMAT_VERSION}")
    return h5, fmt


def plot_file(h5_path):
    """Draw every figure of one results file into the staging area; returns their paths."""
    h5, fmt = open_results(h5_path)
    with h5, reading():
        return [save(fig, figure_path(h5_path, name), rect=rect)
                for name, fig, rect in FIGURES[fmt](h5, h5_path)]


def parse_size(text):
    parts = text.split(",")
    try:
        w, h = (float(x) for x in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not W,H in inches (e.g. 6.5,4)") from None
    if not (0.5 <= w <= 50 and 0.5 <= h <= 50):
        raise argparse.ArgumentTypeError(f"'{text}': width and height must be in [0.5, 50] inches")
    return (w, h)


def parse_dpi(text):
    try:
        dpi = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if not 20 <= dpi <= 1200:
        raise argparse.ArgumentTypeError(f"{dpi}: dpi must be in [20, 1200]")
    return dpi


class Parser(argparse.ArgumentParser):
    """Bad arguments end with "NAME: error: ..." and the bad-input exit code, as the C++ CLI's."""

    def __init__(self, name, **kwargs):
        super().__init__(**kwargs)
        self.tool = name

    def error(self, message):
        print(f"{self.tool}: error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def main(argv):
    parser = Parser("trackbound_plot", prog=os.path.basename(argv[0]), description="figures of a trackbound results file")
    parser.add_argument("file")
    parser.add_argument("-o", "--output-dir", default=None, help="directory for the figures (default: beside FILE)")
    parser.add_argument("--format", choices=("png", "svg", "pdf"), default="png")
    parser.add_argument("--dpi", type=parse_dpi, default=DPI)
    parser.add_argument("--size", type=parse_size, default=None, help="W,H in inches for every figure")
    parser.add_argument("--force", action="store_true", help="replace existing figure files")
    args = parser.parse_args(argv[1:])
    Options.directory, Options.format, Options.dpi = args.output_dir, args.format, args.dpi
    Options.size, Options.force = args.size, args.force
    stop_on_signals()
    out = args.output_dir
    if out is not None and (os.path.lexists(out) and not os.path.isdir(out)):
        # makedirs said only "File exists" here.
        what = (f"a symbolic link to '{os.readlink(out)}', which is not a directory" if os.path.islink(out)
                else "not a directory")
        print(f"trackbound_plot: error: -o '{out}' is {what}: plot writes its figures into a directory "
              "(and makes it if it does not exist); nothing was written", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        plot_file(args.file)
        commit_staged()
    except Exists as err:
        print(f"trackbound_plot: error: already there: {err} (use --force to replace them; "
              "nothing was written)", file=sys.stderr)
        return EXIT_BAD_INPUT
    except NotOurs as err:
        discard_staged()
        print(f"trackbound_plot: error: '{args.file}': {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Interrupted as err:
        discard_staged()
        print(f"trackbound_plot: interrupted ({err.name}) before it ended; nothing was written",
              file=sys.stderr)
        return 128 + err.signum
    except OSError as err:
        discard_staged()
        # An unwritable directory, a full disk, a file h5py cannot read: say which, no traceback.
        where = f" '{err.filename}'" if getattr(err, "filename", None) else ""
        print(f"trackbound_plot: error:{where} {err.strerror or err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BaseException:
        discard_staged()
        raise
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
