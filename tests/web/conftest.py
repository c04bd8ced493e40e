"""The dashboard's browser tests: a real braccio-gateway on the twin with its web port, and
Debian's headless Chromium driven by chromedriver (python3-selenium).

The gateway serves the page under SECURITY_HEADERS (a Content-Security-Policy among them);
open_dashboard (test_dashboard.py) checks that the page carries them and runs under them with
no violation. other_origin: a second local web server, another site's page in the browser.

Environment (set by CTest, tests/web/CMakeLists.txt):
  BRACCIO_GATEWAY          the braccio-gateway executable
  BRACCIO_SCREENSHOT_DIR   where screenshots go (a CI artifact), default ./screenshots
"""

import hashlib
import http.server
import importlib.util
import os
import threading
import urllib.parse
from pathlib import Path

import pytest
import yaml
from selenium import webdriver
from selenium.webdriver.chrome.service import Service

REPO = Path(__file__).resolve().parents[2]
ASSETS = REPO / "assets"
WEB_ROOT = REPO / "web"
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
WINDOW = (1400, 1000)

# What the gateway's web port sends on every HTTP response (gateway/server, web_session): the
# page may load only what its own origin serves (no inline script or style, no eval), may not
# be framed, and leaks no referrer.
CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; "
    "object-src 'none'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
)
SECURITY_HEADERS = {
    "content-security-policy": CSP,
    "x-frame-options": "DENY",
    "x-content-type-options": "nosniff",
    "referrer-policy": "no-referrer",
    "cross-origin-opener-policy": "same-origin",
    "cross-origin-resource-policy": "same-origin",
}


def csp_directives(policy):
    """A policy as {directive: [sources]}: equal policies compare equal whatever the order of
    their directives and the spaces between them."""
    directives = {}
    for directive in policy.split(";"):
        if directive.strip():
            name, *sources = directive.split()
            directives[name.lower()] = sources
    return directives


def screenshot_dir():
    d = Path(os.environ.get("BRACCIO_SCREENSHOT_DIR", "screenshots"))
    d.mkdir(parents=True, exist_ok=True)
    return d


def check_vendor():
    """web/vendor/api.js and api.json: the API's static coders and its JSON descriptor (the
    options), made by scripts/web-deps from api.proto."""
    proto = REPO / "proto" / "braccio" / "v1" / "api.proto"
    for made in (WEB_ROOT / "vendor" / "api.js", WEB_ROOT / "vendor" / "api.json"):
        if not made.exists():
            pytest.fail(f"{made} is missing: run scripts/web-deps (scripts/install-deps runs it)")
        if made.stat().st_mtime < proto.stat().st_mtime:
            pytest.fail(f"{made} is older than {proto}: run scripts/web-deps to remake it")


def gateway_config(tmp_path, base, tokens=None):
    """assets/config/<base>.yaml with its paths made absolute and the web port on, at port 0;
    tokens ({name: (role, secret)}) in place of its auth."""
    source = ASSETS / "config" / f"{base}.yaml"
    config = yaml.safe_load(source.read_text())
    if tokens:
        config["auth"] = {
            "tokens": [
                {"name": name, "role": role, "sha256": hashlib.sha256(secret.encode()).hexdigest()}
                for name, (role, secret) in tokens.items()
            ]
        }
    config["arm"]["urdf"] = str((source.parent / config["arm"]["urdf"]).resolve())
    twin = config["backend"]["twin"]
    twin["scene"] = str((source.parent / twin["scene"]).resolve())
    config["web"] = {"enabled": True, "address": "127.0.0.1", "port": 0, "root": str(WEB_ROOT)}
    config["log"] = {"level": "warn"}
    path = tmp_path / f"{base}-web.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def load_gateway_launcher():
    """The Python package's GatewayProcess (clients/python/src/braccio/gateway.py), loaded from
    its file: the tests' one launcher, with no install of the package (and its generated
    messages) into Debian's python3."""
    path = REPO / "clients" / "python" / "src" / "braccio" / "gateway.py"
    spec = importlib.util.spec_from_file_location("braccio_gateway_launcher", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


GATEWAY_LAUNCHER = load_gateway_launcher()


class Gateway(GATEWAY_LAUNCHER.GatewayProcess):
    """A gateway on `config` with its web port (its address: .url), at the config's own pacing
    (twin: the wall clock), logging to log_path."""

    def __init__(self, config, log_path):
        exe = os.environ.get("BRACCIO_GATEWAY")
        if not exe or not Path(exe).is_file():
            pytest.fail("BRACCIO_GATEWAY must name the braccio-gateway executable")
        super().__init__(executable=exe, config=config, pacing=None, log=log_path, web=True)
        self.url = f"http://{self.web_host}:{self.web_port}/"


@pytest.fixture
def start_gateway(tmp_path):
    """start_gateway("twin-max" | "twin", tokens=None) -> a running gateway with .url, stopped
    after the test (tokens: see gateway_config)."""
    check_vendor()
    started = []

    def start(base, tokens=None):
        g = Gateway(gateway_config(tmp_path, base, tokens), tmp_path / f"gateway-{len(started)}.log")
        started.append(g)
        return g

    yield start
    for g in started:
        g.stop()


class OtherOrigin:
    """Another site: a plain HTTP server on 127.0.0.1 at a port of its own (so another origin than
    the gateway's web port), with no security headers. It serves .pages ({"/path": text}, .html
    as HTML, the rest as JavaScript) and web/vendor/'s scripts, as a page copying the
    dashboard's would. Its address: .url."""

    def __init__(self):
        self.pages = {}
        pages = self.pages
        vendor = (WEB_ROOT / "vendor").resolve()

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self):
                path = urllib.parse.urlsplit(self.path).path
                if path in pages:
                    body = pages[path].encode()
                elif path.startswith("/vendor/") and path.endswith(".js"):
                    file = (WEB_ROOT / path.lstrip("/")).resolve()
                    if not file.is_relative_to(vendor) or not file.is_file():
                        return self.send_error(404)
                    body = file.read_bytes()
                else:
                    return self.send_error(404)
                html = path.endswith(".html")
                self.send_response(200)
                self.send_header("Content-Type", f"text/{'html' if html else 'javascript'}; charset=utf-8")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, *args):
                pass

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def stop(self):
        self.server.shutdown()
        self.server.server_close()
        self.thread.join()


@pytest.fixture
def other_origin():
    """OtherOrigin, stopped after the test."""
    site = OtherOrigin()
    yield site
    site.stop()


@pytest.fixture(scope="session")
def browser():
    """One headless Chromium for the test (as root in CI: --no-sandbox; no display needed)."""
    for exe in (CHROMIUM, CHROMEDRIVER):
        if not Path(exe).is_file():
            pytest.fail(f"{exe} is missing: scripts/install-deps installs chromium chromium-driver")
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in (
        "--headless=new",
        "--no-sandbox",
        # WebGL without a GPU: Chromium's software renderer, which it no longer picks by itself.
        "--enable-unsafe-swiftshader",
        "--use-angle=swiftshader",
        f"--window-size={WINDOW[0]},{WINDOW[1]}",
        "--force-device-scale-factor=1",
        "--disable-background-timer-throttling",
        "--disable-renderer-backgrounding",
        "--disable-backgrounding-occluded-windows",
    ):
        options.add_argument(arg)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_script_timeout(30)
    yield driver
    driver.quit()
