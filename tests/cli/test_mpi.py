"""MPI: a 2-rank run on localhost against a 1-process run of the same study (per-sample datasets
identical), the same for tune and falsify, resume of a killed run under MPI, and the commands
that refuse to run distributed.

Usage: test_mpi.py PATH/TO/trackbound PATH/TO/mpirun WORKDIR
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

EXE = MPIRUN = WORK = None
STUDIES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "studies")


def run(*args):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=WORK)


def mpirun(n, *args):
    # --oversubscribe: CI has 2 cores; root is allowed in containers.
    return subprocess.run([MPIRUN, "--allow-run-as-root", "--oversubscribe", "-np", str(n), EXE, *args],
                          capture_output=True, text=True, cwd=WORK)


def assert_same_samples(test, a, b):
    with h5py.File(a, "r") as f, h5py.File(b, "r") as g:
        test.assertEqual(sorted(f["samples"]), sorted(g["samples"]))
        for name in f["samples"]:
            np.testing.assert_array_equal(f["samples"][name][:], g["samples"][name][:], err_msg=name)
        for name in ("e_norm_samples", "e_norm_q50", "B_min"):
            np.testing.assert_array_equal(f["envelope"][name][:], g["envelope"][name][:], err_msg=name)
        test.assertEqual(json.loads(f.attrs["summary_json"])["worst"],
                         json.loads(g.attrs["summary_json"])["worst"])


class MpiTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read().replace("samples = 40", "samples = 600")
        cls.study = os.path.join(WORK, "mpi_study.toml")
        with open(cls.study, "w") as f:
            f.write(text)
        cls.single = os.path.join(WORK, "single.h5")
        p = run("run", cls.study, "-o", cls.single, "-q", "--threads", "2", "--batch", "64")
        assert p.returncode == 0, p.stderr

    def test_two_ranks_give_the_same_per_sample_datasets(self):
        out = os.path.join(WORK, "two_ranks.h5")
        p = mpirun(2, "run", self.study, "-o", out, "--threads", "1", "--batch", "64", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)  # rank 0 alone prints
        self.assertEqual(j["mpi_ranks"], 2)
        self.assertEqual(j["samples"], 600)
        assert_same_samples(self, self.single, out)

    def test_sensitivity_over_two_ranks_equals_one_process(self):
        # The Saltelli plan is handed out by run index like any design: ranks change nothing.
        one = os.path.join(WORK, "sens_one.h5")
        two = os.path.join(WORK, "sens_two.h5")
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read().replace("samples = 40", "samples = 24")
        study = os.path.join(WORK, "sens_study.toml")
        with open(study, "w") as f:
            f.write(text)
        p = run("sensitivity", study, "-o", one, "-q", "--threads", "2", "--batch", "32")
        self.assertEqual(p.returncode, 0, p.stderr)
        p = mpirun(2, "sensitivity", study, "-o", two, "-q", "--threads", "1", "--batch", "32")
        self.assertEqual(p.returncode, 0, p.stderr)
        assert_same_samples(self, one, two)
        with h5py.File(one, "r") as f, h5py.File(two, "r") as g:
            self.assertEqual(f.attrs["design"], "saltelli")
            for metric in f["sensitivity"]:
                for ds in f["sensitivity"][metric]:
                    np.testing.assert_array_equal(f["sensitivity"][metric][ds][:], g["sensitivity"][metric][ds][:])

    def test_resume_after_a_kill_works_under_mpi(self):
        out = os.path.join(WORK, "killed.h5")
        # Kill once some batches are on disk, but before the end.
        code, done = kill_once_rows_are_written([EXE, "run", self.study, "-o", out, "-q", "--threads", "1",
                                                 "--batch", "16"], out + ".partial", 64, WORK)
        if code == 0:
            self.skipTest("the run finished before it could be killed")
        self.assertLess(done, 600)
        p = mpirun(2, "run", self.study, "--resume", out, "-q", "--threads", "1", "--batch", "64")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertFalse(os.path.exists(out + ".partial"))
        assert_same_samples(self, self.single, out)

    def test_sigterm_under_mpi_stops_every_rank_and_resumes(self):
        # SIGTERM (what SLURM sends at the time limit) reaches rank 0, the writer, at its 120th
        # row write (the fault hook, src/io/h5.hpp): every rank stops after that batch, the
        # partial is closed cleanly, and a resume completes the study exactly.
        out = os.path.join(WORK, "terminated.h5")
        for leftover in (out, out + ".partial"):
            if os.path.exists(leftover):
                os.remove(leftover)
        env = dict(os.environ, TRACKBOUND_FAULT_TRACE="1")
        trace = subprocess.run([EXE, "run", self.study, "-o", os.path.join(WORK, "trace.h5"), "--force", "-q",
                                "--threads", "1", "--batch", "16"], cwd=WORK, capture_output=True, text=True, env=env)
        self.assertEqual(trace.returncode, 0, trace.stderr)
        writes = [int(line.split()[2].rstrip(":")) for line in trace.stderr.splitlines()
                  if line.startswith("fault point") and line.endswith("write rows")]
        env = dict(os.environ, TRACKBOUND_FAULT_AT=f"{writes[120]}:sigterm")
        p = subprocess.run([MPIRUN, "--allow-run-as-root", "--oversubscribe", "-np", "2", EXE, "run", self.study,
                            "-o", out, "-q", "--threads", "1", "--batch", "16"], capture_output=True, text=True,
                           cwd=WORK, env=env)
        self.assertIn("interrupted (SIGTERM)", p.stderr)
        self.assertNotEqual(p.returncode, 0)
        with h5py.File(out + ".partial", "r") as f:  # closed cleanly: a plain open works
            self.assertEqual(f.attrs["complete"], 0)
        p = mpirun(2, "run", self.study, "--resume", out, "-q", "--threads", "1", "--batch", "16")
        self.assertEqual(p.returncode, 0, p.stderr)
        assert_same_samples(self, self.single, out)

    def test_tune_is_the_same_on_two_ranks(self):
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read()
        # A step budget of 500 makes 7 of the 12 candidates fail on some scenario (on different
        # ones): the search stops a candidate at its first failure, on each rank apart, and the
        # failures it reports must still be the same.
        text += ('\n[tune]\nvariables = ["sigma1", "sigma2", "gamma"]\nsigma1 = [0.005, 0.05]\n'
                 'sigma2_gap = [0.001, 0.3]\ngamma = [0.5, 20]\nscenarios = 5\nmax_evaluations = 12\n'
                 'scenario_max_steps = 500\n')
        study = os.path.join(WORK, "mpi_tune.toml")
        with open(study, "w") as f:
            f.write(text)
        one, two = os.path.join(WORK, "tune1.h5"), os.path.join(WORK, "tune2.h5")
        p1 = run("tune", study, "-o", one, "--json", "--threads", "2")
        p2 = mpirun(2, "tune", study, "-o", two, "--json", "--threads", "1")
        self.assertEqual(p1.returncode, p2.returncode, p2.stderr)
        a, b = json.loads(p1.stdout), json.loads(p2.stdout)
        self.assertEqual(a["tuned"], b["tuned"])
        self.assertEqual(a["out_of_sample"], b["out_of_sample"])
        with h5py.File(one, "r") as f, h5py.File(two, "r") as g:
            for name in f["history"]:
                if name != "seconds":
                    np.testing.assert_array_equal(f["history"][name][:], g["history"][name][:], err_msg=name)
            failures = json.loads(f["history"].attrs["failures_json"])
            self.assertTrue(0 < len(failures) < 12, failures)
            self.assertEqual(failures, json.loads(g["history"].attrs["failures_json"]))

    def test_falsify_is_the_same_on_two_ranks(self):
        study = os.path.join(STUDIES, "falsify_planted.toml")
        one, two = os.path.join(WORK, "fal1.h5"), os.path.join(WORK, "fal2.h5")
        p1 = run("falsify", study, "-o", one, "--repeat", "3", "--json", "--threads", "2")
        p2 = mpirun(2, "falsify", study, "-o", two, "--repeat", "3", "--json", "--threads", "1")
        self.assertEqual(p2.returncode, 0, p2.stderr)
        a, b = json.loads(p1.stdout), json.loads(p2.stdout)
        for key in ("search", "random", "best"):
            self.assertEqual(a[key], b[key], key)
        with h5py.File(one, "r") as f, h5py.File(two, "r") as g:
            for group in ("search", "random"):
                for name in f[group]:
                    np.testing.assert_array_equal(f[group][name][:], g[group][name][:], err_msg=name)

    def test_an_implementation_study_and_its_falsification_are_the_same_on_two_ranks(self):
        # Runs outside the theorem (sampled, delayed, noisy measurements from each sample's own
        # stream) are shared out by index like any other: ranks change nothing.
        with open(os.path.join(STUDIES, "quick.toml")) as f:
            text = f.read().replace("samples = 40", "samples = 24")
        text += ("\n[implementation]\nsample_period = { log_uniform = [5e-4, 5e-3] }\n"
                 "input_delay = { uniform = [0.0, 0.01] }\n"
                 "measurement_noise = { rms = 0.01, bandwidth = 100 }\n"
                 "\n[falsify]\nbudget = 12\nrepeat = 2\n")
        study = os.path.join(WORK, "impl_study.toml")
        with open(study, "w") as f:
            f.write(text)
        one, two = os.path.join(WORK, "impl_one.h5"), os.path.join(WORK, "impl_two.h5")
        p = run("run", study, "-o", one, "-q", "--threads", "2", "--batch", "8")
        self.assertEqual(p.returncode, 0, p.stderr)
        p = mpirun(2, "run", study, "-o", two, "-q", "--threads", "1", "--batch", "8")
        self.assertEqual(p.returncode, 0, p.stderr)
        assert_same_samples(self, one, two)
        with h5py.File(two, "r") as f:
            self.assertTrue(np.all(f["samples/class"][:] == 7))  # outside_theorem
        f1, f2 = os.path.join(WORK, "impl_fal1.h5"), os.path.join(WORK, "impl_fal2.h5")
        p1 = run("falsify", study, "-o", f1, "--json", "--threads", "2")
        p2 = mpirun(2, "falsify", study, "-o", f2, "--json", "--threads", "1")
        self.assertEqual(p1.returncode, 0, p1.stderr)
        self.assertEqual(p2.returncode, 0, p2.stderr)
        a, b = json.loads(p1.stdout), json.loads(p2.stdout)
        self.assertEqual(a["falsified_kind"], "outside_theorem")
        for key in ("search", "random", "best", "falsified_kind"):
            self.assertEqual(a[key], b[key], key)

    def test_other_commands_refuse_to_run_distributed(self):
        p = mpirun(2, "simulate", "--example", "2", "--no-output")
        self.assertNotEqual(p.returncode, 0)
        self.assertIn("runs in one process", p.stderr)
        # One rank under mpirun is an ordinary run.
        p = mpirun(1, "simulate", "--example", "2", "--no-output", "--json")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(json.loads(p.stdout)["status"], "reached_end")


if __name__ == "__main__":
    EXE, MPIRUN, WORK = os.path.abspath(sys.argv[1]), sys.argv[2], os.path.abspath(sys.argv[3])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    unittest.main(argv=[sys.argv[0], "-v"])
