#!/usr/bin/python3
"""natmo report in a real browser (issue 8): renders the page for a real CMU clip and for a
copy whose right arm was corrupted, opens both in headless Chromium and checks that the page
raises no console errors, the 3-D canvas is not blank, the corrupted copy's flagged list names
the corrupted limb, and a click on the timeline seeks (the skeleton moves). Also renders the
same clips through a real natmo-server and checks the pages carry the same scores.

usage: report_browser_test.py SOURCE_DIR BUILD_DIR
Exit 77 (ctest: skipped) with a message when Chromium or ../shared/data is absent."""
import json, math, os, re, shutil, subprocess, sys, tempfile, time

SRC, BUILD = sys.argv[1], sys.argv[2]
DATA = os.path.join(SRC, "..", "shared", "data", "cmu", "07")
CLIP, ASF = os.path.join(DATA, "07_04-walk.amc"), os.path.join(DATA, "07-walk.asf")
MODEL = os.path.join(SRC, "server", "default_model", "cmu-hmm-ensemble.natmo")
NATMO = os.path.join(BUILD, "client", "natmo")
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def skip(why):
    print("SKIPPED: " + why)
    sys.exit(77)


if not CHROMIUM:
    skip("chromium is not installed (apt-get install chromium; .ci/run installs it)")
if not (os.path.exists(CLIP) and os.path.exists(ASF)):
    skip("needs ../shared/data/cmu/07 (07_04-walk.amc, 07-walk.asf)")


def corrupt_right_arm(src, dst):
    """The right humerus swings 35-60 degrees off its capture, as a broken retarget would."""
    frame = 0
    with open(src) as f, open(dst, "w") as out:
        for line in f:
            parts = line.split()
            if len(parts) == 1 and parts[0].isdigit():
                frame = int(parts[0])
            elif parts and parts[0] == "rhumerus":
                vals = [float(v) for v in parts[1:]]
                vals = [v + 35.0 + 25.0 * math.sin(0.21 * frame + k) for k, v in enumerate(vals)]
                line = "rhumerus " + " ".join("%.6f" % v for v in vals) + "\n"
            out.write(line)


def browse(page, tmp, n):
    """Self-test run (#selftest) -> its JSON and Chromium's log; then a screenshot."""
    profile = os.path.join(tmp, "chromium-%d" % n)
    flags = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--user-data-dir=" + profile,
             "--enable-unsafe-swiftshader", "--window-size=1400,1000"]
    run = subprocess.run(flags + ["--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0", "--dump-dom",
                                  "file://" + page + "#selftest"], capture_output=True, text=True, timeout=120)
    m = re.search(r'<pre id="natmo-selftest"[^>]*>([^<]*)</pre>', run.stdout)
    assert m and m.group(1), "the self-test did not finish:\n" + run.stdout[-2000:] + run.stderr[-3000:]
    result = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    shot = os.path.join(tmp, "shot-%d.png" % n)
    subprocess.run(flags + ["--virtual-time-budget=5000", "--screenshot=" + shot, "file://" + page],
                   capture_output=True, timeout=120)
    return result, run.stderr, shot


def check_page(page, tmp, n):
    result, log, shot = browse(page, tmp, n)
    console = [l for l in log.splitlines() if ":CONSOLE" in l and re.search(r"Uncaught|Error|error", l)]
    assert not console, "console errors in %s:\n%s" % (page, "\n".join(console))
    assert result["errors"] == [], "page errors: %s" % result["errors"]
    assert result["webgl"], "no WebGL context"
    assert result["frame_after"] != result["frame_before"], "clicking the timeline did not seek: %s" % result
    assert result["skeleton_moved_m"] > 0.05, "seeking did not move the skeleton: %s" % result
    assert result["pixels_changed"], "seeking did not change the rendered picture"
    import matplotlib.image as mpimg  # Debian's python3-matplotlib (PNG decoder)
    img = mpimg.imread(shot)
    x, y, w, h = [int(round(v)) for v in result["canvas"]]
    view = img[y:y + h, x:x + w, :3]
    assert view.size > 0, "canvas rectangle %s outside the screenshot %s" % (result["canvas"], img.shape)
    colours = len({tuple(p) for p in (view.reshape(-1, 3) * 255).astype(int)[::7].tolist()})
    assert view.std() > 0.02 and colours > 20, "the 3-D view looks blank (std %.4f, %d colours)" % (view.std(), colours)
    print("  %s: seek %d -> %d, skeleton moved %.2f m, view std %.3f, %d colours, flagged %s" %
          (os.path.basename(page), result["frame_before"], result["frame_after"], result["skeleton_moved_m"],
           view.std(), colours, result["flagged"]))
    return result


def report(args, out):
    run = subprocess.run([NATMO, "report", "--asf", ASF, "-o", out, "--json"] + args, capture_output=True, text=True,
                         timeout=300)
    assert run.returncode in (0, 1), "natmo report failed (%d): %s" % (run.returncode, run.stderr)
    return json.loads(run.stdout)


def page_data(path):
    with open(path) as f:
        html = f.read()
    m = re.search(r'<script id="natmo-data" type="application/json">(.*?)</script>', html, re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


def main():
    tmp = tempfile.mkdtemp(prefix="natmo-report-test-")
    try:
        bad = os.path.join(tmp, "07_04-walk-broken-right-arm.amc")
        corrupt_right_arm(CLIP, bad)
        offline = report([CLIP, bad, "--model", MODEL], os.path.join(tmp, "offline"))
        clean_page, bad_page = offline["clips"][0]["page"], offline["clips"][1]["page"]
        size = os.path.getsize(bad_page)
        print("pages: %s (%d bytes), %s" % (clean_page, os.path.getsize(clean_page), bad_page))
        assert size < 3_000_000, "page too large: %d bytes" % size

        clean = check_page(clean_page, tmp, 0)
        broken = check_page(bad_page, tmp, 1)
        assert not broken["natural"], "the corrupted copy passed as natural"
        assert set(broken["flagged"]) & {"rhumerus", "right_arm"}, \
            "flagged list %s names neither rhumerus nor right_arm" % broken["flagged"]
        assert not set(clean["flagged"]) & {"rhumerus", "right_arm"}, "the clean clip flags the right arm"
        with open(os.path.join(tmp, "offline", "index.html")) as f:
            index = f.read()
        assert 0 <= index.find('href="clips/07_04-walk-broken-right-arm.html"') < index.find('href="clips/07_04-walk.html"'), \
            "index is not ranked worst first"

        # The same pages through a real daemon (embedded default model) on loopback.
        port_file = os.path.join(tmp, "port")
        server = subprocess.Popen([os.path.join(BUILD, "server", "natmo-server"), "--listen", "127.0.0.1:0",
                                   "--port-file", port_file, "--metrics-listen", ""],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            for _ in range(200):
                if os.path.exists(port_file) and os.path.getsize(port_file):
                    break
                time.sleep(0.05)
            port = open(port_file).read().strip()
            remote = report([CLIP, bad, "--server", "127.0.0.1:" + port], os.path.join(tmp, "remote"))
        finally:
            server.terminate()
            server.wait(timeout=30)
        for a, b in zip(offline["clips"], remote["clips"]):
            da, db = page_data(a["page"]), page_data(b["page"])
            assert da["result"] == db["result"], "offline and served pages disagree for %s" % a["file"]
            assert da["member_frames"] == db["member_frames"] and da["positions"] == db["positions"]
        print("served pages carry the same scores as offline ones")
        print("report browser test: ok")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


main()
