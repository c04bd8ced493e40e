"""The pytest plugin as a user meets it: an inner pytest run (pytester) with the plugin's options
on the command line and in the ini file, each changing the gateway the fixture starts."""

import re
from pathlib import Path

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
