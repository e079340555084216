# Deployment tests (issue 19), label `deploy`: a 3-server fleet on loopback from deploy/cluster-local.sh behind
# HAProxy and nginx over TLS (affinity, failover, the dead server's return, a drain), the page through the proxy
# in Chromium, and offline checks of the systemd unit and the Kubernetes manifests. The fleet tests run alone
# (RUN_SERIAL): they time reconnections on a machine whose cores the three servers share.
if(TARGET isowave)
  set(env "ISOWAVE_BIN=$<TARGET_FILE:isowave>")
  add_test(NAME deploy.fleet_haproxy COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_fleet.py
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy.fleet_haproxy PROPERTIES ENVIRONMENT "${env};PROXY=haproxy")
  add_test(NAME deploy.fleet_nginx COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_fleet.py
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy.fleet_nginx PROPERTIES ENVIRONMENT "${env};PROXY=nginx")
  add_test(NAME deploy.drain COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_drain.py
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(deploy.drain PROPERTIES ENVIRONMENT "${env}")
  add_test(NAME deploy.page_failover COMMAND ${PROJECT_SOURCE_DIR}/tests/web/run.sh fleet.test.js)
  set_tests_properties(deploy.page_failover PROPERTIES
    ENVIRONMENT "${env};ISOWAVE_ARTIFACTS=${PROJECT_BINARY_DIR}/web-artifacts")
  set_tests_properties(deploy.fleet_haproxy deploy.fleet_nginx deploy.drain deploy.page_failover PROPERTIES
    LABELS "deploy" RUN_SERIAL TRUE TIMEOUT 300)
endif()
add_test(NAME deploy.k8s_manifests COMMAND ${PROJECT_SOURCE_DIR}/deploy/k8s/check.sh)
add_test(NAME deploy.systemd_unit COMMAND ${PROJECT_SOURCE_DIR}/deploy/systemd/check.sh)
set_tests_properties(deploy.k8s_manifests deploy.systemd_unit PROPERTIES LABELS "deploy" TIMEOUT 60 SKIP_RETURN_CODE 77)
