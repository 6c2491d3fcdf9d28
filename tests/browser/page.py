#!/usr/bin/python3
"""The `strata view` page in a real browser: Debian's headless Chromium, driven by Selenium.

Waits until the map, the robot and its footprint are drawn, sends a goal by clicking on the
map, waits for the reply and for the mission to carry it out, presses E-STOP and Release, and
saves a screenshot of the map. Prints one JSON object (the report); exits non-zero on failure.

Chromium is started so that it reaches for no outside host (no sync, no updates, no
translation, no metrics upload): it talks only to the viewer on loopback.
"""

import argparse
import glob
import json
import shutil
import sys
import tempfile

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.support.ui import WebDriverWait

QUIET = [
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-dev-shm-usage",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-features=Translate,OptimizationHints,MediaRouter",
    "--metrics-recording-only",
    "--window-size=1280,900",
]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--url", required=True)
    p.add_argument("--goal", required=True, help="x,y in the map frame, metres")
    p.add_argument("--screenshot", required=True)
    p.add_argument("--timeout", type=float, default=60.0)
    a = p.parse_args()
    gx, gy = (float(v) for v in a.goal.split(","))

    # A profile of its own, removed afterwards, and the singleton-socket folder Chromium makes
    # in /tmp whatever TMPDIR says: nothing is left behind.
    sockets_before = set(glob.glob("/tmp/org.chromium.Chromium.*"))
    profile = tempfile.mkdtemp(prefix="strata-view-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for flag in QUIET + [f"--user-data-dir={profile}"]:
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
    report = {}
    try:
        driver.get(a.url)
        wait = WebDriverWait(driver, a.timeout, poll_frequency=0.1)
        s = lambda expr: driver.execute_script("return window.__strata && (" + expr + ")")
        wait.until(lambda d: s("__strata.mapDrawn && __strata.robotDrawn"))
        report["robots"] = s("__strata.robots")

        # Click on the map where the goal is: the page turns the click into map coordinates.
        canvas = driver.find_element("id", "c")
        px, py = s(f"__strata.worldToPage({gx}, {gy})")
        rect = driver.execute_script("return arguments[0].getBoundingClientRect().toJSON()", canvas)
        # Offsets from the element's centre (Selenium 4's origin).
        dx = px - (rect["left"] + rect["width"] / 2)
        dy = py - (rect["top"] + rect["height"] / 2)
        n_before = s("__strata.nReplies")
        ActionChains(driver).move_to_element_with_offset(canvas, int(dx), int(dy)).click().perform()
        wait.until(lambda d: s(f"__strata.nReplies > {n_before}"))
        reply = s("__strata.lastReply")
        report["goal_reply"] = reply
        if reply.get("outcome") != "accepted":
            raise RuntimeError(f"goal refused: {reply}")
        goal_id = reply["goal_id"]
        wait.until(lambda d: s(f"__strata.pathDrawn && __strata.mission && __strata.mission.goal_id === {goal_id}"))
        wait.until(lambda d: s(f"__strata.mission.goal_id === {goal_id} && "
                               "['succeeded','aborted','cancelled'].includes(__strata.mission.state)"))
        report["goal_state"] = s("__strata.mission.state")
        canvas.screenshot(a.screenshot)

        driver.find_element("id", "estop").click()
        wait.until(lambda d: s("__strata.estop === true"))
        report["estop_after_engage"] = s("__strata.estop")
        driver.find_element("id", "release").click()
        wait.until(lambda d: s("__strata.estop === false"))
        report["estop_after_release"] = s("__strata.estop")
    except Exception as e:  # the report says how far it got
        report["error"] = repr(e)
        report["page_state"] = driver.execute_script(
            "return window.__strata && JSON.stringify({m: __strata.mapDrawn, r: __strata.robotDrawn,"
            " p: __strata.pathDrawn, robots: __strata.robots, reply: __strata.lastReply,"
            " mission: __strata.mission, estop: __strata.estop, connected: __strata.connected})")
        print(json.dumps(report))
        return 1
    finally:
        driver.quit()
        for folder in set(glob.glob("/tmp/org.chromium.Chromium.*")) - sockets_before:
            shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(profile, ignore_errors=True)
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
