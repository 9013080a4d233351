"""End-to-end tests of the trackbound executable: JSON keys, exit codes, HDF5 read by h5py, plots.

Usage: test_cli.py PATH/TO/trackbound WORKDIR
"""

import importlib.util
import json
import re
import os
import shutil
import signal
import stat
import subprocess
import sys
import time
import unittest

import h5py
import numpy as np

EXE = None
WORK = None

# One vocabulary: simulate --json uses the names of the study's per-sample datasets.
REQUIRED_KEYS = {"e_norm_final", "e_norm_max_after_transient", "theta_hat_final", "v_abs_max",
                 "ratio_certified", "ratio_certified_after_transient", "ratio_empirical", "v_ratio",
                 "theta_tilde_ratio", "class", "first_class", "decision", "d0_certified", "d0_empirical",
                 "deviation_max", "deviation_band", "error_floor_final", "rhs_evals", "steps", "status",
                 "wall_s"}


def run(*args):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=WORK)


def simulate_json(*args):
    p = run("simulate", "--json", *args)
    return p, (json.loads(p.stdout) if p.stdout.strip().startswith("{") else None)


PLOT_SCRIPT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "src", "plot",
                           "trackbound_plot.py")


def fresh_dir(name):
    """WORK/name, emptied (made if missing); returns its path."""
    where = os.path.join(WORK, name)
    shutil.rmtree(where, ignore_errors=True)
    os.makedirs(where)
    return where


def quick_results(test, path, *extra):
    """`run studies/quick.toml -q -o path` (with extra flags), asserted to succeed; returns path."""
    p = run("run", os.path.join(STUDIES, "quick.toml"), "-q", *extra, "-o", path)
    test.assertEqual(p.returncode, 0, p.stderr)
    return path


def shipped_study_with(source, path, *replace):
    """studies/<source> with each (old, new) of replace applied (old must be there), written to
    path (its directory made); returns path."""
    with open(os.path.join(STUDIES, source)) as f:
        text = f.read()
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "w") as f:
        f.write(text)
    return path


def plot_module():
    """The plotting script as a module, to look inside the figures it draws."""
    spec = importlib.util.spec_from_file_location("trackbound_plot", PLOT_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def figure_texts(fig):
    """Every legend entry and legend title, axes title, text in an axes and suptitle of a
    matplotlib figure."""
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    texts = [t.get_text() for leg in legends for t in leg.get_texts()]
    texts += [leg.get_title().get_text() for leg in legends]
    texts += [ax.get_title() for ax in fig.axes]
    texts += [t.get_text() for ax in fig.axes for t in ax.texts]
    if fig._suptitle is not None:
        texts.append(fig._suptitle.get_text())
    return texts


def plotted(test, p, suffixes, min_bytes=10000):
    """`plot` succeeded and printed one PNG path per line, the paths ending in suffixes, each
    file there and larger than min_bytes."""
    test.assertEqual(p.returncode, 0, p.stderr)
    lines = p.stdout.strip().splitlines()
    test.assertEqual(len(lines), len(suffixes), lines)
    for line, suffix in zip(lines, suffixes):
        test.assertTrue(line.endswith(suffix), (line, suffix))
        path = os.path.join(WORK, line)
        test.assertGreater(os.path.getsize(path), min_bytes, path)
    return [os.path.join(WORK, line) for line in lines]


def has_colour(png, rgb, tolerance=0.03):
    """True when some pixel of the PNG is within tolerance of the colour rgb (0-1 floats)."""
    import matplotlib.image
    pixels = matplotlib.image.imread(png)[..., :3]
    return bool(np.any(np.all(np.abs(pixels - np.asarray(rgb)) < tolerance, axis=-1)))


class SimulateTest(unittest.TestCase):
    def test_a_deviation_just_above_its_band_is_said_not_to_be_a_break(self):
        # Example 1's max |u - c v| ends 3.6e-6 above Lemma 1's band, within the check's
        # tolerance; the summary printed both numbers and left max > band unexplained.
        p, j = simulate_json("--example", "1", "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertGreater(j["deviation_max"], j["deviation_band"])
        self.assertEqual(j["invariant_break"], "none")
        human = run("simulate", "--example", "1", "--no-output")
        line = [x for x in human.stdout.splitlines() if "Lemma 1 band" in x]
        self.assertEqual(len(line), 1, human.stdout)
        over = j["deviation_max"] - j["deviation_band"]
        self.assertIn(f"(above it by {over:.2g}, {over / j['deviation_band']:.2g} of the band: within the "
                      "check's tolerance (docs/theory.md \u00a710), not a break)", line[0])

    def test_examples_meet_the_acceptance_criteria(self):
        for example in ("1", "2"):
            with self.subTest(example=example):
                out = os.path.join(WORK, f"ex{example}.h5")
                p, j = simulate_json("--example", example, "-o", out)
                self.assertEqual(p.returncode, 0, p.stderr)
                self.assertTrue(REQUIRED_KEYS <= set(j), REQUIRED_KEYS - set(j))
                self.assertEqual(j["status"], "reached_end")
                self.assertLess(j["e_norm_final"], 1e-3)
                self.assertLess(j["ratio_certified"], 1.0)
                self.assertEqual(j["class"], "holds")
                self.assertLessEqual(j["d0_empirical"], j["d0_certified"])
                self.assertGreater(j["rhs_evals"], 0)
                # No reading built on the false premise of a gap in (30).
                self.assertFalse([k for k in j if "corrected" in k or "r_bar" in k])
                self.assertNotIn("corrected", p.stdout)
                # 100x tighter tolerances, and the explicit integrator: 1e-4 relative.
                _, tight = simulate_json("--example", example, "--rtol", "1e-9", "--atol", "1e-12",
                                         "--no-output")
                _, rk = simulate_json("--example", example, "--method", "dopri5", "--no-output",
                                      "--max-steps", "50000000")
                # The default is the NDF; CVODE is selectable (also by its old name, bdf).
                self.assertEqual(j["method"], "ndf")
                _, cv = simulate_json("--example", example, "--method", "cvode", "--no-output")
                _, bdf = simulate_json("--example", example, "--method", "bdf", "--no-output")
                self.assertEqual(cv["method"], "cvode")
                self.assertEqual(bdf["method"], "cvode")
                self.assertEqual(bdf["theta_hat_final"], cv["theta_hat_final"])
                for other in (tight, rk, cv):
                    self.assertEqual(other["status"], "reached_end")
                    rel = abs(other["theta_hat_final"] / j["theta_hat_final"] - 1.0)
                    self.assertLess(rel, 1e-4)

    def test_hdf5_file_reads_in_h5py(self):
        out = os.path.join(WORK, "ex2_h5py.h5")
        p = run("simulate", "--example", "2", "-o", out)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("reached_end", p.stdout)
        self.assertIn(out, p.stdout)
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["format"], "trackbound/simulate")
            tr = f["traces"]
            n = len(tr["t"])
            self.assertEqual(n, 2001)
            self.assertEqual(tr["X"].shape, (n, 2))
            self.assertEqual(tr["e"].shape, (n, 2))
            for name in ("t", "X", "X_d", "e", "e_norm", "theta_hat", "v", "u", "f", "B"):
                self.assertIn("units", tr[name].attrs, name)
                self.assertIn("description", tr[name].attrs, name)
            # e is the integrated state and X = e + X_d: X − X_d gives e back to the rounding of X.
            e = tr["X"][:] - tr["X_d"][:]
            np.testing.assert_allclose(tr["e"][:], e, rtol=0, atol=4 * np.finfo(float).eps * np.abs(tr["X"][:]).max())
            np.testing.assert_allclose(tr["e_norm"][:], np.linalg.norm(tr["e"][:], axis=1), rtol=1e-14)
            self.assertIn("deviation", tr)
            self.assertTrue(np.all(tr["e_norm"][:] <= tr["B"][:]))
            self.assertAlmostEqual(f["theorem"].attrs["d0_certified"], 3.1, places=12)
            self.assertEqual(f["parameters"].attrs["control_sign"], "minus")
            P = f["theorem"]["P"][:]
            np.testing.assert_allclose(P, [[5.8617, 3.0586], [3.0586, 5.5584]], atol=5e-5)

    def test_printed_sign_diverges_and_says_so(self):
        p, j = simulate_json("--example", "1", "--printed-sign", "--no-output",
                             "--max-steps", "20000")
        self.assertEqual(p.returncode, 1)
        self.assertNotEqual(j["status"], "reached_end")
        self.assertGreater(j["ratio_certified"], 1.0)
        self.assertNotEqual(j["class"], "holds")

    def test_maxima_do_not_depend_on_the_output_grid(self):
        # Acceptance: Example 1's max ratio with output_dt 0.05 within 0.2% of a 0.001 s grid.
        _, coarse = simulate_json("--example", "1", "--output-dt", "0.05", "--no-output")
        _, fine = simulate_json("--example", "1", "--output-dt", "0.001", "--no-output")
        for key in ("ratio_certified", "ratio_certified_after_transient", "v_ratio", "d0_empirical", "v_abs_max"):
            self.assertAlmostEqual(coarse[key] / fine[key], 1.0, delta=2e-3, msg=key)
        self.assertGreater(coarse["ratio_certified"], 0.2795)  # the 0.05 s grid alone read 0.2740

    def test_bad_input_exits_2_and_writes_nothing(self):
        out = os.path.join(WORK, "must_not_exist.h5")
        cases = [
            (["--example", "3"], "example"),
            (["--rtol", "-1"], "integrator.rtol"),
            (["--atol", "0"], "integrator.atol"),
            (["--max-steps", "0"], "integrator.max_steps"),
            (["--method", "rk4"], "method"),
            (["--horizon", "-5"], "horizon"),
            (["--bogus"], "bogus"),
        ]
        for args, needle in cases:
            with self.subTest(args=args):
                p = run("simulate", "-o", out, *args)
                self.assertEqual(p.returncode, 2, p.stdout + p.stderr)
                self.assertIn(needle, p.stderr)
                self.assertEqual(len(p.stderr.strip().splitlines()), 1, p.stderr)
                self.assertTrue(p.stderr.startswith("trackbound simulate: error:"), p.stderr)
                self.assertFalse(os.path.exists(out))
                self.assertFalse(os.path.exists(out + ".partial"))


STUDIES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "studies")
STUDY_KEYS = {"samples", "classes", "first_run_classes", "decision_table", "groups", "runs_per_s",
              "wall_s", "violations", "worst", "excluded", "reruns"}


class StudyTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.quick = os.path.join(STUDIES, "quick.toml")
        cls.out1 = os.path.join(WORK, "quick_t1.h5")
        cls.out2 = os.path.join(WORK, "quick_t2.h5")
        cls.p1 = run("run", cls.quick, "-o", cls.out1, "--threads", "1", "--json")
        cls.p2 = run("run", cls.quick, "-o", cls.out2, "--threads", "2", "--json")

    def test_run_prints_the_summary_json(self):
        self.assertEqual(self.p1.returncode, 0, self.p1.stderr)
        j = json.loads(self.p1.stdout)
        self.assertTrue(STUDY_KEYS <= set(j), STUDY_KEYS - set(j))
        self.assertEqual(j["samples"], 40)
        self.assertEqual(sum(j["classes"].values()), 40)
        self.assertNotIn("40/40", self.p1.stderr)  # no progress line when stderr is not a terminal
        up = j["violations"]["certified"]["clopper_pearson_upper_95"]
        n = j["conclusive_runs"]
        self.assertEqual(n, j["classes"]["holds"] + j["classes"]["violates_certified"]
                         + j["classes"]["violates_empirical_only"])
        if j["violations"]["certified"]["count"] == 0:
            self.assertAlmostEqual(up, 1 - 0.05 ** (1 / n), places=12)
        # The implementations of the first runs and of the confirmation runs, never the same.
        self.assertEqual((j["first_method"], j["confirmation_method"]), ("ndf", "cvode"))
        # The sentence rounds the bound up to 3 significant digits (0.0722 for 0.072157...), so
        # that it stays true as printed; it printed all 16 digits.
        m = re.search(r"rate below ([0-9.e+-]+) with 95% confidence", j["violations"]["certified"]["statement"])
        self.assertIsNotNone(m, j["violations"]["certified"]["statement"])
        self.assertGreaterEqual(float(m.group(1)), up)
        self.assertLess(float(m.group(1)), up * 1.01)
        self.assertLessEqual(len(m.group(1).replace("0.", "").lstrip("0").replace(".", "")), 3)
        # Every row of the decision table is reported, and the rows account for every sample.
        rows = j["decision_table"]
        self.assertEqual([r["row"] for r in rows], list(range(1, 14)))
        self.assertEqual(sum(r["count"] for r in rows), 40)
        self.assertEqual(j["groups"]["theorem_applies"]["count"], n)
        self.assertIn("ratio_certified_after_transient", j["groups"]["theorem_applies"]["quantiles"])
        self.assertFalse([k for k in j["groups"]["theorem_applies"]["quantiles"] if "corrected" in k])

    def test_thread_count_does_not_change_per_sample_datasets(self):
        with h5py.File(self.out1, "r") as a, h5py.File(self.out2, "r") as b:
            self.assertEqual(set(a["samples"]), set(b["samples"]))
            for name in a["samples"]:
                np.testing.assert_array_equal(a["samples"][name][:], b["samples"][name][:], err_msg=name)
            np.testing.assert_array_equal(a["envelope/e_norm_samples"][:], b["envelope/e_norm_samples"][:])

    def test_results_file_reads_in_h5py(self):
        with h5py.File(self.out1, "r") as f:
            self.assertEqual(f.attrs["format"], "trackbound/study")
            self.assertEqual(f.attrs["complete"], 1)
            with open(self.quick) as sf:
                self.assertEqual(f.attrs["study_text"], sf.read())
            cols = {k: f["samples"][k][:] for k in f["samples"]}  # what pandas.DataFrame takes
            self.assertTrue(all(len(v) == 40 for v in cols.values()))
            for name in ("b", "m", "b_r", "theta_hat0", "x0_1", "ratio_certified", "class", "status"):
                self.assertIn(name, cols)
                self.assertIn("description", f["samples"][name].attrs)
            self.assertTrue(np.all((cols["b"] >= 0.7) & (cols["b"] <= 1.3)))
            self.assertTrue(set(np.unique(cols["theta_hat0"])) <= {0.0, 0.5, 1.0})
            # LHS: one b per stratum of width 0.6/40.
            strata = np.floor((cols["b"] - 0.7) / 0.6 * 40).astype(int)
            self.assertEqual(len(set(strata)), 40)
            env = f["envelope"]
            g = len(env["t"])
            self.assertEqual(g, 51)
            self.assertEqual(env["e_norm_samples"].shape, (40, g))
            # Every dataset is checksummed; all but the envelope of the samples are compressed.
            self.assertIsNone(env["e_norm_samples"].compression)
            self.assertTrue(env["e_norm_samples"].fletcher32)
            self.assertEqual(f["samples"]["ratio_certified"].compression, "gzip")
            self.assertTrue(f["samples"]["ratio_certified"].fletcher32)
            self.assertTrue(np.all(env["e_norm_q05"][:] <= env["e_norm_q95"][:]))
            self.assertIn("traces", f["nominal"])
            self.assertEqual(len(f["worst"]), 3)
            r1 = f["worst/rank_1"].attrs["ratio_certified"]
            self.assertAlmostEqual(r1, np.nanmax(cols["ratio_certified"]), places=14)

    def test_every_dataset_and_key_is_documented(self):
        # docs/hdf5-schema.md stays true to the code: every per-sample dataset of a study file
        # and every key of simulate --json is named there.
        doc_path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "hdf5-schema.md")
        with open(doc_path) as f:
            doc = f.read()
        with h5py.File(self.out1, "r") as f:
            params = {"b", "m", "b_r", "theta_hat0", "x0_1"}
            missing = [k for k in f["samples"] if k not in params and f"`{k}`" not in doc]
        self.assertEqual(missing, [])
        _, j = simulate_json("--example", "1", "--no-output")
        self.assertEqual([k for k in j if f"`{k}`" not in doc], [])

    def test_plot_draws_the_study_figures(self):
        p = run("plot", self.out1)
        plotted(self, p, ("quick_t1_envelope.png", "quick_t1_ratio_hist.png",
                          "quick_t1_ratio_vs_params.png"))
        # Every run holds: one envelope panel, and no orange (the assumption_not_met colour).
        self.assertFalse(has_colour(os.path.join(WORK, "quick_t1_envelope.png"), (1.0, 0.498, 0.055)))
        tp = plot_module()
        with h5py.File(self.out1, "r") as f:
            study = tp.Study(f, self.out1)
            fig = tp.fig_study_envelope(study)
            self.assertEqual(len(fig.axes), 1)
            self.assertIn("theorem applies 40, assumptions not met 0, undecided 0",
                          fig._suptitle.get_text())
            fig, _ = tp.fig_study_ratio_hist(study)
            titles = [ax.get_title() for ax in fig.axes]
            self.assertEqual(len(titles), 2)
            self.assertIn("ratio_certified_after_transient", titles[1])

    def test_provenance_attributes(self):
        with h5py.File(self.out1, "r") as f:
            for key in ("tool_version", "git_revision", "study_hash", "seed", "library_versions", "machine"):
                self.assertIn(key, f.attrs)
            self.assertIn("hardware threads", f.attrs["machine"])
            # The revision of the code that wrote the file, not of an older configure.
            head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True,
                                  cwd=os.path.dirname(os.path.abspath(__file__)))
            if head.returncode == 0:
                self.assertEqual(f.attrs["git_revision"], head.stdout.strip())
            self.assertIn("SUNDIALS 6.", f.attrs["library_versions"])
            self.assertIn("oneTBB", f.attrs["library_versions"])

    def test_summary_command(self):
        p = run("summary", self.out1, "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(json.loads(p.stdout)["samples"], 40)
        p = run("summary", self.out1)
        self.assertIn("classes", p.stdout)
        self.assertIn("with 95% confidence", p.stdout)
        p = run("summary", os.path.join(WORK, "ex2_h5py.h5") if os.path.exists(os.path.join(WORK, "ex2_h5py.h5")) else self.quick)
        self.assertEqual(p.returncode, 2)

    def test_replay_reproduces_a_sample_bit_for_bit(self):
        out = os.path.join(WORK, "replay17.h5")
        p = run("replay", self.out1, "--sample", "17", "-o", out, "--json")
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        j = json.loads(p.stdout)
        self.assertTrue(j["identical"], j["differing"])
        with h5py.File(self.out1, "r") as f, h5py.File(out, "r") as r:
            self.assertEqual(r.attrs["format"], "trackbound/simulate")
            self.assertEqual(j["row"]["ratio_certified"], f["samples/ratio_certified"][17])
            self.assertEqual(r["parameters"].attrs["b"], f["samples/b"][17])
        p = run("replay", self.out1, "--sample", "40")
        self.assertEqual(p.returncode, 2)
        self.assertIn("sample", p.stderr)

    def test_replay_of_a_file_from_other_code_says_both_revisions(self):
        # A row written by another revision can differ because the code changed (a verdict rule,
        # the integrator): replay says so, with both revisions, instead of only "DIFFERS".
        where = fresh_dir("replay_other_code")
        other = os.path.join(where, "other.h5")
        shutil.copy(self.out1, other)
        p = run("replay", other, "--sample", "3", "--no-output", "--json")
        self.assertEqual(p.returncode, 0, p.stdout + p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual(j["written_by_revision"], j["replayed_by_revision"])
        with h5py.File(other, "r+") as f:
            f.attrs["git_revision"] = "0123456789ab"
            column = f["samples/e_norm_final"]
            column[3] = column[3] * 2.0  # as if the code had computed it differently
        p = run("replay", other, "--sample", "3", "--no-output", "--json")
        self.assertEqual(p.returncode, 1, p.stdout + p.stderr)  # differs
        j = json.loads(p.stdout)
        self.assertEqual(j["differing"], ["e_norm_final"])
        self.assertEqual(j["written_by_revision"], "0123456789ab")
        self.assertNotEqual(j["replayed_by_revision"], "0123456789ab")
        p = run("replay", other, "--sample", "3", "--no-output")
        self.assertEqual(p.returncode, 1, p.stdout + p.stderr)  # differs
        self.assertIn("DIFFERS from the stored row", p.stdout)
        self.assertIn("written by trackbound revision 0123456789ab", p.stdout)
        self.assertIn("a change of the code between them", p.stdout)

    def test_simulate_runs_the_nominal_point(self):
        p, j = simulate_json(self.quick, "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(j["status"], "reached_end")
        self.assertEqual(j["horizon"], 5.0)  # from the study's [simulation]

    def test_a_hold_within_a_factor_2_of_the_bound_is_left_to_the_rerun(self):
        # One sample of studies/example2_design_grid.toml (sigma2 = 0.2, l = 1): its first run
        # holds at 0.80 of the bound, beyond the floor but within the factor
        # 1 + kSingleRunMargin = 2 a single integration must keep (docs/theory.md section 9), so
        # the rerun decides (row 7). Before the rule it held on the first run alone (row 1).
        path = os.path.join(fresh_dir("near_bound"), "near_bound.toml")
        with open(path, "w") as f:
            f.write(NEAR_BOUND_STUDY)
        p, j = simulate_json(path, "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertTrue(0.5 < j["ratio_certified"] < 0.9, j["ratio_certified"])
        self.assertEqual(j["first_class"], "inconclusive")
        self.assertEqual(j["t_unresolved"], 0.0)  # the window of the sup at t = 0.02 s
        self.assertEqual(j["rerun_class"], "holds")
        self.assertEqual(j["class"], "holds")
        self.assertEqual(j["decision"], 7)
        p = run("simulate", path, "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("decision table row 7: rerun holds", p.stdout)
        self.assertIn("within a factor 2 below it on one integration", p.stdout)

    def test_bad_study_exits_2_and_writes_nothing(self):
        bad = os.path.join(WORK, "bad_study.toml")
        with open(self.quick) as f:
            text = f.read().replace("samples = 40", "samples = 0")
        with open(bad, "w") as f:
            f.write(text)
        out = os.path.join(WORK, "bad_out.h5")
        p = run("run", bad, "-o", out)
        self.assertEqual(p.returncode, 2)
        self.assertIn("bad_study.toml:5", p.stderr)
        self.assertIn("study.samples", p.stderr)
        self.assertFalse(os.path.exists(out))
        self.assertFalse(os.path.exists(out + ".partial"))
        p = run("run", os.path.join(WORK, "no_such.toml"))
        self.assertEqual(p.returncode, 2)


def same_samples(test, a_path, b_path):
    with h5py.File(a_path, "r") as a, h5py.File(b_path, "r") as b:
        test.assertEqual(set(a["samples"]), set(b["samples"]))
        for name in a["samples"]:
            np.testing.assert_array_equal(a["samples"][name][:], b["samples"][name][:], err_msg=name)
        np.testing.assert_array_equal(a["envelope/e_norm_samples"][:], b["envelope/e_norm_samples"][:])
        for name in ("e_norm_q05", "e_norm_q50", "e_norm_q95"):
            np.testing.assert_array_equal(a["envelope"][name][:], b["envelope"][name][:])
        test.assertEqual([a["worst"][k].attrs["sample"] for k in sorted(a["worst"])],
                         [b["worst"][k].attrs["sample"] for k in sorted(b["worst"])])


class ExpressionStudyTest(unittest.TestCase):
    """A plant, reference and disturbance written as expressions (studies/pendulum_friction.toml)."""

    def test_check_prints_the_model_as_read(self):
        p = run("check", os.path.join(STUDIES, "pendulum_friction.toml"))
        self.assertEqual(p.returncode, 0, p.stderr)
        out = p.stdout
        # The plant solved for x'' with the nominal numbers and the signs of (1), as understood.
        self.assertIn("x^(2) = -0.30000000000000004*x2 - 8*sin(x1) - 0.35*tanh(kf * x2)", out)
        self.assertIn("with kf = 10", out)
        self.assertIn("dead zone (3): m = 1, b_r = 0.25, b_l = -0.25", out)
        self.assertIn("x_d(t) = (((0.8 * sin(0.7 * t)) * exp(-0.05 * t)) + (0.4 * tanh(0.5 * (t - 8))))", out)
        self.assertIn("d(t) = (0.1 * sign(sin(0.9 * t)))", out)
        self.assertIn("f of (17):    f = 1 + sqrt((x2)^2 + 1)", out)
        self.assertIn("lambda_min(P) = ", out)
        self.assertIn("certified d0 = ", out)
        self.assertIn("assumptions of Theorem 1 at the nominal point: all hold", out)

    def test_simulate_prints_the_model_it_ran(self):
        p = run("simulate", os.path.join(STUDIES, "pendulum_friction.toml"), "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("  plant (1):    x^(2) = -0.30000000000000004*x2 - 8*sin(x1) - 0.35*tanh(kf * x2)", p.stdout)
        self.assertIn("  reference:    x_d(t) = (((0.8 * sin(0.7 * t))", p.stdout)
        p = run("simulate", "--example", "1", "--no-output")
        self.assertIn("  plant (1):    x^(1) = 1*sigmoid(x1) + 1*u + d(t)", p.stdout)

    def test_run_replay_and_the_model_in_the_file(self):
        out = os.path.join(WORK, "pendulum.h5")
        p = run("run", os.path.join(STUDIES, "pendulum_friction.toml"), "-o", out, "--force", "--json", "-q")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual(j["samples"], 2000)
        self.assertEqual(j["classes"]["holds"], 2000)
        with h5py.File(out, "r") as f:
            model = f.attrs["model"]
            model = model.decode() if isinstance(model, bytes) else model
            self.assertIn("tanh(kf * x2)", model)
            text = f.attrs["study_text"]
            text = text.decode() if isinstance(text, bytes) else text
            self.assertIn('regressors = ["x2", "sin(x1)", "tanh(kf*x2)", "x1*x2"]', text)
        r = run("replay", out, "--sample", "1758", "-o", os.path.join(WORK, "pendulum_1758.h5"), "--force", "--json")
        self.assertEqual(r.returncode, 0, r.stdout + r.stderr)
        self.assertTrue(json.loads(r.stdout)["identical"])
        with h5py.File(os.path.join(WORK, "pendulum_1758.h5"), "r") as f:
            groups = [g for g in f.values() if isinstance(g, h5py.Group) and "model" in g.attrs]
            self.assertTrue(groups, list(f.keys()))
            model = groups[0].attrs["model"]
            model = model.decode() if isinstance(model, bytes) else model
            self.assertIn("tanh(kf * x2)", model)

    def test_examples_written_as_expressions_are_the_same_studies(self):
        for example, samples in ((2, 300), (1, 60)):
            self.same_study("example%d_uncertain" % example, "example%d_expressions" % example, samples)

    def same_study(self, builtin, written, samples):
        # The first samples of a study and of the same study written with expressions: every
        # per-sample dataset is the same bit for bit.
        outs = []
        for name in (builtin, written):
            with open(os.path.join(STUDIES, name + ".toml")) as f:
                text = f.read().replace("samples = 10000", "samples = %d" % samples)
            path = os.path.join(WORK, name + "_part.toml")
            with open(path, "w") as f:
                f.write(text)
            out = os.path.join(WORK, name + "_part.h5")
            p = run("run", path, "-o", out, "--force", "-q")
            self.assertEqual(p.returncode, 0, p.stderr)
            outs.append(out)
        with h5py.File(outs[0], "r") as a, h5py.File(outs[1], "r") as b:
            names = [k for k in a["samples"].keys() if k not in ("wall_s",)]
            self.assertIn("ratio_certified", names)
            self.assertIn("theta_hat_final", names)
            for k in names:
                self.assertIn(k, b["samples"], k)
                x, y = a["samples"][k][()], b["samples"][k][()]
                self.assertEqual(len(x), samples)
                if x.dtype.kind == "f":
                    self.assertTrue(np.array_equal(x, y, equal_nan=True), k)
                else:
                    self.assertTrue(np.array_equal(x, y), k)

    def test_a_sample_whose_reference_has_a_pole_does_not_meet_the_assumptions(self):
        # x_d = 0.8 sin(0.7 t)/(w - t) with w uniform on [5, 45]: a pole inside [0, 20] for the
        # samples with w < 20, whose certified sup of x_d'' is +inf (Assumption 1 fails).
        with open(os.path.join(STUDIES, "pendulum_friction.toml")) as f:
            text = f.read()
        text = text.replace("kf = { uniform = [5, 15] }", "kf = { uniform = [5, 15] }\nw = { uniform = [5, 45] }")
        text = text.replace('x_d = "0.8*sin(0.7*t)*exp(-0.05*t) + 0.4*tanh(0.5*(t - 8))"', 'x_d = "0.8*sin(0.7*t)/(w - t)"')
        text = text.replace("samples = 2000", "samples = 64")
        path = os.path.join(WORK, "pole.toml")
        with open(path, "w") as f:
            f.write(text)
        out = os.path.join(WORK, "pole.h5")
        p = run("run", path, "-o", out, "--force", "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(out, "r") as f:
            w = f["samples"]["w"][()]
            cls = f["samples"]["class"][()]  # codes: 0 holds, 3 assumption_not_met
        self.assertGreater(sum(w < 20), 0)
        for wi, c in zip(w, cls):
            self.assertEqual(c, 3 if wi < 20 else 0, wi)

    def test_bad_expressions_name_line_and_column(self):
        with open(os.path.join(STUDIES, "pendulum_friction.toml")) as f:
            text = f.read()
        bad = os.path.join(WORK, "pendulum_bad.toml")
        with open(bad, "w") as f:
            f.write(text.replace('"x1*x2"', '"x1*x3"'))
        line = next(i + 1 for i, l in enumerate(text.splitlines()) if l.startswith("regressors"))
        column = text.splitlines()[line - 1].index('"x1*x2"') + 1 + 4  # the quote, then x3 at 4
        p = run("check", bad)
        self.assertEqual(p.returncode, 2)
        self.assertIn("pendulum_bad.toml:%d:%d: plant.regressors[3]: unknown symbol 'x3'" % (line, column), p.stderr)
        p = run("run", bad, "-o", os.path.join(WORK, "never.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertFalse(os.path.exists(os.path.join(WORK, "never.h5")))


class ReliabilityTest(unittest.TestCase):
    """Crash safety, resume, interruption and overwrite protection of `run`."""

    @classmethod
    def setUpClass(cls):
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read().replace("samples = 40", "samples = 2400")
        cls.study = os.path.join(WORK, "reliability.toml")
        with open(cls.study, "w") as f:
            f.write(text)
        cls.full = os.path.join(WORK, "reliability_full.h5")
        p = run("run", cls.study, "-o", cls.full, "-q", "--batch", "100")
        assert p.returncode == 0, p.stderr
        cls.rng = np.random.default_rng(12345)

    def start(self, out):
        return subprocess.Popen([EXE, "run", self.study, "-o", out, "-q", "--batch", "100"],
                                cwd=WORK, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def test_sigkill_then_resume_equals_an_uninterrupted_run(self):
        import signal
        import time
        for k, delay in enumerate(self.rng.uniform(0.15, 0.9, size=4)):
            with self.subTest(kill_after_s=round(float(delay), 3)):
                out = os.path.join(WORK, f"killed_{k}.h5")
                proc = self.start(out)
                time.sleep(float(delay))
                proc.send_signal(signal.SIGKILL)
                proc.communicate()
                if proc.returncode == 0:  # finished before the kill: nothing to test at this point
                    same_samples(self, self.full, out)
                    continue
                if not os.path.exists(out + ".partial") and os.path.exists(out):
                    # Killed after the final rename and the partial's removal, before the process
                    # ended (the state "complete" of docs/reliability.md): the results are whole,
                    # and a resume says there is nothing to do.
                    with h5py.File(out, "r") as f:
                        self.assertEqual(f.attrs["complete"], 1)
                    same_samples(self, self.full, out)
                    p = run("run", self.study, "--resume", out, "-q", "--batch", "100")
                    self.assertEqual(p.returncode, 2, p.stderr)
                    self.assertIn("nothing to resume", p.stderr)
                    continue
                if not os.path.exists(out + ".partial"):
                    p = run("run", self.study, "--resume", out, "-q", "--batch", "100")
                    if os.path.exists(out):
                        # Killed before its first rows were safe (a slow build): only the new
                        # file was there, and the resume started over.
                        self.assertEqual(p.returncode, 0, p.stderr)
                        same_samples(self, self.full, out)
                    else:  # killed before it wrote anything: nothing to resume, said so
                        self.assertEqual(p.returncode, 2)
                        self.assertIn("not found", p.stderr)
                    continue
                # The killed file is readable (SWMR read) and holds a finished prefix of rows.
                with h5py.File(out + ".partial", "r", swmr=True) as f:
                    idx = f["samples/index"][:]
                    done = int(np.sum(idx >= 0))  # an integer column: -1 until the row is written
                    np.testing.assert_array_equal(idx[:done], np.arange(done))
                    self.assertTrue(np.all(idx[done:] == -1))
                with h5py.File(self.full, "r") as f:
                    for name in ("ratio_certified", "theta_hat_final", "b"):
                        with h5py.File(out + ".partial", "r", swmr=True) as g:
                            np.testing.assert_array_equal(g["samples"][name][:done], f["samples"][name][:done])
                p = run("run", self.study, "--resume", out, "-q", "--batch", "100")
                self.assertEqual(p.returncode, 0, p.stderr)
                self.assertFalse(os.path.exists(out + ".partial"))
                same_samples(self, self.full, out)

    def test_sigint_stops_cleanly_and_says_how_to_resume(self):
        import signal
        from kill_helper import signal_once_rows_are_written
        out = os.path.join(WORK, "interrupted.h5")
        # Interrupted once rows are on disk: a fixed 0.4 s interrupted the ASan build before its
        # handler was installed, and SIGINT then killed it outright.
        code, _, err = signal_once_rows_are_written(
            [EXE, "run", self.study, "-o", out, "-q", "--batch", "100"], out + ".partial", 100, WORK, signal.SIGINT)
        if code == 0:
            self.skipTest("the study finished before the interrupt")
        self.assertEqual(code, 130, err)
        self.assertIn("interrupted (SIGINT) after", err)
        self.assertIn("--resume " + out, err)
        with h5py.File(out + ".partial", "r") as f:  # closed cleanly: a plain open works
            self.assertEqual(f.attrs["complete"], 0)
        p = run("run", self.study, "--resume", out, "-q", "--batch", "100")
        self.assertEqual(p.returncode, 0, p.stderr)
        same_samples(self, self.full, out)

    def test_resume_of_another_study_is_refused(self):
        from kill_helper import kill_once_rows_are_written
        out = os.path.join(WORK, "other.h5")
        # Killed once rows are on disk: before that there is nothing to resume and a resume starts
        # over (a fixed sleep killed it that early under the sanitizers).
        code, _ = kill_once_rows_are_written([EXE, "run", self.study, "-o", out, "-q", "--batch", "100"],
                                             out + ".partial", 100, WORK)
        if code == 0:
            self.skipTest("finished before the kill")
        other = os.path.join(WORK, "other_study.toml")
        with open(self.study) as f:
            text = f.read().replace("seed = 7", "seed = 8")
        with open(other, "w") as f:
            f.write(text)
        p = run("run", other, "--resume", out)
        self.assertEqual(p.returncode, 2)
        self.assertIn("different study file", p.stderr)
        self.assertTrue(os.path.exists(out + ".partial"))  # left as it was
        p = run("run", self.study, "-o", out)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--resume", p.stderr)

    def test_existing_results_are_not_overwritten_without_force(self):
        p = run("run", self.study, "-o", self.full, "-q")
        self.assertEqual(p.returncode, 2)
        self.assertIn("--force", p.stderr)
        target = os.path.join(WORK, "once.h5")
        self.assertEqual(run("simulate", "--example", "2", "-o", target).returncode, 0)
        before = os.path.getmtime(target)
        p = run("simulate", "--example", "2", "-o", target)
        self.assertEqual(p.returncode, 2)
        self.assertIn("exists", p.stderr)
        self.assertEqual(os.path.getmtime(target), before)
        self.assertEqual(run("simulate", "--example", "2", "-o", target, "--force").returncode, 0)
        p = run("run", self.study, "--resume", self.full)
        self.assertEqual(p.returncode, 2)
        self.assertIn("nothing to resume", p.stderr)


BAD_STUDIES = [
    # (replace this, with this, the message must contain these)
    ("samples = 40", "samples = = 40", ["syntax error", ":5"]),
    ("keep_worst = 3", "keep_worst = 3\nworst = 2", ["study.worst", "unknown key"]),
    ("samples = 40", "samples = \"forty\"", ["study.samples", "integer"]),
    ("samples = 40", "samples = 0", ["study.samples", "1 <= samples <= 100000000"]),
    ("[controller]", "[controller]\nsigma2 = 0.001", ["sigma2", "sigma2 > sigma1"]),
    ("b_r = { uniform = [0.4, 0.6] }", "b_r = { uniform = [0.6, 0.4] }", ["b_r", "lo < hi"]),
    ("b_r = { uniform = [0.4, 0.6] }", "b_r = { uniform = [0.4, 0.4] }", ["b_r", "lo < hi"]),
    ("rtol = 1e-6", "rtol = -1e-6", ["rtol", "rtol > 0"]),
    ("example = 2", "example = 7", ["plant.example", "1 and 2"]),
    ("kind = \"deadzone\"", "kind = \"saturation\"", ["actuator.kind", "hysteresis, deadzone, none"]),
    ("[controller]", "[controller]\nk = [0.5, -1.1]", ["Hurwitz"]),
    ("m = { normal = [1.0, 0.1] }", "m = { normal = [1.0, -0.1] }", ["actuator.m", "sd > 0"]),
    # Example 1's actuator is a hysteresis: its dead zone has no b_l to fall back on.
    ("example = 2", "example = 1", [":15: actuator.b_l: missing"]),
]

# A general plant (Example 2 written out key by key): nothing comes from the paper, so every key
# that defines the loop must be there. The line numbers in MISSING_KEYS are those of this text.
GENERAL_STUDY = """[study]
samples = 2
seed = 1
[plant]
order = 2
regressors = [
  { kind = "sigmoid", i = 1 },
  { kind = "quadratic_sine", i = 1, j = 2 },
  { kind = "state_sin_time", i = 1, gain = 0.5, omega = 3 },
]
a = [-1, 1, 1]
b = 1
[actuator]
kind = "deadzone"
m = 1
b_r = 0.5
b_l = -0.6
[controller]
sigma1 = 0.01
sigma2 = 0.1
gamma = 4
l = 100
k = [-1, -1.1]
Q = [[6, 3], [3, 6]]
h_i = [1, 1, 1]
h = 1
theta_hat0 = 0
[initial]
x0 = [-2.5, 3.5]
[reference]
amplitude = 2.5
omega = 1
[disturbance]
kind = "none"
[simulation]
horizon = 1
transient = 0.5
"""

# A first run within a factor 2 of the bound (StudyTest): GENERAL_STUDY at one sample of
# studies/example2_design_grid.toml (sigma2 = 0.2, l = 1) over the paper's horizon.
NEAR_BOUND_STUDY = GENERAL_STUDY
for old, new in [("samples = 2", "samples = 1"),
                 ("a = [-1, 1, 1]", "a = [-1.2948663613508467, 1.131383235084362, 0.5872396551772527]"),
                 ("b = 1\n[actuator]", "b = 1.0465679196760547\n[actuator]"),
                 ("m = 1\n", "m = 1.048017737860227\n"),
                 ("b_r = 0.5", "b_r = 0.5160037189765229"),
                 ("b_l = -0.6", "b_l = -0.540812264308813"),
                 ("sigma2 = 0.1", "sigma2 = 0.2"),
                 ("l = 100", "l = 1"),
                 ("theta_hat0 = 0\n", "theta_hat0 = 0.44257263983149275\n"),
                 ("x0 = [-2.5, 3.5]", "x0 = [-2.742212261551174, 3.5470625818229014]"),
                 ("amplitude = 2.5", "amplitude = 2.839746013140172"),
                 ("omega = 1\n[disturbance]", "omega = 0.9139201970502706\n[disturbance]"),
                 ("horizon = 1\ntransient = 0.5", "horizon = 20\noutput_dt = 0.05\ntransient = 1.0")]:
    assert NEAR_BOUND_STUDY.count(old) == 1, old
    NEAR_BOUND_STUDY = NEAR_BOUND_STUDY.replace(old, new)

MISSING_KEYS = [
    # (replace this, with this, the error must name "FILE:LINE: key: ...")
    (", omega = 3 }", " }", "9: plant.regressors[2].omega: missing"),
    ("gain = 0.5, ", "", "9: plant.regressors[2].gain: missing"),
    ("\"sigmoid\", i = 1", "\"sigmoid\"", "7: plant.regressors[0].i: missing"),
    ("\"sigmoid\", i = 1", "\"sigmoid\", i = 1, omega = 2",
     "7: plant.regressors[0].omega: does not apply to regressor kind 'sigmoid'"),
    ("b = 1\n", "", "4: plant.b: missing"),
    ("b_l = -0.6\n", "", "13: actuator.b_l: missing"),
    ("gamma = 4\n", "", "18: controller.gamma: missing"),
    ("theta_hat0 = 0\n", "", "18: controller.theta_hat0: missing"),
    ("x0 = [-2.5, 3.5]\n", "", "28: initial.x0: missing"),
    ("[disturbance]\nkind = \"none\"\n", "", "4: [disturbance]: missing"),
]


class BadInputTest(unittest.TestCase):
    def test_an_output_that_is_not_a_regular_file_is_refused_even_with_force(self):
        # Every output is written beside its name and renamed into place. `export -o /dev/full
        # --force` (as root) replaced the device by a regular file and said it had written the
        # table; a symbolic link was replaced by a file, its target left as it was. FIFOs and
        # links stand in for devices here: a regression must not replace a device of the machine.
        where = fresh_dir("not_regular")
        study = quick_results(self, os.path.join(where, "quick.h5"))
        fifo = os.path.join(where, "fifo")
        os.mkfifo(fifo)
        target = os.path.join(where, "target.csv")
        with open(target, "w") as f:
            f.write("mine\n")
        link = os.path.join(where, "link.csv")
        os.symlink(target, link)
        commands = {
            "export": ["export", study],
            "report": ["report", study],
            "simulate": ["simulate", "--example", "2", "--horizon", "2"],
            "run": ["run", os.path.join(STUDIES, "quick.toml"), "-q"],
        }
        for name, args in commands.items():
            for output, needle in ((fifo, "is a FIFO"), (link, "is a symbolic link (to '" + target + "')"),
                                   (where, "is a directory")):
                with self.subTest(command=name, output=output):
                    json_flag = ["--json"] if name in ("simulate", "run") else []  # export, report have none
                    p = run(*args, "-o", output, "--force", *json_flag)
                    self.assertEqual(p.returncode, 2, p.stderr)
                    self.assertIn(needle, p.stderr)
                    if json_flag:  # the error object, as for every refusal
                        self.assertEqual(json.loads(p.stdout)["exit_code"], 2)
                    self.assertTrue(stat.S_ISFIFO(os.stat(fifo).st_mode))
                    self.assertTrue(os.path.islink(link))
                    with open(target) as f:
                        self.assertEqual(f.read(), "mine\n")
        self.assertEqual(sorted(os.listdir(where)), ["fifo", "link.csv", "quick.h5", "target.csv"])
        # "-" is stdout for export, and refused by the commands whose output cannot go there.
        p = run("run", os.path.join(STUDIES, "quick.toml"), "-q", "-o", "-")
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn("-o -: this output cannot go to stdout", p.stderr)
        self.assertFalse(os.path.exists(os.path.join(WORK, "-")))
        # An existing output without --force: with --json, the error object as for every refusal
        # (it was a line on stderr only).
        p = run("simulate", "--example", "2", "--horizon", "2", "-o", target, "--json")
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn("exists; use --force", json.loads(p.stdout)["error"])

    def test_an_input_that_is_a_fifo_or_a_directory_is_named_and_never_waited_on(self):
        # summary, export, report, plot and run --resume opened a FIFO and blocked until some
        # process wrote to it: a hang. --resume said a FIFO "is complete", falsify --from that it
        # did not exist.
        where = fresh_dir("fifo_inputs")
        fifo = os.path.join(where, "in.h5")
        os.mkfifo(fifo)
        os.mkfifo(os.path.join(where, "r.h5.partial"))
        quick = os.path.join(STUDIES, "quick.toml")
        cases = [
            (["summary", fifo], f"'{fifo}' is a FIFO, not a results file"),
            (["export", fifo, "-o", os.path.join(where, "t.csv")], f"'{fifo}' is a FIFO, not a results file"),
            (["report", fifo], f"'{fifo}' is a FIFO, not a results file"),
            (["plot", fifo], f"'{fifo}' is a FIFO, not a results file"),
            (["replay", fifo, "--sample", "0"], f"'{fifo}' is a FIFO, not a results file"),
            (["summary", where], f"'{where}' is a directory, not a results file"),
            (["run", quick, "-q", "--resume", fifo], f"--resume {fifo}: '{fifo}' is a FIFO, not a results file"),
            (["run", quick, "-q", "--resume", os.path.join(where, "r.h5")], "r.h5.partial' is a FIFO, not a results file"),
            (["falsify", quick, "--from", fifo, "-o", os.path.join(where, "f.h5")],
             f"--from {fifo}: it is a FIFO, not a study results file"),
        ]
        for args, needle in cases:
            with self.subTest(args=args[0:2]):
                p = subprocess.run([EXE, *args], capture_output=True, text=True, cwd=WORK, timeout=30)
                self.assertEqual(p.returncode, 2, p.stderr)
                self.assertIn(needle, p.stderr)
        self.assertEqual(sorted(os.listdir(where)), ["in.h5", "r.h5.partial"])

    def test_export_to_stdout(self):
        where = fresh_dir("export_stdout")
        study = quick_results(self, os.path.join(where, "quick.h5"))
        self.assertEqual(run("export", study, "-o", os.path.join(where, "table.csv")).returncode, 0)
        p = subprocess.run([EXE, "export", study, "-o", "-"], capture_output=True, cwd=where)
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(os.path.join(where, "table.csv"), "rb") as f:
            self.assertEqual(p.stdout, f.read())
        self.assertIn(b"40 rows x", p.stderr)  # what was written: on stderr, stdout is the table
        self.assertIn(b"-> stdout", p.stderr)
        self.assertEqual(sorted(os.listdir(where)), ["quick.h5", "table.csv"])
        # A stdout that cannot take the table is an error, not a success.
        with open("/dev/full", "wb") as full:
            p = subprocess.run([EXE, "export", study, "-o", "-"], stdout=full, stderr=subprocess.PIPE, cwd=where)
        self.assertEqual(p.returncode, 1, p.stderr)
        self.assertIn(b"trackbound export: error: stdout: the table could not be written completely", p.stderr)

    def test_a_file_of_a_newer_format_version_is_refused_by_every_reader(self):
        # format_version was written and never read: a file of a newer layout would have been
        # read as if it were this one's.
        where = fresh_dir("newer_format")
        quick = os.path.join(STUDIES, "quick.toml")
        study = quick_results(self, os.path.join(where, "quick.h5"))
        sim = os.path.join(where, "ex2.h5")
        self.assertEqual(run("simulate", "--example", "2", "-o", sim).returncode, 0)
        for path in (study, sim):
            with h5py.File(path, "r+") as f:
                self.assertEqual(f.attrs["format_version"], 2)
                f.attrs["format_version"] = 3
        before = sorted(os.listdir(where))
        for args in (["summary", study], ["export", study, "-o", os.path.join(where, "x.csv")],
                     ["replay", study, "--sample", "0", "-o", os.path.join(where, "r.h5")],
                     ["falsify", quick, "--from", study, "--budget", "4", "--repeat", "1", "-o",
                      os.path.join(where, "f.h5")],
                     ["plot", study, "-o", os.path.join(where, "p")], ["plot", sim, "-o", os.path.join(where, "p")],
                     ["report", study, "-o", os.path.join(where, "r.html")]):
            with self.subTest(command=args[0], file=os.path.basename(args[1])):
                p = run(*args)
                self.assertEqual(p.returncode, 2, p.stderr)
                self.assertIn("written by a newer trackbound (format_version 3); this one reads format versions "
                              "1 to 2", p.stderr)
        self.assertEqual(sorted(os.listdir(where)), before)

    def test_a_results_file_of_another_kind_is_named_with_the_commands_that_read_it(self):
        # summary, export, replay and --resume of a simulate or hysteresis file said only "not a
        # trackbound study results file", as if it were not trackbound's at all.
        where = os.path.join(WORK, "other_kinds")
        os.makedirs(where, exist_ok=True)
        files = {"simulate": os.path.join(where, "ex2.h5"), "hysteresis": os.path.join(where, "hys.h5")}
        self.assertEqual(run("simulate", "--example", "2", "-o", files["simulate"], "--force").returncode, 0)
        self.assertEqual(run("hysteresis", "-o", files["hysteresis"], "--force").returncode, 0)
        for kind, path in files.items():
            for args, what in ((["summary", path], "summary reads the results of run and sensitivity"),
                               (["export", path, "-o", os.path.join(where, "x.csv")],
                                "export reads the results of run and sensitivity"),
                               (["replay", path, "--sample", "0", "-o", os.path.join(where, "r.h5")],
                                "replay re-runs a sample of run or sensitivity")):
                with self.subTest(kind=kind, command=args[0]):
                    p = run(*args)
                    self.assertEqual(p.returncode, 2, p.stderr)
                    self.assertIn(f"a {kind} results file (format trackbound/{kind}), not a study's", p.stderr)
                    self.assertIn(what, p.stderr)
                    self.assertIn("plot draws every kind of results file", p.stderr)
        self.assertEqual(sorted(os.listdir(where)), ["ex2.h5", "hys.h5"])

    def test_force_never_writes_over_a_file_the_command_reads(self):
        # -o naming the study file or the results file read, however spelled (./, a link), is
        # refused even with --force: it used to replace the study file with the results, or
        # the study's results with a CSV, a page or a replay's trace.
        where = os.path.join(WORK, "input_as_output")
        os.makedirs(where, exist_ok=True)
        study = os.path.join(where, "study.toml")
        shutil.copy(os.path.join(STUDIES, "quick.toml"), study)
        with open(study, "a") as f:
            f.write('\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 3\n')
        results = os.path.join(where, "results.h5")
        self.assertEqual(run("run", study, "-q", "-o", results).returncode, 0)
        link = os.path.join(where, "link.h5")
        os.symlink("results.h5", link)
        cases = [(["simulate", study], study), (["run", study, "-q"], study), (["sensitivity", study, "-q"], study),
                 (["tune", study, "-q"], study), (["falsify", study, "--budget", "6", "--repeat", "1", "-q"], study),
                 (["falsify", study, "--from", results, "--budget", "6", "--repeat", "1", "-q"], results),
                 (["export", results], os.path.join(where, ".", "results.h5")), (["report", results], link),
                 (["replay", results, "--sample", "1"], link)]
        for cmd, output in cases:
            with open(study, "rb") as f, open(results, "rb") as g:
                before = (f.read(), g.read())
            p = run(*cmd, "-o", output, "--force")
            self.assertEqual(p.returncode, 2, f"{cmd}: {p.stderr}")
            self.assertIn("is the file it reads", p.stderr, cmd)
            self.assertIn("never an input", p.stderr, cmd)
            with open(study, "rb") as f, open(results, "rb") as g:
                self.assertEqual((f.read(), g.read()), before, f"{cmd} changed its input")

    def test_every_bad_study_exits_2_names_the_problem_and_writes_nothing(self):
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            good = f.read()
        for k, (old, new, needles) in enumerate(BAD_STUDIES):
            with self.subTest(new=new):
                self.assertIn(old, good)
                path = os.path.join(WORK, f"bad_{k}.toml")
                with open(path, "w") as f:
                    f.write(good.replace(old, new, 1))
                out = os.path.join(WORK, f"bad_{k}.h5")
                for cmd in (["run", path, "-o", out], ["simulate", path, "-o", out]):
                    p = run(*cmd)
                    self.assertEqual(p.returncode, 2, p.stdout + p.stderr)
                    self.assertEqual(len(p.stderr.strip().splitlines()), 1, p.stderr)  # one line
                    self.assertIn(f"bad_{k}.toml", p.stderr)
                    for needle in needles:
                        self.assertIn(needle, p.stderr)
                    self.assertFalse(os.path.exists(out))
                    self.assertFalse(os.path.exists(out + ".partial"))

    def test_every_missing_key_of_a_general_plant_exits_2_names_it_and_writes_nothing(self):
        good = os.path.join(WORK, "general_complete.toml")
        with open(good, "w") as f:
            f.write(GENERAL_STUDY)
        p = run("simulate", good, "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)  # so each refusal below is the missing key's
        for k, (old, new, where) in enumerate(MISSING_KEYS):
            with self.subTest(new=new, where=where):
                self.assertIn(old, GENERAL_STUDY)
                name = f"general_missing_{k}"
                path = os.path.join(WORK, name + ".toml")
                with open(path, "w") as f:
                    f.write(GENERAL_STUDY.replace(old, new, 1))
                out = os.path.join(WORK, name + ".h5")
                p = run("run", path, "-o", out)
                self.assertEqual(p.returncode, 2, p.stdout + p.stderr)
                self.assertEqual(len(p.stderr.strip().splitlines()), 1, p.stderr)  # one line
                self.assertIn(f"{name}.toml:{where}", p.stderr)  # file:line: key: ...
                self.assertFalse(os.path.exists(out))
                self.assertFalse(os.path.exists(out + ".partial"))
                self.assertFalse(os.path.exists(os.path.join(WORK, "results", name + ".h5")))

    def test_missing_unreadable_and_foreign_files(self):
        p = run("run", os.path.join(WORK, "missing.toml"))
        self.assertEqual(p.returncode, 2)
        p = run("run", WORK)  # a directory is not a study file
        self.assertEqual(p.returncode, 2)
        self.assertIn("not a regular file", p.stderr)
        foreign = os.path.join(WORK, "foreign_for_bad.h5")
        with h5py.File(foreign, "w") as f:
            f["x"] = np.arange(3.0)
        for cmd in (["summary", foreign], ["replay", foreign, "--sample", "0"],
                    ["plot", foreign]):
            p = run(*cmd)
            self.assertEqual(p.returncode, 2, cmd)
            self.assertIn("not a trackbound", p.stderr)
        text = os.path.join(WORK, "not_hdf5.h5")
        with open(text, "w") as f:
            f.write("plain text\n")
        for cmd in (["summary", text], ["replay", text, "--sample", "0"]):
            p = run(*cmd)
            self.assertEqual(p.returncode, 2, cmd)
            self.assertIn("not a readable HDF5 file", p.stderr)
        p = run("run", os.path.join(STUDIES, "quick.toml"), "--threads", "-1", "-o", os.path.join(WORK, "t.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("threads", p.stderr)
        p = run("run", os.path.join(STUDIES, "quick.toml"), "--batch", "0", "-o", os.path.join(WORK, "t.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("batch", p.stderr)
        self.assertFalse(os.path.exists(os.path.join(WORK, "t.h5")))
        p = run("run", os.path.join(STUDIES, "quick.toml"), "--resume", os.path.join(WORK, "never.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("not found", p.stderr)
        hys = os.path.join(WORK, "hys_bad.h5")
        p = run("hysteresis", "--B1", "5", "-o", hys)
        self.assertEqual(p.returncode, 2)
        self.assertIn("c > B1", p.stderr)
        self.assertFalse(os.path.exists(hys))
        # The drive and its time grid too (a NaN ω wrote a file of NaNs with exit 1, a NaN
        # horizon ended in an internal error).
        for bad, needle in ((["--omega", "nan"], "omega = nan. Violated constraint: finite"),
                            (["--amplitude", "inf"], "amplitude = inf. Violated constraint: finite"),
                            (["--horizon", "nan"], "horizon = nan. Violated constraint: horizon > 0"),
                            (["--horizon", "-1"], "horizon = -1. Violated constraint: horizon > 0"),
                            (["--horizon", "1e300"], "horizon / output_dt <= 1e8 output points")):
            p = run("hysteresis", *bad, "-o", hys)
            self.assertEqual(p.returncode, 2, bad)
            self.assertIn(needle, p.stderr)
            self.assertFalse(os.path.exists(hys), bad)
        # A drive the integration cannot follow: exit 1, and the file it writes says how the run
        # ended and where its traces stop (it had the points and nothing else).
        p = run("hysteresis", "--amplitude", "1e300", "-o", hys)
        self.assertEqual(p.returncode, 1, p.stderr)
        self.assertIn("non_finite_state (state or right-hand side not finite near t = ", p.stdout)
        self.assertIn("the traces stop there)", p.stdout)
        with h5py.File(hys, "r") as f:
            self.assertEqual(f.attrs["status"], "non_finite_state")
            self.assertIn("not finite near t = ", f.attrs["status_message"])
            self.assertEqual(f.attrs["t_reached"], f["traces/t"][-1])
        os.remove(hys)
        self.assertEqual(run("hysteresis", "-o", hys).returncode, 0)
        with h5py.File(hys, "r") as f:
            self.assertEqual((f.attrs["status"], f.attrs["status_message"]), ("reached_end", ""))
            self.assertEqual(f.attrs["t_reached"], 10.0)
        os.remove(hys)
        p = run("simulate", "--horizon", "-1", "-o", hys)
        self.assertEqual(p.returncode, 2)
        self.assertIn("horizon = -1. Violated constraint: horizon > 0", p.stderr)
        self.assertLess(len(p.stderr), 200)  # not CLI11's range up to DBL_MAX in 309 digits
        p = run("replay", os.path.join(WORK, "missing.h5"), "--sample", "0")
        self.assertEqual(p.returncode, 2)


class JsonErrorTest(unittest.TestCase):
    def test_under_json_every_error_is_one_object_on_stdout_and_a_line_on_stderr(self):
        missing_toml = os.path.join(WORK, "missing_for_json.toml")
        missing_h5 = os.path.join(WORK, "missing_for_json.h5")
        quick = os.path.join(STUDIES, "quick.toml")
        cases = [
            (["simulate", missing_toml, "--json"], "simulate", "File does not exist"),
            (["run", missing_toml, "--json"], "run", "no such file"),
            (["sensitivity", missing_toml, "--json"], "sensitivity", "no such file"),
            (["tune", quick, "--json", "-o", os.path.join(WORK, "never_tune.h5")], "tune", "no [tune] section"),
            (["falsify", missing_toml, "--json"], "falsify", "no such file"),
            (["summary", missing_h5, "--json"], "summary", "No such file"),
            (["replay", missing_h5, "--sample", "0", "--json"], "replay", "No such file"),
            (["run", quick, "--threads", "x", "--json"], "run", "--threads"),  # a bad flag
        ]
        for args, command, needle in cases:
            with self.subTest(args=args):
                p = run(*args)
                self.assertEqual(p.returncode, 2, p.stderr)
                j = json.loads(p.stdout)  # the whole of stdout is one object
                self.assertEqual(j["exit_code"], 2)
                self.assertEqual(j["command"], command)
                self.assertIn(needle, j["error"])
                self.assertEqual(p.stderr.strip(), f"trackbound {command}: error: {j['error']}")
        # Without --json, stdout stays empty.
        p = run("run", missing_toml)
        self.assertEqual((p.returncode, p.stdout), (2, ""))


class OutputRulesTest(unittest.TestCase):
    def test_replay_writes_beside_its_input_or_nothing_with_no_output(self):
        sub = os.path.join(WORK, "replay_dir")
        os.makedirs(sub, exist_ok=True)
        study = os.path.join(sub, "r.h5")
        self.assertEqual(run("run", os.path.join(STUDIES, "quick.toml"), "-o", study, "-q").returncode, 0)
        p = run("replay", study, "--sample", "4", "--no-output", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertIsNone(j["output"])
        self.assertTrue(j["identical"])
        self.assertEqual(os.listdir(sub), ["r.h5"])
        self.assertFalse(os.path.exists(os.path.join(WORK, "results", "quick_sample4.h5")))
        p = run("replay", study, "--sample", "4", "--json")  # the working directory is WORK
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(json.loads(p.stdout)["output"], os.path.join(sub, "r_sample4.h5"))
        self.assertTrue(os.path.isfile(os.path.join(sub, "r_sample4.h5")))
        p = run("replay", study, "--sample", "4")
        self.assertEqual(p.returncode, 2)
        self.assertIn("--force", p.stderr)


class PlotFormatTest(unittest.TestCase):
    """Every figure kind of every file kind as SVG and PDF; -o, --force and the all-or-nothing rule."""

    def make_files(self, where):
        os.makedirs(where, exist_ok=True)
        files = {}
        files["simulate"] = os.path.join(where, "ex2.h5")
        self.assertEqual(run("simulate", "--example", "2", "-o", files["simulate"]).returncode, 0)
        files["hysteresis"] = os.path.join(where, "hys.h5")
        self.assertEqual(run("hysteresis", "-o", files["hysteresis"]).returncode, 0)
        quick = os.path.join(STUDIES, "quick.toml")
        files["study"] = os.path.join(where, "quick.h5")
        self.assertEqual(run("run", quick, "-o", files["study"], "-q").returncode, 0)
        files["sensitivity"] = os.path.join(where, "quick_sens.h5")
        self.assertEqual(run("sensitivity", quick, "-o", files["sensitivity"], "-q").returncode, 0)
        with open(quick) as f:
            text = f.read()
        grid = os.path.join(where, "quick_grid.toml")
        with open(grid, "w") as f:
            f.write(text.replace('design = "lhs"', 'design = "grid"').replace("samples = 40", "samples = 2")
                    .replace("theta_hat0 = { choice = [0.0, 0.5, 1.0] }",
                             'theta_hat0 = 0.5\nl = { grid = [10, 1000], levels = 3, scale = "log" }'))
        files["grid"] = os.path.join(where, "quick_grid.h5")
        p = run("run", grid, "-o", files["grid"], "-q")
        self.assertEqual(p.returncode, 0, p.stderr)
        tune = os.path.join(where, "quick_tune.toml")
        with open(tune, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 4\n')
        files["tune"] = os.path.join(where, "quick_tune.h5")
        self.assertIn(run("tune", tune, "-o", files["tune"]).returncode, (0, 1))
        files["falsify"] = os.path.join(where, "quick_falsify.h5")
        p = run("falsify", quick, "--budget", "8", "--repeat", "1", "-o", files["falsify"])
        self.assertEqual(p.returncode, 0, p.stderr)
        return files

    def test_vector_figures_for_every_kind_and_the_output_rules(self):
        files = self.make_files(os.path.join(WORK, "formats"))
        expected = {"simulate": 6, "hysteresis": 1, "study": 3, "sensitivity": 4, "grid": 4, "tune": 1,
                    "falsify": 1}
        for kind, path in files.items():
            names = {}
            for fmt, magic in (("svg", b"<?xml"), ("pdf", b"%PDF")):
                with self.subTest(kind=kind, fmt=fmt):
                    out = os.path.join(WORK, "formats", fmt)
                    p = run("plot", path, "--format", fmt, "-o", out)
                    self.assertEqual(p.returncode, 0, p.stderr)
                    written = p.stdout.split()
                    self.assertEqual(len(written), expected[kind], written)
                    for w in written:
                        self.assertTrue(w.startswith(out + os.sep) and w.endswith("." + fmt), w)
                        with open(w, "rb") as f:
                            self.assertEqual(f.read(len(magic)), magic, w)
                    names[fmt] = sorted(os.path.splitext(os.path.basename(w))[0] for w in written)
            self.assertEqual(names["svg"], names["pdf"])  # the same figures in both formats
        # Equal certified and empirical ratios are one histogram, said so; unequal ones two.
        tp = plot_module()
        for kind in ("study", "grid"):
            with h5py.File(files[kind], "r") as f:
                fig, _ = tp.fig_study_ratio_hist(tp.Study(f, files[kind]))
                s = f["samples"]
                ok = s["class"][:] <= 2
                same = np.allclose(np.nan_to_num(s["ratio_empirical"][:][ok], nan=-1.0),
                                   np.nan_to_num(s["ratio_certified"][:][ok], nan=-1.0), rtol=1e-9, atol=0)
            texts = figure_texts(fig)
            self.assertEqual(any("the bars show both readings" in t for t in texts), same, texts)
            self.assertEqual(any("empirical d0 (dashed)" in t for t in texts), not same, texts)
        # Beside the file by default; never replaced without --force, and then nothing is written.
        study = files["study"]
        p = run("plot", study, "--dpi", "60", "--size", "6,4")
        self.assertEqual(p.returncode, 0, p.stderr)
        pngs = p.stdout.split()
        self.assertTrue(all(os.path.dirname(w) == os.path.dirname(study) for w in pngs))
        import matplotlib.image
        self.assertEqual(matplotlib.image.imread(pngs[0]).shape[:2], (240, 360))  # 6 x 4 in at 60 dpi
        before = {w: os.path.getmtime(w) for w in pngs}
        os.remove(pngs[-1])  # one missing, the others there: still nothing written
        p = run("plot", study)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--force", p.stderr)
        self.assertFalse(os.path.exists(pngs[-1]))
        self.assertTrue(all(os.path.getmtime(w) == t for w, t in before.items() if w != pngs[-1]))
        leftovers = [n for n in os.listdir(os.path.dirname(study)) if n.startswith(".trackbound_plot")]
        self.assertEqual(leftovers, [])
        p = run("plot", study, "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertTrue(os.path.exists(pngs[-1]))
        for bad in (["--format", "jpg"], ["--dpi", "5"], ["--size", "6x4"]):
            p = run("plot", study, "--force", *bad)
            self.assertEqual(p.returncode, 2, bad)


def run_on_terminal(*args):
    """Runs trackbound with stderr on a pseudo-terminal; returns (exit code, what it drew there)."""
    import pty
    master, slave = pty.openpty()
    proc = subprocess.Popen([EXE, *args], stdout=subprocess.DEVNULL, stderr=slave, cwd=WORK)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 4096)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    return proc.wait(), b"".join(chunks).decode(errors="replace")


class OverrideTest(unittest.TestCase):
    def test_samples_horizon_and_seed_override_the_study_and_are_recorded(self):
        quick = os.path.join(STUDIES, "quick.toml")
        out = os.path.join(WORK, "override_run.h5")
        p = run("run", quick, "--samples", "12", "--horizon", "2", "--seed", "5", "-o", out, "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual((j["samples"], j["seed"]), (12, 5))
        with h5py.File(out, "r") as f:
            self.assertEqual(f["envelope"]["t"][-1], 2.0)
            text = f.attrs["study_text"]
            for line in ("samples = 12  # set by --samples", "seed = 5  # set by --seed",
                         "horizon = 2  # set by --horizon"):
                self.assertIn(line, text)
        # The stored study is the one run: replay reproduces a row bit for bit.
        p = run("replay", out, "--sample", "11", "--no-output", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertTrue(json.loads(p.stdout)["identical"])
        # tune and falsify take them too, and store the study as run.
        with open(quick) as f:
            text = f.read()
        tune = os.path.join(WORK, "override_tune.toml")
        with open(tune, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 3\n')
        tout = os.path.join(WORK, "override_tune.h5")
        p = run("tune", tune, "--horizon", "1.5", "--seed", "9", "-o", tout, "-q")
        self.assertIn(p.returncode, (0, 1), p.stderr)
        with h5py.File(tout, "r") as f:
            self.assertIn("horizon = 1.5  # set by --horizon", f.attrs["study_text"])
        fout = os.path.join(WORK, "override_falsify.h5")
        p = run("falsify", quick, "--samples", "100", "--horizon", "1.5", "--budget", "6", "--repeat", "1",
                "-o", fout, "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(fout, "r") as f:
            self.assertIn("horizon = 1.5  # set by --horizon", f.attrs["study_text"])
        # nan is a value given, not the absence of --horizon; an integer beyond 64 bits is not
        # read as the type's limit, nor a negative one into an unsigned option modulo 2^64.
        for bad, needle in ((["--samples", "0"], "samples >= 1"), (["--horizon", "-1"], "horizon > 0"),
                            (["--seed", "-2"], "seed >= 0"), (["--horizon", "nan"], "--horizon = nan"),
                            (["--seed", "99999999999999999999999"], "--seed: 99999999999999999999999 is out of range"),
                            (["--samples", "9223372036854775808"], "--samples: 9223372036854775808 is out of range"),
                            (["--batch", "-1"], "--batch: -1 is negative"),
                            (["--threads", "100000"], "--threads: Value 100000 not in range 0 to 1024")):
            p = run("run", quick, *bad, "-o", os.path.join(WORK, "override_bad.h5"))
            self.assertEqual(p.returncode, 2)
            self.assertIn(needle, p.stderr)
            self.assertFalse(os.path.exists(os.path.join(WORK, "override_bad.h5")))


class FigureTitleTest(unittest.TestCase):
    def test_paper_figure_numbers_only_for_the_papers_examples(self):
        tp = plot_module()
        cases = ((["--example", "2"], "Fig. 8: Example 2: parameter estimate"),
                 ([os.path.join(STUDIES, "pendulum_friction.toml")], "pendulum_friction: parameter estimate"))
        for args, title in cases:
            out = os.path.join(WORK, "titles_" + ("ex2" if "--example" in args else "own") + ".h5")
            self.assertEqual(run("simulate", *args, "-o", out).returncode, 0)
            with h5py.File(out, "r") as f:
                name = tp.text(f["parameters"].attrs["name"])
                run_ = tp.read_traces(f["traces"])
                run_["_label"] = tp.run_label(name)
                number = tp.PAPER_NUMBERS.get(name, tp.OTHER_NUMBERS)[3]
                fig = tp.fig_theta_hat(run_, number)
            self.assertEqual(fig.axes[0].get_title(), title)


class FigureZoomTest(unittest.TestCase):
    """The linear error figure and the dead-zone figure zoom in where the whole view shows nothing."""

    def test_error_after_the_transient_and_a_narrow_dead_zone_get_their_own_panel(self):
        tp = plot_module()
        # Example 1: |e| is below 5% of its start from about 0.2 s on; panel (b) shows the rest.
        path = os.path.join(WORK, "zoom_ex1.h5")
        self.assertEqual(run("simulate", "--example", "1", "-o", path, "--force").returncode, 0)
        with h5py.File(path, "r") as f:
            r = tp.read_traces(f["traces"])
        r["_label"] = "Example 1"
        fig = tp.fig_error(r, "3")
        self.assertEqual(len(fig.axes), 2)
        t, e = r["t"][0], tp.as_columns(r["e"][0])
        k = tp.zoom_start(t, e)
        self.assertLess(t[k], 1.0)
        self.assertTrue(np.all(np.abs(e[k:]) < 0.05 * np.abs(e).max()))
        low, high = fig.axes[1].get_ylim()
        self.assertLess(high - low, 0.2 * (np.abs(e).max()))  # its own scale, not the transient's
        # An error that never settles keeps one panel.
        t = np.linspace(0, 20, 401)
        one = tp.fig_error({"t": (t, "s"), "e": (np.sin(t), "x"), "_label": "x"}, "b")
        self.assertEqual(len(one.axes), 1)
        # A dead zone of +-0.2 under v up to 90 (a user's plant): panel (c) shows v near the band.
        v = 90 * np.exp(-t / 3) * np.sin(2 * t) + 0.5 * np.sin(5 * t)
        u = np.where(v > 0.2, v - 0.2, np.where(v < -0.2, v + 0.2, 0.0))
        fig = tp.control_deadzone({"t": (t, "s"), "v": (v, "v"), "u": (u, "u"), "_label": "p"}, "e",
                                  {"b_l": -0.2, "b_r": 0.2})
        self.assertEqual(len(fig.axes), 3)
        self.assertEqual(fig.axes[2].get_ylim(), (-0.8, 0.8))
        # Example 2's band (-0.6, 0.5) under |v| < 10 is visible as it is: two panels.
        path = os.path.join(WORK, "zoom_ex2.h5")
        self.assertEqual(run("simulate", "--example", "2", "-o", path, "--force").returncode, 0)
        with h5py.File(path, "r") as f:
            r = tp.read_traces(f["traces"])
            params = tp.attrs_dict(f["parameters"])
        r["_label"] = "Example 2"
        self.assertEqual(len(tp.control_deadzone(r, "9", params).axes), 2)


class FormatVersionOneTest(unittest.TestCase):
    def test_a_file_with_float_code_columns_reads_as_before(self):
        """format_version 1 stored every /samples column as float64 with NaN for none; every
        reader still takes such a file and gives what it gives for the same file in version 2."""
        quick = os.path.join(STUDIES, "quick.toml")
        v2, v1 = os.path.join(WORK, "v2.h5"), os.path.join(WORK, "v1.h5")
        self.assertEqual(run("run", quick, "-o", v2, "-q", "--force").returncode, 0)
        shutil.copy(v2, v1)
        with h5py.File(v1, "a") as f:
            s = f["samples"]
            for name in list(s):
                if s[name].dtype.kind != "i":
                    continue
                raw = s[name][:]
                attrs = {k: v for k, v in s[name].attrs.items() if k != "codes"}
                del s[name]
                new = s.create_dataset(name, data=np.where(raw == -1, np.nan, raw.astype(float)))
                for k, v in attrs.items():
                    new.attrs[k] = v
            f.attrs["format_version"] = 1
        a, b = run("summary", v2, "--json"), run("summary", v1, "--json")
        self.assertEqual(json.loads(a.stdout), json.loads(b.stdout))
        p = run("replay", v1, "--sample", "5", "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("bit for bit", p.stdout)
        for path in (v1, v2):
            self.assertEqual(run("export", path, "--force").returncode, 0)
        with open(v1[:-3] + ".csv") as f1, open(v2[:-3] + ".csv") as f2:
            self.assertEqual(f1.read(), f2.read())
        p = run("plot", v1, "-o", os.path.join(WORK, "v1_figures"), "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(len(p.stdout.split()), 3)


class ExportAndSnippetTest(unittest.TestCase):
    def test_export_reads_back_with_pandas_and_every_documented_snippet_runs(self):
        import pandas as pd
        where = os.path.join(WORK, "snippets")
        os.makedirs(os.path.join(where, "results"), exist_ok=True)
        quick = os.path.join(STUDIES, "quick.toml")
        with open(quick) as f:
            text = f.read()
        made = {
            "results/example2.h5": ["simulate", "--example", "2"],
            "results/example2_uncertain.h5": ["run", quick, "-q"],
            "results/example2_sensitivity.h5": ["sensitivity", quick, "--samples", "8", "-q"],
            "results/falsify_planted_falsify.h5": ["falsify", quick, "--budget", "6", "--repeat", "1"],
        }
        tune = os.path.join(where, "tune.toml")
        with open(tune, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 3\n')
        made["results/example2_tune.h5"] = ["tune", tune]
        for path, args in made.items():
            p = run(*args, "-o", os.path.join(where, path))
            self.assertIn(p.returncode, (0, 1), p.stderr)
        study = os.path.join(where, "results/example2_uncertain.h5")
        # -o into directories that do not exist yet makes them; a file in the way is named.
        nested = os.path.join(where, "new", "dirs", "rows.csv")
        p = run("export", study, "-o", nested)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertTrue(os.path.isfile(nested))
        blocker = os.path.join(where, "a_file")
        with open(blocker, "w") as f:
            f.write("x\n")
        p = run("export", study, "-o", os.path.join(blocker, "rows.csv"))
        self.assertEqual(p.returncode, 2, p.stderr)  # said before the work, as bad input
        self.assertIn(f"'{blocker}' is a regular file, not a directory; nothing was done", p.stderr)
        # tune and falsify said it only after their search, whose work was lost: now before it.
        for args in (["tune", tune], ["falsify", os.path.join(STUDIES, "quick.toml"), "--budget", "2", "--repeat", "1"],
                     ["simulate", "--example", "2", "--horizon", "2"], ["hysteresis"]):
            out = os.path.join(blocker, "sub", "out.h5")
            p = run(*args, "-o", out)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn(f"output '{out}' cannot be written: '{blocker}' is a regular file, not a directory",
                          p.stderr)
        p = run("export", study)
        self.assertEqual(p.returncode, 0, p.stderr)
        csv = os.path.join(where, "results/example2_uncertain.csv")
        self.assertIn(csv, p.stdout)
        df = pd.read_csv(csv, header=[0, 1], float_precision="round_trip")
        with h5py.File(study, "r") as f:
            s = f["samples"]
            self.assertEqual(sorted(df["parameter"].columns), sorted(k for k in s if s[k].attrs["role"] == "parameter"))
            self.assertEqual(sorted(df["parameter"].columns), ["b", "b_r", "m", "theta_hat0", "x0_1"])
            self.assertIn("ratio_certified", df["outcome"].columns)
            self.assertIn("index", df["bookkeeping"].columns)
            for role, name in df.columns:  # bit for bit; NaN where the file has NaN, or -1 (none) in an integer column
                self.assertEqual(s[name].attrs["role"], role)
                column = s[name][:]
                if column.dtype.kind == "i":
                    column = np.where(column == -1, np.nan, column.astype(float))
                np.testing.assert_array_equal(df[role][name].to_numpy(), column, err_msg=name)
            # Codes, flags, rows of the decision table and counts are integers with their code tables.
            for name in ("index", "class", "first_class", "rerun_class", "status", "rerun_status", "decision",
                         "invariant_break", "rerun", "assumptions_met", "steps", "rhs_evals"):
                self.assertEqual(s[name].dtype, np.int64, name)
            self.assertEqual(list(s["class"].attrs["codes"]),
                             ["holds", "violates_certified", "violates_empirical_only", "assumption_not_met",
                              "numerical_failure", "inaccurate", "inconclusive", "outside_theorem"])
            self.assertEqual(list(s["status"].attrs["codes"])[0], "reached_end")
            self.assertEqual(list(s["invariant_break"].attrs["codes"])[0], "none")
            self.assertEqual(s["ratio_certified"].dtype, np.float64)
            self.assertEqual(int(f.attrs["format_version"]), 2)
        p = run("export", study)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--force", p.stderr)
        p = run("export", study, "--format", "parquet", "-o", os.path.join(where, "x.parquet"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("only csv", p.stderr)
        p = run("export", os.path.join(where, "results/example2.h5"), "-o", os.path.join(where, "no.csv"))
        self.assertEqual(p.returncode, 2)
        self.assertFalse(os.path.exists(os.path.join(where, "no.csv")))
        # Every python snippet of docs/hdf5-schema.md, in a directory holding the files it reads.
        with open(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "docs", "hdf5-schema.md")) as f:
            snippets = re.findall(r"```python\n(.*?)```", f.read(), re.S)
        self.assertGreaterEqual(len(snippets), 6)
        for code in snippets:
            with self.subTest(snippet=code.splitlines()[1] if len(code.splitlines()) > 1 else code):
                p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=where)
                self.assertEqual(p.returncode, 0, p.stderr)


class ProgressTest(unittest.TestCase):
    def test_long_commands_draw_progress_on_a_terminal_and_nothing_with_q(self):
        quick = os.path.join(STUDIES, "quick.toml")
        with open(quick) as f:
            text = f.read()
        tune = os.path.join(WORK, "progress_tune.toml")
        with open(tune, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 4\n')
        commands = {
            "runs": ["run", quick, "-o", os.path.join(WORK, "progress_run.h5")],
            "evaluations": ["tune", tune, "-o", os.path.join(WORK, "progress_tune.h5")],
            "simulations": ["falsify", quick, "--budget", "20", "--repeat", "1",
                            "-o", os.path.join(WORK, "progress_falsify.h5")],
            "runs ": ["sensitivity", quick, "-o", os.path.join(WORK, "progress_sens.h5")],
        }
        for unit, args in commands.items():
            with self.subTest(command=args[0]):
                code, drawn = run_on_terminal(*args)
                self.assertIn(code, (0, 1), drawn)
                self.assertRegex(drawn, r"\[#+\] (\d+)/\1 " + unit.strip() + r" .*ETA \d+ s")
                code, drawn = run_on_terminal(*args, "--force", "-q")
                self.assertIn(code, (0, 1), drawn)
                self.assertNotIn("ETA", drawn)


class TuneTest(unittest.TestCase):
    def test_tune_is_deterministic_across_threads_and_keeps_sigma2_above_sigma1(self):
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read()
        text += """
[tune]
variables = ["sigma1", "sigma2", "gamma"]
sigma1 = [0.005, 0.05]
sigma2_gap = [0.001, 0.3]
gamma = [0.5, 20]
scenarios = 3
max_evaluations = 10
"""
        study = os.path.join(WORK, "tune_small.toml")
        with open(study, "w") as f:
            f.write(text)
        results = []
        for threads in ("1", "2"):
            out = os.path.join(WORK, f"tune_t{threads}.h5")
            p = run("tune", study, "-o", out, "--threads", threads, "--json")
            self.assertIn(p.returncode, (0, 1), p.stderr)
            j = json.loads(p.stdout)
            for key in ("tuned", "paper", "out_of_sample", "global_result", "evaluations"):
                self.assertIn(key, j)
            self.assertEqual(j["out_of_sample"]["scenarios"], 30)
            results.append(j["tuned"])
            with h5py.File(out, "r") as f:
                self.assertEqual(f.attrs["format"], "trackbound/tune")
                h = f["history"]
                self.assertTrue(np.all(h["candidate_sigma2"][:] > h["candidate_sigma1"][:]))
                self.assertEqual(len(h["objective"]), j["evaluations"])
                self.assertEqual(len(h["seconds"]), j["evaluations"])
                self.assertTrue(np.all(h["seconds"][:] >= 0.0))
                failures = json.loads(h.attrs["failures_json"])
                infeasible = np.flatnonzero(~np.isfinite(h["objective"][:]))
                self.assertEqual(sorted(x["evaluation"] for x in failures), list(infeasible))
        self.assertEqual(results[0], results[1])
        # The human summary prints the fresh-scenario worst cases as the in-sample ones (%.6g), and
        # a word where the JSON has null; it printed the JSON itself ("null", 16 digits).
        p = run("tune", study, "-o", os.path.join(WORK, "tune_human.h5"), "--force")
        self.assertIn(p.returncode, (0, 1), p.stderr)
        line = [x for x in p.stdout.splitlines() if "fresh scenarios" in x]
        self.assertEqual(len(line), 1, p.stdout)
        m = re.search(r"tuned (\S+)(?: \(a run failed\))?, paper (\S+?)(?: \(a run failed\))?, ratio (\S+)$", line[0])
        self.assertIsNotNone(m, line[0])
        for value, key in zip(m.groups(), ("tuned_worst", "paper_worst", "ratio_tuned_to_paper")):
            expected = j["out_of_sample"][key]
            self.assertEqual(value, "none" if expected is None else f"{expected:.6g}", line[0])
        # The convergence figure of the tuning run.
        p = run("plot", os.path.join(WORK, "tune_t1.h5"))
        self.assertEqual(p.returncode, 0, p.stderr)
        png = os.path.join(WORK, "tune_t1_convergence.png")
        self.assertEqual(p.stdout.strip().splitlines(), [png])
        self.assertGreater(os.path.getsize(png), 10000)
        p = run("tune", os.path.join(STUDIES, "quick.toml"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("no [tune] section", p.stderr)


class FalsifyTest(unittest.TestCase):
    def test_a_study_integrated_by_cvode_is_confirmed_by_the_ndf(self):
        # With method = "cvode" every confirmation rerun was CVODE's again: not an independent
        # check. The summary and falsify's JSON name the other implementation.
        study = shipped_study_with("quick.toml", os.path.join(WORK, "quick_cvode.toml"),
                                   ("rtol = 1e-6", 'method = "cvode"\nrtol = 1e-6'))
        p = run("run", study, "-q", "--json", "-o", os.path.join(WORK, "quick_cvode.h5"), "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual((j["first_method"], j["confirmation_method"]), ("cvode", "ndf"))
        human = run("summary", os.path.join(WORK, "quick_cvode.h5"))
        self.assertIn("decision table (first run with cvode, rerun with ndf at 100x tighter tolerances", human.stdout)
        p = run("falsify", study, "--budget", "4", "--repeat", "1", "--json", "-o",
                os.path.join(WORK, "quick_cvode_falsify.h5"), "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(json.loads(p.stdout)["confirmation_method"], "trackbound NDF")

    def test_planted_violation_is_found_confirmed_and_reproduced(self):
        out = os.path.join(WORK, "planted.h5")
        p = run("falsify", os.path.join(STUDIES, "falsify_planted.toml"), "-o", out, "--repeat", "3",
                "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual(j["search"]["falsified"], 3)
        self.assertEqual(j["search"]["falsification_rate"], 1.0)
        self.assertTrue(j["best_confirmed"])
        # The human summary: the figures at 6 significant digits, as tune and run print them
        # ("mean 269.1111111111111" before); the point's coordinates keep every digit.
        human = run("falsify", os.path.join(STUDIES, "falsify_planted.toml"), "-o",
                    os.path.join(WORK, "planted_human.h5"), "--repeat", "3", "--force")
        self.assertEqual(human.returncode, 0, human.stderr)
        search = [x for x in human.stdout.splitlines() if x.startswith("  search: ")][0]
        best = j["search"]["best_measure"]
        self.assertTrue(search.endswith(f"; best {best:.6g}"), search)
        mean = j["search"]["mean_simulations_to_falsify"]
        self.assertIn(f"mean {mean:.6g},", search)
        at = [x for x in human.stdout.splitlines() if x.startswith("    at ")][0]
        shown = dict(token.split("=") for token in at.split()[1:])
        self.assertEqual({k: float(v) for k, v in shown.items()}, j["best"]["parameters"])
        # A planted bound is not the paper's: what is found is "falsified", not a counterexample.
        self.assertEqual(j["falsified_kind"], "falsified")
        for key in ("random", "box", "best", "simulations", "confirmation_simulations"):
            self.assertIn(key, j)
        self.assertEqual(len(j["box"]), 12)
        # The falsified point's file: a study of fixed values that simulate and run reproduce.
        ce = j["falsified_file"]
        self.assertEqual(ce, os.path.join(WORK, "planted_falsified.toml"))
        self.assertTrue(os.path.isfile(ce))
        self.assertFalse(os.path.exists(os.path.join(WORK, "planted_counterexample.toml")))
        p2, sim = simulate_json(ce, "--no-output")
        self.assertEqual(p2.returncode, 0, p2.stderr)
        self.assertEqual(sim["ratio_certified"], j["best"]["ratio_certified"])
        self.assertGreater(sim["ratio_certified"] / 0.38, 1.0)
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["format"], "trackbound/falsify")
            s = f["search"]
            self.assertEqual(len(s["measure"]), sum(r["simulations"] for r in j["search"]["per_run"]))
            self.assertTrue(np.all(np.diff(s["best_so_far"][:][s["repeat"][:] == 0]) >= 0))
            self.assertIn("random", f)
        p = run("plot", out)
        plotted(self, p, ("planted_falsification.png",))
        # A planted (scaled) bound is falsified, never labelled a counterexample to Theorem 1.
        with h5py.File(out, "r") as f:
            texts = figure_texts(plot_module().fig_falsification(f))
        self.assertIn("first confirmed falsified point (one per run)", texts)
        self.assertFalse([t for t in texts if "counterexample" in t], texts)
        # Never overwritten without --force.
        p = run("falsify", os.path.join(STUDIES, "falsify_planted.toml"), "-o", out)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--force", p.stderr)

    def test_warm_start_from_a_study_and_bad_input(self):
        quick = os.path.join(STUDIES, "quick.toml")
        mc = os.path.join(WORK, "quick_for_falsify.h5")
        self.assertEqual(run("run", quick, "-o", mc, "-q").returncode, 0)
        out = os.path.join(WORK, "quick_falsify.h5")
        p = run("falsify", quick, "--from", mc, "--warm", "3", "--budget", "12", "--json", "-o", out)
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual(j["warm_starts"], 3)
        self.assertFalse(j["best_confirmed"])
        self.assertIsNone(j["falsified_file"])
        self.assertEqual(j["falsified_kind"], "counterexample")
        # The worst point is always written as a study file that reproduces it.
        self.assertEqual(j["worst_file"], os.path.join(WORK, "quick_falsify_worst.toml"))
        _, sim = simulate_json(j["worst_file"], "--no-output")
        self.assertEqual(sim["ratio_certified"], j["best"]["ratio_certified"])
        self.assertEqual(sim["ratio_certified_after_transient"], j["best"]["ratio_certified_after_transient"])
        with h5py.File(out, "r") as f, h5py.File(mc, "r") as m:
            s = f["search"]
            self.assertEqual(list(s["phase"][:3]), [0, 0, 0])  # warm starts first
            fig = plot_module().fig_falsification(f)
            warm = [ln for ln in fig.axes[0].lines if ln.get_marker() == "D"]
            self.assertEqual(len(warm), 1)
            np.testing.assert_array_equal(warm[0].get_ydata(), s["measure"][:3])
            self.assertIn("warm start: one of the 3 worst samples of --from, evaluated first", figure_texts(fig))
            self.assertEqual(len(s["phase"]), 12)
            worst = np.argsort(-m["samples"]["ratio_certified"][:], kind="stable")[:3]
            self.assertTrue(np.allclose(s["b"][:3], m["samples"]["b"][:][worst], rtol=0, atol=0))
        # Bad input: exit 2, one line naming the problem, nothing written.
        other = os.path.join(WORK, "planted_mc.h5")
        bad = [
            (["--from", os.path.join(WORK, "nothing.h5")], "no such file"),
            (["--from", os.path.join(WORK, "planted.toml.h5")], "no such file"),
            (["--measure", "speed"], "--measure 'speed' is not one of"),
            (["--measure", "ratio_printed"], "--measure 'ratio_printed' is not one of"),
            (["--budget", "-3"], "--budget"),
        ]
        for args, message in bad:
            with self.subTest(args=args):
                target = os.path.join(WORK, "never.h5")
                p = run("falsify", quick, "-o", target, *args)
                self.assertEqual(p.returncode, 2, p.stdout)
                self.assertIn(message, p.stderr)
                self.assertEqual(len(p.stderr.strip().splitlines()), 1)
                self.assertFalse(os.path.exists(target))
                self.assertFalse(os.path.exists(os.path.join(WORK, "never_worst.toml")))
        planted = os.path.join(STUDIES, "falsify_planted.toml")
        p = run("falsify", planted, "--from", mc, "-o", os.path.join(WORK, "never.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("are not the study's", p.stderr)
        p = run("falsify", os.path.join(STUDIES, "quick.toml"), "--from", quick, "-o", other)
        self.assertEqual(p.returncode, 2)
        self.assertIn("not an HDF5 file", p.stderr)
        self.assertFalse(os.path.exists(other))


class PlotTest(unittest.TestCase):
    def test_ctrl_c_during_plot_or_report_says_nothing_was_written(self):
        # A Ctrl-C printed Python's KeyboardInterrupt traceback (from inside matplotlib), and
        # trackbound died by the signal in silence.
        where = fresh_dir("plot_sigint")
        study = quick_results(self, os.path.join(where, "q.h5"), "--samples", "400")
        figs = os.path.join(where, "new", "figs")

        def interrupt(args, sig, group, when):
            proc = subprocess.Popen([EXE, *args], cwd=where, start_new_session=True, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
            when(proc)
            self.assertIsNone(proc.poll(), f"{args[0]} ended before the signal")
            (os.killpg if group else os.kill)(proc.pid, sig)  # group: a terminal's Ctrl-C
            _, err = proc.communicate(timeout=60)
            return proc.returncode, err

        def while_drawing(proc):  # the staging directory of the first figure is there
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and proc.poll() is None:
                if os.path.isdir(figs) and any(n.startswith(".trackbound_plot") for n in os.listdir(figs)):
                    return
                time.sleep(0.01)

        def child_of(proc):  # the pid of trackbound's child (forked, maybe not yet the script), or None
            for pid in filter(str.isdigit, os.listdir("/proc")):
                try:
                    with open(f"/proc/{pid}/stat") as f:
                        if int(f.read().rsplit(")", 1)[1].split()[1]) == proc.pid:
                            return int(pid)
                except (OSError, IndexError, ValueError):
                    continue
            return None

        def at_fork(proc):  # at once when the child is there: Python's start-up, before the script's handlers
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and proc.poll() is None and child_of(proc) is None:
                time.sleep(0.001)

        def while_importing(proc):  # some way into the script's imports (about a second), no figure yet
            at_fork(proc)
            time.sleep(0.3)

        # A signal in the first milliseconds was ignored by the script's Python until 2026-12-21,
        # and the command then finished with exit 0: trackbound now holds both blocked through the
        # exec until the script's handlers are in place (at_fork), so none is lost.
        report = ["report", study, "-o", os.path.join(where, "r.html")]
        cases = [("plot", ["plot", study, "-o", figs], while_drawing), ("plot", ["plot", study, "-o", figs], at_fork),
                 ("plot", ["plot", study, "-o", figs], while_importing), ("report", report, at_fork),
                 ("report", report, while_importing)]
        for name, args, when in cases:
            for sig, group in ((signal.SIGINT, True), (signal.SIGINT, False), (signal.SIGTERM, False)):
                with self.subTest(command=name, when=when.__name__, signal=sig.name, group=group):
                    # A failure must not leave its figures to the next case: each starts clean.
                    shutil.rmtree(os.path.join(where, "new"), ignore_errors=True)
                    if os.path.exists(os.path.join(where, "r.html")):
                        os.remove(os.path.join(where, "r.html"))
                    code, err = interrupt(args, sig, group, when)
                    self.assertEqual(code, 128 + sig, err)
                    self.assertIn(f"trackbound_{name}: interrupted ({sig.name}) before it ended; nothing was written",
                                  err)
                    self.assertNotIn("Traceback", err)
                    self.assertEqual(sorted(os.listdir(where)), ["q.h5"])  # no figure, page or directory made
        # The report's main, stopped while it builds the page, and a signal during its final write.
        harness = (
            "import os, signal, sys, time; sys.path.insert(0, sys.argv[1]); import trackbound_report as tr\n"
            "build, write = tr.report_html, tr.write_atomically\n"
            "if sys.argv[2] == 'build':\n"
            "    tr.report_html = lambda f: (os.kill(os.getpid(), signal.SIGINT), time.sleep(5), build(f))[2]\n"
            "else:\n"
            "    tr.write_atomically = lambda p, t: (os.kill(os.getpid(), signal.SIGTERM), write(p, t))[1]\n"
            "sys.exit(tr.main(['trackbound_report', sys.argv[3], '-o', sys.argv[4]]))\n")
        scripts = os.path.dirname(PLOT_SCRIPT)
        page = os.path.join(where, "h.html")
        p = subprocess.run([sys.executable, "-c", harness, scripts, "build", study, page], capture_output=True,
                           text=True, timeout=120)
        self.assertEqual(p.returncode, 130, p.stderr)
        self.assertIn("trackbound_report: interrupted (SIGINT) before it ended; nothing was written", p.stderr)
        self.assertFalse(os.path.exists(page))
        p = subprocess.run([sys.executable, "-c", harness, scripts, "write", study, page], capture_output=True,
                           text=True, timeout=120)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("trackbound_report: SIGTERM came during the final write, which was finished first", p.stderr)
        self.assertTrue(os.path.isfile(page))
        self.assertEqual([n for n in os.listdir(where) if n.startswith(".trackbound")], [])

    def test_a_script_that_fails_without_a_word_is_named(self):
        # A python that ended with exit 1 and printed nothing (or was killed) left plot and
        # report to end with exit 1 in silence.
        where = fresh_dir("silent_script")
        sim = os.path.join(where, "ex2.h5")
        self.assertEqual(run("simulate", "--example", "2", "--horizon", "2", "-o", sim).returncode, 0)
        killer = os.path.join(where, "killed.sh")
        with open(killer, "w") as f:
            f.write("#!/bin/sh\nkill -9 $$\n")
        os.chmod(killer, 0o755)
        study = quick_results(self, os.path.join(where, "quick.h5"))
        for command, args in (("plot", [sim, "-o", os.path.join(where, "figs")]),
                              ("report", [study, "-o", os.path.join(where, "r.html")])):
            for python, how in (("/bin/false", "ended with exit 1"), (killer, "was killed by signal 9")):
                p = run(command, *args, "--python", python)
                self.assertEqual(p.returncode, 1, p.stderr)
                self.assertIn(f"trackbound {command}: error: '{python} ", p.stderr)
                self.assertIn(how, p.stderr)

    def test_an_output_directory_that_is_a_file_is_named_as_such(self):
        # makedirs said only "'afile' File exists".
        where = fresh_dir("plot_not_a_dir")
        sim = os.path.join(where, "ex2.h5")
        self.assertEqual(run("simulate", "--example", "2", "--horizon", "2", "-o", sim).returncode, 0)
        afile = os.path.join(where, "afile")
        open(afile, "w").close()
        dangling = os.path.join(where, "dangling")
        os.symlink(os.path.join(where, "nowhere"), dangling)
        for out, what in ((afile, "is not a directory"), (dangling, "is a symbolic link to '")):
            p = run("plot", sim, "-o", out)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn(f"-o '{out}' {what}", p.stderr)
            self.assertIn("plot writes its figures into a directory", p.stderr)
        self.assertEqual(sorted(os.listdir(where)), ["afile", "dangling", "ex2.h5"])

    def test_figures_1_to_9(self):
        for example in ("1", "2"):
            self.assertEqual(run("simulate", "--example", example, "-o",
                                 os.path.join(WORK, "plots", f"example{example}.h5")).returncode, 0)
        self.assertEqual(run("hysteresis", "-o", os.path.join(WORK, "plots", "fig1.h5")).returncode, 0)
        figures = {"example1.h5": ("_fig2_state.png", "_fig3_error.png", "_fig3_error_log.png",
                                   "_fig4_theta_hat.png", "_fig5_control.png", "_deviation.png"),
                   "example2.h5": ("_fig6_state.png", "_fig7_error.png", "_fig7_error_log.png",
                                   "_fig8_theta_hat.png", "_fig9_control.png", "_deviation.png"),
                   "fig1.h5": ("_fig1_hysteresis.png",)}
        for name, suffixes in figures.items():
            p = run("plot", os.path.join(WORK, "plots", name))
            plotted(self, p, suffixes)
        # The deviation figures draw Lemma 1's / Lemma 2's band of the file, in its words.
        tp = plot_module()
        for name, lemma, what in (("example1.h5", "Lemma 1", "u - c v"),
                                  ("example2.h5", "Lemma 2", "N(v) - m v")):
            path = os.path.join(WORK, "plots", name)
            with h5py.File(path, "r") as f:
                band = float(f["summary"].attrs["deviation_band"])
                run_ = tp.read_traces(f["traces"])
                run_["_label"] = name
                fig = tp.fig_deviation(run_, tp.attrs_dict(f["parameters"]), tp.attrs_dict(f["summary"]))
            texts = figure_texts(fig)
            self.assertTrue(any(f"{lemma}'s band: |{what}|" in t and f"{band:.5g}" in t for t in texts),
                            texts)
            self.assertEqual(sorted(abs(line.get_ydata()[0]) for line in fig.axes[0].lines
                                    if line.get_linestyle() == "--" and len(line.get_ydata()) == 2),
                             [band, band])
        pngs = sorted(os.listdir(os.path.join(WORK, "plots")))
        for n in range(1, 10):
            self.assertTrue(any(f"_fig{n}_" in png and png.endswith(".png") for png in pngs),
                            f"no PNG for Fig. {n} in {pngs}")
        self.assertTrue(any(png.endswith("_error_log.png") for png in pngs))

    def test_an_empty_histogram_panel_says_why(self):
        # Every run stopped by its work budget before the transient ended: panel (b) has no
        # ratio in any run, and said nothing, which looked like a fault of the figure.
        study = shipped_study_with("quick.toml", os.path.join(WORK, "plots", "budget.toml"),
                                   ("rtol = 1e-6", "rtol = 1e-6\nmax_rhs_evals = 10"))
        out = os.path.join(WORK, "plots", "budget.h5")
        p = run("run", study, "-o", out, "-q", "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        tp = plot_module()
        with h5py.File(out, "r") as f:
            self.assertTrue(np.isnan(f["samples/ratio_certified_after_transient"][:]).all())
            self.assertTrue(np.isfinite(f["samples/ratio_certified"][:]).any())
            fig, _ = tp.fig_study_ratio_hist(tp.Study(f, out))
        texts = figure_texts(fig)
        self.assertTrue(any("no run reached t = 1 s, where the transient ends" in t for t in texts), texts)

    def test_plot_rejects_files_that_are_not_ours(self):
        foreign = os.path.join(WORK, "foreign.h5")
        with h5py.File(foreign, "w") as f:
            f["x"] = np.arange(3.0)
        p = run("plot", foreign)
        self.assertEqual(p.returncode, 2)
        self.assertIn("not a trackbound result", p.stderr)
        text = os.path.join(WORK, "text.h5")
        with open(text, "w") as f:
            f.write("hello\n")
        p = run("plot", text)
        self.assertEqual(p.returncode, 2)
        self.assertIn("not a readable HDF5 file", p.stderr)
        self.assertEqual(run("plot", os.path.join(WORK, "missing.h5")).returncode, 2)

    def test_study_outside_the_assumptions_is_drawn_apart(self):
        # quick.toml with b down to -0.5: b <= 0 breaks an assumption of Theorem 1.
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read()
        self.assertIn("b = { uniform = [0.7, 1.3] }", text)
        text = text.replace("b = { uniform = [0.7, 1.3] }", "b = { uniform = [-0.5, 2.0] }")
        text = text.replace("samples = 40", "samples = 60").replace('name = "quick"', 'name = "mixed"')
        study = os.path.join(WORK, "mixed.toml")
        with open(study, "w") as f:
            f.write(text)
        out = os.path.join(WORK, "mixed.h5")
        p = run("run", study, "-o", out, "--json")
        self.assertIn(p.returncode, (0, 1), p.stderr)
        j = json.loads(p.stdout)
        counts = {g: j["groups"][g]["count"] for g in ("theorem_applies", "assumptions_not_met",
                                                       "undecided")}
        self.assertGreater(counts["assumptions_not_met"], 0)
        self.assertGreater(counts["theorem_applies"], 0)
        p = run("plot", out)
        envelope, _, _ = plotted(self, p, ("mixed_envelope.png", "mixed_ratio_hist.png",
                                           "mixed_ratio_vs_params.png"))
        # The runs outside the assumptions are drawn, in their own colour (orange).
        self.assertTrue(has_colour(envelope, (1.0, 0.498, 0.055)))
        line = (f"theorem applies {counts['theorem_applies']}, assumptions not met "
                f"{counts['assumptions_not_met']}, undecided {counts['undecided']}")
        tp = plot_module()
        with h5py.File(out, "r") as f:
            study = tp.Study(f, out)
            # Envelope: (a) the theorem's runs, (b) the others, each group by name and count.
            fig = tp.fig_study_envelope(study)
            self.assertEqual(len(fig.axes), 2)
            self.assertIn(line, fig._suptitle.get_text().replace("\n", " "))
            first = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
            second = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
            self.assertTrue(all("assumptions not met" not in t for t in first), first)
            self.assertIn(f"assumptions not met ({counts['assumptions_not_met']}): median", second)
            self.assertIn(f"theorem applies ({counts['theorem_applies']}): median", first)
            # Histograms: one entry per group with its count, and the after-transient panel.
            fig, _ = tp.fig_study_ratio_hist(study)
            texts = figure_texts(fig)
            self.assertIn(line, fig._suptitle.get_text().replace("\n", " "))
            for group, label in (("theorem_applies", "theorem applies"),
                                 ("assumptions_not_met", "assumptions not met")):
                self.assertTrue(any(t.startswith(f"{label}: {counts[group]} runs") for t in texts), texts)
            self.assertIn("ratio_certified_after_transient", fig.axes[1].get_title())
            # Scatter: all seven classes in the legend, under the title of their group.
            fig, _ = tp.fig_study_ratio_vs_params(study)
            titles = [leg.get_title().get_text() for leg in fig.legends]
            for group, label in (("theorem_applies", "theorem applies"),
                                 ("assumptions_not_met", "assumptions not met"),
                                 ("undecided", "undecided")):
                self.assertIn(f"{label}: {counts[group]}", titles)
            groups = {leg.get_title().get_text().split(":")[0]:
                      [t.get_text().split(" (")[0] for t in leg.get_texts()] for leg in fig.legends}
            self.assertEqual(groups["theorem applies"], ["holds", "violates certified",
                                                         "violates empirical only"])
            self.assertEqual(groups["assumptions not met"], ["assumption not met"])
            self.assertEqual(groups["undecided"], ["numerical failure", "inaccurate", "inconclusive"])
            # The runs with b <= 0 have no ratio; their panel still spans all of b.
            b = f["samples/b"][:]
            panel = next(ax for ax in fig.axes if ax.get_xlabel().startswith("b  ("))
            self.assertLessEqual(panel.get_xlim()[0], b.min())
            self.assertGreaterEqual(panel.get_xlim()[1], b.max())

    def test_the_script_has_no_corrected_ratio(self):
        # ratio_corrected and r_bar had no basis and are gone from the files: not one word of
        # them may come back into the figures.
        with open(PLOT_SCRIPT) as f:
            lines = f.read().lower().splitlines()
        for word in ("corrected", "r_bar", "bound_ratio_max", "ratio_printed", "counterexample_"):
            found = [f"{PLOT_SCRIPT}:{i + 1}: {line.strip()}" for i, line in enumerate(lines)
                     if word in line]
            self.assertEqual(found, [], word)


def example2_study(name, study_lines, replace=()):
    """studies/example2_uncertain.toml renamed, its sampling design replaced by study_lines and
    the (old, new) pairs of replace applied, written into WORK; returns (path, results path)."""
    with open(os.path.join(STUDIES, "example2_uncertain.toml")) as f:
        text = f.read()
    pairs = [('name = "example2_uncertain"', f'name = "{name}"'), ("samples = 10000\n", ""),
             ('design = "sobol"      # mc | lhs | sobol\n', study_lines), *replace]
    for old, new in pairs:
        assert old in text, old
        text = text.replace(old, new)
    path = os.path.join(WORK, f"{name}.toml")
    with open(path, "w") as f:
        f.write(text)
    return path, os.path.join(WORK, f"{name}.h5")


def panel(fig, metric):
    """The axes of a figure whose title names metric (a colour bar has no title)."""
    return next(ax for ax in fig.axes if metric in ax.get_title())


def worst_per_cell(values, cells, count):
    """max over the runs of every cell of the finite values (NaN if none), cell by cell."""
    out = np.full(count, np.nan)
    for c in range(count):
        v = values[cells == c]
        v = v[np.isfinite(v)]
        if v.size:
            out[c] = v.max()
    return out


SENSITIVITY_METRICS = ("ratio_certified", "e_norm_max_after_transient")


class SensitivityAndGridPlotTest(unittest.TestCase):
    """The figures of design = "saltelli" / "morris" (indices in /sensitivity) and "grid"."""

    def run_study(self, name, study_lines, replace=()):
        study, out = example2_study(name, study_lines, replace)
        p = run("run", study, "-o", out, "-q")
        self.assertIn(p.returncode, (0, 1), p.stderr)
        return out

    def test_saltelli_and_morris_studies_draw_the_sensitivity_figure(self):
        tp = plot_module()
        cases = (("sens_saltelli", 'design = "saltelli"\nsamples = 16\nbootstrap = 100\n',
                  "total", "N = 16 base rows, 224 runs"),
                 ("sens_morris", 'design = "morris"\nsamples = 8\n', "mu_star",
                  "r = 8 trajectories, 104 runs"))
        for name, lines, key, counts in cases:
            with self.subTest(design=name):
                out = self.run_study(name, lines)
                p = run("plot", out)
                plotted(self, p, (f"{name}_envelope.png", f"{name}_ratio_hist.png",
                                  f"{name}_ratio_vs_params.png", f"{name}_sensitivity.png"))
                with h5py.File(out, "r") as f:
                    method = f["sensitivity"].attrs["method"]
                    params = f["sensitivity"].attrs["parameters"].split(",")
                    ranked = {m: np.asarray(f["sensitivity"][m][key][:]) for m in SENSITIVITY_METRICS}
                    fig, _ = tp.fig_study_sensitivity(tp.Study(f, out))
                texts = figure_texts(fig)
                self.assertEqual(method, name.split("_")[1])
                self.assertEqual(len(params), 12)
                title = fig._suptitle.get_text()
                self.assertIn(f"Study {name}", title)
                self.assertIn("Saltelli" if method == "saltelli" else "Morris", title)
                self.assertIn(counts, title)
                for metric in SENSITIVITY_METRICS:
                    self.assertTrue(any(t.startswith(f"(a) {metric}") or t.startswith(f"(b) {metric}")
                                        for t in texts), texts)
                    # Every parameter, ranked by the total index (Saltelli) or mu* (Morris).
                    ax = panel(fig, metric)
                    labels = [t.get_text() for t in ax.get_yticklabels()]
                    v = ranked[metric]
                    order = sorted(range(len(v)), key=lambda i: (not np.isfinite(v[i]),
                                                                 -v[i] if np.isfinite(v[i]) else i))
                    self.assertEqual(labels, [params[i] for i in order])
                    # The dark bars are the file's ST / mu*, in that order.
                    widths = [bar.get_width() for bar in ax.containers[1 if method == "saltelli" else 0]]
                    np.testing.assert_allclose(widths, np.nan_to_num(v[order]), rtol=0, atol=0)
                legend = [t.get_text() for t in fig.legends[0].get_texts()]
                if method == "saltelli":
                    self.assertIn("total index ST", legend)
                    self.assertIn("95 % bootstrap interval (100 resamples)", legend)
                    self.assertTrue(any("base rows used" in t for t in texts), texts)
                else:
                    self.assertTrue(any("trajectories used" in t for t in texts), texts)

    def test_grid_studies_draw_the_worst_run_per_grid_point(self):
        tp = plot_module()
        # Two axes, log-spaced; sigma2 = 2 makes runs numerical failures (hatched cells).
        two = (('sigma2 = 0.1', 'sigma2 = { grid = [0.02, 2.0], levels = 3, scale = "log" }'),
               ('l = 100', 'l = { grid = [1, 1000], levels = 3, scale = "log" }'),
               ("seed = 20261213", "seed = 3"))
        out = self.run_study("grid_two", 'design = "grid"\nsamples = 2\n', two)
        plotted(self, run("plot", out), ("grid_two_envelope.png", "grid_two_ratio_hist.png",
                                         "grid_two_ratio_vs_params.png", "grid_two_grid.png"))
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["grid_axes"], "sigma2,l")
            self.assertEqual(f.attrs["grid_levels"], "3,3")
            per_point = int(f.attrs["design_samples"])
            s = f["samples"]
            cls = s["class"][:]
            columns = {m: s[m][:] for m in SENSITIVITY_METRICS}
            sigma2, l_ = s["sigma2"][:], s["l"][:]
            fig, _ = tp.fig_study_grid(tp.Study(f, out))
        cells = np.arange(cls.size) // per_point   # the last axis (l) varies fastest
        self.assertTrue(np.all(np.diff(sigma2[::3 * per_point]) > 0))
        self.assertTrue(np.all(np.diff(l_[:3 * per_point:per_point]) > 0))
        not_conclusive = worst_per_cell(np.where(np.isin(cls, (0, 1, 2)), 0.0, 1.0), cells, 9)
        violating = worst_per_cell(np.isin(cls, (1, 2)).astype(float), cells, 9)
        self.assertGreater(not_conclusive.sum(), 0)   # the marking is exercised
        for metric, values in columns.items():
            ax = panel(fig, metric)
            mesh = next(c for c in ax.collections if isinstance(c, matplotlib_quadmesh()))
            rows, cols = mesh.get_coordinates().shape[0] - 1, mesh.get_coordinates().shape[1] - 1
            self.assertEqual((rows, cols), (3, 3))
            shown = np.ma.filled(np.ma.asarray(mesh.get_array(), dtype=float), np.nan)
            self.assertEqual(shown.size, 9)
            np.testing.assert_array_equal(shown.reshape(rows, cols),
                                          worst_per_cell(np.where(np.isin(cls, (0, 1, 2)), values, np.nan), cells, 9).reshape(3, 3))
            hatched = [p for p in ax.patches if p.get_hatch()]
            outlined = [p for p in ax.patches if not p.get_hatch() and p.get_linewidth() > 2]
            self.assertEqual(len(hatched), int(not_conclusive.sum()))
            self.assertEqual(len(outlined), int(violating.sum()))
            self.assertEqual(ax.get_xscale(), "log")
            self.assertEqual(ax.get_yscale(), "log")
            np.testing.assert_allclose(ax.get_yticks(), [0.02, 0.2, 2.0], rtol=1e-12)
        self.assertIn("grid over sigma2 (3 levels) \u00d7 l (3 levels), 2 runs per point",
                      fig._suptitle.get_text())
        # One axis: the worst run per level against the level.
        one = (('sigma2 = 0.1', 'sigma2 = { grid = [0.02, 2.0], levels = 4, scale = "log" }'),
               ("seed = 20261213", "seed = 1"))
        out = self.run_study("grid_one", 'design = "grid"\nsamples = 2\n', one)
        plotted(self, run("plot", out), ("grid_one_envelope.png", "grid_one_ratio_hist.png",
                                         "grid_one_ratio_vs_params.png", "grid_one_grid.png"))
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["grid_axes"], "sigma2")
            s = f["samples"]
            cls = s["class"][:]
            columns = {m: s[m][:] for m in SENSITIVITY_METRICS}
            sigma2 = s["sigma2"][:]
            fig, _ = tp.fig_study_grid(tp.Study(f, out))
        cells = np.arange(cls.size) // 2
        levels = sigma2[::2]
        np.testing.assert_allclose(levels, np.geomspace(0.02, 2.0, 4), rtol=1e-12)
        not_conclusive = worst_per_cell(np.where(np.isin(cls, (0, 1, 2)), 0.0, 1.0), cells, 4)
        self.assertGreater(not_conclusive.sum(), 0)
        for metric, values in columns.items():
            ax = panel(fig, metric)
            line = next(ln for ln in ax.lines if ln.get_label() == "worst conclusive run per point (max)")
            np.testing.assert_allclose(line.get_xdata(), levels, rtol=1e-12)
            np.testing.assert_array_equal(line.get_ydata(),
                                          worst_per_cell(np.where(np.isin(cls, (0, 1, 2)), values, np.nan), cells, 4))
            self.assertEqual(ax.get_xscale(), "log")
        texts = figure_texts(fig)
        self.assertTrue(any(t.startswith("\u00d7k: k runs of the point not conclusive") for t in texts),
                        texts)


def matplotlib_quadmesh():
    import matplotlib.collections
    return matplotlib.collections.QuadMesh


if __name__ == "__main__":
    EXE = os.path.abspath(sys.argv[1])
    WORK = os.path.abspath(sys.argv[2])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    # Further arguments go to unittest: e.g. -k SensitivityAndGrid, or a test class name.
    unittest.main(argv=[sys.argv[0], "-v", *sys.argv[3:]])
