#!/usr/bin/env python3
"""The dashboard in headless Chromium; `scripts/browser-test` starts the server and says what
is checked. Usage: browser.py BASE_URL TOKEN REAL_DATA_DIR SCREENSHOT_DIR. Exits 1 on a failure."""

import base64
import json
import os
import struct
import sys
import time
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By
from selenium.common.exceptions import NoSuchElementException, StaleElementReferenceException
from selenium.webdriver.common.keys import Keys
from selenium.webdriver.support import expected_conditions as EC
from selenium.webdriver.support.ui import WebDriverWait

BASE, TOKEN, REAL, SHOTS = sys.argv[1:5]
# Two classes, few short runs: trains in seconds; noise bands so the gate scores each.
TINY = {
    "seed": 9, "classes": [{"name": "healthy", "crack_depth_mm": 0.0}, {"name": "crack_3.1mm", "crack_depth_mm": 3.1}],
    "runs_per_class": 6, "held_out_fraction": 0.34, "record_s": 0.1, "transient_s": 0.05,
    "variation": {"snr_db": [20.0, 10.0], "initial_perturbation": 0.02},
    "svm": {"folds": 2, "c_grid": [10.0], "gamma_scale_grid": [1.0], "windows_per_run": 2},
    "selection": {"enabled": False}, "depth": {"enabled": False, "extra_runs": 0}, "report_pairs": [],
}
os.makedirs(SHOTS, exist_ok=True)
failures = []


def check(ok, message):
    print(("ok   " if ok else "FAIL ") + message)
    if not ok:
        failures.append(message)


options = webdriver.ChromeOptions()
options.binary_location = "/usr/bin/chromium"
options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
for arg in ["--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1280,2200"]:
    options.add_argument(arg)
driver = webdriver.Chrome(service=Service("/usr/bin/chromedriver"), options=options)
wait = WebDriverWait(driver, 60)
by_id = lambda i: driver.find_element(By.ID, i)


def job_state():
    """The job line's state and text (it is redrawn every second: read it again if it went stale)."""
    for _ in range(20):
        try:
            e = by_id("job-state")
            return e.get_attribute("data-state"), e.text
        except (StaleElementReferenceException, NoSuchElementException):
            time.sleep(0.05)
    return None, ""


def set_value(element_id, value):
    e = by_id(element_id)
    e.clear()
    e.send_keys(str(value))


def verdict_after(action):
    """Runs `action` and returns the verdict text once it changes."""
    old = by_id("verdict").text
    action()
    wait.until(lambda d: (by_id("verdict").text != old and by_id("verdict").text) or not by_id("problem").is_displayed() is False)
    return by_id("verdict").text


try:
    driver.get(BASE + "/")
    wait.until(lambda d: by_id("status").text.startswith("ready"))
    check(True, "the page loads and says " + by_id("status").text)
    console = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
    check(not console, f"no console errors (CSP violations included) on load {console}")

    # A simulated cracked record, submitted from the keyboard (Enter in a field).
    set_value("sim-depth", 3.1)
    set_value("sim-snr", 20)
    set_value("sim-seed", 4)
    by_id("sim-seed").send_keys(Keys.ENTER)
    wait.until(lambda d: "Cracked" in by_id("verdict").text or "Healthy" in by_id("verdict").text or by_id("problem").is_displayed())
    text = by_id("verdict").text
    check("Cracked" in text and "crack_3.1mm" in text, "simulated 3.1 mm record: verdict shown: " + text.splitlines()[0])
    charts = [len(by_id(c).find_elements(By.TAG_NAME, "path")) for c in ("chart-windows", "chart-spectrum", "chart-tsa")]
    check(all(n > 0 for n in charts), f"windows, spectrum and synchronous-average charts drawn ({charts} paths)")
    check("mesh" in by_id("spectrum-caption").text, "spectrum marks the mesh orders: " + by_id("spectrum-caption").text)
    driver.save_screenshot(os.path.join(SHOTS, "dashboard-diagnose.png"))

    # A bad input the form lets through: the server's problem+json message, in words.
    set_value("sim-speed", 500)
    by_id("sim-go").click()
    wait.until(lambda d: by_id("problem").is_displayed())
    check("422" in by_id("problem").text, "a 500 Hz shaft speed shows the 422 problem: " + by_id("problem").text[:140])
    set_value("sim-speed", 30)

    # Measured recordings (SpectraQuest) through the file input, with the model that knows them.
    for name, expected in [("h30hz90.csv", "Healthy"), ("b30hz90.csv", "Cracked")]:
        set_value("file-model", "spectraquest")
        by_id("file").send_keys(os.path.abspath(os.path.join(REAL, name)))
        old = by_id("verdict").text
        by_id("file-go").click()
        wait.until(lambda d: by_id("verdict").text != old or by_id("problem").is_displayed())
        shown = by_id("verdict").text
        check(expected in shown and not by_id("problem").is_displayed() and "depth" not in shown.splitlines()[0],
              f"{name} (held-out load 90; a broken tooth has no depth): {shown.splitlines()[0] if shown else by_id('problem').text}")

    # A JSON record whose samples are base64 of little-endian doubles: diagnosed and plotted.
    sim = BASE + "/simulate?seed=6&snr_db=20&duration_s=1&speed_hz=30&crack_depth_mm=3.1"
    record = json.load(urllib.request.urlopen(sim))
    for channel in record["channels"]:
        x = channel["samples"]
        channel["samples"] = base64.b64encode(struct.pack(f"<{len(x)}d", *x)).decode()
    path = os.path.join(SHOTS, "record-base64.json")
    with open(path, "w") as f:
        json.dump(record, f)
    driver.get_log("browser")  # drops the earlier entries (the deliberate 422 above)
    set_value("file-model", "default")
    by_id("file").send_keys(os.path.abspath(path))
    old = by_id("verdict").text
    by_id("file-go").click()
    wait.until(lambda d: by_id("verdict").text != old or by_id("problem").is_displayed())
    shown = by_id("verdict").text
    charts = [len(by_id(c).find_elements(By.TAG_NAME, "path")) for c in ("chart-spectrum", "chart-tsa")]
    severe = [e for e in driver.get_log("browser") if e.get("level") == "SEVERE"]
    check("Cracked" in shown and all(n > 0 for n in charts) and not severe,
          f"a record with base64 samples: {shown.splitlines()[0] if shown else by_id('problem').text}, charts {charts}, console {severe}")

    # Admin: token typed in, a retrain started and cancelled.
    set_value("token", TOKEN)
    by_id("token-go").click()
    wait.until(lambda d: "Recent jobs" in by_id("jobs").text or by_id("problem").is_displayed())
    listed = by_id("model-versions").text
    check("Every model" in listed and "spectraquest" in listed and ("Versions of default" in listed or "registry" in listed),
          "with the token every model name and the versions are listed")
    set_value("retrain-body", '{"runs_per_class": 200, "record_s": 1.0}')
    by_id("retrain-go").click()
    wait.until(lambda d: job_state()[0] == "running")
    check(True, "retrain started: " + job_state()[1][:80])
    time.sleep(1.0)
    by_id("job-cancel").click()
    wait.until(lambda d: job_state()[0] not in ("running", None))
    state, text = job_state()
    check(state == "cancelled", "cancelled from the page: " + text[:100])
    driver.execute_script("document.getElementById('admin').scrollIntoView()")
    driver.save_screenshot(os.path.join(SHOTS, "dashboard-admin.png"))

    # A small model trained to the end: its accuracy against SNR from the job's gate.
    set_value("retrain-model", "tiny")
    set_value("retrain-body", json.dumps(TINY))
    by_id("retrain-go").click()
    wait.until(lambda d: job_state()[0] not in ("running", None))
    state, text = job_state()
    check(state == "succeeded", "a tiny retrain for `tiny` ran to the end: " + text[:120])
    set_value("model-name", "tiny")
    by_id("model-name").send_keys(Keys.ENTER)
    wait.until(lambda d: len(d.find_elements(By.ID, "chart-gate-snr")) > 0 or "no gate scores" in by_id("model-versions").text)
    paths = driver.find_elements(By.CSS_SELECTOR, "#chart-gate-snr path")
    check(len(paths) >= 1 and "20 dB" in by_id("model-versions").text, f"accuracy against SNR drawn for the trained model ({len(paths)} series)")
    driver.execute_script("document.getElementById('models').scrollIntoView()")
    driver.save_screenshot(os.path.join(SHOTS, "dashboard-models.png"))
    check(TOKEN not in driver.current_url, "the token is not in the URL")
    stored = driver.execute_script("return JSON.stringify(localStorage) + JSON.stringify(sessionStorage) + document.cookie")
    check(TOKEN not in stored, "the token is in no storage or cookie")

    # A phone's width: nothing wider than the screen.
    driver.set_window_size(390, 844)
    driver.get(BASE + "/")
    wait.until(lambda d: by_id("status").text.startswith("ready"))
    width = driver.execute_script("return [document.documentElement.scrollWidth, window.innerWidth]")
    if width[0] > width[1] + 1:
        wide = driver.execute_script("""return [...document.querySelectorAll('body *')]
            .filter(e => e.getBoundingClientRect().right > window.innerWidth + 1)
            .slice(0, 5).map(e => e.tagName + '#' + e.id + '.' + e.className)""")
        print("wider than the window:", wide)
    check(width[0] <= width[1] + 1, f"fits a phone's width (content {width[0]} px, window {width[1]} px)")
    driver.save_screenshot(os.path.join(SHOTS, "dashboard-phone.png"))
except Exception as e:  # a timeout or a missing element is a failure with what the page showed
    failures.append(repr(e))
    print("FAIL", repr(e), "| problem box:", by_id("problem").text if by_id("problem") else "")
finally:
    driver.quit()

print(f"RESULT browser checks failed={len(failures)}")
sys.exit(1 if failures else 0)
