"""End-to-end tests of the structured designs and global sensitivity: design constants as study
dimensions, grid / centered / saltelli / morris designs, the sensitivity command, /sensitivity in
the results file, replay, falsify over a design box, and bad input.

Usage: test_designs.py PATH/TO/trackbound WORKDIR
"""

import json
import os
import shutil
import subprocess
import sys
import unittest

import h5py
import numpy as np

from kill_helper import kill_once_rows_are_written

EXE = None
WORK = None
STUDIES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "studies")

# Example 2 over a 5 s horizon with three uncertain quantities: fast enough for dozens of runs.
BASE = """[study]
name = "{name}"
seed = 11
{study}

[plant]
example = 2
b = {{ uniform = [0.7, 1.3] }}

[actuator]
kind = "deadzone"
m = {{ uniform = [0.7, 1.3] }}

[controller]
{controller}

[initial]
x0 = [ {{ uniform = [-3.0, -2.0] }}, 3.5 ]

[simulation]
horizon = 5
output_dt = 0.05
"""


def run(*args):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=WORK)


def write_study(name, study, controller=""):
    path = os.path.join(WORK, name + ".toml")
    with open(path, "w") as f:
        f.write(BASE.format(name=name, study=study, controller=controller))
    return path


def samples_column(path, name):
    with h5py.File(path, "r") as f:
        return f["samples"][name][:]


class SensitivityTest(unittest.TestCase):
    def test_saltelli_study_writes_indices_and_is_thread_count_independent(self):
        study = write_study("sal", 'design = "saltelli"\nsamples = 32\nbootstrap = 200')
        outs = []
        for threads in ("1", "2"):
            out = os.path.join(WORK, f"sal_t{threads}.h5")
            p = run("run", study, "-o", out, "--threads", threads, "-q")
            self.assertEqual(p.returncode, 0, p.stderr)
            outs.append(out)
        self.assertIn("sensitivity (saltelli, 32 base rows, 160 runs", p.stdout)
        with h5py.File(outs[0], "r") as a, h5py.File(outs[1], "r") as b:
            self.assertEqual(a.attrs["samples"], 32 * 5)  # N (d + 2), d = 3
            self.assertEqual(a.attrs["design_samples"], 32)
            g = a["sensitivity"]
            self.assertEqual(g.attrs["method"], "saltelli")
            self.assertEqual(g.attrs["parameters"].split(","), ["b", "m", "x0_1"])
            for metric in ("ratio_certified", "e_norm_max_after_transient"):
                m = g[metric]
                for ds in ("first", "first_lo", "first_hi", "total", "total_lo", "total_hi"):
                    self.assertEqual(m[ds].shape, (3,))
                    np.testing.assert_array_equal(m[ds][:], b["sensitivity"][metric][ds][:])
                self.assertEqual(m.attrs["rows_used"] + m.attrs["rows_dropped"], 32)
                self.assertTrue(np.all(m["total_lo"][:] <= m["total"][:] + 1e-12))
                self.assertTrue(np.all(m["total"][:] <= m["total_hi"][:] + 1e-12))
        # The divergence indicator is only analysed with an [implementation].
        with h5py.File(outs[0], "r") as f:
            self.assertNotIn("diverged", f["sensitivity"])
        # summary --json carries the same indices.
        j = json.loads(run("summary", outs[0], "--json").stdout)
        self.assertEqual(j["sensitivity"]["method"], "saltelli")
        with h5py.File(outs[0], "r") as f:
            self.assertAlmostEqual(j["sensitivity"]["metrics"]["ratio_certified"]["total"][0],
                                   f["sensitivity"]["ratio_certified"]["total"][0], places=14)

    def test_sensitivity_command_sets_the_design_and_replay_reproduces_a_run(self):
        study = write_study("plain", 'design = "sobol"\nsamples = 8')
        out = os.path.join(WORK, "plain_sens.h5")
        p = run("sensitivity", study, "-o", out, "-q")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["design"], "saltelli")
            self.assertIn('design = "saltelli"', f.attrs["study_text"])
            self.assertIn("sensitivity", f)
        # The stored study is the one run: replay gives the row's numbers back.
        r = samples_column(out, "ratio_certified")
        p = run("replay", out, "--sample", "13", "--json", "-o", os.path.join(WORK, "plain_r13.h5"))
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(json.loads(p.stdout)["ratio_certified"], r[13])
        out_m = os.path.join(WORK, "plain_morris.h5")
        p = run("sensitivity", study, "--method", "morris", "-o", out_m, "-q")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("sensitivity (morris, 8 trajectories, 32 runs", p.stdout)
        with h5py.File(out_m, "r") as f:
            g = f["sensitivity"]["ratio_certified"]
            self.assertEqual(g["mu_star"].shape, (3,))
            self.assertTrue(np.all(g["mu_star"][:] >= np.abs(g["mu"][:]) - 1e-12))
        p = run("sensitivity", study, "--method", "sobol", "-o", os.path.join(WORK, "never.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertFalse(os.path.exists(os.path.join(WORK, "never.h5")))


class ResumeTest(unittest.TestCase):
    def test_a_killed_sensitivity_study_resumes_to_the_same_file(self):
        study = write_study("res", 'design = "saltelli"\nsamples = 96\nbootstrap = 100')
        whole = os.path.join(WORK, "res_whole.h5")
        self.assertEqual(run("sensitivity", study, "-o", whole, "-q", "--threads", "1").returncode, 0)
        out = os.path.join(WORK, "res_killed.h5")
        code, _ = kill_once_rows_are_written([EXE, "sensitivity", study, "-o", out, "-q", "--threads", "1",
                                              "--batch", "16"], out + ".partial", 64, WORK)
        if code == 0:
            self.skipTest("the study finished before it could be killed")
        p = run("sensitivity", study, "--resume", out, "-q", "--threads", "2")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(whole, "r") as a, h5py.File(out, "r") as b:
            for name in a["samples"]:
                np.testing.assert_array_equal(a["samples"][name][:], b["samples"][name][:], err_msg=name)
            for metric in a["sensitivity"]:
                for ds in a["sensitivity"][metric]:
                    np.testing.assert_array_equal(a["sensitivity"][metric][ds][:],
                                                  b["sensitivity"][metric][ds][:])


class GridTest(unittest.TestCase):
    def test_grid_over_design_constants_lays_out_cells_and_replays(self):
        study = write_study("grid", 'design = "grid"\nsamples = 2',
                            'sigma2 = { grid = [0.05, 0.2], levels = 3, scale = "log" }\n'
                            'l = { grid = [10, 1000], levels = 2, scale = "log" }')
        out = os.path.join(WORK, "grid.h5")
        p = run("run", study, "-o", out, "-q")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["samples"], 3 * 2 * 2)
            self.assertEqual(f.attrs["grid_axes"], "sigma2,l")
            self.assertEqual(f.attrs["grid_levels"], "3,2")
            s = f["samples"]
            np.testing.assert_allclose(s["sigma2"][:], np.repeat([0.05, 0.1, 0.2], 4), rtol=1e-14)
            np.testing.assert_allclose(s["l"][:], np.tile(np.repeat([10.0, 1000.0], 2), 3), rtol=1e-14)
            # Common random numbers: the same inner points in every cell.
            b = s["b"][:].reshape(6, 2)
            self.assertTrue(np.all(b == b[0]))
            r = s["ratio_certified"][:]
        p = run("replay", out, "--sample", "7", "--json", "-o", os.path.join(WORK, "grid_r7.h5"))
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(json.loads(p.stdout)["ratio_certified"], r[7])

    def test_centered_design_steps_one_quantity_at_a_time(self):
        study = write_study("centered", 'design = "centered"\nsteps = 2')
        out = os.path.join(WORK, "centered.h5")
        p = run("run", study, "-o", out, "-q")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["samples"], 1 + 2 * 2 * 3)
            b, m = f["samples"]["b"][:], f["samples"]["m"][:]
        self.assertEqual(b[0], 1.0)   # the nominal point first: the medians
        self.assertEqual(m[0], 1.0)
        self.assertTrue(np.all(m[1:5] == 1.0))  # the first four runs step b alone
        np.testing.assert_allclose(b[1:5], 1.0 + 0.3 * np.array([-1, -0.5, 0.5, 1]) * 0.998, rtol=1e-12)


class DesignConstantsTest(unittest.TestCase):
    def test_uncertain_design_constants_in_run_falsify_and_tune(self):
        study = write_study("dc", 'samples = 16',
                            'sigma1 = { uniform = [0.005, 0.15] }\nk = [{ uniform = [-1.5, -0.5] }, -1.1]')
        out = os.path.join(WORK, "dc.h5")
        p = run("run", study, "-o", out, "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        s1 = samples_column(out, "sigma1")
        cls = samples_column(out, "class")
        # sigma1 >= sigma2 = 0.1 breaks Theorem 1's sigma2 > sigma1: assumption_not_met, the others run.
        np.testing.assert_array_equal(cls[s1 >= 0.1], 3)
        self.assertTrue(np.all(cls[s1 < 0.1] != 3))
        self.assertEqual(j["classes"]["assumption_not_met"], int(np.sum(s1 >= 0.1)))
        # The smallest bound of the envelope uses each sample's own sigma1.
        with h5py.File(out, "r") as f:
            t = f["envelope"]["t"][:]
            b0 = f["samples"]["bound0_certified"][:]
            ok = np.isfinite(b0)
            expect = np.min(b0[ok][:, None] * np.exp(-s1[ok][:, None] * t[None, :]), axis=0)
            np.testing.assert_allclose(f["envelope"]["B_min"][:], expect, rtol=1e-12)
        # falsify searches the design constants too.
        with open(study) as f:
            text = f.read()
        fstudy = os.path.join(WORK, "dc_falsify.toml")
        with open(fstudy, "w") as f:
            f.write(text + '\n[falsify]\nbudget = 12\nrepeat = 1\nalgorithm = "crs2"\nseed = 3\n')
        p = run("falsify", fstudy, "--json", "-o", os.path.join(WORK, "dc_falsify.h5"))
        self.assertEqual(p.returncode, 0, p.stderr)
        fj = json.loads(p.stdout)
        self.assertEqual([b["name"] for b in fj["box"]], ["b", "m", "sigma1", "k1", "x0_1"])
        # Its worst point is a study file with the design constants fixed at the point.
        self.assertEqual(run("check", fj["worst_file"]).returncode, 0)
        # tune refuses a constant that is also uncertain.
        tstudy = os.path.join(WORK, "dc_tune.toml")
        with open(tstudy, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["sigma1"]\nsigma1 = [0.005, 0.05]\n')
        p = run("tune", tstudy, "-o", os.path.join(WORK, "dc_tune.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("'sigma1' is uncertain in the study", p.stderr)


class BadInputTest(unittest.TestCase):
    def test_bad_designs_exit_2_naming_the_key_and_write_nothing(self):
        cases = [
            ('design = "grid"\nsamples = 2', 'l = { grid = [1, 100], levels = 1 }', "controller.l.levels"),
            ('design = "grid"\nsamples = 2', '', "study.design"),
            ('design = "saltelli"\nsamples = 8', '', None),  # 3 dimensions: fine
            ('design = "morris"\nsamples = 8\nlevels = 5', '', "study.levels"),
            ('samples = 8', 'gamma = { grid = [1, 4], levels = 3 }', "controller.gamma"),
        ]
        for i, (st, ct, key) in enumerate(cases):
            with self.subTest(key=key):
                study = write_study(f"bad{i}", st, ct)
                out = os.path.join(WORK, f"bad{i}.h5")
                p = run("run", study, "-o", out, "-q")
                if key is None:
                    self.assertEqual(p.returncode, 0, p.stderr)
                    continue
                self.assertEqual(p.returncode, 2, p.stdout)
                self.assertIn(key, p.stderr)
                self.assertFalse(os.path.exists(out))
                self.assertFalse(os.path.exists(out + ".partial"))
        # A Saltelli study of one dimension.
        path = os.path.join(WORK, "one.toml")
        with open(path, "w") as f:
            f.write('[study]\nsamples = 8\nseed = 1\ndesign = "saltelli"\n[plant]\nexample = 2\n'
                    'b = { uniform = [0.5, 1.5] }\n')
        p = run("run", path, "-o", os.path.join(WORK, "one.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("study.design", p.stderr)
        self.assertIn("at least 2 uncertain quantities", p.stderr)


def write_implementation(name, implementation, study='samples = 12\ndesign = "sobol"'):
    path = write_study(name, study)
    with open(path, "a") as f:
        f.write("\n[implementation]\n" + implementation + "\n")
    return path


class ImplementationTest(unittest.TestCase):
    """[implementation]: runs outside the theorem, reproducible, and every bad value named."""

    def test_runs_are_outside_the_theorem_reproducible_and_replayable(self):
        study = write_implementation(
            "impl", "sample_period = { uniform = [5e-4, 2e-3] }\ninput_delay = 1e-3\nsaturation = 200\n"
                    "measurement_noise = { rms = { uniform = [0.0, 0.01] }, bandwidth = 300 }")
        one, two = os.path.join(WORK, "impl1.h5"), os.path.join(WORK, "impl2.h5")
        p = run("run", study, "-o", one, "-q", "--threads", "1", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        s = json.loads(p.stdout)
        self.assertEqual(s["classes"]["outside_theorem"], 12)
        self.assertEqual(s["conclusive_runs"], 0)
        self.assertEqual(s["reruns"], 0)
        o = s["outside_theorem"]
        self.assertEqual(o["runs"], 12)
        self.assertIn("input_delay 0.001 s", o["implementation"])
        self.assertIn("sample_period uniform", o["implementation"])
        self.assertIn("measurement_noise_rms uniform", o["implementation"])
        self.assertEqual(o["diverged"]["count"] + 0, o["diverged"]["count"])
        self.assertGreaterEqual(o["within_bound"]["clopper_pearson_lower_95"], 0.0)
        self.assertEqual(run("run", study, "-o", two, "-q", "--threads", "2").returncode, 0)
        with h5py.File(one, "r") as f, h5py.File(two, "r") as g:
            for name in f["samples"]:
                np.testing.assert_array_equal(f["samples"][name][:], g["samples"][name][:], err_msg=name)
            self.assertEqual(list(f["samples/class"][:]), [7] * 12)
            for name in ("sample_period", "measurement_noise_rms", "diverged"):
                self.assertIn(name, f["samples"])
            self.assertEqual(f["samples/sample_period"].attrs["role"], "parameter")
        p = run("replay", one, "--sample", "3", "--no-output")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("bit for bit", p.stdout)
        p = run("summary", one)
        self.assertIn("outside the theorem (", p.stdout)
        # Noise of rms 0 is no noise, bit for bit.
        quiet = write_implementation("quiet", "sample_period = 1e-3\nmeasurement_noise = { rms = 0.0, bandwidth = 300 }")
        none = write_implementation("none", "sample_period = 1e-3")
        for path in (quiet, none):
            self.assertEqual(run("run", path, "-o", path[:-5] + ".h5", "-q").returncode, 0)
        with h5py.File(quiet[:-5] + ".h5", "r") as f, h5py.File(none[:-5] + ".h5", "r") as g:
            for name in g["samples"]:
                np.testing.assert_array_equal(f["samples"][name][:], g["samples"][name][:], err_msg=name)

    def test_a_grid_over_sample_period_and_delay_draws_its_heat_map(self):
        study = write_implementation(
            "impl_grid", 'sample_period = { grid = [1e-3, 1e-2], levels = 2, scale = "log" }\n'
                         "input_delay = { grid = [0.0, 0.01], levels = 2 }",
            study='samples = 3\ndesign = "grid"')
        out = os.path.join(WORK, "impl_grid.h5")
        p = run("run", study, "-o", out, "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        o = json.loads(p.stdout)["outside_theorem"]
        self.assertEqual(o["runs"], 12)
        # Per grid point: its axes' values, its counts and its own Clopper-Pearson bound.
        cells = o["grid_points"]
        self.assertEqual([(c["at"]["sample_period"], c["at"]["input_delay"]) for c in cells],
                         [(1e-3, 0.0), (1e-3, 0.01), (1e-2, 0.0), (1e-2, 0.01)])
        with h5py.File(out, "r") as f:
            div = f["samples/diverged"][:]
            ratio = f["samples/ratio_certified"][:]
        for k, c in enumerate(cells):
            rows = slice(3 * k, 3 * k + 3)
            self.assertEqual(c["runs"], 3)
            self.assertEqual(c["diverged"], int(np.sum(div[rows] == 1)))
            self.assertEqual(c["within_bound"], int(np.sum((div[rows] == 0) & (ratio[rows] <= 1))))
            w = c["within_bound"]
            # Exact one-sided bound: 0 without a success, 0.05^(1/3) when all 3 succeed.
            expect = 0.0 if w == 0 else (0.05 ** (1 / 3) if w == 3 else None)
            if expect is not None:
                self.assertAlmostEqual(c["within_bound_clopper_pearson_lower_95"], expect, places=12)
        self.assertEqual(sum(c["diverged"] for c in cells), o["diverged"]["count"])
        p = run("summary", out)
        self.assertIn("per grid point", p.stdout)
        self.assertIn("sample_period 0.001, input_delay 0.01:", p.stdout)
        with h5py.File(out, "r") as f:
            self.assertEqual(f.attrs["grid_axes"], "sample_period,input_delay")
            self.assertEqual(sorted(set(f["samples/input_delay"][:])), [0.0, 0.01])
        p = run("plot", out, "-o", os.path.join(WORK, "impl_grid_figures"))
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertTrue(any(w.endswith("_grid.png") for w in p.stdout.split()), p.stdout)

    def test_morris_effects_of_divergence_rank_the_delay_first(self):
        # Diverging runs are stopped early, so their other metrics are not outcomes and are
        # dropped; the divergence indicator is one, and its effects say what decides survival.
        study = write_implementation("impl_morris", "sample_period = { log_uniform = [2e-4, 2e-3] }\n"
                                                    "input_delay = { uniform = [0.0, 0.004] }",
                                     study='design = "morris"\nsamples = 10\nlevels = 4')
        out = os.path.join(WORK, "impl_morris.h5")
        p = run("run", study, "-o", out, "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        s = json.loads(p.stdout)
        diverged = s["outside_theorem"]["diverged"]["count"]
        self.assertTrue(0 < diverged < 60, diverged)  # both outcomes occur
        m = s["sensitivity"]["metrics"]["diverged"]
        self.assertEqual(m["trajectories_used"], 10)
        names = s["sensitivity"]["parameters"]
        self.assertEqual(names[int(np.argmax(m["mu_star"]))], "input_delay")
        with h5py.File(out, "r") as f:
            self.assertIn("diverged", f["sensitivity"])
            np.testing.assert_array_equal(f["sensitivity/diverged/mu_star"][:], m["mu_star"])
        # The sensitivity figure gets a panel for the indicator (its text is text in SVG).
        figures = os.path.join(WORK, "impl_morris_figures")
        p = run("plot", out, "-o", figures, "--format", "svg")
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(os.path.join(figures, "impl_morris_sensitivity.svg")) as f:
            svg = f.read()
        self.assertIn("(c) diverged: 1 if the loop diverged", svg)

    def test_tune_designs_for_an_implementation(self):
        study = write_implementation("impl_tune", "sample_period = 1e-3\ninput_delay = 2e-3")
        with open(study, "a") as f:
            f.write('\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 4\n')
        out = os.path.join(WORK, "impl_tune.h5")
        p = run("tune", study, "-o", out, "-q")
        self.assertIn(p.returncode, (0, 1), p.stderr)
        with h5py.File(out, "r") as f:
            self.assertIn("input_delay = 2e-3", f.attrs["study_text"])

    def test_falsify_searches_an_implementation_box_and_never_names_a_counterexample(self):
        # Sample period and delay are dimensions of the box with the plant's b, m, x0_1; a long
        # enough delay makes the loop diverge within the 5 s horizon, which falsifies.
        study = write_implementation("impl_fals", "sample_period = { log_uniform = [1e-4, 1e-2] }\n"
                                                  "input_delay = { uniform = [0.0, 0.02] }")
        with open(study, "a") as f:
            f.write('\n[falsify]\nbudget = 20\nrepeat = 1\n')
        out = os.path.join(WORK, "impl_fals.h5")
        p = run("falsify", study, "-o", out, "-q", "--json", "--threads", "2")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual(j["falsified_kind"], "outside_theorem")
        self.assertIn("sample_period log_uniform", j["outside_theorem"])
        self.assertIn("Fehlberg 7(8)", j["confirmation_method"])
        self.assertEqual([b["name"] for b in j["box"]][-2:], ["sample_period", "input_delay"])
        self.assertTrue(j["best_confirmed"], j["best"])
        self.assertEqual(j["best"]["class"], "outside_theorem")
        self.assertTrue(j["best"]["diverged"] or j["best"]["measure"] > 1.0, j["best"])
        point = os.path.join(WORK, "impl_fals_outside_theorem.toml")
        self.assertEqual(j["falsified_file"], point)
        self.assertFalse(os.path.exists(os.path.join(WORK, "impl_fals_counterexample.toml")))
        self.assertFalse(os.path.exists(os.path.join(WORK, "impl_fals_suspected.toml")))
        with h5py.File(out, "r") as f:
            diverged = f["search/diverged"][:]
            candidate = f["search/candidate"][:]
            self.assertTrue(np.all(candidate[diverged == 1] == 1))
            self.assertTrue(np.all(f["search/class"][:] == 7))
        # The point file fixes the box's values, implementation included, and replays the point.
        with open(point) as f:
            text = f.read()
        self.assertIn("[implementation]", text)
        p = run("run", point, "-o", os.path.join(WORK, "impl_fals_point.h5"), "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        s = json.loads(p.stdout)
        self.assertEqual(s["classes"]["outside_theorem"], 1)
        if j["best"]["diverged"]:
            self.assertEqual(s["outside_theorem"]["diverged"]["count"], 1)
        # simulate names the bound a comparison, never a verdict, for such a run.
        p = run("simulate", point, "--no-output")
        self.assertIn(p.returncode, (0, 1), p.stderr)
        self.assertIn("outside_theorem", p.stdout)
        self.assertIn("a comparison, not a verdict", p.stdout)
        self.assertNotIn("violates", p.stdout)
        # The same search on 1 and 2 threads is the same search.
        again = os.path.join(WORK, "impl_fals_t1.h5")
        p = run("falsify", study, "-o", again, "-q", "--json", "--threads", "1", "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        with h5py.File(out, "r") as f, h5py.File(again, "r") as g:
            for name in f["search"]:
                np.testing.assert_array_equal(f["search"][name][:], g["search"][name][:], err_msg=name)
        # The report names it as outside the theorem.
        page = os.path.join(WORK, "impl_fals.html")
        p = run("report", out, "-o", page)
        self.assertEqual(p.returncode, 0, p.stderr)
        with open(page) as f:
            html = f.read()
        self.assertIn("outside Theorem 1", html)
        self.assertNotIn("a counterexample to Theorem 1", html)
        self.assertIn("Fehlberg 7(8) (the plant side between samples) at 100x tighter tolerances", html)

    def test_falsify_without_a_falsifying_point_in_an_implementation_box(self):
        # A fast computer without delay over 5 s: no point is near the threshold.
        study = write_implementation("impl_safe", "sample_period = { log_uniform = [1e-4, 2e-4] }")
        with open(study, "a") as f:
            f.write('\n[falsify]\nmeasure = "e_norm_max_after_transient"\nthreshold = 10\nbudget = 6\n'
                    'repeat = 1\nrandom_baseline = false\n')
        out = os.path.join(WORK, "impl_safe.h5")
        p = run("falsify", study, "-o", out, "-q", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertFalse(j["best_confirmed"])
        self.assertFalse(j["best"]["diverged"])
        self.assertLess(j["best"]["measure"], 10)
        self.assertIsNone(j["falsified_file"])
        self.assertFalse(os.path.exists(os.path.join(WORK, "impl_safe_outside_theorem.toml")))
        self.assertTrue(os.path.exists(os.path.join(WORK, "impl_safe_worst.toml")))

    def test_bad_values_are_named_and_nothing_is_written(self):
        cases = [
            ("input_delay = 1e-3", "implementation.sample_period"),
            ("sample_period = 0", "implementation.sample_period"),
            ("sample_period = { uniform = [0.0, 1e-3] }", "implementation.sample_period"),
            ("sample_period = 1e-9", "simulation.max_steps"),
            ("sample_period = 1e-3\ninput_delay = -1e-3", "implementation.input_delay"),
            ("sample_period = 1e-3\nsaturation = 0", "implementation.saturation"),
            ("sample_period = 1e-3\nrate_limit = -5", "implementation.rate_limit"),
            ("sample_period = 1e-3\nactuator_lag = { normal = [0.0, 1.0] }", "implementation.actuator_lag"),
            ("sample_period = 1e-3\nmeasurement_noise = 0.1", "implementation.measurement_noise"),
            ("sample_period = 1e-3\nmeasurement_noise = { rms = 0.1 }", "implementation.measurement_noise"),
            ("sample_period = 1e-3\nmeasurement_noise = { rms = 0.1, bandwidth = 0 }",
             "implementation.measurement_noise.bandwidth"),
            ("sample_period = 1e-3\nmeasurement_noise = { rms = -0.1, bandwidth = 10 }",
             "implementation.measurement_noise.rms"),
            ("sample_period = 1e-3\nmeasurement_noise = { rms = { normal = [0.1, 0.01] }, bandwidth = 10 }",
             "implementation.measurement_noise.rms"),
            ("sample_period = 1e-3\nclock = 5", "implementation.clock"),
        ]
        for i, (text, key) in enumerate(cases):
            with self.subTest(key=key, text=text):
                study = write_implementation(f"bad_impl{i}", text)
                out = os.path.join(WORK, f"bad_impl{i}.h5")
                p = run("run", study, "-o", out, "-q")
                self.assertEqual(p.returncode, 2, p.stdout + p.stderr)
                self.assertIn(key, p.stderr)
                self.assertFalse(os.path.exists(out))
                self.assertFalse(os.path.exists(out + ".partial"))


if __name__ == "__main__":
    EXE = os.path.abspath(sys.argv[1])
    WORK = os.path.abspath(sys.argv[2])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    unittest.main(argv=[sys.argv[0], "-v"])
