# DICOM series end to end: make_series.py writes the series (python3-pydicom, GDCM's gdcmconv) from an analytic
# sphere into a temp folder, and test_dicom_cli.py drives the real `isowave` on them (info, render, bench,
# --series, malformed cases, privacy canaries). Only generated data: label unit. Needs a build that reads DICOM.
if(TARGET isowave AND ISO_HAVE_GDCM)
  add_test(NAME dicom.cli COMMAND /usr/bin/python3 -m unittest -v tests/dicom/test_dicom_cli.py
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(dicom.cli PROPERTIES LABELS "unit" TIMEOUT 300
                       ENVIRONMENT "ISOWAVE_BIN=$<TARGET_FILE:isowave>")
endif()
