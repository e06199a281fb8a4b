"""Driving `incusreg annotate` in Debian's headless Chromium (selenium): start the server, open the
page, and click at exact frame points. Used by tests/test_annotate_browser.py and
tests/browser/screenshots.py.

A click lands on an integer CSS pixel; to click a frame point exactly, the view is first panned so
that the point falls on one (the same pan a user does, set through the page's view object)."""

from __future__ import annotations

import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (make setup installs requirements.txt)"
    if not CHROMIUM or not CHROMEDRIVER:
        return "chromium / chromedriver are not installed (run tests/browser/install.sh)"
    return None


class Server:
    """`incusreg annotate ARGS --no-open --port 0`, stopped with Ctrl-C (SIGINT)."""

    def __init__(self, binary: Path, *args):
        self.proc = subprocess.Popen(
            [str(binary), "annotate", *map(str, args), "--no-open", "--port", "0"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stdout.readline()
        m = re.search(r"http://127\.0\.0\.1:\d+/", line)
        if not m:
            self.proc.kill()
            raise RuntimeError(f"no address printed: {line!r} {self.proc.stderr.read()}")
        self.url = m.group(0)

    def stop(self) -> tuple[int, str]:
        self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=30)
        return self.proc.returncode, out


def browser(width: int = 1600, height: int = 1000):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    o = webdriver.ChromeOptions()
    o.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              f"--window-size={width},{height}", "--force-device-scale-factor=1", "--hide-scrollbars"):
        o.add_argument(a)
    o.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(CHROMEDRIVER), options=o)


def open_page(d, url: str, timeout: float = 30) -> None:
    d.get(url)
    wait(d, "return !!(window.annotator && window.annotator.ready)", timeout)


def wait(d, script: str, timeout: float = 30):
    end = time.time() + timeout
    while time.time() < end:
        v = d.execute_script(script)
        if v:
            return v
        time.sleep(0.1)
    raise TimeoutError(f"timed out waiting for: {script}")


def settle(d, timeout: float = 30) -> None:
    """Wait until no render or save is in flight."""
    time.sleep(0.15)
    wait(d, "return !window.annotator.saving", timeout)


def place(d, u: float, v: float, scale: float) -> tuple[int, int]:
    """Pan/zoom so frame point (u, v) lies exactly on a CSS pixel near the viewport's centre;
    returns that pixel in window coordinates."""
    return tuple(
        d.execute_script(
            """
            const [u, v, s] = arguments, view = window.annotator.view;
            const r = view.viewport.getBoundingClientRect();
            const X = Math.round(r.left + r.width / 2), Y = Math.round(r.top + r.height / 2);
            view.scale = s; view.x = X - r.left - u * s; view.y = Y - r.top - v * s; view.apply();
            return [X, Y];
            """,
            u,
            v,
            scale,
        )
    )


def click_frame(d, u: float, v: float, scale: float = 2.0, alt: bool = False) -> None:
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    x, y = place(d, u, v, scale)
    a = ActionBuilder(d)
    a.pointer_action.move_to_location(x, y)
    a.pointer_action.click()
    a.perform()


def key(d, *keys) -> None:
    from selenium.webdriver.common.action_chains import ActionChains

    ActionChains(d).send_keys(*keys).perform()


def console_errors(d) -> list[str]:
    return [e["message"] for e in d.get_log("browser") if e["level"] == "SEVERE"]


def drag(d, points, button: int = 0, modifier: str | None = None, pause: float = 0.05) -> None:
    """Press `button` (0 left, 2 right) at window pixel points[0], move straight to each next point
    in one step (one pointermove each, so the page sees exactly these points), release at the
    last; with `modifier` (a selenium Keys value) held throughout."""
    from selenium.webdriver.common.actions.action_builder import ActionBuilder

    a = ActionBuilder(d, duration=0)
    p, k = a.pointer_action, a.key_action

    def tick(pointer_step):
        pointer_step()
        k.pause(0)

    if modifier:
        k.key_down(modifier)
        p.pause(0)
    tick(lambda: p.move_to_location(*points[0]))
    tick(lambda: p.pointer_down(button=button))
    for x, y in points[1:]:
        tick(lambda: p.pause(pause))
        tick(lambda x=x, y=y: p.move_to_location(x, y))
    tick(lambda: p.pause(pause))
    tick(lambda: p.pointer_up(button=button))
    if modifier:
        k.key_up(modifier)
        p.pause(0)
    a.perform()


def click_at(d, x: int, y: int, modifier: str | None = None) -> None:
    """A click at window pixel (x, y), with `modifier` held."""
    drag(d, [(x, y)], modifier=modifier, pause=0)


def chord(d, modifiers, key_: str) -> None:
    """`key_` pressed with `modifiers` (selenium Keys values) held: Ctrl+Z and the like."""
    from selenium.webdriver.common.action_chains import ActionChains

    a = ActionChains(d)
    for m in modifiers:
        a.key_down(m)
    a.send_keys(key_)
    for m in reversed(modifiers):
        a.key_up(m)
    a.perform()
