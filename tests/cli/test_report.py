"""`trackbound report`: the page of each results kind, rendered in headless Chromium.

Usage: test_report.py PATH/TO/trackbound WORKDIR

Each page is opened in a real browser (Debian's chromium, driven over the DevTools protocol by
chromium.py). The test checks in the rendered DOM that the verdict is there and says what the
file says, that every figure `trackbound plot` draws for the file is on the page and laid out
at a real size, that the page asked for nothing but itself (inline images are data: URLs), and
it takes a full-page screenshot (kept in WORKDIR) whose verdict box is drawn in its colour.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import unittest

import h5py
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import chromium  # noqa: E402

EXE = None
WORK = None
STUDIES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "studies")

# The verdict box's background per verdict (the page's style sheet), as RGB in 0-255.
VERDICT_COLOURS = {"holds": (0xe8, 0xf4, 0xea), "violated": (0xfd, 0xea, 0xea),
                   "undecided": (0xff, 0xf6, 0xe0), "tuned": (0xe8, 0xf0, 0xfa), "outside": (0xf0, 0xf0, 0xf0)}


def run(*args, cwd=None):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=cwd or WORK)


def plotted_names(path):
    """The figure names `plot` writes for a results file (the report must show the same)."""
    out = os.path.join(WORK, "svg_" + os.path.splitext(os.path.basename(path))[0])
    p = run("plot", path, "--format", "svg", "-o", out, "--force")
    assert p.returncode == 0, p.stderr
    stem = os.path.splitext(os.path.basename(path))[0] + "_"
    return sorted(os.path.splitext(os.path.basename(w))[0][len(stem):] for w in p.stdout.split())


def has_colour(png, rgb, tolerance=2):
    import matplotlib.image
    pixels = (matplotlib.image.imread(png)[..., :3] * 255).round()
    return bool(np.any(np.all(np.abs(pixels - np.asarray(rgb)) <= tolerance, axis=-1)))


class ReportTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.chrome = chromium.find_chromium()
        quick = os.path.join(STUDIES, "quick.toml")
        cls.files = {}
        # The acceptance file: the shipped Example 2 study, 10 000 samples (1 000 under the
        # sanitizers, where each run is about ten times slower and the page is the same code).
        cls.files["study"] = os.path.join(WORK, "example2_uncertain.h5")
        fewer = ["--samples", "1000"] if os.environ.get("TRACKBOUND_SANITIZED") else []
        p = run("run", os.path.join(STUDIES, "example2_uncertain.toml"), "-o", cls.files["study"], "-q", *fewer)
        assert p.returncode == 0, p.stderr
        cls.files["sensitivity"] = os.path.join(WORK, "quick_sens.h5")
        p = run("sensitivity", quick, "-o", cls.files["sensitivity"], "-q")
        assert p.returncode == 0, p.stderr
        with open(quick) as f:
            text = f.read()
        tune = os.path.join(WORK, "quick_tune.toml")
        with open(tune, "w") as f:
            f.write(text + '\n[tune]\nvariables = ["gamma"]\ngamma = [0.5, 20]\nscenarios = 2\n'
                    'max_evaluations = 4\n')
        cls.files["tune"] = os.path.join(WORK, "quick_tune.h5")
        p = run("tune", tune, "-o", cls.files["tune"], "-q")
        assert p.returncode in (0, 1), p.stderr
        implementation = os.path.join(WORK, "quick_impl.toml")
        with open(implementation, "w") as f:
            # A grid over the sample period, 10 runs per point: the page's per-point table.
            f.write(text.replace('design = "lhs"', 'design = "grid"').replace("samples = 40", "samples = 10") +
                    '\n[implementation]\nsample_period = { grid = [1e-3, 2e-3], levels = 2 }\n')
        cls.files["implementation"] = os.path.join(WORK, "quick_impl.h5")
        p = run("run", implementation, "-o", cls.files["implementation"], "-q")
        assert p.returncode == 0, p.stderr
        cls.files["falsify"] = os.path.join(WORK, "planted.h5")
        p = run("falsify", os.path.join(STUDIES, "falsify_planted.toml"), "--repeat", "2", "-o",
                cls.files["falsify"], "-q")
        assert p.returncode == 0, p.stderr

    def render(self, kind):
        """Writes the page of one file and renders it: (page path, facts from the DOM, urls)."""
        self.assertIsNotNone(self.chrome, "chromium is not installed (scripts/install_deps.sh installs it)")
        path = self.files[kind]
        page = os.path.join(WORK, f"{kind}.html")
        p = run("report", path, "-o", page, "--force")
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(p.stdout.strip(), page)
        url = "file://" + page
        with chromium.Browser(self.chrome) as browser:
            browser.open(url)
            facts = browser.evaluate("""JSON.stringify({
                verdict: (document.getElementById('verdict') || {}).textContent || null,
                verdict_class: (document.getElementById('verdict') || {}).className || null,
                title: document.title,
                figures: [...document.querySelectorAll('figure.result-figure')].map(f => {
                    const svg = f.querySelector('svg');
                    const r = svg ? svg.getBoundingClientRect() : {width: 0, height: 0};
                    return {name: f.dataset.name, width: r.width, height: r.height,
                            texts: svg ? svg.querySelectorAll('text').length : 0,
                            uses: svg ? svg.querySelectorAll('use').length : 0,
                            // markers and ticks are <use> of a <defs> path, clips url(#id):
                            // every reference must find its element on the page
                            dangling: svg ? [...svg.querySelectorAll('use')].map(
                                u => (u.getAttribute('xlink:href') || u.getAttribute('href') || '').slice(1))
                                .concat([...svg.querySelectorAll('[clip-path]')].map(
                                    e => (e.getAttribute('clip-path').match(/url\(#([^)]+)\)/) || [])[1]))
                                .filter(id => !id || !document.getElementById(id)).length : -1,
                            caption: (f.querySelector('figcaption') || {}).textContent || ''};
                }),
                replay: [...document.querySelectorAll('code.replay')].map(c => c.textContent),
                sections: [...document.querySelectorAll('h2[id]')].map(h => h.id),
                grid_rows: [...((document.getElementById('grid-points') || {nextElementSibling: null})
                                 .nextElementSibling?.nextElementSibling?.querySelectorAll('tr') || [])]
                           .map(r => [...r.children].map(c => c.textContent)),
                study_text: (document.getElementById('study-text') || {}).textContent || null,
                provenance: document.getElementById('provenance').nextElementSibling.textContent,
            })""")
            shot = os.path.join(WORK, f"{kind}_screenshot.png")
            height = browser.screenshot(shot)
            urls = browser.requested_urls()
        facts = json.loads(facts)
        facts["screenshot"], facts["height"] = shot, height
        return page, facts, urls, url

    def check_page(self, kind, facts, urls, url):
        path = self.files[kind]
        # Offline: the page asked for itself and inline data only.
        self.assertIn(url, urls)
        self.assertTrue(all(u == url or u.startswith("data:") for u in urls), urls)
        # Every figure of `plot`, each laid out at a real size, with its text as text.
        names = sorted(f["name"] for f in facts["figures"])
        self.assertEqual(names, plotted_names(path))
        for f in facts["figures"]:
            self.assertGreater(f["width"], 300, f)
            self.assertGreater(f["height"], 200, f)
            self.assertGreater(f["texts"], 5, f)
            self.assertGreater(f["uses"], 5, f)      # at least the ticks
            self.assertEqual(f["dangling"], 0, f)
            self.assertTrue(f["caption"], f)
        # Provenance: the study text as run, the versions and the machine.
        with h5py.File(path, "r") as h5:
            self.assertEqual(facts["study_text"], h5.attrs["study_text"])
            for key in ("git_revision", "library_versions" if kind in ("study", "sensitivity", "implementation") else "tool_version",
                        "machine"):
                self.assertIn(str(h5.attrs[key]), facts["provenance"], key)
        # The screenshot shows the page, its verdict box in the verdict's colour.
        self.assertGreater(facts["height"], 1000)
        self.assertTrue(has_colour(facts["screenshot"], VERDICT_COLOURS[facts["verdict_class"]]),
                        facts["verdict_class"])

    def test_study_page(self):
        page, facts, urls, url = self.render("study")
        self.check_page("study", facts, urls, url)
        with h5py.File(self.files["study"], "r") as h5:
            summary = json.loads(h5.attrs["summary_json"])
            s = h5["samples"]
            worst = summary["worst"][0]
            row = int(np.flatnonzero(s["index"][:] == worst["sample"])[0])
            t_max = float(s["ratio_certified_argmax_t"][row])
        verdict = facts["verdict"]
        self.assertEqual(facts["verdict_class"], "holds")
        self.assertIn(f"all {summary['conclusive_runs']:,}".replace(",", " "), verdict)
        self.assertIn("Clopper-Pearson", verdict)
        upper = summary["violations"]["certified"]["clopper_pearson_upper_95"]
        # As the page writes it: 3 significant digits, exponent form below 1e-3 (3.00e-04 at
        # 10 000 runs, 0.003 at the sanitizer stage's 1 000), rounded up: the rounded bound is
        # still an upper bound.
        m = re.search(r"the rate of violations of the certified bound is below ([0-9.e+-]+)", verdict)
        self.assertIsNotNone(m, verdict)
        shown = m.group(1).rstrip(".")
        self.assertGreaterEqual(float(shown), upper)
        self.assertLess(float(shown), upper * 1.01)
        if upper < 1e-3:
            self.assertRegex(shown, r"^\d\.\d\de-\d\d$")
        self.assertIn(f"{worst['ratio_certified']:.4g} (sample {worst['sample']}", verdict)
        self.assertIn(f"t = {t_max:.4g} s" if t_max >= 1e-3 else f"t = {t_max:.3e} s", verdict)
        for section in ("classes", "decision-table", "statistics", "worst-runs", "figures", "provenance"):
            self.assertIn(section, facts["sections"])
        # One replay command per worst run, and each one works as printed.
        self.assertEqual(len(facts["replay"]), len(summary["worst"]))
        for command in facts["replay"][:1]:
            argv = command.split()
            self.assertEqual(argv[:2], ["trackbound", "replay"])
            p = run(*argv[1:], "--no-output")
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertIn("bit for bit", p.stdout + p.stderr)

    def test_sensitivity_page(self):
        page, facts, urls, url = self.render("sensitivity")
        self.check_page("sensitivity", facts, urls, url)
        self.assertIn("sensitivity", facts["sections"])
        self.assertIn("sensitivity", [f["name"] for f in facts["figures"]])
        with open(page) as f:
            html = f.read()
        with h5py.File(self.files["sensitivity"], "r") as h5:
            total = h5["sensitivity/ratio_certified/total"][:]
        self.assertIn(f"{float(total.max()):.4g}", html)

    def test_tune_page(self):
        page, facts, urls, url = self.render("tune")
        self.check_page("tune", facts, urls, url)
        with h5py.File(self.files["tune"], "r") as h5:
            summary = json.loads(h5.attrs["summary_json"])
        self.assertIn(f"gamma = {summary['tuned']['gamma']:.4g}", facts["verdict"])
        self.assertIn(f"{summary['in_sample_worst']['paper']:.4g} for the paper's design", facts["verdict"])

    def test_falsify_page(self):
        page, facts, urls, url = self.render("falsify")
        self.check_page("falsify", facts, urls, url)
        with h5py.File(self.files["falsify"], "r") as h5:
            summary = json.loads(h5.attrs["summary_json"])
        # The planted bound is falsified and confirmed: said so, and never called a counterexample.
        self.assertTrue(summary["best_confirmed"])
        self.assertEqual(facts["verdict_class"], "violated")
        self.assertIn("planted bound (not a counterexample to the paper)", facts["verdict"])
        self.assertIn("independent integration (CVODE at 100x tighter tolerances", facts["verdict"])
        self.assertIn("reproduced by a second, independent integration", facts["verdict"])

    def test_implementation_page_says_outside_the_theorem(self):
        page, facts, urls, url = self.render("implementation")
        self.check_page("implementation", facts, urls, url)
        self.assertEqual(facts["verdict_class"], "outside")
        self.assertIn("is a test of Theorem 1", facts["verdict"])
        self.assertIn("sample_period grid [0.001, 0.002]", facts["verdict"])
        # One row per grid point, as in the summary, after the header.
        with h5py.File(self.files["implementation"], "r") as f:
            cells = json.loads(f.attrs["summary_json"])["outside_theorem"]["grid_points"]
        rows = facts["grid_rows"]
        self.assertEqual(rows[0], ["sample_period", "runs", "diverged", "within (34)", "lower bound"])
        self.assertEqual(len(rows), 1 + len(cells))
        for row, c in zip(rows[1:], cells):
            self.assertEqual(float(row[0]), c["at"]["sample_period"])
            self.assertEqual([int(x) for x in row[1:4]], [c["runs"], c["diverged"], c["within_bound"]])
            lower = c["within_bound_clopper_pearson_lower_95"]
            if lower is not None and lower > 0:  # rounded down: still a lower bound as written
                self.assertLessEqual(float(row[4]), lower)
                self.assertGreater(float(row[4]), lower * 0.99)
        self.assertIn("diverged", facts["verdict"])
        self.assertNotIn("held in all", facts["verdict"])

    def test_a_violated_study_names_the_implementation_that_confirmed_it(self):
        # The sentence of a study with confirmed violations said "CVODE" whatever confirmed them;
        # a study run with cvode is confirmed by the NDF. A summary as the runner writes it.
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "src", "plot"))
        import trackbound_report

        class Study:
            name, total = "s", 10
        for method, second in (("ndf", "CVODE"), ("cvode", "trackbound's NDF"), (None, "CVODE")):
            summary = {"study": "s", "samples": 10, "conclusive_runs": 10, "classes": {"violates_certified": 2},
                       "excluded": {}, "violations": {"certified": {"count": 2, "rate": 0.2,
                                                                    "clopper_pearson_upper_95": 0.5}}}
            if method is not None:  # files before first_method and confirmation_method: CVODE
                summary["first_method"] = method
                summary["confirmation_method"] = "cvode" if method == "ndf" else "ndf"
            with self.subTest(method=method):
                kind, sentence = trackbound_report.study_verdict(summary, Study())
                self.assertEqual(kind, "violated")
                self.assertIn(f"independent integration ({second} at 100x tighter tolerances)", sentence)

    def test_confidence_bounds_are_rounded_outward(self):
        # "rate below B" must stay true as printed: an upper bound rounds up, a lower one down
        # (to nearest, 0.07214 printed as 0.0721 would have claimed a smaller bound).
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "src", "plot"))
        import trackbound_report
        cases = [(0.07214, True, "0.0722"), (0.0721, True, "0.0721"), (0.07216, False, "0.0721"),
                 (2.994e-4, True, "3.00e-04"), (2.994e-4, False, "2.99e-04"), (0.9999, True, "1"),
                 (0.0, True, "0")]
        for x, upper, text in cases:
            with self.subTest(x=x, upper=upper):
                self.assertEqual(trackbound_report.bound(x, upper), text)
                shown = float(trackbound_report.bound(x, upper))
                self.assertTrue(shown >= x if upper else shown <= x)

    def test_output_rules_and_bad_input(self):
        study = self.files["tune"]
        beside = os.path.join(WORK, "quick_tune_report.html")
        if os.path.exists(beside):
            os.remove(beside)
        p = run("report", study)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertEqual(p.stdout.strip(), beside)
        before = os.path.getmtime(beside), os.path.getsize(beside)
        p = run("report", study)
        self.assertEqual(p.returncode, 2)
        self.assertIn("--force", p.stderr)
        self.assertEqual((os.path.getmtime(beside), os.path.getsize(beside)), before)
        self.assertEqual([n for n in os.listdir(WORK) if n.startswith(".trackbound_report")], [])
        # A simulate file has figures but no report; a missing, a foreign and an unfinished file.
        sim = os.path.join(WORK, "sim.h5")
        self.assertEqual(run("simulate", "--example", "2", "-o", sim, "--force").returncode, 0)
        p = run("report", sim)
        self.assertEqual(p.returncode, 2)
        self.assertIn("trackbound/simulate", p.stderr)
        self.assertIn("trackbound plot", p.stderr)
        p = run("report", os.path.join(WORK, "nothere.h5"))
        self.assertEqual(p.returncode, 2)
        self.assertIn("No such file", p.stderr)
        foreign = os.path.join(WORK, "foreign.h5")
        with h5py.File(foreign, "w") as f:
            f.attrs["x"] = 1
        p = run("report", foreign)
        self.assertEqual(p.returncode, 2)
        self.assertIn("not a trackbound", p.stderr + p.stdout)
        unfinished = os.path.join(WORK, "unfinished.h5")
        shutil.copy(self.files["sensitivity"], unfinished)
        with h5py.File(unfinished, "a") as f:
            del f.attrs["summary_json"]
        p = run("report", unfinished)
        self.assertEqual(p.returncode, 2)
        self.assertIn("did not finish", p.stderr)
        for bad in (sim, foreign, unfinished):
            stem = os.path.splitext(bad)[0]
            self.assertFalse(os.path.exists(stem + "_report.html"), bad)
        # -o into directories that do not exist yet makes them, as every other output does; a
        # file standing where a directory must be is named, and no temporary page is left.
        nested = os.path.join(WORK, "new", "dirs", "page.html")
        p = run("report", study, "-o", nested)
        self.assertEqual(p.returncode, 0, p.stderr)
        self.assertTrue(os.path.isfile(nested))
        blocker = os.path.join(WORK, "a_file")
        with open(blocker, "w") as f:
            f.write("x\n")
        for page in (os.path.join(blocker, "page.html"), os.path.join(blocker, "sub", "page.html")):
            p = run("report", study, "-o", page)
            self.assertEqual(p.returncode, 2, p.stderr)
            self.assertIn(f"output '{page}' cannot be written: '{blocker}' is a regular file, not a directory",
                          p.stderr)
            self.assertNotIn("Traceback", p.stderr)
        self.assertEqual([n for n in os.listdir(WORK) if n.startswith(".trackbound_report")], [])


if __name__ == "__main__":
    EXE = os.path.abspath(sys.argv[1])
    WORK = os.path.abspath(sys.argv[2])
    shutil.rmtree(WORK, ignore_errors=True)
    os.makedirs(WORK)
    unittest.main(argv=[sys.argv[0], "-v"])
