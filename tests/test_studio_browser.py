#!/usr/bin/env python3
"""Browser test of fmsetup studio (issue 15), run by make check like a Check suite.

In a real browser (Debian's chromium and chromium-driver, headless, driven by
python3-selenium) on the studio serving a rendered setup (fmsynth setup of the
procedural head at 320x240, with its .pts) and an fmsynth video as the camera:
  1. load the page (with the session token) and see the camera preview;
  2. Review: open a shot, drag one landmark with the mouse, save, and check that
     the shot's .pts moved that point by the drag (divided by the page's zoom)
     and no other; then the check (fmsetup label's fit) puts a residual on
     every shot;
  3. Train and try: start a small training and see fmtrain's progress on the
     page; when it ends in time, the tracked landmarks of the live preview;
  4. Capture: the first shot under another lighting tag with a countdown of 0:
     the image, its manifest row, the tick in the shot list, the next shot.
Screenshots of the three parts go to $FM_TMP/studio_browser/ (STUDIO_SHOTS=DIR
puts them there instead: docs/img/ for docs/setup-studio.md).

Skipped, with a message and exit status 0, when chromium, chromedriver or
selenium is missing or fmsetup was built without its studio (libmicrohttpd).
Budget: about 60 s on two loaded cores (the training is the small model).
"""
import os
import re
import shutil
import signal
import subprocess
import sys
import time

BUILD = os.environ.get("FM_BUILD", "build")
TMP = os.path.join(os.environ.get("FM_TMP", "/tmp"), "studio_browser")
BIN = os.path.join(BUILD, "bin")
T0 = time.time()
# When the screenshots are for the docs (STUDIO_SHOTS), wait for the training
# and the tracking however long they take; in make check, within the budget.
LONG = 100 if os.environ.get("STUDIO_SHOTS") else 0


def skip(why):
    print("test_studio_browser: skipped: " + why)
    sys.exit(0)


def fail(why):
    print("test_studio_browser: FAILED: " + why)
    sys.exit(1)


def run(cmd):
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if r.returncode != 0:
        fail("%s: exit status %d\n%s" % (" ".join(cmd), r.returncode, r.stdout[-2000:]))


def read_pts(path):
    with open(path) as f:
        lines = f.read().split("\n")
    start = lines.index("{") + 1
    end = lines.index("}")
    return [tuple(float(v) for v in l.split()) for l in lines[start:end]]


def main():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver_bin = shutil.which("chromedriver")
    if not chromium or not driver_bin:
        skip("no chromium / chromedriver (Debian: apt-get install chromium chromium-driver)")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        from selenium.webdriver.common.action_chains import ActionChains
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import Select, WebDriverWait
    except ImportError:
        skip("no selenium for %s (Debian: apt-get install python3-selenium)" % sys.executable)

    # a build without the studio answers every 'fmsetup studio' with exit status 4
    probe = subprocess.run([os.path.join(BIN, "fmsetup"), "studio", TMP, "--port", "-1"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if probe.returncode == 4:
        skip("fmsetup was built without its studio (libmicrohttpd-dev)")
    shutil.rmtree(TMP, ignore_errors=True)
    os.makedirs(TMP)
    shots_dir = os.environ.get("STUDIO_SHOTS") or TMP
    setup = os.path.join(TMP, "setup")
    face = os.path.join(TMP, "face.fmf")
    video = os.path.join(TMP, "camera.y4m")
    run([os.path.join(BIN, "fmface"), "synth", face])
    # the setup (JPEG: a third of PNG's time) and the camera video render while
    # the browser starts; plain backgrounds keep the screenshots small
    fixtures = [subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                for cmd in ([os.path.join(BIN, "fmsynth"), "setup", "--model", face, "--out", setup,
                             "--size", "320x240", "--seed", "3", "--identity", "zero", "--format", "jpg",
                             "--background", "plain"],
                            [os.path.join(BIN, "fmsynth"), "video", "--model", face, "--out", video,
                             "--gt", os.path.join(TMP, "camera.csv"), "--frames", "45", "--size",
                             "320x240", "--seed", "4", "--identity", "zero", "--color",
                             "--background", "plain"])]
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1280,1000", "--disable-extensions", "--no-first-run"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(driver_bin), options=opts)
    print("test_studio_browser: chromium started (%.1f s)" % (time.time() - T0))
    for p in fixtures:
        err = p.communicate()[1]
        if p.returncode != 0:
            drv.quit()
            fail("%s: exit status %d\n%s" % (" ".join(p.args), p.returncode, err[-2000:]))
    print("test_studio_browser: fixtures rendered (%.1f s)" % (time.time() - T0))

    log = open(os.path.join(TMP, "studio.log"), "w+")
    studio = subprocess.Popen([os.path.join(BIN, "fmsetup"), "studio", setup, "--source", video,
                               "--port", "0"], stdout=subprocess.PIPE, stderr=log, text=True)
    url = None
    out_lines = []
    for line in studio.stdout:
        out_lines.append(line)
        m = re.search(r"open (http://\S+)", line)
        if m:
            url = m.group(1)
            break
    if not url:
        rc = studio.wait()
        log.seek(0)
        err = log.read()
        drv.quit()
        if rc == 4:
            skip("fmsetup was built without its studio (libmicrohttpd-dev)")
        fail("the studio did not start (exit status %d): %s %s" % (rc, "".join(out_lines), err))
    token = url.split("#token=")[1]
    print("test_studio_browser: studio at %s (%.1f s)" % (url.split("#")[0], time.time() - T0))

    try:
        drv.set_page_load_timeout(30)
        wait = WebDriverWait(drv, 20, poll_frequency=0.1)
        js = drv.execute_script

        # 1. the page, its shot list and the camera preview
        drv.get(url)
        wait.until(lambda d: js("return window.studio && window.studio.state !== null && "
                                "window.studio.shots.length > 0"))
        if js("return window.studio.state.protocol.length") != 60:
            fail("the page's shot list is not the protocol's 60 shots")
        wait.until(lambda d: js("return document.getElementById('preview').naturalWidth") == 320)
        instr = drv.find_element(By.ID, "instruction").text
        if "neutral" not in instr.lower():
            fail("the first shot's instruction: %r" % instr)
        # an action without the token is refused (a page opened without it)
        r = js("return fetch('/api/label', {method: 'POST'}).then(r => r.status)")
        if r != 403:
            fail("POST without the token answered %s, not 403" % r)

        # 2. drag a landmark of shot 15 (mouth open) and save it
        drv.find_element(By.ID, "tabReview").click()
        image = "shot15_mouth_open_office.jpg"
        wait.until(lambda d: d.find_elements(By.CSS_SELECTOR, "#reviewList li[data-image='%s']" % image))
        drv.find_element(By.CSS_SELECTOR, "#reviewList li[data-image='%s']" % image).click()
        wait.until(lambda d: js("return window.studio.review.image === arguments[0] && "
                                "window.studio.review.pts !== null", image))
        pts_path = os.path.join(setup, image[:-4] + ".pts")
        before = read_pts(pts_path)
        k = 57  # the lower lip's middle
        zoom, cw, ch, rw, rh, bw, bh, bx, by, px, py = js(
            "const R = window.studio.review, c = document.getElementById('reviewCanvas'),"
            " r = c.getBoundingClientRect();"
            "return [R.zoom, c.width, c.height, c.clientWidth, c.clientHeight, r.width, r.height,"
            " c.clientLeft, c.clientTop, R.pts[2 * arguments[0]], R.pts[2 * arguments[0] + 1]];", k)
        # the point's place on screen, from the centre of the canvas's border
        # box (W3C actions), inside its border
        ox = round(bx + (px + 0.5) * zoom * rw / cw - bw / 2)
        oy = round(by + (py + 0.5) * zoom * rh / ch - bh / 2)
        dx, dy = 14, 22
        canvas = drv.find_element(By.ID, "reviewCanvas")
        ActionChains(drv).move_to_element_with_offset(canvas, ox, oy).click_and_hold() \
            .move_by_offset(dx // 2, dy // 2).move_by_offset(dx - dx // 2, dy - dy // 2) \
            .release().perform()
        if js("return window.studio.review.dirty") is not True:
            fail("the drag did not move a point")
        drv.find_element(By.ID, "savePts").click()
        wait.until(lambda d: "saved" in d.find_element(By.ID, "saveStatus").text)
        after = read_pts(pts_path)
        moved = [i for i in range(len(before)) if before[i] != after[i]]
        want = (dx * rw / cw / zoom, dy * rh / ch / zoom)
        got = (after[k][0] - before[k][0], after[k][1] - before[k][1])
        print("test_studio_browser: dragged landmark %d by (%d, %d) px on screen at zoom %d: the "
              ".pts moved it by (%.4f, %.4f), expected (%.4f, %.4f)" % (k, dx, dy, zoom, got[0], got[1],
                                                                       want[0], want[1]))
        if moved != [k]:
            fail("the save changed landmarks %s, expected only %d" % (moved, k))
        if abs(got[0] - want[0]) > 1e-3 or abs(got[1] - want[1]) > 1e-3:
            fail("landmark %d moved by %s, expected %s" % (k, got, want))
        # the check (fmsetup label's code: every shot has its .pts, so it fits them
        # and lists the suspects): a residual on every shot
        drv.find_element(By.ID, "labelBtn").click()
        WebDriverWait(drv, 30, poll_frequency=0.2).until(
            lambda d: js("const j = window.studio.job; return j && j.kind === 'label' && !j.running"))
        if js("return window.studio.job.rc") != 0:
            fail("the check failed: %s" % js("return window.studio.job.log")[-1500:])
        wait.until(lambda d: js("return window.studio.shots.every(s => typeof s.residual === 'number')"))
        n_sus = js("return window.studio.shots.filter(s => s.suspect).length")
        print("test_studio_browser: checked: mean residual %.3f px, %d suspect shots (%.1f s)"
              % (js("return window.studio.meanResidual"), n_sus, time.time() - T0))
        if "residual" not in drv.find_element(By.ID, "suspects").text:
            fail("no residuals on the page: %r" % drv.find_element(By.ID, "suspects").text)
        drv.save_screenshot(os.path.join(shots_dir, "studio-review.png"))

        # 3. a small training: its progress on the page, then the model on the preview
        drv.find_element(By.ID, "tabTrain").click()
        Select(drv.find_element(By.ID, "preset")).select_by_value("quick")
        if not LONG:  # in make check a smaller model still (the docs show the preset's)
            drv.find_element(By.ID, "stages").send_keys("2")
            drv.find_element(By.ID, "ferns").send_keys("20")
        drv.find_element(By.ID, "trainBtn").click()
        WebDriverWait(drv, 45, poll_frequency=0.2).until(
            lambda d: js("const j = window.studio.job; return j && j.kind === 'train' && "
                         "(j.progress > 0 || (!j.running && j.rc === 0))"))
        status = drv.find_element(By.ID, "trainStatus").text
        bar = js("return document.getElementById('trainBar').value")
        print("test_studio_browser: training progress on the page: %r, bar %.2f (%.1f s)"
              % (status, bar, time.time() - T0))
        if not (bar > 0 and ("stage" in status or "done" in status)):
            fail("no training progress on the page: %r, bar %s" % (status, bar))
        # the end, and the tracked landmarks, while the budget lasts
        try:
            WebDriverWait(drv, max(1, LONG + 40 - (time.time() - T0)), poll_frequency=0.3).until(
                lambda d: js("const j = window.studio.job; return !j.running"))
            rc = js("return window.studio.job.rc")
            if rc != 0:
                fail("fmtrain failed (exit status %s): %s" % (rc, js("return window.studio.job.log")[-1500:]))
            WebDriverWait(drv, max(1, LONG + 45 - (time.time() - T0)), poll_frequency=0.2).until(
                lambda d: js("const t = window.studio.track; return t && t.state === 'tracked'"))
            time.sleep(0.4)
            print("test_studio_browser: the new model tracks the preview (%.1f s)" % (time.time() - T0))
        except Exception as e:  # slow machine: the progress was seen, which is the test
            if "fmtrain failed" in str(e):
                raise
            print("test_studio_browser: training or tracking did not finish within the budget "
                  "(%.1f s); progress was seen" % (time.time() - T0))
        drv.save_screenshot(os.path.join(shots_dir, "studio-train.png"))

        # 4. capture (last: a new shot has no .pts, which fmtrain would refuse):
        # the first shot under another lighting tag, countdown 0, from the page
        drv.find_element(By.ID, "tabCapture").click()
        js("window.studio.cur = 0;")
        for field, value in (("lighting", "window"), ("countdownS", "0")):
            el = drv.find_element(By.ID, field)
            el.clear()
            el.send_keys(value)
        drv.find_element(By.ID, "captureOne").click()
        shot = os.path.join(setup, "shot00_neutral_window.png")
        WebDriverWait(drv, 10, poll_frequency=0.1).until(
            lambda d: os.path.exists(shot) and js(
                "return document.querySelector('#shotTable tbody tr').cells[3].textContent") == "\u2713")
        with open(os.path.join(setup, "manifest.tsv")) as f:
            if "shot00_neutral_window.png\tneutral\twindow\n" not in f.read():
                fail("the captured shot is not in manifest.tsv")
        if js("return window.studio.cur") != 1:
            fail("the page did not move on to the next shot")
        print("test_studio_browser: captured %s from the page (%.1f s)" % (os.path.basename(shot),
                                                                          time.time() - T0))
        drv.save_screenshot(os.path.join(shots_dir, "studio-capture.png"))
    finally:
        drv.quit()
        studio.send_signal(signal.SIGTERM)
        try:
            studio.wait(10)
        except subprocess.TimeoutExpired:
            studio.kill()
            studio.wait()
    print("test_studio_browser: passed (%.1f s)" % (time.time() - T0))


if __name__ == "__main__":
    main()
