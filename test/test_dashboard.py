"""``furuta dashboard`` in a real headless browser (Debian's chromium, driven by Playwright).

One dashboard with its simulated graph serves every test of the module, on
a ROS domain of its own; the tests drive the page as a user would (fill,
click, wait for what the page says) and check the result where it lands:
the node's parameter read back through its service, the bag on disk.
"""
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from conftest import next_domain
from furuta_common.processes import ros_environment

pytestmark = pytest.mark.graph
CHROMIUM = "/usr/bin/chromium"


def _chromium() -> str:
    """Debian's chromium, installed here when missing (the test set-up's one system package)."""
    found = shutil.which("chromium") or (CHROMIUM if os.path.exists(CHROMIUM) else None)
    if found:
        return found
    out = subprocess.run(["apt-get", "install", "-y", "-q", "chromium"], capture_output=True,
                         text=True, timeout=900, env={**os.environ,
                                                      "DEBIAN_FRONTEND": "noninteractive"})
    if out.returncode != 0:
        subprocess.run(["apt-get", "update", "-q"], capture_output=True, timeout=600)
        out = subprocess.run(["apt-get", "install", "-y", "-q", "chromium"],
                             capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, f"installing chromium failed: {out.stderr[-2000:]}"
    return shutil.which("chromium") or CHROMIUM


@pytest.fixture(scope="module")
def dashboard(tmp_path_factory):
    """(url, domain, runs folder) of a running ``furuta dashboard``; stopped with SIGINT after."""
    domain = next_domain()
    runs = tmp_path_factory.mktemp("dashboard") / "runs"
    proc = subprocess.Popen([sys.executable, "-m", "furuta_cli.cli", "--json", "dashboard",
                             "--port", "0", "--runs", str(runs)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ros_environment(domain),
                            start_new_session=True)
    try:
        line = proc.stdout.readline()
        assert line, f"furuta dashboard printed nothing: {proc.stderr.read()[-3000:]}"
        url = json.loads(line)["url"]
        yield url, domain, runs
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            code = proc.wait()
        left = subprocess.run(["pgrep", "-s", str(proc.pid)], capture_output=True, text=True)
        assert not left.stdout.strip(), f"processes left behind: {left.stdout}"
        assert code == 130, f"furuta dashboard exited {code}: {proc.stderr.read()[-2000:]}"


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright
    executable = _chromium()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def page(browser, dashboard):
    url, _, _ = dashboard
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("document.getElementById('connection').textContent === 'connected'",
                           timeout=20000)
    yield page
    page.close()
    assert not errors, f"the page raised: {errors}"


def node_value(domain, node, name):
    from furuta_common.graph import GraphClient
    with GraphClient("test_dashboard_probe", domain_id=domain) as client:
        client.wait_for_nodes([node], timeout_s=20.0)
        return client.get_parameters(node, [name])[name]


def panel(page, node, group):
    selector = f"#panel-{node} fieldset[data-group='{group}']"
    # The time is printed: a panel is asked for once its node is on the graph, and
    # answers in well under a second here (5-6 s from a node's start, import included).
    start = time.monotonic()
    try:
        page.wait_for_selector(selector, timeout=45000, state="attached")
        print(f"{selector}: {time.monotonic() - start:.1f} s")
    except Exception:
        raise AssertionError(f"no {selector}; the panels say: "
                             f"{page.text_content('#panels')[-400:]!r}") from None
    return selector


def apply_and_wait(page, selector):
    page.locator(f"{selector} button.apply").click()
    page.wait_for_function(
        f"!['', 'setting…'].includes(document.querySelector(\"{selector} .reason\").textContent)",
        timeout=40000)
    return page.text_content(f"{selector} .reason")


@pytest.mark.quick      # the quick loop's one dashboard in a browser
def test_the_page_loads_and_its_plots_move(page, browser, dashboard):
    page.wait_for_function("window.dashboard.data.state.t.length > 10", timeout=30000)
    first = page.evaluate("window.dashboard.data.state.t.slice(-1)[0]")
    page.wait_for_timeout(1500)
    second = page.evaluate("window.dashboard.data.state.t.slice(-1)[0]")
    assert second > first + 0.5                 # the state kept coming: the plot moves
    # a page opened now gets the whole window at once, not only what follows
    late = browser.new_page()
    try:
        late.goto(dashboard[0])
        late.wait_for_function("document.getElementById('connection').textContent "
                               "=== 'connected'", timeout=20000)
        assert late.evaluate("window.dashboard.data.state.t.length") > 50
    finally:
        late.close()
    for name in ("control", "estimate"):
        page.wait_for_function(f"window.dashboard.data.{name}.t.length > 10", timeout=20000)
    assert page.text_content("#mode").startswith("mode: ")
    # panels from the nodes' own descriptors
    for node in ("furuta_sim", "furuta_controller", "furuta_friction"):
        panel(page, node, "general" if node == "furuta_friction" else "lqr"
              if node == "furuta_controller" else "model")
    read_only = page.locator("#panel-furuta_sim input[data-name='model.l']")
    assert read_only.is_disabled()
    assert "Pendulum length" in read_only.get_attribute("title")


def test_a_change_from_the_page_reaches_the_node_q_and_r_together(page, dashboard):
    _, domain, _ = dashboard
    lqr = panel(page, "furuta_controller", "lqr")
    q = [20.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 2.0, 0, 0, 0, 0, 1.0]
    page.locator(f"{lqr} input[data-name='lqr.Q']").fill(json.dumps(q))
    page.locator(f"{lqr} input[data-name='lqr.R']").fill("2.5")
    assert apply_and_wait(page, lqr) == "accepted"
    assert node_value(domain, "furuta_controller", "lqr.R") == 2.5
    assert node_value(domain, "furuta_controller", "lqr.Q") == q


def test_a_refused_change_shows_the_nodes_reason_and_changes_nothing(page, dashboard):
    _, domain, _ = dashboard
    before = node_value(domain, "furuta_controller", "lqr.R")
    lqr = panel(page, "furuta_controller", "lqr")
    page.locator(f"{lqr} input[data-name='lqr.R']").fill("-1")
    reason = apply_and_wait(page, lqr)
    assert reason.startswith("refused: ") and "out of range" in reason
    assert node_value(domain, "furuta_controller", "lqr.R") == before


def test_recording_start_and_stop_give_a_bag_listed_as_a_run(page, dashboard):
    from furuta_bag.bagfile import bag_info
    _, _, runs = dashboard
    page.fill("#bag-name", "from-the-page")
    page.click("#record-start")
    page.wait_for_function("document.getElementById('record-status').textContent"
                           ".startsWith('recording into')", timeout=40000)
    assert page.is_disabled("#record-start") and page.is_disabled("[data-scenario=step]")
    page.wait_for_timeout(2000)
    page.click("#record-stop")
    page.wait_for_function("document.getElementById('record-status').textContent"
                           ".startsWith('saved')", timeout=60000)
    info = bag_info(runs / "from-the-page")
    counts = {name: t["count"] for name, t in info["topics"].items()}
    # 2 s at 100 Hz: recording starts once every stream is in, so each has them all
    for topic in ("/furuta/joint_states", "/furuta/command", "/furuta/controller/status",
                  "/furuta/friction/estimate"):
        assert counts[topic] > 150, counts
    page.wait_for_selector("#runs-list tr[data-run='from-the-page']", timeout=20000)
    # the same name again is refused with the reason, and nothing is overwritten
    page.fill("#bag-name", "from-the-page")
    page.click("#record-start")
    page.wait_for_function("document.getElementById('record-status').textContent"
                           ".startsWith('refused')", timeout=20000)
    assert "exists already" in page.text_content("#record-status")


@pytest.mark.timeout(300)
def test_a_runs_report_is_made_from_its_button_and_a_failure_says_why(page, dashboard):
    """The run recorded above: its "make report" button runs ``furuta report`` and the row
    then links the report, served by the dashboard; a report that cannot be made says the
    command's reason in the row (a run file removed under it)."""
    url, _, runs = dashboard
    row = "#runs-list tr[data-run='from-the-page']"
    page.click("#runs-refresh")
    page.click(f"{row} button:has-text('make report')")
    link = page.wait_for_selector(f"{row} a:has-text('report')", timeout=180000)
    assert (runs / "from-the-page.html").exists()
    served = page.request.get(url.rstrip("/") + link.get_attribute("href"))
    assert served.status == 200 and "from-the-page" in served.text()
    # a bag whose data file is gone: the button says why, and the page goes on
    (runs / "broken").mkdir()
    shutil.copy(runs / "from-the-page" / "metadata.yaml", runs / "broken" / "metadata.yaml")
    page.click("#runs-refresh")
    page.click("#runs-list tr[data-run='broken'] button:has-text('make report')")
    page.wait_for_selector("#runs-list tr[data-run='broken'] .reason.refused", timeout=120000)
    reason = page.text_content("#runs-list tr[data-run='broken'] .reason.refused")
    print(f"\nrefused report: {reason}")
    assert reason.startswith(" failed: furuta report: error: ") and "unreadable bag" in reason
    assert not (runs / "broken.html").exists()


@pytest.mark.timeout(240)
def test_the_step_button_runs_the_scenario_with_progress_and_locks_meanwhile(page, dashboard):
    from furuta_analysis.analyze import analyze_bag
    _, _, runs = dashboard
    page.click("[data-scenario=step]")
    page.wait_for_function("document.getElementById('scenario-status').textContent"
                           ".startsWith('playing step')", timeout=40000)
    assert page.is_disabled("[data-scenario=rls_convergence]")
    assert page.is_disabled("#record-start")
    assert page.evaluate("document.querySelector(\"#panel-furuta_controller fieldset\")"
                         ".disabled")
    page.wait_for_function("document.getElementById('scenario-progress').value > 0.1",
                           timeout=30000)
    page.wait_for_function("document.getElementById('scenario-status').textContent"
                           ".startsWith('step done')", timeout=120000)
    assert not page.is_disabled("[data-scenario=step]")
    bag = page.text_content("#scenario-status").split("done: ", 1)[1]
    result = analyze_bag(bag)
    assert result["scenario"] == "step"
    assert result["catch_time_s"] is not None            # swung up from hanging and caught
    assert {p["name"] for p in result["phases"]} == {"before_step", "step"}
    assert str(runs) in bag


def test_a_lost_graph_is_said_and_its_return_too(page, dashboard):
    """The plant stopped (SIGSTOP: no state) for a few seconds: the page says the graph is
    lost; once it runs again the banner goes. Last in the module: it stalls the graph."""
    plants = subprocess.run(["pgrep", "-f", "furuta_sim.plant_node"], capture_output=True,
                            text=True).stdout.split()
    # the dashboard's own plant: the one whose environment has this test's domain
    domain = str(dashboard[1])
    ours = [p for p in plants if f"ROS_DOMAIN_ID={domain}".encode() in
            open(f"/proc/{p}/environ", "rb").read().split(b"\0")]
    assert len(ours) == 1, (plants, domain)
    pid = int(ours[0])
    os.kill(pid, signal.SIGSTOP)
    try:
        page.wait_for_function("document.getElementById('banner').textContent"
                               ".startsWith('No state for')", timeout=20000)
        assert "lost" in page.text_content("#banner")
    finally:
        os.kill(pid, signal.SIGCONT)
    page.wait_for_function("document.getElementById('banner').classList.contains('hidden')",
                           timeout=20000)


def test_nodes_that_join_later_get_their_panels_and_the_wait_is_said(browser, tmp_path):
    """``furuta dashboard --attach`` on an empty graph, then the controller, then the
    estimator: the page says it found no node, then shows the controller's panel and says
    which nodes it is still waiting for, then the estimator's panel too. (A page once
    showed only the nodes on the graph at its first look, and never the later ones.)"""
    from furuta_common.processes import ProcessGroup
    domain = next_domain()
    env = ros_environment(domain)
    proc = subprocess.Popen([sys.executable, "-m", "furuta_cli.cli", "--json", "dashboard",
                             "--attach", "--port", "0", "--runs", str(tmp_path / "runs")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            start_new_session=True)
    group = ProcessGroup(env=env, log_dir=tmp_path / "logs")
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    try:
        line = proc.stdout.readline()
        assert line, f"furuta dashboard printed nothing: {proc.stderr.read()[-3000:]}"
        page.goto(json.loads(line)["url"])
        page.wait_for_function("document.getElementById('panels').textContent"
                               ".includes('no node of the graph found yet')", timeout=30000)
        group.start_python("furuta_controller", "furuta_control.controller_node")
        panel(page, "furuta_controller", "lqr")
        page.wait_for_selector("#error-furuta_friction", timeout=10000)
        assert "not on the graph" in page.text_content("#error-furuta_friction")
        assert "not on the graph" in page.text_content("#error-furuta_sim")
        group.start_python("furuta_friction", "furuta_friction.estimator_node")
        panel(page, "furuta_friction", "general")
        assert page.query_selector("#error-furuta_friction") is None
        assert "not on the graph" in page.text_content("#error-furuta_sim")
    finally:
        page.close()
        group.stop()
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
