"""Load the quick book (tests/_book.py: the notebooks that tests/test_notebooks.py executed in quick mode,
built with execution off) in headless Chromium: every chapter in the table of contents opens, no image is
broken, equations are typeset by the locally served MathJax, and no request leaves localhost. Screenshots of
the index and of one chapter go to ``book/_build/screenshots/``. conftest.py runs these tests after the
notebook tests.
"""

import functools
import http.server
import json
import shutil
import threading
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHOTS = ROOT / "book" / "_build" / "screenshots"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
                  "--enable-unsafe-swiftshader",
                  "--window-size=1280,900"]

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def _have_chromium() -> bool:
    return shutil.which("chromium") is not None and shutil.which("chromedriver") is not None


@pytest.fixture(scope="module")
def server(student_book):
    handler = functools.partial(_QuietHandler, directory=str(student_book))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    t = threading.Thread(target=httpd.serve_forever, daemon=True)
    t.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    if not _have_chromium():
        pytest.fail("chromium + chromedriver are not installed (make test installs them with apt-get)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium")
    for f in CHROMIUM_FLAGS:
        opts.add_argument(f)
    opts.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    opts.set_capability("goog:loggingPrefs", {"performance": "ALL", "browser": "ALL"})
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    d.set_page_load_timeout(60)
    yield d
    d.quit()


def _requests(driver) -> list[str]:
    urls = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    return urls


def _wait(pred, timeout=20.0, step=0.25):
    t0 = time.time()
    while time.time() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return pred()


def test_book_in_browser(driver, server):
    SHOTS.mkdir(parents=True, exist_ok=True)
    driver.get(server + "/index.html")
    assert "selfevo-lite" in driver.title
    driver.save_screenshot(str(SHOTS / "index.png"))
    toc = driver.execute_script(
        "return Array.from(document.querySelectorAll('.toctree-wrapper a.reference.internal'))"
        ".map(a => a.href)")
    assert any(Path(urlparse(u).path).stem == "reproduce" for u in toc), f"no reproduction page in {toc}"
    chapters = sorted({u.split("#")[0] for u in toc if "/chapters/" in urlparse(u).path})
    expected = sorted(p.stem for p in (ROOT / "chapters").glob("[0-9][0-9]_*.ipynb"))
    assert [Path(urlparse(u).path).stem for u in chapters] == expected, (
        f"table of contents lists {chapters}, chapters/ has {expected}")
    problems, all_requests, replay_pages = [], list(_requests(driver)), {}
    for i, url in enumerate(chapters):
        driver.get(url)
        name = Path(urlparse(url).path).stem
        h1 = _wait(lambda: driver.execute_script(
            "const h=document.querySelector('article h1'); return h ? h.textContent : ''"), timeout=30)
        if not h1.strip():
            problems.append(f"{name}: no title (page did not open?)")
        _wait(lambda: driver.execute_script(
            "return Array.from(document.images).every(im => im.complete)"), timeout=20)
        broken = driver.execute_script(
            "return Array.from(document.images).filter(im => !(im.complete && im.naturalWidth > 0))"
            ".map(im => im.src)")
        n_img = driver.execute_script("return document.querySelectorAll('article img').length")
        if n_img == 0:
            problems.append(f"{name}: no figure on the page (did the notebook's plots reach the book?)")
        if broken:
            problems.append(f"{name}: broken images {broken}")
        n_math = driver.execute_script("return document.querySelectorAll('.math').length")
        if n_math:
            typeset = _wait(lambda: driver.execute_script(
                "return document.querySelectorAll('mjx-container').length"), timeout=30)
            if not typeset:
                problems.append(f"{name}: {n_math} math elements but no MathJax output (mjx-container)")
        n_frames = driver.execute_script("return document.querySelectorAll('iframe.selfevo-replay3d').length")
        replay_pages[name] = n_frames
        for k in range(n_frames):
            frame = driver.find_elements("css selector", "iframe.selfevo-replay3d")[k]
            driver.execute_script("arguments[0].scrollIntoView()", frame)
            driver.switch_to.frame(frame)
            webgl = _wait(lambda: driver.execute_script(
                "const c = document.querySelector('canvas');"
                "return !!(c && (c.getContext('webgl2') || c.getContext('webgl')))"), timeout=30)
            driver.switch_to.default_content()
            if not webgl:
                problems.append(f"{name}: 3D replay iframe #{k} has no WebGL canvas")
        if i == 1 or len(chapters) == 1:
            driver.save_screenshot(str(SHOTS / f"{name}.png"))
        all_requests += _requests(driver)
    outside = sorted({u for u in all_requests
                      if urlparse(u).scheme in ("http", "https", "ws", "wss")
                      and urlparse(u).hostname not in ("127.0.0.1", "localhost")})
    assert not outside, f"requests left localhost: {outside}"
    for name, n in replay_pages.items():
        if name.startswith("07_") and n == 0:
            problems.append(f"{name}: the meshcat 3D replay (iframe.selfevo-replay3d) is not embedded")
    assert not problems, "\n".join(problems)
    assert (SHOTS / "index.png").stat().st_size > 10_000


@pytest.fixture(scope="module")
def instructor_server(instructor_book):
    """The instructor edition (``make book-instructor``) of the same executed chapters, served locally."""
    handler = functools.partial(_QuietHandler, directory=str(instructor_book))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}"
    httpd.shutdown()


def test_instructor_edition_in_browser(driver, instructor_server):
    """The guide is listed and renders its exercise table; a chapter's solutions are collapsed drop-downs
    that open on a click; nothing is fetched from outside."""
    driver.get(instructor_server + "/index.html")
    toc = driver.execute_script(
        "return Array.from(document.querySelectorAll('.toctree-wrapper a.reference.internal')).map(a => a.href)")
    guide = [u for u in toc if Path(urlparse(u).path).stem == "instructor"]
    assert guide, f"no instructor guide in {toc}"
    driver.get(guide[0])
    rows = _wait(lambda: driver.execute_script("return document.querySelectorAll('article table tbody tr').length"))
    assert rows >= 10, f"the guide's exercise table has {rows} rows"
    driver.get(instructor_server + "/chapters/01_driving_mdp.html")
    n = _wait(lambda: driver.execute_script("return document.querySelectorAll('.solution.dropdown').length"))
    assert n >= 1, "chapter 1 shows no solution drop-down"
    shown = ("const s = document.querySelector('.solution.dropdown');"
             "const b = Array.from(s.children).filter(c => !c.classList.contains('admonition-title')"
             " && !c.classList.contains('toggle-button'))[0];"
             "return !!(b && getComputedStyle(b).visibility === 'visible' && b.getBoundingClientRect().height > 0);")
    assert _wait(lambda: not driver.execute_script(shown)), "the first solution is open before a click"
    driver.execute_script("arguments[0].scrollIntoView()", driver.find_element("css selector", ".solution.dropdown"))
    driver.execute_script("const s = document.querySelector('.solution.dropdown');"
                          "(s.querySelector('button.toggle-button') || s.querySelector('.admonition-title')).click();")
    assert _wait(lambda: driver.execute_script(shown)), "the first solution does not open on a click"
    driver.save_screenshot(str(SHOTS / "instructor_01.png"))
    outside = sorted({u for u in _requests(driver) if urlparse(u).scheme in ("http", "https", "ws", "wss")
                      and urlparse(u).hostname not in ("127.0.0.1", "localhost")})
    assert not outside, f"requests left localhost: {outside}"
