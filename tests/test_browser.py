"""The reports in a real browser: headless Chromium opens index.html and the reports the CLI wrote.

Checks, in Chromium (no selenium / playwright / DevTools client needed):

* every inline figure renders: each top-level ``<svg>`` has a nonzero bounding box, fits the
  page width and draws something; every ``*.svg`` written beside a report is inlined in it;
* every link resolves: each ``<a href>`` (as resolved by the browser) points to an existing
  file, or to an element id of the page for ``#fragment`` links;
* no console errors: no ``console.error``, uncaught exception, unhandled rejection or failed
  resource load;
* the screenshot is not blank (decoded PNG with many distinct colours and nontrivial variance).

How: a copy of each page, written beside it (so relative links resolve the same way), gets a
probe ``<script>`` as the first child of ``<head>``. The probe hooks the error channels, and on
``load`` measures the page and writes the result, URI-encoded, into a ``<pre>``; Chromium's
``--dump-dom`` (with ``--virtual-time-budget`` so timers run) prints the DOM after scripts,
and the test parses the result out of it. The screenshot is taken of the untouched report.

Chromium: $CHROMIUM, else ``chromium`` on PATH, else /usr/bin/chromium (.ci/run installs
Debian's). Missing: the test fails when $CI is set, and is skipped otherwise.
Set REPORT_SCREENSHOT=/some/file.png to keep a copy of the screenshot for a person to look at.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from urllib.parse import unquote, urlsplit
from urllib.request import url2pathname

import pytest

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ("exercise_06", "exercise_01", "example_394")
MAIN_REPORT = "exercise_06"
WINDOW = (1200, 2000)
CHROMIUM_TIMEOUT = 60  # seconds per Chromium invocation (each takes ~1-3 s)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-quic",
         "--no-first-run", "--disable-component-update", "--disable-sync", "--disable-extensions",
         "--hide-scrollbars", "--mute-audio", f"--window-size={WINDOW[0]},{WINDOW[1]}",
         "--enable-logging=stderr", "--v=0"]

PROBE_ID = "__browser_probe_result"
PROBE = """<script>
(function () {
  var errors = [];
  var origError = console.error;
  console.error = function () {
    errors.push("console.error: " + Array.prototype.map.call(arguments, String).join(" "));
    return origError.apply(console, arguments);
  };
  window.addEventListener("error", function (e) {
    var t = e.target;
    if (t && t !== window && t.tagName) {
      errors.push("failed to load <" + t.tagName.toLowerCase() + "> " + (t.currentSrc || t.src || t.href || ""));
    } else {
      errors.push("uncaught: " + e.message + " at " + e.filename + ":" + e.lineno);
    }
  }, true);
  window.addEventListener("unhandledrejection", function (e) {
    errors.push("unhandled rejection: " + e.reason);
  });
  window.addEventListener("load", function () {
    setTimeout(function () {
      var svgs = [], links = [];
      document.querySelectorAll("svg").forEach(function (s) {
        if (s.parentElement && s.parentElement.closest("svg")) return;  // nested svg: part of its parent
        var r = s.getBoundingClientRect(), fig = s.closest("figure");
        var cap = fig ? fig.querySelector("figcaption") : null;
        svgs.push({figure: fig ? fig.id : null, caption: cap ? cap.textContent.trim() : "",
                   x: r.left, y: r.top + window.scrollY, w: r.width, h: r.height,
                   shapes: s.querySelectorAll("path, line, polyline, polygon, rect, circle, use").length,
                   visibility: getComputedStyle(s).visibility, display: getComputedStyle(s).display});
      });
      document.querySelectorAll("a[href]").forEach(function (a) {
        var raw = a.getAttribute("href");
        links.push({raw: raw, abs: a.href, text: a.textContent.trim(),
                    target_id_exists: raw.charAt(0) === "#" ? !!document.getElementById(raw.slice(1)) : null});
      });
      var out = {svgs: svgs, links: links, errors: errors, title: document.title,
                 innerWidth: window.innerWidth, scrollWidth: document.documentElement.scrollWidth,
                 scrollHeight: document.documentElement.scrollHeight,
                 textLength: document.body ? document.body.innerText.length : 0};
      var pre = document.createElement("pre");
      pre.id = "%s";
      pre.textContent = "PROBE:" + encodeURIComponent(JSON.stringify(out)) + ":END";
      document.body.appendChild(pre);
    }, 0);
  });
})();
</script>
""" % PROBE_ID


# --------------------------------------------------------------------------------------------
# Chromium


def _find_chromium() -> str | None:
    for cand in (os.environ.get("CHROMIUM"), shutil.which("chromium"), "/usr/bin/chromium"):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return cand
    return None


_MISSING = ("headless Chromium not found (looked at $CHROMIUM, `chromium` on PATH, /usr/bin/chromium); "
            "install Debian's package: apt-get install chromium (.ci/run does)")
# Outside CI a machine without Chromium skips these tests, with the reason shown by `pytest -ra`;
# in CI ($CI set, as .ci/run does) they run and fail: there the report must be seen rendering.
pytestmark = pytest.mark.skipif(_find_chromium() is None and not os.environ.get("CI"), reason=_MISSING)


@pytest.fixture(scope="module")
def chromium():
    exe = _find_chromium()
    if exe is None:  # only reached in CI (see pytestmark)
        pytest.fail(_MISSING, pytrace=False)
    return exe


class Browser:
    """One fresh profile per call; HOME points into tmp so nothing is written outside it."""

    def __init__(self, exe: str, scratch: Path):
        self.exe, self.scratch, self.calls = exe, scratch, 0

    def run(self, *args: str) -> subprocess.CompletedProcess:
        self.calls += 1
        home = self.scratch / f"call{self.calls}"
        profile = home / "profile"
        profile.mkdir(parents=True)
        env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"),
                   XDG_CACHE_HOME=str(home / ".cache"))
        cmd = [self.exe, *FLAGS, f"--user-data-dir={profile}", *args]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                                start_new_session=True)
        try:
            out, err = proc.communicate(timeout=CHROMIUM_TIMEOUT)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the process group this call started, nothing else
            proc.communicate()
            pytest.fail(f"Chromium did not finish within {CHROMIUM_TIMEOUT} s: {' '.join(cmd)}")
        res = subprocess.CompletedProcess(cmd, proc.returncode, out, err)
        assert res.returncode == 0, f"Chromium exited {res.returncode}:\n{_tail(err)}"
        return res


def _tail(text: str, n: int = 30) -> str:
    return "\n".join(text.splitlines()[-n:])


def _console_lines(stderr: str) -> list[str]:
    """Chromium's own log of page console messages ('...:CONSOLE...] "msg", source: url (line)')."""
    return [ln for ln in stderr.splitlines() if ":CONSOLE" in ln]


def _console_errors(stderr: str) -> list[str]:
    return [ln for ln in _console_lines(stderr) if re.search(r"uncaught|error|failed", ln, re.I)]


# --------------------------------------------------------------------------------------------
# Fixtures: the CLI run, the probes, the screenshot


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    files = [str(ROOT / "problems" / f"{p}.yaml") for p in PROBLEMS]
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-m", "pipeline", "run", *files, "--out", str(out), "--quiet"],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert proc.returncode == 0, f"pipeline run failed ({proc.returncode}):\n{proc.stderr}"
    assert (out / "index.html").is_file()
    for p in PROBLEMS:
        assert (out / p / "report.html").is_file(), p
    return out


@pytest.fixture(scope="module")
def browser(chromium, tmp_path_factory):
    return Browser(chromium, tmp_path_factory.mktemp("chromium"))


def _probe(browser: Browser, page: Path) -> dict:
    """Open an instrumented copy of ``page`` (beside it) in Chromium and return what the probe measured."""
    html = page.read_text()
    m = re.search(r"<head[^>]*>", html, re.I)
    assert m, f"{page}: no <head>"
    copy = page.with_name(f".probe.{page.name}")
    copy.write_text(html[:m.end()] + "\n" + PROBE + html[m.end():])
    try:
        res = browser.run("--virtual-time-budget=5000", "--dump-dom", copy.as_uri())
    finally:
        copy.unlink()
    m = re.search(r'<pre id="%s">PROBE:([^<]*):END</pre>' % PROBE_ID, res.stdout)
    assert m, (f"{page}: the probe did not report (page did not load or its scripts did not run)\n"
               f"stdout head: {res.stdout[:500]!r}\nstderr:\n{_tail(res.stderr)}")
    data = json.loads(unquote(m.group(1)))
    data["stderr_console"] = _console_lines(res.stderr)
    data["stderr_console_errors"] = _console_errors(res.stderr)
    data["page"] = page
    return data


@pytest.fixture(scope="module")
def probes(browser, results):
    cache: dict[str, dict] = {}

    def get(rel: str) -> dict:
        if rel not in cache:
            cache[rel] = _probe(browser, results / rel)
        return cache[rel]

    return get


@pytest.fixture(scope="module")
def screenshot(browser, results, tmp_path_factory):
    shot = tmp_path_factory.mktemp("shot") / "report.png"
    res = browser.run(f"--screenshot={shot}", (results / MAIN_REPORT / "report.html").as_uri())
    assert shot.is_file() and shot.stat().st_size > 0, f"no screenshot written:\n{_tail(res.stderr)}"
    keep = os.environ.get("REPORT_SCREENSHOT")
    if keep:
        shutil.copyfile(shot, keep)
    return shot, res


PAGES = ["index.html"] + [f"{p}/report.html" for p in PROBLEMS]


# --------------------------------------------------------------------------------------------
# Tests


@pytest.mark.parametrize("rel", PAGES)
def test_no_console_errors(probes, rel):
    d = probes(rel)
    assert not d["errors"], f"{rel}: errors in the page:\n" + "\n".join(d["errors"])
    assert not d["stderr_console_errors"], f"{rel}: Chromium logged:\n" + "\n".join(d["stderr_console_errors"])
    assert d["title"] and d["textLength"] > 200, f"{rel}: page looks empty (title {d['title']!r})"


@pytest.mark.parametrize("rel", PAGES)
def test_links_resolve(probes, results, rel):
    d = probes(rel)
    assert d["links"], f"{rel}: no links at all"
    bad = []
    for link in d["links"]:
        parts = urlsplit(link["abs"])
        if link["raw"].startswith("#"):
            if not link["target_id_exists"]:
                bad.append(f"{link['raw']!r}: no element with that id")
        elif parts.scheme == "file":
            target = Path(url2pathname(unquote(parts.path)))
            if not target.exists():
                bad.append(f"{link['raw']!r} ({link['text']!r}) -> {target}: missing")
        elif parts.scheme in ("http", "https", "mailto"):
            continue  # external: not checked offline
        else:
            bad.append(f"{link['raw']!r}: unexpected scheme {parts.scheme!r}")
    assert not bad, f"{rel}: broken links:\n" + "\n".join(bad)


def test_index_links_every_report(probes):
    hrefs = {link["raw"] for link in probes("index.html")["links"]}
    assert {f"{p}/report.html" for p in PROBLEMS} <= hrefs


def test_report_links_back_to_index(probes, results):
    links = probes(f"{MAIN_REPORT}/report.html")["links"]
    targets = {Path(url2pathname(urlsplit(link["abs"]).path)).resolve() for link in links
               if urlsplit(link["abs"]).scheme == "file"}
    assert (results / "index.html").resolve() in targets
    assert (results / MAIN_REPORT / "summary.json").resolve() in targets


@pytest.mark.parametrize("problem", PROBLEMS)
def test_figures_render(probes, results, problem):
    d = probes(f"{problem}/report.html")
    on_disk = sorted(f.stem for f in (results / problem).glob("*.svg"))
    svgs = d["svgs"]
    assert on_disk, f"{problem}: no figures written"
    assert len(svgs) == len(on_disk), f"{problem}: {len(svgs)} inline <svg> for {len(on_disk)} files {on_disk}"
    assert sorted(s["figure"] for s in svgs) == sorted(f"fig-{n}" for n in on_disk)
    bad = []
    for s in svgs:
        where = f"{s['figure']} ({s['caption']!r})"
        if not (s["w"] > 50 and s["h"] > 50):
            bad.append(f"{where}: bounding box {s['w']:.0f} x {s['h']:.0f} px")
        if s["x"] < 0 or s["x"] + s["w"] > d["innerWidth"] + 0.5:
            bad.append(f"{where}: spans x = {s['x']:.0f}..{s['x'] + s['w']:.0f}, window {d['innerWidth']} px")
        if s["shapes"] < 5:
            bad.append(f"{where}: draws only {s['shapes']} shapes")
        if s["visibility"] != "visible" or s["display"] == "none":
            bad.append(f"{where}: hidden ({s['visibility']}, {s['display']})")
        if not s["caption"]:
            bad.append(f"{where}: no caption")
    assert not bad, f"{problem}: figures that do not render:\n" + "\n".join(bad)


@pytest.mark.parametrize("rel", PAGES)
def test_no_horizontal_overflow(probes, rel):
    d = probes(rel)
    assert d["scrollWidth"] <= d["innerWidth"], (
        f"{rel}: page is {d['scrollWidth']} px wide in a {d['innerWidth']} px window (horizontal scrolling)")


def test_screenshot_not_blank(screenshot):
    from PIL import Image, ImageStat

    shot, res = screenshot
    with Image.open(shot) as im:
        im.load()
        assert im.format == "PNG"
        assert im.size == WINDOW, im.size
        rgb = im.convert("RGB")
    colours = rgb.getcolors(maxcolors=1 << 20)
    assert colours is not None
    n_colours = len(colours)
    std = ImageStat.Stat(rgb.convert("L")).stddev[0]
    most = max(c for c, _ in colours) / (WINDOW[0] * WINDOW[1])
    assert n_colours >= 64, f"screenshot has only {n_colours} distinct colours"
    assert std > 10, f"screenshot grey-level standard deviation {std:.1f}: nearly uniform"
    assert most < 0.99, f"{most:.1%} of the screenshot is one colour"
    errs = _console_errors(res.stderr)
    assert not errs, "Chromium logged console errors for the untouched report:\n" + "\n".join(errs)
