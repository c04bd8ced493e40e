"""Another site's page, open in the same browser while the gateway runs, can neither drive the
arm nor show the dashboard: its WebSocket to the gateway's /api is refused before the upgrade
(the Origin is not the gateway's page's: HTTP 403), so that no Hello is answered and no job is
made; and a frame of the dashboard in it stays empty (X-Frame-Options: DENY, CSP
frame-ancestors 'none'). The other site: conftest's other_origin, a local server at another
port. That the dashboard itself runs under the policy: open_dashboard, in every test."""

import io

from PIL import Image
from selenium.webdriver.common.by import By

from conftest import screenshot_dir
from test_dashboard import open_dashboard, wait_js

STATUS_BAR = (0x20, 0x26, 0x2E)  # web/style.css .status: the band atop the dashboard

# A page of another site that speaks the API as the dashboard does (the same coders, served by
# its own site): on the socket's opening it says Hello and submits a joint move, as an admin
# may on a gateway without tokens, and records all that comes back.
ATTACK_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><title>another site</title>
<script type="module" src="attack.js"></script></head>
<body><p>another site</p></body></html>
"""
ATTACK_JS = """
import {braccio} from './vendor/api.js';

const {ClientMessage, ServerMessage} = braccio.v1;
const result = window.attack = {opened: false, sent: [], received: [], closed: null};
const send = (socket, message) => {
  socket.send(ClientMessage.encode(ClientMessage.fromObject(message)).finish());
  result.sent.push(Object.keys(message).find((k) => k !== 'request_id'));
};
const socket = new WebSocket(new URLSearchParams(location.search).get('api'));
socket.binaryType = 'arraybuffer';
socket.onopen = () => {
  result.opened = true;
  send(socket, {request_id: 1, hello: {client_name: 'another site', protocol_version: 1}});
  send(socket, {
    request_id: 2,
    submit_job: {spec: {joint_move: {servo_deg: [45, 130, 60, 120, 90, 73]}, label: 'another site'}},
  });
};
socket.onmessage = (event) => result.received.push(
    ServerMessage.toObject(ServerMessage.decode(new Uint8Array(event.data)), {oneofs: true}).body);
socket.onclose = (event) => {
  result.closed = {code: event.code, reason: event.reason};
};
"""

# A page of another site framing the dashboard (its address in ?src=).
FRAME_HTML = """<!doctype html>
<html><head><meta charset="utf-8"><title>another site</title>
<script type="module" src="frame.js"></script></head>
<body><p>another site, framing the dashboard:</p>
<iframe id="dashboard" width="1000" height="700"></iframe></body></html>
"""
FRAME_JS = """
const frame = document.getElementById('dashboard');
window.framed = {loaded: false};
frame.onload = () => {
  window.framed.loaded = true;
};
frame.src = new URLSearchParams(location.search).get('src');
"""

# In a page of the gateway's own origin: its own session (Hello, then ListJobs of every job,
# finished ones too), answering with the ListJobs reply's body, or why there is none.
LIST_JOBS = """
const done = arguments[arguments.length - 1];
import('./vendor/api.js').then(({braccio}) => {
  const {ClientMessage, ServerMessage} = braccio.v1;
  const socket = new WebSocket(`ws://${location.host}/api`);
  socket.binaryType = 'arraybuffer';
  const send = (message) => socket.send(ClientMessage.encode(ClientMessage.fromObject(message)).finish());
  socket.onopen = () => {
    send({request_id: 1, hello: {client_name: 'the test', protocol_version: 1}});
    send({request_id: 2, list_jobs: {include_finished: true, max_jobs: 1000}});
  };
  socket.onmessage = (event) => {
    const message = ServerMessage.toObject(ServerMessage.decode(new Uint8Array(event.data)),
                                           {enums: String, longs: Number, arrays: true, oneofs: true});
    if (message.request_id === 1 && message.body !== 'welcome') done({refused: message});
    if (message.request_id === 2) {
      done(message.body === 'job_list' ? {jobs: message.job_list.jobs} : {refused: message});
      socket.close();
    }
  };
  socket.onclose = (event) => done({closed: event.code});
}).catch((e) => done({error: String(e)}));
"""


def gateway_api(gateway):
    return "ws://" + gateway.url.removeprefix("http://").rstrip("/") + "/api"


def test_another_sites_page_cannot_open_the_api_nor_make_a_job(start_gateway, other_origin, browser):
    gateway = start_gateway("twin-max")
    other_origin.pages.update({"/attack.html": ATTACK_HTML, "/attack.js": ATTACK_JS})
    api = gateway_api(gateway)
    browser.get(f"{other_origin.url}attack.html?api={api}")
    attack = wait_js(
        browser,
        "window.attack && (window.attack.closed || window.attack.received.length) && window.attack",
        "the other site's socket to close or be answered",
    )
    console = [e["message"] for e in browser.get_log("browser")]
    # The upgrade was refused: the socket never opened, so that nothing was sent on it, and it
    # closed (1006: no close frame) without a message.
    assert not attack["opened"] and attack["sent"] == [] and attack["received"] == [], attack
    assert attack["closed"] and attack["closed"]["code"] == 1006, attack
    # By an HTTP 403, the browser says.
    assert any(api in m and "403" in m for m in console), console
    # No job: as the gateway's own page sees it, by its own session (which the gateway lets in:
    # same code, its own origin) asking for every job there is.
    open_dashboard(browser, gateway.url)
    jobs = browser.execute_async_script(LIST_JOBS)
    assert jobs == {"jobs": []}, jobs


def test_another_sites_page_cannot_frame_the_dashboard(start_gateway, other_origin, browser):
    gateway = start_gateway("twin-max")
    other_origin.pages.update({"/frame.html": FRAME_HTML, "/frame.js": FRAME_JS})
    browser.get(f"{other_origin.url}frame.html?src={gateway.url}")
    # The frame's load event comes once its document is in: the dashboard's (its markup, the
    # #view among it, there by then) or the browser's page saying it refused it.
    wait_js(browser, "window.framed?.loaded", "the frame to load")
    frame = browser.find_element(By.ID, "dashboard")
    rect = browser.execute_script(
        "const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.right, r.bottom];", frame
    )
    png = browser.get_screenshot_as_png()
    (screenshot_dir() / "framed-by-another-site.png").write_bytes(png)
    image = Image.open(io.BytesIO(png)).convert("RGB")
    console = [e["message"] for e in browser.get_log("browser")]
    browser.switch_to.frame(frame)
    try:
        inside = browser.execute_script(
            "return {href: location.href, view: !!document.getElementById('view'),"
            " dashboard: !!window.dashboard, title: document.title};"
        )
    finally:
        browser.switch_to.default_content()
    # Not the dashboard in the frame: the browser's own page instead of the gateway's.
    assert not inside["view"] and not inside["dashboard"], inside
    assert not inside["href"].startswith(gateway.url), inside
    # Nor drawn there: none of the dashboard's dark status bar in the frame's top 40 pixels
    # (where the dashboard would show it across the frame's width).
    left, top, right, _ = (int(round(v)) for v in rect)
    band = [image.getpixel((x, y)) for x in range(left + 2, right - 2) for y in range(top + 2, top + 40)]
    dark = sum(1 for rgb in band if max(abs(c - t) for c, t in zip(rgb, STATUS_BAR)) <= 8)
    assert dark < len(band) // 100, f"{dark} of {len(band)} pixels atop the frame of the dashboard's status bar"
    # For the reason the headers give.
    assert any(gateway.url in m and ("frame-ancestors" in m or "X-Frame-Options" in m) for m in console), console
