"""What the browser tests share: Debian's Chromium under Playwright (sync API) against
pytest-django's live server, a log of every page's requests, console errors, uncaught
exceptions and Content-Security-Policy violations, and the steps a user takes (log in, open
the map, click a path).

Every page opened through ``new_page`` is checked when the test ends: no request to a host
other than the live server, no console error, no uncaught exception, no CSP violation.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from urllib.parse import urlsplit

import pytest
from playwright.sync_api import Error as PlaywrightError

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "artifacts"
VENDOR = ROOT / "frontend" / "static" / "vendor"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
PASSWORDS = {"engineer": "rock-solid-1", "admin": "rock-solid-2", "root": "rock-solid-3"}
TIMEOUT_MS = 10_000


@pytest.fixture(scope="session")
def browser():
    executable = shutil.which("chromium")
    if executable is None:
        pytest.fail("Debian's chromium is not installed: run scripts/setup.sh (make test does)")
    if not (VENDOR / "leaflet" / "leaflet.js").exists():
        pytest.fail(
            "frontend/static/vendor/ is missing: run `npm ci && npm run build` in frontend/"
        )
    from playwright.sync_api import sync_playwright

    # Playwright's sync API runs an event loop in this thread; the ORM calls of the tests
    # (fixtures, direct updates) are still synchronous.
    previous = os.environ.get("DJANGO_ALLOW_ASYNC_UNSAFE")
    os.environ["DJANGO_ALLOW_ASYNC_UNSAFE"] = "true"
    ARTIFACTS.mkdir(exist_ok=True)
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(
                executable_path=executable, headless=True, args=CHROMIUM_FLAGS
            )
            yield browser
            browser.close()
    finally:
        if previous is None:
            os.environ.pop("DJANGO_ALLOW_ASYNC_UNSAFE", None)
        else:
            os.environ["DJANGO_ALLOW_ASYNC_UNSAFE"] = previous


#: Runs in every page before its own scripts (Playwright injects it; the page's CSP does not
#: apply): keeps the CSP violations the page reports.
CSP_RECORDER = """
window.__cspViolations = [];
document.addEventListener("securitypolicyviolation", (event) => {
  window.__cspViolations.push({
    directive: event.effectiveDirective, blocked: event.blockedURI, sample: event.sample,
    source: event.sourceFile + ":" + event.lineNumber,
  });
});
"""


class PageLog:
    """What a page did: every request URL, console errors, uncaught exceptions and the CSP
    violations it reported. ``allowed_origins``: other origins a test expects (tiles)."""

    def __init__(self, page, origin: str, allowed_origins: tuple[str, ...] = ()):
        self.page = page
        self.origin = origin
        self.allowed = {urlsplit(o)[:2] for o in allowed_origins}
        self.requests: list[str] = []
        self.errors: list[str] = []
        self.csp: list[dict] = []
        page.add_init_script(CSP_RECORDER)
        self.failed: list[str] = []  # "status url" of every answer >= 400, to explain errors
        page.on("request", lambda request: self.requests.append(request.url))
        page.on(
            "response",
            lambda response: (
                self.failed.append(f"{response.status} {response.url}")
                if response.status >= 400
                else None
            ),
        )
        page.on("console", self._console)
        page.on("pageerror", lambda error: self.errors.append(f"uncaught: {error}"))

    def _console(self, message) -> None:
        if message.type != "error":
            return
        where = (message.location or {}).get("url", "")
        if urlsplit(where).path == "/favicon.ico":
            return  # the browser's own guess for pages without an icon (the admin's)
        self.errors.append(f"console.{message.type}: {message.text} ({where})")

    def foreign_requests(self) -> list[str]:
        expected = urlsplit(self.origin)
        foreign = []
        for url in self.requests:
            parts = urlsplit(url)
            if parts.scheme in ("data", "blob", "about"):
                continue
            if (parts.scheme, parts.netloc) in self.allowed:
                continue
            if (parts.scheme, parts.netloc) != (expected.scheme, expected.netloc):
                foreign.append(url)
        return foreign

    def csp_violations(self) -> list[dict]:
        """The violations reported by the page shown now (and those kept by earlier
        ``csp_violations`` calls on pages it showed before)."""
        try:
            self.csp.extend(self.page.evaluate("() => window.__cspViolations.splice(0)"))
        except Exception:  # the page is closed or navigating: what was kept stands
            pass
        return self.csp

    def check(self) -> None:
        assert self.requests, "the page made no request at all"
        assert self.foreign_requests() == [], f"requests to other hosts: {self.foreign_requests()}"
        assert self.errors == [], (
            f"console errors or uncaught exceptions: {self.errors} {self.failed}"
        )
        assert self.csp == [], f"Content-Security-Policy violations: {self.csp}"


@pytest.fixture
def new_page(browser, live_server):
    """``new_page(width, height)`` -> (page, log); every page is checked at the end."""
    opened = []

    def _open(width: int = 1366, height: int = 860, allowed_origins: tuple[str, ...] = ()):
        context = browser.new_context(viewport={"width": width, "height": height})
        context.set_default_timeout(TIMEOUT_MS)
        page = context.new_page()
        log = PageLog(page, live_server.url, allowed_origins)
        opened.append((context, log))
        return page, log

    yield _open
    for context, log in opened:
        log.csp_violations()
        _leave(log.page)
        context.close()
        log.check()


def _leave(page) -> None:
    """Send a page to about:blank before its context closes: a test that ended mid-navigation
    (a download, a report still rendering) could otherwise hang ``context.close()``. A page
    that does not leave within 10 s is closed anyway."""
    try:
        page.goto("about:blank", timeout=10_000)
    except PlaywrightError:
        pass


def screenshot(page, name: str) -> Path:
    path = ARTIFACTS / f"frontend-{name}.png"
    page.screenshot(path=str(path), full_page=False)
    return path


def log_in(page, live_server, username: str, next_path: str = "/") -> None:
    page.goto(f"{live_server.url}/accounts/login/?next={next_path}")
    page.get_by_label("Username").fill(username)
    page.get_by_label("Password").fill(PASSWORDS[username])
    page.get_by_role("button", name="Log in").click()
    page.wait_for_url(f"{live_server.url}{next_path}")


def open_map(page, live_server, site, username: str = "engineer") -> None:
    log_in(page, live_server, username, f"/sites/{site.pk}/")
    page.wait_for_selector("body[data-ready=true]")
    page.wait_for_selector("body[data-loading=false]")


def wait_for_config(page, key: str) -> None:
    """Wait until every section path is drawn for configuration ``key`` and loading ended.
    (A horizontal path has an empty bounding box: Playwright would call it invisible.)"""
    page.wait_for_function(
        """(key) => {
            const paths = [...document.querySelectorAll("path[data-section-id]")];
            return paths.length > 0 && paths.every((p) => p.dataset.config === key)
                && document.body.dataset.loading === "false";
        }""",
        arg=key,
    )


def click_path(page, selector: str) -> None:
    """Click the middle of an SVG path, as a user does."""
    x, y = page.locator(selector).evaluate(
        """(path) => {
            const point = path.getPointAtLength(path.getTotalLength() / 2);
            const matrix = path.getScreenCTM();
            return [point.x * matrix.a + matrix.e, point.y * matrix.d + matrix.f];
        }"""
    )
    page.mouse.click(x, y)


def api(page, path: str):
    """GET an API URL with the page's session (same origin, so it is on the request log)."""
    return page.evaluate(
        """async (path) => {
            const response = await fetch(path, {credentials: "same-origin"});
            if (!response.ok) throw new Error(path + ": " + response.status);
            return response.json();
        }""",
        path,
    )


def scale_colors(page, risks: list) -> list[str]:
    """The page's own riskColor() of each risk."""
    return page.evaluate(
        """async (risks) => {
            const scale = await import("/static/frontend/scale.js");
            return risks.map((r) => scale.riskColor(r));
        }""",
        risks,
    )


def ratio_colors(page, pairs: list) -> list[dict]:
    return page.evaluate(
        """async (pairs) => {
            const scale = await import("/static/frontend/scale.js");
            return pairs.map(([a, b]) => {
                const ratio = scale.riskRatio(a, b);
                return {ratio, color: scale.ratioColor(ratio)};
            });
        }""",
        pairs,
    )


def drawn_sections(page) -> dict[str, dict]:
    """{section id: {risk, stroke, ratio, config}} of the section paths on the map."""
    return page.evaluate(
        """() => Object.fromEntries([...document.querySelectorAll("path[data-section-id]")].map(
            (el) => [el.dataset.sectionId, {
                risk: el.dataset.risk, stroke: el.getAttribute("stroke"),
                ratio: el.dataset.ratio ?? null, config: el.dataset.config,
            }]))"""
    )


def assert_colours_match_api(page, qra: dict) -> dict[str, str]:
    drawn = drawn_sections(page)
    sections = {str(s["section_id"]): s for s in qra["sections"]}
    assert set(drawn) == set(sections)
    ids = sorted(sections)
    expected = dict(
        zip(ids, scale_colors(page, [sections[i]["total_risk"] for i in ids]), strict=True)
    )
    for sid in ids:
        assert float(drawn[sid]["risk"]) == pytest.approx(sections[sid]["total_risk"], rel=1e-12)
        assert drawn[sid]["stroke"] == expected[sid], sections[sid]["name"]
    return {sid: drawn[sid]["stroke"] for sid in ids}
