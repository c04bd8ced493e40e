# The dashboard (web/) in a real browser, CTest label "browser": Debian's headless Chromium
# driven by chromedriver through python3-selenium (Debian's python3, as scripts/test-python
# uses), against a real braccio-gateway on the twin with its web port at port 0. Each test
# starts its own gateway and browser (10-25 s each alone, most of it Chromium starting and
# rendering in software: labelled slow too). They run one at a time (RUN_SERIAL): beside other
# suites on two cores a software-rendered page ran five times slower. Screenshots go to
# screenshots/ here, a CI artifact. Each is FILE::TEST, named web_dashboard.TEST for
# test_dashboard.py, web_security.TEST for test_security.py.
set(BRACCIO_WEB_TESTS
  test_dashboard.py::test_the_page_draws_the_arm_where_the_telemetry_puts_it
  test_dashboard.py::test_a_pick_and_place_clicked_on_the_table_moves_the_ball_and_draws_it_there
  test_dashboard.py::test_the_estop_button_stops_a_running_job_and_holds_the_arm
  test_dashboard.py::test_a_second_page_sees_the_first_pages_job_live
  test_dashboard.py::test_each_role_finds_greyed_what_the_requests_needs_role_refuses_it
  test_security.py::test_another_sites_page_cannot_open_the_api_nor_make_a_job
  test_security.py::test_another_sites_page_cannot_frame_the_dashboard)

foreach(test ${BRACCIO_WEB_TESTS})
  string(REGEX REPLACE "^test_([a-z_]+)\\.py::(.+)$" "web_\\1.\\2" name "${test}")
  add_test(NAME ${name}
           COMMAND /usr/bin/python3 -m pytest -p no:cacheprovider -q
                   ${CMAKE_CURRENT_SOURCE_DIR}/${test}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(${name} PROPERTIES
    LABELS "browser;slow"
    RUN_SERIAL TRUE
    TIMEOUT 180
    ENVIRONMENT
      "BRACCIO_GATEWAY=$<TARGET_FILE:braccio-gateway>;BRACCIO_SCREENSHOT_DIR=${CMAKE_CURRENT_BINARY_DIR}/screenshots;PYTHONDONTWRITEBYTECODE=1")
endforeach()
