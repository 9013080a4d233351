"""Crash safety of `trackbound run`: kill it at every fault point, fail its writes like a full
disk, signal it during the final write, damage its files; every time, what the user does next
(`--resume`, or any reading command) must end in the uninterrupted run's results, or in a clear
exit 2 within seconds. docs/reliability.md describes the protocol under test.

Usage: test_faults.py PATH/TO/trackbound WORKDIR

Every fault point of the writer is numbered (h5::FaultPoint, inert unless the environment sets
TRACKBOUND_FAULT_AT). TRACKBOUND_FAULT_STRIDE (default 4) tries every k-th point of the kill
sweep, offset so that successive runs of the suite cover different points;
TRACKBOUND_FAULT_STRIDE=1 tries them all (11 minutes on 2 cores).
"""

import concurrent.futures
import fcntl
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
import unittest

import h5py
import numpy as np

EXE = None
WORK = None
STUDY = None
ARGS = ["-q", "--batch", "50", "--threads", "1"]
STRIDE = int(os.environ.get("TRACKBOUND_FAULT_STRIDE", "4"))
# The other sweeps try about this many points each (fewer when the kill sweep is sparse too, as
# under the sanitizers, where every process is several times slower).
SWEEP = 12 if STRIDE >= 20 else 50
# Attributes that differ between two correct runs by nature (time of day, timings).
UNSTABLE_ATTRS = {"created_utc"}
UNSTABLE_SUMMARY = {"wall_s", "write_s", "runs_per_s", "output"}


def run(cwd, *args, env=None, timeout=120, file_size_limit=None):
    """trackbound ARGS in cwd. file_size_limit: RLIMIT_FSIZE in bytes, so that writes beyond it
    really fail (the kernel refuses them with EFBIG, as a full disk refuses them with ENOSPC)."""
    full_env = dict(os.environ)
    for k in ("TRACKBOUND_FAULT_AT", "TRACKBOUND_FAULT_TRACE"):
        full_env.pop(k, None)
    if env:
        full_env.update(env)

    def limited():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (file_size_limit, file_size_limit))

    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=cwd, env=full_env,
                          timeout=timeout, preexec_fn=limited if file_size_limit is not None else None)


def fault_points(cwd, *args):
    """The numbered fault points an uninterrupted run passes, as (number, what)."""
    p = run(cwd, *args, env={"TRACKBOUND_FAULT_TRACE": "1"})
    assert p.returncode == 0, p.stderr
    points = []
    for line in p.stderr.splitlines():
        if line.startswith("fault point "):
            number, what = line[len("fault point "):].split(": ", 1)
            points.append((int(number), what))
    return points


def differences(reference, candidate):
    """Every dataset, attribute and summary entry of the reference that the candidate lacks or
    has otherwise (the per-sample wall times excepted). Empty when the files agree."""
    out = []
    with h5py.File(reference, "r") as a, h5py.File(candidate, "r") as b:
        def visit(name, obj):
            if name == "timing/wall_s":
                return
            if name not in b:
                out.append(f"missing {name}")
                return
            other = b[name]
            for k, v in obj.attrs.items():
                w = other.attrs.get(k)
                if w is None or not np.array_equal(np.asarray(v), np.asarray(w)):
                    out.append(f"attribute {name}@{k}")
            if isinstance(obj, h5py.Dataset):
                x, y = obj[()], other[()]
                if x.shape != y.shape or not np.array_equal(x, y, equal_nan=True):
                    out.append(f"dataset {name}")
        a.visititems(visit)
        # The root's attributes (visititems skips the root).
        for k, v in a.attrs.items():
            if k in UNSTABLE_ATTRS:
                continue
            if k == "summary_json":
                sa = {k2: v2 for k2, v2 in json.loads(v).items() if k2 not in UNSTABLE_SUMMARY}
                sb = {k2: v2 for k2, v2 in json.loads(b.attrs[k]).items() if k2 not in UNSTABLE_SUMMARY}
                if sa != sb:
                    out.append("summary_json: " + ", ".join(k2 for k2 in sa if sa.get(k2) != sb.get(k2)))
            elif k not in b.attrs or not np.array_equal(np.asarray(v), np.asarray(b.attrs[k])):
                out.append(f"root attribute {k}")
    return out


def recover(cwd):
    """What a user does after a crash: `--resume` until the study is complete. Returns the
    exit codes and messages, to check that each step said something sensible."""
    log = []
    for _ in range(3):
        final = os.path.exists(os.path.join(cwd, "out.h5"))
        partial = os.path.exists(os.path.join(cwd, "out.h5.partial")) or os.path.exists(
            os.path.join(cwd, "out.h5.partial.new"))
        if final and not partial:
            return log
        if partial:
            p = run(cwd, "run", STUDY, "--resume", "out.h5", *ARGS)
        else:  # nothing was saved: the run is simply started again
            p = run(cwd, "run", STUDY, "-o", "out.h5", *ARGS)
        log.append((p.returncode, p.stderr.strip()[-300:]))
    return log


def left_behind(d, log):
    """The files of directory d besides out.h5 that should not be there. A run killed after its
    results were in place (and the partial removed) leaves its lock file, which no process holds
    any more: the next run to out.h5 takes it and removes it. That one is allowed when nothing
    ran after the kill (log empty), if it is indeed not held."""
    left = sorted(set(os.listdir(d)) - {"out.h5"})
    if not log and left == ["out.h5.lock"]:
        with open(os.path.join(d, "out.h5.lock"), "rb") as f:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                left = []
            except OSError:
                left = ["out.h5.lock (still held)"]
    return left


class Base(unittest.TestCase):
    reference = None

    @classmethod
    def setUpClass(cls):
        ref_dir = os.path.join(WORK, "reference")
        if Base.reference is None:
            shutil.rmtree(ref_dir, ignore_errors=True)
            os.makedirs(ref_dir)
            p = run(ref_dir, "run", STUDY, "-o", "out.h5", *ARGS)
            assert p.returncode == 0, p.stderr
            Base.reference = os.path.join(ref_dir, "out.h5")

    def fresh_dir(self, name):
        d = os.path.join(WORK, name)
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
        return d

    def assert_recovered(self, d, what):
        log = recover(d)
        final = os.path.join(d, "out.h5")
        self.assertTrue(os.path.exists(final), f"{what}: no out.h5 after resuming; {log}")
        for code, message in log:
            self.assertIn(code, (0, 2), f"{what}: resume ended with {code}: {message}")
        diff = differences(self.reference, final)
        self.assertEqual(diff, [], f"{what}: the resumed file differs from the uninterrupted run")
        left = left_behind(d, log)
        self.assertEqual(left, [], f"{what}: files left behind")


class KillAtEveryPoint(Base):
    def test_sigkill_at_every_fault_point_then_resume(self):
        d = self.fresh_dir("count")
        points = fault_points(d, "run", STUDY, "-o", "out.h5", *ARGS)
        n = len(points)
        self.assertGreater(n, 500)
        stride = STRIDE
        offset = int(time.time()) % stride if stride > 1 else 0
        chosen = [k for k, _ in points if (k - 1) % stride == offset]
        # The end of the run, where a lost summary write lost every row, is always tried in full.
        chosen = sorted(set(chosen) | {k for k, what in points if k > n - 40})

        def attempt(k):
            d = self.fresh_dir(f"kill_{k}")
            p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
            if p.returncode != -signal.SIGKILL:
                return f"point {k}: not killed (exit {p.returncode})"
            log = recover(d)
            final = os.path.join(d, "out.h5")
            if not os.path.exists(final):
                return f"point {k} ({points[k - 1][1]}): no results after resuming: {log}"
            bad = [c for c, _ in log if c not in (0, 2)]
            try:
                diff = differences(self.reference, final)
            except OSError as e:  # h5py cannot open it: "file is already open for write", say
                diff = [f"h5py cannot open out.h5: {e}"]
            left = left_behind(d, log)
            shutil.rmtree(d, ignore_errors=True)
            if bad or diff or left:
                return f"point {k} ({points[k - 1][1]}): exits {log}, differences {diff[:5]}, left {left}"
            return None

        with concurrent.futures.ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1)) as pool:
            failures = [f for f in pool.map(attempt, chosen) if f]
        print(f"\nSIGKILL at {len(chosen)} of {n} fault points (stride {stride}, offset {offset}): "
              f"{len(chosen) - len(failures)} recovered", file=sys.stderr)
        self.assertEqual(failures, [])


class KillDuringResume(Base):
    def test_a_killed_resume_resumes(self):
        # A run killed in the middle of sampling, then its resume killed at its own points.
        base = self.fresh_dir("resume_base")
        points = fault_points(base, "run", STUDY, "-o", "out.h5", *ARGS)
        mid = [k for k, what in points if what == "write rows"][120]
        shutil.rmtree(base)
        os.makedirs(base)
        p = run(base, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(mid)})
        self.assertEqual(p.returncode, -signal.SIGKILL)
        probe = self.fresh_dir("resume_probe")
        shutil.copy(os.path.join(base, "out.h5.partial"), probe)
        resume_points = fault_points(probe, "run", STUDY, "--resume", "out.h5", *ARGS)
        stride = max(1, len(resume_points) // SWEEP)
        failures = []
        for k in [k for k, _ in resume_points][::stride]:
            d = self.fresh_dir(f"resume_{k}")
            shutil.copy(os.path.join(base, "out.h5.partial"), d)
            p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
            if p.returncode != -signal.SIGKILL:
                failures.append(f"resume point {k}: not killed ({p.returncode})")
                continue
            try:
                self.assert_recovered(d, f"resume killed at point {k}")
            except AssertionError as e:
                failures.append(str(e)[:300])
            shutil.rmtree(d, ignore_errors=True)
        self.assertEqual(failures, [])


class FullDisk(Base):
    def test_a_write_failing_like_a_full_disk_then_resume(self):
        d = self.fresh_dir("enospc_count")
        points = fault_points(d, "run", STUDY, "-o", "out.h5", *ARGS)
        writes = [k for k, what in points if not what.endswith(" [no write]")]
        failures = []
        for k in writes[:: max(1, len(writes) // SWEEP)] + writes[-3:]:
            d = self.fresh_dir(f"enospc_{k}")
            p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": f"{k}:enospc"})
            if p.returncode != 1 or "No space left on device" not in p.stderr:
                failures.append(f"point {k}: exit {p.returncode}, {p.stderr[-200:]}")
                continue
            if os.path.exists(os.path.join(d, "out.h5.partial")) and "--resume" not in p.stderr:
                failures.append(f"point {k}: the message does not say how to resume: {p.stderr[-200:]}")
            try:
                self.assert_recovered(d, f"disk full at point {k}")
            except AssertionError as e:
                failures.append(str(e)[:300])
            shutil.rmtree(d, ignore_errors=True)
        self.assertEqual(failures, [])


class SignalsDuringTheFinalWrite(Base):
    def test_sigint_and_sigterm_in_the_final_write_finish_it(self):
        d = self.fresh_dir("signal_count")
        points = fault_points(d, "run", STUDY, "-o", "out.h5", *ARGS)
        creates = [k for k, what in points if what == "create file"]
        copies = [k for k, what in points if what == "copy file"]
        self.assertEqual(len(creates), 1)  # the partial
        self.assertEqual(len(copies), 1)  # the final file, a copy of the closed partial
        final_write = [k for k, _ in points if k >= copies[0]]
        failures = []
        for sig in ("sigint", "sigterm"):
            for k in final_write[:: max(1, len(final_write) // (SWEEP // 2))] + final_write[-3:]:
                d = self.fresh_dir(f"{sig}_{k}")
                p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": f"{k}:{sig}"})
                if p.returncode != 0:
                    failures.append(f"{sig} at {k}: exit {p.returncode} {p.stderr[-200:]}")
                    continue
                try:
                    self.assert_recovered(d, f"{sig} at point {k}")
                except AssertionError as e:
                    failures.append(str(e)[:300])
                shutil.rmtree(d, ignore_errors=True)
        self.assertEqual(failures, [])

    def test_sigterm_while_sampling_stops_cleanly_and_resumes(self):
        d = self.fresh_dir("sigterm_sampling")
        points = fault_points(d, "run", STUDY, "-o", "out.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][60]
        shutil.rmtree(d)
        os.makedirs(d)
        p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": f"{k}:sigterm"})
        self.assertEqual(p.returncode, 128 + signal.SIGTERM, p.stderr)
        self.assertIn("resume with", p.stderr)
        with h5py.File(os.path.join(d, "out.h5.partial"), "r") as f:  # closed cleanly: a plain open works
            self.assertEqual(f.attrs["complete"], 0)
        self.assert_recovered(d, "SIGTERM while sampling")


class Damaged(Base):
    """A damaged partial or results file: every reading command exits 2 within 5 s, saying so."""

    def commands(self, path):
        return [["run", STUDY, "--resume", path, *ARGS], ["summary", path], ["summary", "--json", path],
                ["replay", path, "--sample", "3", "-o", "replay_out.h5", "--force"], ["plot", path]]

    def check_all(self, d, path, what):
        damaged = os.path.join(d, "damaged.copy")
        shutil.copy(os.path.join(d, path), damaged)
        for cmd in self.commands(path):
            shutil.copy(damaged, os.path.join(d, path))  # a resume that succeeded consumed it
            start = time.monotonic()
            p = run(d, *cmd, timeout=30)
            took = time.monotonic() - start
            self.assertLess(took, 5.0, f"{what}: {cmd[0]} took {took:.1f} s")
            self.assertNotIn("Traceback", p.stderr)
            # The damage may miss everything a command reads; what it reads is checksummed
            # (metadata by HDF5, every dataset chunk by Fletcher-32), so success must then be right.
            if cmd[0] == "run" and p.returncode == 0:
                self.assertEqual(differences(self.reference, os.path.join(d, "out.h5")), [], what)
                continue
            if cmd[0] == "replay" and p.returncode == 0:
                self.assertRegex(p.stdout, "identical to the stored row|not computed yet", what)
                continue
            if cmd[0] == "plot" and p.returncode == 0:
                continue
            self.assertEqual(p.returncode, 2, f"{what}: {' '.join(cmd)} exited {p.returncode}: {p.stderr[-300:]}")
            self.assertRegex(p.stderr, r"damaged or incomplete results file|did not finish", f"{what}: {' '.join(cmd)}")

    def killed_partial(self, d):
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][120]
        p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
        self.assertEqual(p.returncode, -signal.SIGKILL)
        return os.path.join(d, "out.h5.partial")

    def test_truncated_partial(self):
        for size in (1024, 4096, 100000):
            d = self.fresh_dir(f"truncated_{size}")
            partial = self.killed_partial(d)
            with open(partial, "r+b") as f:
                f.truncate(size)
            self.check_all(d, "out.h5.partial", f"partial truncated to {size} bytes")

    def test_header_damaged(self):
        for offset in (0, 8, 40, 200, 1000, 3000):
            d = self.fresh_dir(f"header_{offset}")
            partial = self.killed_partial(d)
            with open(partial, "r+b") as f:
                f.seek(offset)
                f.write(b"\xde\xad\xbe\xef" * 16)
            self.check_all(d, "out.h5.partial", f"bytes damaged at {offset}")

    def test_a_torn_chunk_of_finished_rows_is_run_again(self):
        # A batch rewrites in place the chunks its rows share with earlier rows, and a kill inside
        # that write can leave one torn (seen in CI: the envelope's chunk, checksum failed, resume
        # refused). Damaging the middle of such a chunk of a killed partial is the same state:
        # the resume keeps what reads back, says how many finished rows it runs again, and ends
        # with the uninterrupted run's file.
        for dataset in ("envelope/e_norm_samples", "samples/ratio_certified"):
            d = self.fresh_dir("torn_" + dataset.replace("/", "_"))
            partial = self.killed_partial(d)
            with h5py.File(partial, "r", swmr=True) as f:
                finished = int(np.sum(f["samples/index"][:] >= 0))
                info = f[dataset].id.get_chunk_info(0)
            self.assertGreater(finished, 0)
            with open(partial, "r+b") as f:
                f.seek(info.byte_offset + info.size // 2)
                f.write(b"\xde\xad\xbe\xef" * 4)
            p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS)
            self.assertEqual(p.returncode, 0, f"{dataset}: {p.stderr}")
            self.assertIn(f"resuming: {finished} more samples were finished but do not read back", p.stderr)
            self.assertNotIn("HDF5-DIAG", p.stderr)
            self.assertEqual(differences(self.reference, os.path.join(d, "out.h5")), [], dataset)
            self.assertEqual(sorted(set(os.listdir(d)) - {"probe.h5"}), ["out.h5"], dataset)  # probe: fault_points

    def test_damage_deep_inside_a_complete_file_is_reported_by_every_reader(self):
        # A flipped byte in the object header of one dataset, or in one chunk of it, deep inside
        # a complete file: the superblock and the root read back, so only the readers that need
        # that object see it. They exit 2 and say the file is damaged; none prints a traceback or
        # takes the object for absent and draws the rest; none writes anything. A reader that does
        # not need the object gives the output of the undamaged file.
        def header(f, name):
            return h5py.h5o.get_info(f[name].id).addr + 20  # inside the checksummed header

        def chunk(f, name):
            info = f[name].id.get_chunk_info(0)
            return info.byte_offset + info.size // 2

        readers = {
            "plot": (["plot", "out.h5", "-o", "figs"], "figs"),
            "report": (["report", "out.h5", "-o", "page.html"], "page.html"),
            "export": (["export", "out.h5", "-o", "rows.csv"], "rows.csv"),
            "replay": (["replay", "out.h5", "--sample", "3", "-o", "replay.h5"], "replay.h5"),
        }
        clean = self.fresh_dir("deep_clean")
        shutil.copy(self.reference, os.path.join(clean, "out.h5"))
        for reader, (cmd, out) in readers.items():
            p = run(clean, *cmd)
            self.assertEqual(p.returncode, 0, f"{reader} of the undamaged file: {p.stderr}")
        with open(os.path.join(clean, "rows.csv"), "rb") as f:
            clean_rows = f.read()
        cases = [("samples/ratio_certified", header, ("plot", "report", "export", "replay")),
                 ("samples/ratio_certified", chunk, ("plot", "report", "export", "replay")),
                 ("worst/rank_1/traces/t", header, ("plot", "report")),
                 ("worst/rank_1/traces/e_norm", chunk, ("plot", "report"))]
        for name, where, must_fail in cases:
            what = f"{where.__name__} of {name}"
            d = self.fresh_dir("deep_" + where.__name__ + "_" + name.replace("/", "_"))
            path = os.path.join(d, "out.h5")
            shutil.copy(self.reference, path)
            with h5py.File(path, "r") as f:
                offset = where(f, name)
            with open(path, "r+b") as f:
                f.seek(offset)
                f.write(b"\xde\xad\xbe\xef")
            for reader, (cmd, out) in readers.items():
                p = run(d, *cmd, timeout=30)
                self.assertNotIn("Traceback", p.stderr, f"{what}: {reader}")
                if reader in must_fail or p.returncode != 0:
                    self.assertEqual(p.returncode, 2, f"{what}: {reader} exited {p.returncode}: {p.stderr[-300:]}")
                    self.assertIn("damaged or incomplete results file", p.stderr, f"{what}: {reader}")
                    self.assertFalse(os.path.exists(os.path.join(d, out)), f"{what}: {reader} wrote {out}")
                elif reader == "export":
                    with open(os.path.join(d, out), "rb") as f:
                        self.assertEqual(f.read(), clean_rows, what)
                elif reader == "replay":
                    self.assertIn("identical to the stored row", p.stdout, what)

    def test_damaged_complete_file(self):
        d = self.fresh_dir("damaged_final")
        shutil.copy(self.reference, os.path.join(d, "final.h5"))
        with open(os.path.join(d, "final.h5"), "r+b") as f:
            f.truncate(2048)
        for cmd in (["summary", "final.h5"], ["replay", "final.h5", "--sample", "1", "-o", "r.h5"], ["plot", "final.h5"]):
            start = time.monotonic()
            p = run(d, *cmd, timeout=30)
            self.assertLess(time.monotonic() - start, 5.0)
            self.assertEqual(p.returncode, 2, f"{cmd}: {p.stderr}")
            self.assertIn("damaged or incomplete results file", p.stderr)


class Defects(Base):
    """One test per defect of the adversarial review that is not a crash point (D2-D19)."""

    def study_with(self, d, old, new, name="x.toml"):
        with open(STUDY) as f:
            text = f.read()
        self.assertIn(old, text)
        path = os.path.join(d, name)
        with open(path, "w") as f:
            f.write(text.replace(old, new, 1))
        return path

    def assert_refused(self, d, study, needle):
        p = run(d, "run", study, "-o", "out.h5", *ARGS)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn(needle, p.stderr)
        self.assertEqual(sorted(os.listdir(d)), sorted(x for x in os.listdir(d) if x.endswith(".toml")),
                         "a refused study wrote something")

    def test_running_out_of_memory_stops_the_study_and_names_the_grid(self):
        # A heap that runs out is the machine's limit, not the sample's: it was recorded as a
        # numerical failure of the sample, so the classes depended on the memory and the thread
        # count. Now the study stops (exit 1), names the grid that did not fit, keeps its partial
        # for a resume and writes no results file. Here 10^7 output points (400 MB of grid per
        # run) under a 300 MB address-space limit that the 0.05 s grid runs in with room to spare.
        with open(EXE, "rb") as f:
            if b"__asan_init" in f.read():
                self.skipTest("AddressSanitizer reserves more address space than any limit here")
        limit = 300 << 20

        def limited():
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

        d = self.fresh_dir("oom")
        ok = subprocess.run([EXE, "run", STUDY, "-o", "fits.h5", *ARGS], capture_output=True, text=True,
                            cwd=d, timeout=120, preexec_fn=limited)
        self.assertEqual(ok.returncode, 0, ok.stderr)
        big = self.study_with(d, "output_dt = 0.05", "output_dt = 2e-7", name="big.toml")
        p = subprocess.run([EXE, "run", big, "-o", "out.h5", *ARGS], capture_output=True, text=True, cwd=d,
                           timeout=120, preexec_fn=limited)
        self.assertEqual(p.returncode, 1, p.stderr)
        self.assertIn("out of memory in sample 0", p.stderr)
        self.assertIn("10000001 points (horizon / output_dt), about 400.0 MB per run and thread", p.stderr)
        self.assertIn("resume with: trackbound run " + big + " --resume out.h5", p.stderr)
        self.assertFalse(os.path.exists(os.path.join(d, "out.h5")))
        self.assertTrue(os.path.exists(os.path.join(d, "out.h5.partial")))
        # The tuner and the falsifier counted such a run as a failed design or an ill-posed point.
        here = os.path.dirname(os.path.abspath(__file__))
        for command, name, where in (("tune", "example2_tune.toml", "a tuning scenario"),
                                     ("falsify", "falsify_planted.toml", "a falsification point")):
            with self.subTest(command=command):
                with open(os.path.join(here, "..", "..", "studies", name)) as f:
                    text = f.read()
                self.assertIn("output_dt = 0.05", text)
                path = os.path.join(d, name)
                with open(path, "w") as f:
                    f.write(text.replace("output_dt = 0.05", "output_dt = 2e-7", 1))
                p = subprocess.run([EXE, command, path, "-o", command + ".h5", "--threads", "1"], capture_output=True,
                                   text=True, cwd=d, timeout=120, preexec_fn=limited)
                self.assertEqual(p.returncode, 1, p.stderr)
                self.assertIn("out of memory in " + where, p.stderr)
                self.assertEqual([x for x in os.listdir(d) if x.startswith(command + ".h5")], [])

    def test_d2_killed_before_any_row_is_saved_starts_over(self):
        d = self.fresh_dir("d2")
        p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": "5"})
        self.assertEqual(p.returncode, -signal.SIGKILL)
        self.assertFalse(os.path.exists(os.path.join(d, "out.h5.partial")))
        p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS[1:])
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("interrupted before any finished row was saved; starting over", p.stderr)
        self.assertEqual(differences(self.reference, os.path.join(d, "out.h5")), [])
        # And a fresh run (no --resume) is not blocked by what the kill left.
        d = self.fresh_dir("d2_fresh")
        run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": "5"})
        self.assertEqual(run(d, "run", STUDY, "-o", "out.h5", *ARGS).returncode, 0)

    def test_d3_a_failed_resume_leaves_its_source_intact(self):
        d = self.fresh_dir("d3")
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][120]
        run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
        partial = os.path.join(d, "out.h5.partial")
        with open(partial, "rb") as f:
            before = f.read()
        resume_points = fault_points(self.fresh_dir("d3_probe"), "run", STUDY, "--resume", os.path.join(d, "out.h5"),
                                     "-o", "elsewhere.h5", *ARGS)
        copy = [k for k, what in resume_points if what == "write rows"][10]
        p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": f"{copy}:enospc"})
        self.assertEqual(p.returncode, 1, p.stderr)
        with open(partial, "rb") as f:
            self.assertEqual(f.read(), before, "the failed resume changed its source")
        self.assertEqual(sorted(os.listdir(d)), ["out.h5.partial", "probe.h5"])
        self.assert_recovered_from(d)

    def test_d20_real_write_failures_exit_1_and_keep_the_partial(self):
        # Writes that really fail (a file-size limit: the kernel refuses them with EFBIG, as it
        # refuses them with ENOSPC on a full disk), not injected ones: HDF5 then cannot close the
        # file either, and closing it again at exit used to crash (SIGSEGV in H5F__close_cb).
        d = self.fresh_dir("d20")
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][-1]
        run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})  # killed late
        partial = os.path.join(d, "out.h5.partial")
        with open(partial, "rb") as f:
            before = f.read()
        for args in (["--resume", "out.h5"], ["-o", "fresh.h5"]):
            p = run(d, "run", STUDY, *args, *ARGS, file_size_limit=len(before) // 2)
            self.assertEqual(p.returncode, 1, f"{args}: {p.returncode} {p.stderr[-300:]}")
            self.assertIn("error", p.stderr)
        with open(partial, "rb") as f:
            self.assertEqual(f.read(), before, "the failed resume changed its source")
        self.assert_recovered_from(d)

    def test_d21_a_full_disk_at_the_final_copy_says_so(self):
        # A real full disk: a small tmpfs that holds the partial but not its copy. The kernel's
        # copy reports it as an I/O error; the message must say that space ran out.
        d = self.fresh_dir("d21")
        small = os.path.join(d, "small")
        os.makedirs(small)
        probe = os.path.join(d, "probe")
        os.makedirs(probe)
        k = [k for k, what in fault_points(probe, "run", STUDY, "-o", "p.h5", *ARGS) if what == "copy file"][0]
        run(probe, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})  # killed there
        size = os.path.getsize(os.path.join(probe, "out.h5.partial"))  # the complete partial
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size * 3 // 2 + 65536}", "tmpfs", small],
                                 capture_output=True)
        if mounted.returncode != 0:
            self.skipTest("cannot mount a small tmpfs here (needs root): " + mounted.stderr.decode()[:100])
        try:
            p = run(small, "run", STUDY, "-o", "out.h5", *ARGS)
            self.assertEqual(p.returncode, 1, p.stderr)
            self.assertIn("No space left on device (the copy needs", p.stderr)
            self.assertIn("--resume", p.stderr)
            self.assertEqual(sorted(os.listdir(small)), ["out.h5.partial"])
        finally:
            subprocess.run(["umount", small], capture_output=True)

    def test_d22_other_commands_whose_writes_fail_write_nothing_and_say_why(self):
        # simulate, hysteresis and falsify write their HDF5 file whole, then rename it into place.
        # HDF5 holds what it writes in its caches until the close, so a full disk (here a file-size
        # limit, which the kernel refuses with EFBIG as it refuses a full disk with ENOSPC) often
        # shows first at that close. It used to be a destructor's, its failure ignored: a file
        # that h5py cannot open ("already open for write") was renamed into place, exit 0.
        here = os.path.dirname(os.path.abspath(__file__))
        planted = os.path.join(here, "..", "..", "studies", "falsify_planted.toml")
        for args in (["simulate", "--example", "2"], ["hysteresis"], ["falsify", planted, "--threads", "1"]):
            d = self.fresh_dir("d22")
            p = run(d, *args, "-o", "x.h5", file_size_limit=50000)
            self.assertEqual(p.returncode, 1, f"{args}: {p.returncode} {p.stderr[-300:]}")
            self.assertIn("File too large", p.stderr, args)
            self.assertEqual(os.listdir(d), [], args)
            # Without the limit the same command writes a whole file, which plain h5py opens.
            p = run(d, *args, "-o", "x.h5")
            self.assertEqual(p.returncode, 0, p.stderr)
            with h5py.File(os.path.join(d, "x.h5"), "r") as f:
                self.assertGreater(len(f.keys()), 0, args)

    def assert_recovered_from(self, d):
        p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(differences(self.reference, os.path.join(d, "out.h5")), [])

    def test_d7_two_writers_never_share_a_file(self):
        d = self.fresh_dir("d7")
        with open(os.path.join(d, "out.h5.lock"), "w") as held:
            fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
            for extra in ([], ["--force"]):
                p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, *extra)
                self.assertEqual(p.returncode, 2, p.stderr)
                self.assertIn("another trackbound run is writing", p.stderr)
        # A real second process, while the first is writing.
        big = self.study_with(d, "samples = 200", "samples = 2000", "big.toml")
        first = subprocess.Popen([EXE, "run", big, "-o", "out.h5", "--force", *ARGS], cwd=d,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30
        while not os.path.exists(os.path.join(d, "out.h5.partial")) and time.monotonic() < deadline:
            time.sleep(0.02)
        second = run(d, "run", big, "-o", "out.h5", "--force", *ARGS)
        self.assertEqual(first.wait(timeout=120), 0)
        first.stderr.close()
        self.assertEqual(second.returncode, 2, second.stderr)
        self.assertIn("another trackbound run is writing", second.stderr)
        self.assertEqual(run(d, "summary", "out.h5").returncode, 0)

    def test_two_commands_writing_one_output_at_once_both_finish(self):
        # Two `simulate -o X --force` at once: the second truncated the first's X.partial, or
        # removed it when its own create failed; both ended with exit 1 and no X. The commit now
        # takes X's lock, waiting for the other's write.
        d = self.fresh_dir("one_output_two_writers")
        procs = [subprocess.Popen([EXE, "simulate", "--example", "1", "-o", "same.h5", "--force"], cwd=d,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for _ in range(3)]
        for proc in procs:
            _, err = proc.communicate(timeout=120)
            self.assertEqual(proc.returncode, 0, err)
        with h5py.File(os.path.join(d, "same.h5"), "r") as f:
            self.assertEqual(f.attrs["format"], "trackbound/simulate")
        self.assertEqual(os.listdir(d), ["same.h5"])
        # A writer that holds the lock delays the commit, which then happens.
        with open(os.path.join(d, "same.h5.lock"), "w") as held:
            fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
            proc = subprocess.Popen([EXE, "simulate", "--example", "2", "--horizon", "2", "-o", "same.h5",
                                     "--force"], cwd=d, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            time.sleep(1.5)
            self.assertIsNone(proc.poll(), "the commit did not wait for the lock's holder")
            os.remove(os.path.join(d, "same.h5.lock"))  # as a holder does before it lets go
        _, err = proc.communicate(timeout=120)
        self.assertEqual(proc.returncode, 0, err)
        self.assertIn("another trackbound process is writing 'same.h5'; waiting for it (at most 60 s)", err)
        with h5py.File(os.path.join(d, "same.h5"), "r") as f:
            self.assertEqual(f.attrs["horizon"], 2.0)
        self.assertEqual(os.listdir(d), ["same.h5"])

    def test_d8_replay_of_an_inconsistent_file_is_refused(self):
        d = self.fresh_dir("d8")
        for name, change in (("attr.h5", lambda f: f.attrs.modify("samples", 10**9)),
                             ("short.h5", lambda f: (f["samples"].__delitem__("rms"),
                                                     f["samples"].create_dataset("rms", data=np.zeros(5))))):
            path = os.path.join(d, name)
            shutil.copy(self.reference, path)
            with h5py.File(path, "r+") as f:
                change(f)
            p = run(d, "replay", name, "--sample", "150", "-o", "r.h5", "--force")
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn("damaged or incomplete results file", p.stderr)

    def test_d9_d14_d15_d16_d19_limits(self):
        d = self.fresh_dir("limits")
        cases = [
            ("rtol = 1e-6", "rtol = 10", "rtol <= 1e-2"),
            ("atol = 1e-9", "atol = 1", "atol <= 1e-2"),
            ("output_dt = 0.05", "output_dt = 10", "output_dt <= horizon"),
            ("horizon = 2", "horizon = 2\ntransient = 50", "transient < horizon"),
            ("samples = 200", "samples = 1000000000000", "samples <= 100000000"),
            ("samples = 200", "samples = 9223372036854775807", "samples <= 100000000"),
            ('name = "quick"', 'name = "../../../etc/evil"', "study.name"),
            ('name = "quick"', 'name = ""', "study.name"),
            ('name = "quick"', 'name = "a\\u0000b"', "study.name"),
            ('name = "quick"', 'name = ".hidden"', "study.name"),
            ("horizon = 2", "horizon = 2\nmax_steps = 1000000000", "max_steps <= 1e8"),
            ("[simulation]", '[disturbance]\nkind = "noise"\nrms = 0.1\nbandwidth = 1e12\ncomponents = 4096\n[simulation]',
             "bandwidth <= 1e4"),
            ("[simulation]", '[disturbance]\nkind = "noise"\nrms = 0.1\nbandwidth = 1e4\ncomponents = 4096\n[simulation]',
             "components * bandwidth (rad/s) * horizon (s) <= 1e7"),
        ]
        for old, new, needle in cases:
            with self.subTest(new=new):
                sub = self.fresh_dir("limits_case")
                self.assert_refused(sub, self.study_with(sub, old, new), needle)

    def test_d19_a_work_budget_ends_a_run_deterministically(self):
        d = self.fresh_dir("d19")
        study = self.study_with(d, "horizon = 2", "horizon = 2\nmax_rhs_evals = 300")
        p = run(d, "run", study, "-o", "out.h5", "--json", *ARGS)
        self.assertEqual(p.returncode, 0, p.stderr)
        j = json.loads(p.stdout)
        self.assertEqual(j["classes"]["numerical_failure"], 200)
        with h5py.File(os.path.join(d, "out.h5"), "r") as f:
            # 300 evaluations, and the solver also counts the call that was refused.
            self.assertLessEqual(f["samples/rhs_evals"][:].max(), 301)
            self.assertLessEqual(f["samples/rerun_rhs_evals"][:].max(), 301)
        with open(study) as f:
            self.assertIn("max_rhs_evals = 300", f.read())

    def test_d10_replay_of_a_row_not_computed_yet(self):
        d = self.fresh_dir("d10")
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][120]
        run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
        p = run(d, "replay", "out.h5.partial", "--sample", "199", "-o", "r.h5", "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertIn("not computed yet", p.stdout)
        self.assertNotIn("DIFFERS", p.stdout)
        p = run(d, "replay", "out.h5.partial", "--sample", "3", "-o", "r.h5", "--force")
        self.assertIn("identical to the stored row", p.stdout)

    def test_d11_garbage_summary_is_a_damaged_file(self):
        d = self.fresh_dir("d11")
        for garbage in ("{not json", '{"study": 3}', "[]"):
            shutil.copy(self.reference, os.path.join(d, "g.h5"))
            with h5py.File(os.path.join(d, "g.h5"), "r+") as f:
                f.attrs["summary_json"] = garbage
            for cmd in (["summary", "g.h5"], ["summary", "--json", "g.h5"]):
                p = run(d, *cmd)
                self.assertEqual(p.returncode, 2, f"{garbage}: {p.stderr}")
                self.assertIn("damaged or incomplete results file", p.stderr)

    def test_d12_plot_that_cannot_write_says_so(self):
        d = self.fresh_dir("d12")
        shutil.copy(self.reference, os.path.join(d, "out.h5"))
        # Root ignores directory permissions, so the figure's path is taken by a directory.
        os.makedirs(os.path.join(d, "out_envelope.png"))
        p = run(d, "plot", "out.h5")
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertNotIn("Traceback", p.stderr)
        self.assertIn("out_envelope.png", p.stderr)

    def test_d13_resume_elsewhere_never_touches_the_source(self):
        d = self.fresh_dir("d13")
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][120]
        run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
        os.remove(os.path.join(d, "probe.h5"))
        partial = os.path.join(d, "out.h5.partial")
        with open(partial, "rb") as f:
            before = (os.stat(partial).st_mtime_ns, f.read())
        listing = sorted(os.listdir(d))
        other = self.fresh_dir("d13_elsewhere")
        p = run(other, "run", STUDY, "--resume", partial, "-o", "moved.h5", *ARGS)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(differences(self.reference, os.path.join(other, "moved.h5")), [])
        with open(partial, "rb") as f:
            self.assertEqual((os.stat(partial).st_mtime_ns, f.read()), before)
        self.assertEqual(sorted(os.listdir(d)), listing)

    def test_a_resume_without_the_flags_of_the_interrupted_run_names_them(self):
        # --samples and --seed change the study; the same file without them is another study,
        # and the refusal says which flags the interrupted run had.
        d = self.fresh_dir("resume_flags")
        flags = ["--samples", "150", "--seed", "3"]
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *flags, *ARGS)
        k = [k for k, what in points if what == "write rows"][1]
        p = run(d, "run", STUDY, "-o", "out.h5", *flags, *ARGS, env={"TRACKBOUND_FAULT_AT": str(k)})
        self.assertEqual(p.returncode, -signal.SIGKILL)
        p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn("made from a different study file", p.stderr)
        self.assertIn("The interrupted run was started with --samples 150 --seed 3: give --resume the same.", p.stderr)
        p = run(d, "run", STUDY, "--resume", "out.h5", *flags, *ARGS)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(differences(os.path.join(d, "probe.h5"), os.path.join(d, "out.h5")), [])


    def test_a_partial_of_a_newer_format_version_is_not_resumed(self):
        # A partial left by a newer trackbound may be laid out otherwise: the resume refuses it
        # (exit 2) and leaves it as it was, for the trackbound that wrote it.
        d = self.fresh_dir("resume_newer")
        points = fault_points(d, "run", STUDY, "-o", "probe.h5", *ARGS)
        k = [k for k, what in points if what == "write rows"][1]
        # A SIGTERM closes the partial cleanly, so that h5py can open it for writing.
        p = run(d, "run", STUDY, "-o", "out.h5", *ARGS, env={"TRACKBOUND_FAULT_AT": f"{k}:sigterm"})
        self.assertEqual(p.returncode, 128 + signal.SIGTERM, p.stderr)
        partial = os.path.join(d, "out.h5.partial")
        with h5py.File(partial, "r+") as f:
            self.assertEqual(f.attrs["format_version"], 2)
            f.attrs["format_version"] = 3
        with open(partial, "rb") as f:
            before = f.read()
        p = run(d, "run", STUDY, "--resume", "out.h5", *ARGS)
        self.assertEqual(p.returncode, 2, p.stderr)
        self.assertIn("written by a newer trackbound (format_version 3)", p.stderr)
        with open(partial, "rb") as f:
            self.assertEqual(f.read(), before)
        self.assertFalse(os.path.exists(os.path.join(d, "out.h5")))

class SignalsInCommandsThatDoNotResume(unittest.TestCase):
    """tune and falsify write their results only at the end, and cannot resume. SIGINT and SIGTERM
    used to end them by the signal's default action: exit 130 or 143 without a word. They now say
    that nothing was written, with the same exit codes; during the final write the signal waits
    until the write is finished."""

    SHIPPED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "studies")

    def small_tune(self, d):
        with open(os.path.join(self.SHIPPED, "quick.toml")) as f:
            text = f.read()
        path = os.path.join(d, "tune.toml")
        with open(path, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["sigma1", "gamma"]\nsigma1 = [0.005, 0.05]\n'
                    'gamma = [0.5, 20]\nscenarios = 2\nmax_evaluations = 4\nout_of_sample_factor = 10\n')
        return path

    def signal_after(self, d, args, sig, seconds=1.5):
        env = {k: v for k, v in os.environ.items() if not k.startswith("TRACKBOUND_FAULT")}
        proc = subprocess.Popen([EXE, *args], cwd=d, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        time.sleep(seconds)
        self.assertIsNone(proc.poll(), f"{args[0]} ended before the signal; the test needs a longer search")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
        return proc.returncode, out, err

    def test_a_signal_during_the_search_says_nothing_was_written(self):
        searches = {
            "tune": ["tune", os.path.join(self.SHIPPED, "example1_tune.toml"), "-o", "t.h5", "--threads", "2"],
            "falsify": ["falsify", os.path.join(self.SHIPPED, "example1_uncertain.toml"), "-o", "f.h5",
                        "--budget", "100000", "--repeat", "1", "--threads", "2"],
            # One loop that creeps to its step budget (docs/theory.md §12): about 9 s.
            "simulate": ["simulate", "--example", "1", "--horizon", "3000", "-o", "s.h5"],
        }
        for command, args in searches.items():
            for sig, name in ((signal.SIGINT, "SIGINT"), (signal.SIGTERM, "SIGTERM")):
                with self.subTest(command=command, signal=name):
                    d = os.path.join(WORK, f"nores_{command}_{name}")
                    shutil.rmtree(d, ignore_errors=True)
                    os.makedirs(d)
                    code, out, err = self.signal_after(d, args + ["--json"] * (sig == signal.SIGTERM), sig)
                    self.assertEqual(code, 128 + sig, err)
                    self.assertIn(f"trackbound {command}: interrupted ({name}) before it ended; nothing was "
                                  f"written. A {command} does not resume", err)
                    self.assertEqual(os.listdir(d), [], "an interrupted search left files")
                    if sig == signal.SIGTERM:  # --json: the one object on stdout, as every error's
                        j = json.loads(out)
                        self.assertEqual((j["command"], j["exit_code"]), (command, 128 + sig))
                        self.assertIn("nothing was written", j["error"])
                    shutil.rmtree(d, ignore_errors=True)

    def test_a_signal_during_the_final_write_waits_for_it(self):
        base = os.path.join(WORK, "nores_write")
        shutil.rmtree(base, ignore_errors=True)
        os.makedirs(base)
        cases = {
            "tune": (["tune", self.small_tune(base), "-o", "out.h5", "--threads", "1"], "trackbound/tune"),
            "falsify": (["falsify", os.path.join(self.SHIPPED, "quick.toml"), "-o", "out.h5", "--budget", "3",
                         "--repeat", "1", "--threads", "1"], "trackbound/falsify"),
        }
        for command, (args, fmt) in cases.items():
            probe = os.path.join(base, command + "_probe")
            os.makedirs(probe)
            points = fault_points(probe, *args)
            self.assertGreater(len(points), 3, command)
            ks = [k for k, _ in points]
            for k in sorted({ks[0], ks[len(ks) // 2], ks[-1]}):
                for sig in ("sigint", "sigterm"):
                    with self.subTest(command=command, point=k, signal=sig):
                        d = os.path.join(base, f"{command}_{sig}_{k}")
                        os.makedirs(d)
                        p = run(d, *args, env={"TRACKBOUND_FAULT_AT": f"{k}:{sig}"})
                        self.assertIn(p.returncode, (0, 1), p.stderr)
                        self.assertIn(f"{sig.upper()} came during the final write, which was finished first",
                                      p.stderr)
                        with h5py.File(os.path.join(d, "out.h5"), "r") as f:
                            self.assertEqual(f.attrs["format"], fmt)
                        self.assertEqual([x for x in os.listdir(d) if x.endswith(".partial")], [])
                        shutil.rmtree(d)


if __name__ == "__main__":
    EXE = os.path.abspath(sys.argv[1])
    WORK = os.path.abspath(sys.argv[2])
    os.makedirs(WORK, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    with open(os.path.join(here, "..", "..", "studies", "quick.toml")) as f:
        text = f.read()
    text = text.replace("samples = 40", "samples = 200").replace("horizon = 5", "horizon = 2")
    STUDY = os.path.join(WORK, "faults.toml")
    with open(STUDY, "w") as f:
        f.write(text)
    unittest.main(argv=[sys.argv[0], "-v", *sys.argv[3:]])  # then optional test names
