"""Draw the paper's Section 4 figures from a trackbound HDF5 results file.

Usage:  python3 trackbound_plot.py FILE.h5

A "trackbound/hysteresis" file gives Fig. 1 (the loop u against v of (2)).
A "trackbound/simulate" file gives five figures: state against reference,
tracking error (linear and log scale, the log one with the bound (34)),
parameter estimate theta_hat, and the control v / actuator output u.
They are numbered as in the paper (example1: 2-5, example2: 6-9; any
other run: a-e). Each PNG is written next to FILE.h5 as
<stem>_fig<N>_<what>.png and its path is printed on its own line.
Exit status: 0 on success, 2 when FILE.h5 is not a trackbound result.
"""

import os
import sys

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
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


# ---------------------------------------------------------------- reading


def text(value):
    """An HDF5 string attribute as str (h5py may hand back bytes)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return text(value[()])
    return str(value)


def read_format(h5):
    """The root 'format' attribute, or None when it is missing."""
    return text(h5.attrs["format"]) if "format" in h5.attrs else None


def read_traces(group):
    """All datasets of a traces group: name -> (array, units)."""
    traces = {}
    for name, ds in group.items():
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


def with_units(label, units):
    return f"{label} [{units}]" if units else label


def time_axis(ax, t, units):
    """Time axis over the whole horizon, with a grid."""
    ax.set_xlim(t[0], t[-1])
    ax.set_xlabel(with_units("time t", units))
    ax.grid(True, alpha=0.4)


def headroom(ax, fraction=0.25):
    """Extend the y range upwards so an upper legend does not sit on the curves."""
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + fraction * (high - low))


def save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    print(path)
    return path


def out_path(h5_path, number, what):
    stem, _ = os.path.splitext(h5_path)
    return f"{stem}_fig{number}_{what}.png"


# ---------------------------------------------------------------- Fig. 1


def plot_hysteresis_file(h5, h5_path):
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
    return [save(fig, out_path(h5_path, "1", "hysteresis"))]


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
    fig.suptitle(f"Fig. {number}: {run['_label']}: {what}")
    return fig


def fig_error(run, number):
    """Tracking error components e_i(t) on a linear scale."""
    t, t_units = run["t"]
    e, units = run["e"]
    e = as_columns(e)
    n = e.shape[1]
    comp = component_units(units, n)
    fig, ax = plt.subplots(figsize=FIGSIZE)
    for i in range(n):
        name = "$e$" if n == 1 else f"$e_{i + 1}$"
        ax.plot(t, e[:, i], lw=1.2, label=with_units(name, comp[i]))
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylabel(with_units("tracking error e", comp[0]) if n == 1 else "tracking errors $e_i$")
    time_axis(ax, t, t_units)
    ax.legend(loc="upper right")
    ax.set_title(f"Fig. {number}: {run['_label']}: tracking error{'s' if n > 1 else ''}")
    return fig


def log_limits(values, bound):
    """Y range of the log plot: from the smallest positive error to above the bound."""
    pos = np.concatenate([values[values > 0], bound[bound > 0]])
    if pos.size == 0:
        return None
    low = max(pos.min(), pos.max() * 1e-14)
    return low / 2.0, pos.max() * 2.0


def fig_error_log(run, number, summary):
    """||e(t)|| on a log scale with the exponential bound (34)."""
    t, t_units = run["t"]
    en, units = run["e_norm"]
    bound, _ = run["B"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.semilogy(t, np.where(en > 0, en, np.nan), lw=1.0, label="||e(t)||")
    ax.semilogy(t, np.where(bound > 0, bound, np.nan), "r--", lw=1.4,
                label="bound (34), certified d0")
    limits = log_limits(en, bound)
    if limits:
        ax.set_ylim(*limits)
    ax.set_ylabel(with_units("||e(t)||", units))
    time_axis(ax, t, t_units)
    ax.grid(True, which="minor", alpha=0.15)
    ax.legend(loc="lower left")
    ratio = summary.get("bound_ratio_max")
    ratio_text = f", max ||e||/bound = {float(ratio):.3g}" if ratio is not None else ""
    ax.set_title(f"Fig. {number}: {run['_label']}: tracking error, log scale{ratio_text}")
    return fig


def fig_theta_hat(run, number):
    """The adaptive estimate theta_hat(t) of (22)."""
    t, t_units = run["t"]
    th, units = run["theta_hat"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, th, lw=1.4, label=r"$\hat{\theta}$")
    ax.set_ylabel(with_units(r"$\hat{\theta}$", units))
    time_axis(ax, t, t_units)
    ax.set_title(f"Fig. {number}: {run['_label']}: parameter estimate")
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
    fig.suptitle(f"Fig. {number}: {run['_label']}: designed input v and actual input u")
    return fig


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
    fig.suptitle(f"Fig. {number}: {run['_label']}: designed input v and dead-zone region")
    return fig


def control_plain(run, number):
    """v against t (no actuator nonlinearity)."""
    t, t_units = run["t"]
    v, v_units = run["v"]
    fig, ax = plt.subplots(figsize=FIGSIZE)
    ax.plot(t, v, lw=0.9)
    ax.set_ylabel(with_units("designed input v", v_units))
    time_axis(ax, t, t_units)
    ax.set_title(f"Fig. {number}: {run['_label']}: designed input v")
    return fig


def fig_control(run, number, params):
    actuator = params.get("actuator", "none")
    if actuator == "hysteresis":
        return control_hysteresis(run, number)
    if actuator == "deadzone":
        return control_deadzone(run, number, params)
    return control_plain(run, number)


def run_label(name):
    """'example1' -> 'Example 1'; other names as they are."""
    if name.startswith("example") and name[7:].isdigit():
        return f"Example {name[7:]}"
    return name or "run"


def plot_simulate_file(h5, h5_path):
    """Figs. 2-5 / 6-9 / a-e of a closed-loop run."""
    params = attrs_dict(h5["parameters"])
    summary = attrs_dict(h5["summary"]) if "summary" in h5 else {}
    run = read_traces(h5["traces"])
    name = params.get("name", "")
    run["_label"] = run_label(name)
    numbers = PAPER_NUMBERS.get(name, OTHER_NUMBERS)
    makers = [
        ("state", lambda nr: fig_state(run, nr)),
        ("error", lambda nr: fig_error(run, nr)),
        ("error_log", lambda nr: fig_error_log(run, nr, summary)),
        ("theta_hat", lambda nr: fig_theta_hat(run, nr)),
        ("control", lambda nr: fig_control(run, nr, params)),
    ]
    return [save(make(nr), out_path(h5_path, nr, what))
            for (what, make), nr in zip(makers, numbers)]


# ---------------------------------------------------------------- main

PLOTTERS = {
    "trackbound/hysteresis": plot_hysteresis_file,
    "trackbound/simulate": plot_simulate_file,
}


def plot_file(h5_path):
    """Write every figure of one results file; returns the PNG paths."""
    try:
        h5 = h5py.File(h5_path, "r")
    except OSError as err:
        raise NotOurs(f"cannot open as HDF5 ({err})") from err
    with h5:
        fmt = read_format(h5)
        if fmt is None or not fmt.startswith(FORMAT_PREFIX):
            raise NotOurs("not a trackbound result (no root attribute format = trackbound/...)")
        if fmt not in PLOTTERS:
            raise NotOurs(f"format '{fmt}' has no figures (known: {', '.join(PLOTTERS)})")
        return PLOTTERS[fmt](h5, h5_path)


def main(argv):
    if len(argv) != 2:
        print(f"usage: {os.path.basename(argv[0])} FILE.h5", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        plot_file(argv[1])
    except NotOurs as err:
        print(f"trackbound_plot: error: '{argv[1]}': {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
