# The dashboard (web/) in a real browser, CTest label "browser": Debian's headless Chromium
# driven by chromedriver through python3-selenium (Debian's python3, as scripts/test-python
# uses), against a real braccio-gateway on the twin with its web port at port 0. Each test
# starts its own gateway and browser (10-25 s each alone, most of it Chromium starting and
# rendering in software: labelled slow too). They run one at a time (RUN_SERIAL): beside other
# suites on two cores a software-rendered page ran five times slower. Screenshots go to
# screenshots/ here, a CI artifact.
set(BRACCIO_WEB_TESTS
  test_the_page_draws_the_arm_where_the_telemetry_puts_it
  test_a_pick_and_place_clicked_on_the_table_moves_the_ball_and_draws_it_there
  test_the_estop_button_stops_a_running_job_and_holds_the_arm
  test_a_second_page_sees_the_first_pages_job_live)

foreach(test ${BRACCIO_WEB_TESTS})
  add_test(NAME web_dashboard.${test}
           COMMAND /usr/bin/python3 -m pytest -p no:cacheprovider -q
                   ${CMAKE_CURRENT_SOURCE_DIR}/test_dashboard.py::${test}
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(web_dashboard.${test} PROPERTIES
    LABELS "browser;slow"
    RUN_SERIAL TRUE
    TIMEOUT 180
    ENVIRONMENT
      "BRACCIO_GATEWAY=$<TARGET_FILE:braccio-gateway>;BRACCIO_SCREENSHOT_DIR=${CMAKE_CURRENT_BINARY_DIR}/screenshots;PYTHONDONTWRITEBYTECODE=1")
endforeach()
