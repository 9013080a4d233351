"""End-to-end tests of the trackbound executable: JSON keys, exit codes, HDF5 read by h5py, plots.

Usage: test_cli.py PATH/TO/trackbound WORKDIR
"""

import json
import os
import shutil
import subprocess
import sys
import unittest

import h5py
import numpy as np

EXE = None
WORK = None

REQUIRED_KEYS = {"e_norm_final", "e_norm_max_after_1s", "theta_hat_final", "v_abs_max",
                 "bound_ratio_max", "rhs_evals", "steps", "status", "wall_s"}


def run(*args):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=WORK)


def simulate_json(*args):
    p = run("simulate", "--json", *args)
    return p, (json.loads(p.stdout) if p.stdout.strip().startswith("{") else None)


class SimulateTest(unittest.TestCase):
    def test_examples_meet_the_acceptance_criteria(self):
        for example in ("1", "2"):
            with self.subTest(example=example):
                out = os.path.join(WORK, f"ex{example}.h5")
                p, j = simulate_json("--example", example, "-o", out)
                self.assertEqual(p.returncode, 0, p.stderr)
                self.assertTrue(REQUIRED_KEYS <= set(j), REQUIRED_KEYS - set(j))
                self.assertEqual(j["status"], "reached_end")
                self.assertLess(j["e_norm_final"], 1e-3)
                self.assertLess(j["bound_ratio_max"], 1.0)
                self.assertGreater(j["rhs_evals"], 0)
                # 100x tighter tolerances, and the explicit integrator: 1e-4 relative.
                _, tight = simulate_json("--example", example, "--rtol", "1e-9", "--atol", "1e-12",
                                         "--no-output")
                _, rk = simulate_json("--example", example, "--method", "dopri5", "--no-output",
                                      "--max-steps", "50000000")
                for other in (tight, rk):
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
            e = tr["X"][:] - tr["X_d"][:]
            np.testing.assert_allclose(tr["e"][:], e, rtol=0, atol=1e-12)
            np.testing.assert_allclose(tr["e_norm"][:], np.linalg.norm(e, axis=1), rtol=1e-12)
            self.assertTrue(np.all(tr["e_norm"][:] <= tr["B"][:]))
            self.assertAlmostEqual(f["theorem"].attrs["d0_certified"], 3.1, places=12)
            P = f["theorem"]["P"][:]
            np.testing.assert_allclose(P, [[5.8617, 3.0586], [3.0586, 5.5584]], atol=5e-5)

    def test_printed_sign_diverges_and_says_so(self):
        p, j = simulate_json("--example", "1", "--printed-sign", "--no-output",
                             "--max-steps", "20000")
        self.assertEqual(p.returncode, 1)
        self.assertNotEqual(j["status"], "reached_end")
        self.assertGreater(j["bound_ratio_max"], 1.0)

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
                self.assertFalse(os.path.exists(out))
                self.assertFalse(os.path.exists(out + ".partial"))


class PlotTest(unittest.TestCase):
    def test_figures_1_to_9(self):
        for example in ("1", "2"):
            self.assertEqual(run("simulate", "--example", example, "-o",
                                 os.path.join(WORK, "plots", f"example{example}.h5")).returncode, 0)
        self.assertEqual(run("hysteresis", "-o", os.path.join(WORK, "plots", "fig1.h5")).returncode, 0)
        for name in ("example1.h5", "example2.h5", "fig1.h5"):
            p = run("plot", os.path.join(WORK, "plots", name))
            self.assertEqual(p.returncode, 0, p.stderr)
        pngs = sorted(os.listdir(os.path.join(WORK, "plots")))
        for n in range(1, 10):
            self.assertTrue(any(f"_fig{n}_" in png and png.endswith(".png") for png in pngs),
                            f"no PNG for Fig. {n} in {pngs}")
        self.assertTrue(any(png.endswith("_error_log.png") for png in pngs))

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


if __name__ == "__main__":
    EXE = os.path.abspath(sys.argv[1])
    WORK = os.path.abspath(sys.argv[2])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    unittest.main(argv=[sys.argv[0], "-v"])
