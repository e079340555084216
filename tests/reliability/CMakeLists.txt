# Reliability tests (issue 9 §3, §4, §6): a real `isowave serve` on 127.0.0.1 under soak, slow consumers, churn,
# slowloris connections and faults. Label `reliability`; each runs alone (RUN_SERIAL: they measure fps, RSS and
# descriptors of a server sharing the machine's cores). `ctest -L reliability` takes about 3 minutes on 2 cores.
# The soak reads RELIABILITY_SOAK_S from the environment ctest runs in (60 s by default; CI may pass e.g. 20).
if(TARGET isowave)
  set(ISO_RELIABILITY_TESTS soak slow_consumer churn slowloris faults hostile_client)
  set(ISO_RELIABILITY_TIMEOUT_soak 240)
  set(ISO_RELIABILITY_TIMEOUT_slow_consumer 240)
  set(ISO_RELIABILITY_TIMEOUT_churn 360)
  set(ISO_RELIABILITY_TIMEOUT_slowloris 120)
  set(ISO_RELIABILITY_TIMEOUT_faults 180)
  set(ISO_RELIABILITY_TIMEOUT_hostile_client 180)
  foreach(t IN LISTS ISO_RELIABILITY_TESTS)
    add_test(NAME reliability.${t}
             COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_${t}.py
             WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
    set_tests_properties(reliability.${t} PROPERTIES LABELS "reliability" RUN_SERIAL TRUE
                         TIMEOUT ${ISO_RELIABILITY_TIMEOUT_${t}}
                         ENVIRONMENT "ISOWAVE_BIN=$<TARGET_FILE:isowave>")
  endforeach()
endif()
