# Service tests: the scheduler, registry, config and static-file rules without sockets (label unit), and a real
# `isowave serve` on an ephemeral 127.0.0.1 port driven by real Beast WebSocket/HTTP clients (label server).
find_package(PkgConfig REQUIRED)
pkg_check_modules(ISO_SERVER_TEST_TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
find_package(Boost 1.81 REQUIRED CONFIG COMPONENTS headers)

add_executable(iso_server_unit_tests scheduler_test.cpp scheduler_slices_test.cpp pacing_test.cpp scheduler_pacing_test.cpp registry_test.cpp config_test.cpp auth_throttle_test.cpp
               browser_guard_test.cpp admission_test.cpp client_address_test.cpp metrics_test.cpp)
target_link_libraries(iso_server_unit_tests PRIVATE iso::server_core iso::proto iso::renderer GTest::gtest
                      GTest::gtest_main)
target_compile_definitions(iso_server_unit_tests PRIVATE ISO_SHARED_DIR="${ISO_SHARED_DIR}")
iso_set_warnings(iso_server_unit_tests)
iso_enable_sanitizers(iso_server_unit_tests)
gtest_discover_tests(iso_server_unit_tests PROPERTIES LABELS "unit" TIMEOUT 60 DISCOVERY_TIMEOUT 60)

if(TARGET isowave)
  # All Beast code lives in test_client.cpp (one slow translation unit); the tests see only test_client.h.
  add_library(iso_server_test_client STATIC test_client.cpp server_process.cpp)
  target_include_directories(iso_server_test_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(iso_server_test_client PRIVATE Boost::headers)
  target_compile_definitions(iso_server_test_client PRIVATE BOOST_ASIO_NO_DEPRECATED)
  target_compile_definitions(iso_server_test_client PRIVATE ISOWAVE_BIN="$<TARGET_FILE:isowave>")
  iso_set_warnings(iso_server_test_client)
  iso_enable_sanitizers(iso_server_test_client)
  # After iso_set_warnings: GCC 12 reports -Wnull-dereference inside asio's inlined scheduler, not in our code.
  target_compile_options(iso_server_test_client PRIVATE -Wno-null-dereference)

  add_executable(iso_server_live_tests live_test.cpp)
  target_link_libraries(iso_server_live_tests PRIVATE iso_server_test_client iso::proto iso::renderer
                        nlohmann_json::nlohmann_json PkgConfig::ISO_SERVER_TEST_TURBOJPEG GTest::gtest
                        GTest::gtest_main)
  target_compile_definitions(iso_server_live_tests PRIVATE ISO_SHARED_DIR="${ISO_SHARED_DIR}")
  add_dependencies(iso_server_live_tests isowave)
  iso_set_warnings(iso_server_live_tests)
  iso_enable_sanitizers(iso_server_live_tests)
  gtest_discover_tests(iso_server_live_tests PROPERTIES LABELS "server" TIMEOUT 120 DISCOVERY_TIMEOUT 60)

  # The Python reference client's suite (offline fakes + live tests that start the server from $ISOWAVE_BIN).
  # /usr/bin/python3 has numpy and websockets; unittest exits non-zero when a test fails.
  add_test(NAME server.python_client
           COMMAND /usr/bin/python3 -m unittest discover -s tests/clients -p test_python_client.py -v
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(server.python_client PROPERTIES LABELS "server" TIMEOUT 180
                       ENVIRONMENT "ISOWAVE_BIN=$<TARGET_FILE:isowave>")

  # The live Python suites: each starts its own `isowave serve` (ISOWAVE_BIN) on 127.0.0.1.
  function(iso_python_server_test name file)
    add_test(NAME server.${name} COMMAND /usr/bin/python3 -m unittest -v ${file}
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(server.${name} PROPERTIES LABELS "server" TIMEOUT 180
                         ENVIRONMENT "ISOWAVE_BIN=$<TARGET_FILE:isowave>")
  endfunction()
  # CSRF and DNS rebinding: Content-Type, Origin and Host rules on the API, the WebSocket and the page; `isowave
  # token` and a misspelt command (raw sockets and http.client).
  iso_python_server_test(browser_security tests/server/test_browser_security.py)
  # What a careless user trips over: dataset names, token-less requests, body limit, error logs, config keys,
  # the port taken, frame headers, running out of descriptors, trusted proxies.
  iso_python_server_test(careless_clients tests/server/test_careless_clients.py)
  # What one frame may cost: march step floor, --max-frame-cost, --max-frame-ms, a closed WebSocket's frame.
  iso_python_server_test(frame_limits tests/server/test_frame_limits.py)
  # What one client may hold: --max-sessions-per-client (sessions and HTTP renders together), --max-connections.
  iso_python_server_test(client_limits tests/server/test_client_limits.py)
  # A client flooding stills without waiting: flat memory, another session's latency; errors counted once.
  iso_python_server_test(flooding_client tests/server/test_flooding_client.py)
  # SIGTERM during a tree build, an HTTP render and an upload of frames: exit 0 within 2 s, staged.
  iso_python_server_test(shutdown tests/server/test_shutdown.py)
  # What the listing says of a patient scan (orientation, modality, unit, description, --hide-descriptions, no
  # patient attribute), DICOM series in --data-dir, unusable datasets (a clear 400, one start-up line), uploads.
  iso_python_server_test(datasets_uploads tests/server/test_datasets_uploads.py)
  # WebSocket pick/stats/cancel, the Origin check, the rate and session limits (websockets client).
  iso_python_server_test(ws_messages tests/server/test_ws_messages.py)
  # Looking inside: clip/crop/colour errors naming their field (WebSocket and HTTP), the frame header's legend
  # (also the still follow-up's and X-Isowave-Legend), a pick's cap (the reference Python client).
  iso_python_server_test(look_inside tests/server/test_look_inside.py)
  # The error-bounded level of detail: lod_pixels taken and refused naming it, every header's lod (level 0 exact,
  # auto within its budget, fastest unbounded; the still follow-up's and X-Isowave-Lod), /metrics' lod figures.
  iso_python_server_test(lod tests/server/test_lod.py)
  # Interactive pacing by detail: every interactive header true to what was rendered (detail, lod, ratio), level 0
  # paced coarser under a budget it cannot hold, a fixed level and "fastest" never changed, the still follow-up
  # exact at full size, --pace-detail off, /metrics' frames by detail.
  iso_python_server_test(pacing tests/server/test_pacing.py)
endif()
