"""The pytest plugin as a user meets it: an inner pytest run (pytester) with the plugin's options
on the command line and in the ini file, each changing the gateway the fixture starts."""

import re
from pathlib import Path

import pytest
import yaml

pytest_plugins = ["pytester"]


def default_scene(welcome) -> Path:
    # "twin: scene /abs/path/default.yaml, pacing max": the scene the gateway was built with.
    match = re.search(r"scene (\S+),", welcome.backend_description)
    assert match, welcome.backend_description
    return Path(match.group(1))


def test_the_scene_option_gives_the_twin_another_scene(pytester, braccio_client):
    scene = yaml.safe_load(default_scene(braccio_client.welcome).read_text())
    ball = next(o for o in scene["objects"] if o["name"] == "ball")
    ball["position_m"] = [-0.100, -0.160, 0.020]
    moved = pytester.path / "moved-ball.yaml"
    moved.write_text(yaml.safe_dump(scene))
    pytester.makepyfile(
        """
        def test_ball_moved(braccio_client):
            ball = next(o for o in braccio_client.welcome.scene_objects if o.name == "ball")
            assert (round(ball.pose.x_mm), round(ball.pose.y_mm)) == (-100, -160)
        """
    )
    pytester.runpytest("--braccio-scene", str(moved)).assert_outcomes(passed=1)
    # Without the option: the default scene, so the same test fails.
    pytester.runpytest().assert_outcomes(failed=1)


def test_pacing_from_the_command_line_and_from_the_ini_file(pytester):
    pytester.makepyfile(
        """
        def test_pacing(braccio_client, request):
            expected = float(request.config.getoption("expected"))
            assert braccio_client.welcome.pacing_factor == expected
        """
    )
    pytester.makeconftest(
        """
        def pytest_addoption(parser):
            parser.addoption("--expected")
        """
    )
    pytester.runpytest("--braccio-pacing", "realtime", "--expected", "1").assert_outcomes(passed=1)
    pytester.runpytest("--expected", "0").assert_outcomes(passed=1)  # the default: max
    pytester.makeini("[pytest]\nbraccio_pacing = 2.5\n")
    pytester.runpytest("--expected", "2.5").assert_outcomes(passed=1)
    result = pytester.runpytest("--braccio-pacing", "fast", "--expected", "0")
    assert result.ret != 0
    result.stderr.fnmatch_lines(["*--braccio-pacing 'fast': give max, realtime, or a factor*"])


def test_a_gateway_that_is_not_there_errors_saying_where_it_looked(pytester, tmp_path):
    pytester.makepyfile("def test_x(braccio_client):\n    pass\n")
    missing = tmp_path / "no-such-gateway"
    result = pytester.runpytest("--braccio-gateway", str(missing))
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines([f"*{missing} is not an executable file (from --braccio-gateway)*"])


def test_a_config_with_relative_paths_is_used_from_its_own_directory(pytester, braccio_client):
    scene = default_scene(braccio_client.welcome)
    config_dir = pytester.path / "cfg"
    config_dir.mkdir()
    (config_dir / "scene.yaml").write_text(scene.read_text())
    (config_dir / "gateway.yaml").write_text(
        "log: {level: warn}\nlimits: {max_queue_depth: 3}\n"
        "backend: {kind: twin, twin: {scene: scene.yaml, pacing: realtime}}\n"
    )
    pytester.makepyfile(
        """
        def test_config(braccio_client):
            w = braccio_client.welcome
            assert w.limits.max_queue_depth == 3
            assert "cfg/scene.yaml" in w.backend_description
            assert w.pacing_factor == 0  # the fixture's pacing (max) over the config's
        """
    )
    result = pytester.runpytest("--braccio-config", str(config_dir / "gateway.yaml"))
    result.assert_outcomes(passed=1)


# --- One suite on several backends -------------------------------------------------------------

def needs_the_emulator():
    """The emulator's backends, or a skip saying why this build has none."""
    import braccio
    try:
        braccio.gateway.describe(None, "mega-sim")
    except braccio.gateway.GatewayStartError as e:
        pytest.skip(f"no emulator in this build: {e}")


SUITE = """
import pytest
import braccio

def test_welcome(braccio_client, braccio_backend):
    kind = braccio.api_pb2.BACKEND_KIND_TWIN if braccio_backend.name == "twin" else \\
        braccio.api_pb2.BACKEND_KIND_MEGA
    assert braccio_client.welcome.backend == kind

@pytest.mark.braccio_needs("object_poses")
def test_sees_the_ball(braccio_client):
    frame = next(braccio_client.telemetry(rate_hz=10))
    assert braccio.find_object(frame, "ball").pose.z_mm > 0

def test_reads_a_prediction_as_if_measured(braccio_client):
    frame = next(braccio_client.telemetry(rate_hz=10))
    braccio.find_object(frame, "ball")
"""


def test_each_test_runs_once_per_backend_and_skips_say_what_the_backend_lacks(pytester):
    needs_the_emulator()
    pytester.makepyfile(SUITE)
    result = pytester.runpytest("--braccio-backends", "twin,mega-sim", "-rs", "-v")
    result.assert_outcomes(passed=4, skipped=1, failed=1)
    result.stdout.fnmatch_lines_random([
        "*test_welcome?twin? PASSED*",
        "*test_welcome?mega-sim? PASSED*",
        "*test_sees_the_ball?twin? PASSED*",
        "*test_sees_the_ball?mega-sim? SKIPPED*",
        "*test_reads_a_prediction_as_if_measured?twin? PASSED*",
        "*test_reads_a_prediction_as_if_measured?mega-sim? FAILED*",
        "*SKIPPED*needs object_poses: mega-sim does not measure it (it predicts it: "
        "Capabilities.predicted_object_poses)*",
    ])
    # The failure names the object and the way out.
    result.stdout.fnmatch_lines(["*NotMeasured: ball's pose and grasp in this frame are "
                                 "predicted by the shadow twin*braccio_needs('object_poses')*"])


def test_a_real_arm_is_refused_before_any_test_starts_unless_allowed(pytester):
    pytester.makepyfile("def test_x(braccio_client):\n    raise AssertionError('it ran')\n")
    result = pytester.runpytest("--braccio-config", "mega")
    assert result.ret == pytest.ExitCode.USAGE_ERROR  # stopped before any test, none ran
    out = result.stdout.str() + result.stderr.str()
    assert "it ran" not in out
    assert "drives a real arm: a test suite must never move it by accident" in out, out
    assert "--braccio-allow-hardware" in out
    # Allowed, the gateway itself then wants the credential a real arm needs.
    result = pytester.runpytest("--braccio-config", "mega", "--braccio-allow-hardware")
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines(["*auth.tokens*drives a real arm and the config gives no token*"])


def test_a_pacing_given_for_a_backend_without_one_is_refused_the_default_is_not(pytester):
    needs_the_emulator()
    pytester.makepyfile("def test_x(braccio_client):\n    pass\n")
    pytester.runpytest("--braccio-config", "mega-sim").assert_outcomes(passed=1)
    result = pytester.runpytest("--braccio-backends", "twin,mega-sim", "--braccio-pacing", "max")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    out = result.stdout.str() + result.stderr.str()
    assert "--braccio-pacing is the twin's, but braccio backend 'mega-sim' is the Mega" in out, out


def test_an_unknown_capability_or_config_is_refused_naming_what_exists(pytester):
    pytester.makepyfile(
        "import pytest\n\n@pytest.mark.braccio_needs('object_pose')\n"
        "def test_x(braccio_client):\n    pass\n"
    )
    result = pytester.runpytest()
    assert result.ret != 0
    out = result.stdout.str() + result.stderr.str()
    assert "braccio_needs('object_pose'): name capabilities among measured_joints, " \
           "object_poses" in out, out
    pytester.makepyfile("def test_x(braccio_client):\n    pass\n")
    result = pytester.runpytest("--braccio-backends", "twin,megasim")
    assert result.ret != 0
    out = result.stdout.str() + result.stderr.str()
    assert "megasim: no such file, nor a shipped config (mega, mega-physics, mega-sim" in out, out
    result = pytester.runpytest("--braccio-backends", "twin", "--braccio-config", "twin")
    assert result.ret != 0
    assert "give --braccio-config or --braccio-backends, not both" in result.stderr.str()


def test_each_test_has_its_own_journal_and_no_web_port_unless_asked(pytester, tmp_path):
    # A config that keeps a journal in one fixed place and serves a fixed web port: two tests
    # run at once (pytest -n 2) share neither.
    fixed = tmp_path / "fixed-state"
    (tmp_path / "gw.yaml").write_text(
        f"log: {{level: warn}}\njournal: {{state_dir: {fixed}}}\n"
        "web: {enabled: true, port: 7448}\nbackend: {kind: twin}\n"
    )
    pytester.makepyfile(
        """
        import pytest, braccio

        def run_a_job(client):
            job = client.run(braccio.jobs.joint_move([80, 100, 80, 90, 90, 40]), timeout=30)
            assert job.state == braccio.api_pb2.JOB_STATE_SUCCEEDED

        @pytest.mark.parametrize("n", range(4))
        def test_own_state(braccio_client, braccio_gateway, tmp_path, n):
            run_a_job(braccio_client)
            assert braccio_gateway.web_port is None
            assert (tmp_path / "braccio-state" / "journal.sqlite3").exists()

        @pytest.mark.braccio_web
        def test_web(braccio_gateway):
            assert braccio_gateway.web_port not in (None, 7448)
        """
    )
    result = pytester.runpytest("--braccio-config", str(tmp_path / "gw.yaml"), "-n", "2")
    result.assert_outcomes(passed=5)
    assert not fixed.exists(), "the config's own state_dir was used"
