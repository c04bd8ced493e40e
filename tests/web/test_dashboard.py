"""The dashboard in a real browser against a real gateway on the twin: it draws the arm where
the telemetry puts it, a pick and place clicked on the table succeeds and the ball is drawn at
its place point, the E-STOP button stops a running job, a second page sees the first
page's job live, and each role finds greyed, with the reason, what its role may not do by each
request's needs_role in api.proto. Each page is checked to run under the gateway's Content-Security-Policy with no
violation (open_dashboard). Screenshots go to BRACCIO_SCREENSHOT_DIR."""

import io
import math
import re
import time

from PIL import Image
from selenium.webdriver.common.action_chains import ActionChains
from selenium.webdriver.common.by import By

from arm_geometry import Arm, any_pixel, colour_near, project
from conftest import ASSETS, REPO, SECURITY_HEADERS, csp_directives, screenshot_dir

ARM_COLOUR = 0xE8730C  # web/js/scene.js ARM_COLOUR
ARM = Arm(ASSETS / "braccio.urdf")


def wait_js(driver, expression, what, timeout=30.0, args=()):
    deadline = time.monotonic() + timeout
    while True:
        value = driver.execute_script(f"return {expression};", *args)
        if value:
            return value
        if time.monotonic() > deadline:
            logs = "\n".join(str(e) for e in driver.get_log("browser"))
            raise AssertionError(f"timed out after {timeout} s waiting for {what} ({expression}); console:\n{logs}")
        time.sleep(0.05)


# Run in each new document before its own scripts: records the Content-Security-Policy
# violations its events report (an eval refused inside a try, too, which the console may not).
CSP_WATCH = """
if (!window.cspViolations) {
  window.cspViolations = [];
  document.addEventListener('securitypolicyviolation', (e) => window.cspViolations.push(
      `${e.violatedDirective} refused ${e.blockedURI || 'inline'} at ${e.sourceFile}:${e.lineNumber}`));
}
"""


def open_dashboard(driver, url):
    watch = driver.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument", {"source": CSP_WATCH})
    try:
        driver.get(url)
    finally:
        driver.execute_cdp_cmd("Page.removeScriptToEvaluateOnNewDocument", {"identifier": watch["identifier"]})
    wait_js(
        driver,
        "document.body.dataset.state === 'connected' && window.dashboard?.state.telemetry",
        "the page to connect and get telemetry",
        45,
    )
    # The canvas fills its box (the page's resize observer has run) and stays put.
    last = None
    for _ in range(100):
        rendered(driver)
        now = driver.execute_script(
            "const v = document.getElementById('view').getBoundingClientRect();"
            "const c = window.dashboard.projection();"
            "return Math.abs(v.width - 2 - c.width) < 1 && Math.abs(v.height - 2 - c.height) < 1 && [c.width, c.height];"
        )
        if now and now == last:
            break
        last = now
    else:
        raise AssertionError(f"the 3D view's size did not settle: {last}")
    check_under_the_csp(driver)


def check_under_the_csp(driver):
    """The page, loaded and connected, came with the gateway's security headers and runs under
    its Content-Security-Policy with nothing refused: no violation reported, none in the console."""
    console = driver.get_log("browser")
    refused = [
        e["message"]
        for e in console
        if e.get("source") == "security" or "Content Security Policy" in e["message"] or "Refused to" in e["message"]
    ]
    violations = driver.execute_script("return window.cspViolations;")
    assert violations == [] and refused == [], f"the page broke its Content-Security-Policy: {violations} {refused}"
    # The headers of the page's response, as the page's origin sees them.
    headers = driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "fetch(location.href, {cache: 'no-store'})"
        "  .then((r) => done(Object.fromEntries(arguments[0].map((h) => [h, r.headers.get(h)]))))"
        "  .catch((e) => done({error: String(e)}));",
        list(SECURITY_HEADERS),
    )
    for name, value in SECURITY_HEADERS.items():
        got = headers.get(name)
        if name == "content-security-policy":
            assert got and csp_directives(got) == csp_directives(value), f"{name}: {got!r}, not {value!r}"
        else:
            assert got and got.lower() == value.lower(), f"{name}: {got!r}, not {value!r}"
    # And the browser holds this document to it: an inline script and a style attribute added
    # are refused (the test's own scripts may eval: DevTools' evaluations are exempt).
    ran = driver.execute_script(
        "const s = document.createElement('script'); s.textContent = 'window.inlineScriptRan = true;';"
        "document.head.append(s); s.remove();"
        "const i = document.createElement('i'); i.setAttribute('style', 'color: rgb(1, 2, 3)');"
        "document.body.append(i); const styled = getComputedStyle(i).color === 'rgb(1, 2, 3)'; i.remove();"
        "return {script: window.inlineScriptRan === true, style: styled};"
    )
    assert ran == {"script": False, "style": False}, f"the page is not under its policy: {ran}"
    reported = wait_js(driver, "window.cspViolations.length >= 2 && window.cspViolations", "the refusals reported", 5)
    assert [v.split()[0] for v in reported] == ["script-src-elem", "style-src-attr"], reported
    driver.get_log("browser")  # the refusals' messages, not to be taken for the next page's


def rendered(driver):
    """Returns after two animation frames: what the state says is on the canvas."""
    driver.execute_async_script("requestAnimationFrame(() => requestAnimationFrame(arguments[0]));")


def screenshot(driver, name):
    png = driver.get_screenshot_as_png()
    (screenshot_dir() / f"{name}.png").write_bytes(png)
    return Image.open(io.BytesIO(png)).convert("RGB")


def job_id_from(driver, result_id):
    text = wait_js(
        driver,
        f"document.getElementById('{result_id}').textContent.match(/job #\\d+|refused.*/)?.[0]",
        "the submit's answer",
    )
    match = re.match(r"job #(\d+)", text)
    assert match, f"the gateway refused the job: {text}"
    return int(match.group(1))


def job_row(driver, job_id):
    return driver.execute_script(
        "const r = document.querySelector(`#jobs tr[data-job-id='${arguments[0]}']`);"
        "return r && {state: r.dataset.state, text: r.textContent,"
        " progress: Number(r.querySelector('[data-progress]').dataset.progress)};",
        job_id,
    )


def wait_job_state(driver, job_id, states, timeout=60.0):
    state = "document.querySelector(`#jobs tr[data-job-id='${arguments[0]}']`)?.dataset.state"
    return wait_js(
        driver,
        f"arguments[1].includes({state}) && {state}",
        f"job {job_id} to be {' or '.join(states)} in the job list",
        timeout,
        (job_id, states),
    )


def click_table(driver, x_mm, y_mm):
    """Clicks the canvas where the table point (x, y, 0) is drawn."""
    projection = driver.execute_script("return window.dashboard.projection();")
    px = project(projection, (x_mm / 1000, y_mm / 1000, 0.0))
    canvas = driver.find_element(By.CSS_SELECTOR, "#view canvas")
    # Selenium's offsets are from the element's centre.
    dx = px[0] - (projection["left"] + projection["width"] / 2)
    dy = px[1] - (projection["top"] + projection["height"] / 2)
    ActionChains(driver).move_to_element_with_offset(canvas, int(round(dx)), int(round(dy))).click().perform()


def scene_object(driver, name):
    return driver.execute_script(
        "return window.dashboard.state.welcome.scene_objects.find(o => o.name === arguments[0]);", name
    )


def click_pick_place(driver, obj, place_xy):
    click_table(driver, obj["pose"]["x_mm"], obj["pose"]["y_mm"])
    click_table(driver, *place_xy)
    state = driver.execute_script("return {pick: window.dashboard.state.pick, place: window.dashboard.state.place};")
    assert state["pick"]["object"]["name"] == obj["name"], state
    assert state["pick"]["z_mm"] == obj["pick_z_mm"], state
    # The click, raycast onto the table, lands within a pixel of the point meant (a pixel is
    # several mm on the far side of the table: compared on the screen).
    projection = driver.execute_script("return window.dashboard.projection();")
    meant = project(projection, (place_xy[0] / 1000, place_xy[1] / 1000, 0))
    got = project(projection, (state["place"]["x_mm"] / 1000, state["place"]["y_mm"] / 1000, 0))
    assert math.dist(meant, got) < 1.5, (meant, got, state)
    driver.find_element(By.ID, "submit-pick-place").click()
    return job_id_from(driver, "pick-place-result"), state


def test_the_page_draws_the_arm_where_the_telemetry_puts_it(start_gateway, browser):
    gateway = start_gateway("twin-max")
    open_dashboard(browser, gateway.url)
    target = [45, 130, 60, 120, 90, 73]
    browser.execute_script(
        "document.querySelectorAll('#sliders input').forEach((s, i) => { s.value = arguments[0][i]; s.oninput(); });",
        target,
    )
    browser.find_element(By.ID, "submit-joint-move").click()
    job = job_id_from(browser, "joint-move-result")
    assert wait_job_state(browser, job, ["JOB_STATE_SUCCEEDED", "JOB_STATE_FAILED"]) == "JOB_STATE_SUCCEEDED"
    wait_js(
        browser,
        f"window.dashboard.state.drawnServoDeg.every((d, i) => Math.abs(d - {target}[i]) < 0.5)",
        "the drawn pose to reach the move's target",
    )
    rendered(browser)
    servo = browser.execute_script("return window.dashboard.state.drawnServoDeg;")
    projection = browser.execute_script("return window.dashboard.projection();")
    image = screenshot(browser, "arm-pose")
    is_arm = lambda rgb: colour_near(rgb, ARM_COLOUR)  # noqa: E731

    # Where the URDF's forward kinematics put the links at the telemetry's pose: arm-coloured.
    drawn = {}
    for link in ("upper_arm", "forearm", "wrist", "hand", "finger_left", "finger_right"):
        for centre in ARM.shape_centres(link, servo):
            drawn[link] = project(projection, centre)
    drawn["gripper tip"] = project(projection, ARM.point("gripper_centre", servo))
    for name, xy in drawn.items():
        assert any_pixel(image, xy, is_arm), f"{name} at {xy}: no arm colour there, {image.getpixel(tuple(map(int, xy)))}"

    # Where the same links would be were the arm straight up (home): not drawn, unless the arm
    # at its real pose covers that pixel. And the bare table: not arm-coloured.
    home = [90, 90, 90, 90, 90, 73]
    absent = []
    for link in ("wrist", "hand"):
        absent += [project(projection, c) for c in ARM.shape_centres(link, home)]
    absent.append(project(projection, ARM.point("gripper_centre", home)))
    absent.append(project(projection, (0.25, 0.25, 0.0)))
    for xy in absent:
        assert min(math.dist(xy, d) for d in drawn.values()) > 25, "the check points overlap"
        assert not any_pixel(image, xy, is_arm), f"arm colour at {xy}, where the arm is not"


def test_a_pick_and_place_clicked_on_the_table_moves_the_ball_and_draws_it_there(start_gateway, browser):
    gateway = start_gateway("twin-max")
    open_dashboard(browser, gateway.url)
    ball = scene_object(browser, "ball")
    place = (0.0, -250.0)  # in the camera's sight, not behind the base
    job, points = click_pick_place(browser, ball, place)
    rendered(browser)
    screenshot(browser, "pick-place-points")
    assert wait_job_state(browser, job, ["JOB_STATE_SUCCEEDED", "JOB_STATE_FAILED"], 60) == "JOB_STATE_SUCCEEDED", job_row(
        browser, job
    )
    # The telemetry says the ball is at the place point; the page draws it where the telemetry says.
    wait_js(
        browser,
        "window.dashboard.state.telemetry.objects.find(o => o.name === 'ball').grasp === 'GRASP_STATE_FREE'",
        "the ball to be free after the release",
    )
    rendered(browser)
    telemetry_ball = browser.execute_script(
        "return window.dashboard.state.telemetry.objects.find(o => o.name === 'ball').pose;"
    )
    drawn = browser.execute_script("return window.dashboard.objectsDrawn().ball;")
    colours = browser.execute_script("return window.dashboard.graspColours;")
    aimed = (points["place"]["x_mm"], points["place"]["y_mm"])
    assert math.dist((telemetry_ball["x_mm"], telemetry_ball["y_mm"]), aimed) < 10, telemetry_ball
    assert math.dist((drawn["x_mm"], drawn["y_mm"]), (telemetry_ball["x_mm"], telemetry_ball["y_mm"])) < 1, drawn
    assert drawn["colour"] == colours["GRASP_STATE_FREE"] and not drawn["predicted"], drawn
    # Home (the page's button) takes the hand out of the way of the camera.
    browser.find_element(By.ID, "home").click()
    home = job_id_from(browser, "joint-move-result")
    assert wait_job_state(browser, home, ["JOB_STATE_SUCCEEDED", "JOB_STATE_FAILED"]) == "JOB_STATE_SUCCEEDED"
    rendered(browser)
    image = screenshot(browser, "pick-place-done")
    projection = browser.execute_script("return window.dashboard.projection();")
    at_place = project(projection, (drawn["x_mm"] / 1000, drawn["y_mm"] / 1000, drawn["z_mm"] / 1000))
    at_pick = project(projection, (ball["pose"]["x_mm"] / 1000, ball["pose"]["y_mm"] / 1000, ball["pose"]["z_mm"] / 1000))
    is_ball = lambda rgb: colour_near(rgb, colours["GRASP_STATE_FREE"])  # noqa: E731
    assert any_pixel(image, at_place, is_ball), f"no ball drawn at its place point {at_place}"
    assert not any_pixel(image, at_pick, is_ball, radius=4), f"a ball still drawn at its pick point {at_pick}"
    row = job_row(browser, job)
    assert "pick place" in row["text"] and row["progress"] == 1, row


def test_the_estop_button_stops_a_running_job_and_holds_the_arm(start_gateway, browser):
    gateway = start_gateway("twin")  # paced to the wall clock: the job is still running
    open_dashboard(browser, gateway.url)
    job, _ = click_pick_place(browser, scene_object(browser, "ball"), (-130.0, 130.0))
    wait_js(
        browser,
        f"window.dashboard.state.telemetry.job_id === {job} && window.dashboard.state.telemetry.job_progress > 0.1",
        "the job to be running",
    )
    # From a page state half-way through choosing points: the button works all the same.
    click_table(browser, 100.0, -100.0)
    browser.find_element(By.ID, "estop").click()
    assert wait_job_state(browser, job, ["JOB_STATE_FAILED", "JOB_STATE_SUCCEEDED"]) == "JOB_STATE_FAILED"
    row = job_row(browser, job)
    assert "ESTOPPED" in row["text"] and row["progress"] < 0.9, row
    wait_js(browser, "document.getElementById('estop-state').textContent === 'E-STOP ENGAGED'", "the e-stop shown")
    # The arm holds: the commanded pose does not move for half a second.
    before = browser.execute_script("return window.dashboard.state.telemetry.commanded_servo_deg;")
    time.sleep(0.5)
    after = browser.execute_script("return window.dashboard.state.telemetry.commanded_servo_deg;")
    assert max(abs(a - b) for a, b in zip(before, after)) < 0.01, (before, after)
    # What may not be done is greyed out, with the reason.
    for button in ("submit-joint-move", "home"):
        element = browser.find_element(By.ID, button)
        assert not element.is_enabled() and "e-stop is engaged" in element.get_attribute("title")
    assert "e-stop is engaged" in browser.find_element(By.ID, "joint-move-reason").text
    screenshot(browser, "estop-engaged")
    browser.find_element(By.ID, "reset-estop").click()
    wait_js(browser, "document.getElementById('estop-state').textContent === 'e-stop clear'", "the e-stop reset")
    wait_js(browser, "!document.getElementById('home').disabled", "Home enabled again")
    assert not browser.find_element(By.ID, "reset-estop").is_enabled()


def test_a_second_page_sees_the_first_pages_job_live(start_gateway, browser):
    gateway = start_gateway("twin")
    open_dashboard(browser, gateway.url)
    first = browser.current_window_handle
    browser.switch_to.new_window("window")
    open_dashboard(browser, gateway.url)
    second = browser.current_window_handle
    browser.switch_to.window(first)
    job, _ = click_pick_place(browser, scene_object(browser, "ball"), (-130.0, 130.0))
    browser.switch_to.window(second)
    # Loaded before the job existed: what it shows came by the gateway's push.
    seen_running = wait_js(
        browser,
        f"(() => {{ const j = window.dashboard.state.jobs.get({job});"
        " return j && j.state === 'JOB_STATE_RUNNING' && j.progress > 0 && j.progress < 1 && {phase: j.phase, progress: j.progress}; })()",
        "the second page to show the job running",
    )
    row = job_row(browser, job)
    # The job list in sight for the screenshot (the other checks read the page's state).
    browser.execute_script("document.querySelector('.jobs-card').scrollIntoView();")
    screenshot(browser, "second-page-running")
    assert row["state"] == "JOB_STATE_RUNNING" and seen_running["phase"] in row["text"], row
    assert wait_job_state(browser, job, ["JOB_STATE_SUCCEEDED", "JOB_STATE_FAILED"], 40) == "JOB_STATE_SUCCEEDED"
    row = job_row(browser, job)
    assert "web dashboard" in row["text"] and "web: ball to" in row["text"], row


ROLE_TOKENS = {"watcher": ("observer", "look-only"), "alice": ("operator", "alice-secret")}


def needs_role_in_the_proto():
    """{request: role} as api.proto's ClientMessage.body says it, read from its text."""
    text = (REPO / "proto" / "braccio" / "v1" / "api.proto").read_text()
    body = re.search(r"^message ClientMessage \{.*?^  oneof body \{(.*?)^  \}", text, re.S | re.M).group(1)
    members = re.findall(r"^\s*\w+ \w+ = \d+", body, re.M)
    needs = dict(re.findall(r"^\s*\w+ (\w+) = \d+ \[\((?:braccio\.v1\.)?needs_role\) = (ROLE_\w+)\];", body, re.M))
    assert len(needs) == len(members) > 0, (members, needs)
    return needs


def button_says(driver, button_id, enabled, starts):
    element = driver.find_element(By.ID, button_id)
    title = element.get_attribute("title")
    assert element.is_enabled() == enabled and title.startswith(starts), (button_id, element.is_enabled(), title)


def test_each_role_finds_greyed_what_the_requests_needs_role_refuses_it(start_gateway, browser):
    gateway = start_gateway("twin", tokens=ROLE_TOKENS)  # paced: the job runs while it is looked at
    open_dashboard(browser, gateway.url + "#token=look-only")
    observer = browser.current_window_handle
    assert browser.execute_script("return window.dashboard.roles.needs;") == needs_role_in_the_proto()
    assert browser.find_element(By.ID, "role").text == "observer (watcher)"
    button_says(browser, "estop", False, "the e-stop needs the operator role; this session is observer")
    for button in ("submit-joint-move", "home"):
        button_says(browser, button, False, "submitting a job needs the operator role; this session is observer")

    browser.switch_to.new_window("window")
    open_dashboard(browser, gateway.url + "#token=alice-secret")
    operator = browser.current_window_handle
    assert browser.find_element(By.ID, "role").text == "operator (alice)"
    button_says(browser, "estop", True, "")
    button_says(browser, "home", True, "")
    job, _ = click_pick_place(browser, scene_object(browser, "ball"), (-130.0, 130.0))
    cancel = f"document.querySelector(`#jobs tr[data-job-id='{job}'] button`)"
    wait_js(browser, f"{cancel} && !{cancel}.disabled", "the operator's own job cancellable")

    browser.switch_to.window(observer)
    title = wait_js(browser, f"{cancel}?.disabled && {cancel}.title", "the observer's Cancel greyed")
    assert title.startswith("cancelling another client's job needs the admin role; this session is observer"), title
    screenshot(browser, "observer-greyed")

    browser.switch_to.window(operator)
    browser.find_element(By.ID, "estop").click()
    wait_js(browser, "document.getElementById('estop-state').textContent === 'E-STOP ENGAGED'", "the e-stop shown")
    # Engaged, so what greys Reset is the role: admin, above the operator's.
    button_says(browser, "reset-estop", False, "resetting the e-stop needs the admin role; this session is operator")
    browser.switch_to.window(observer)
    wait_js(browser, "document.getElementById('estop-state').textContent === 'E-STOP ENGAGED'", "the e-stop shown")
    button_says(browser, "reset-estop", False, "resetting the e-stop needs the admin role; this session is observer")
