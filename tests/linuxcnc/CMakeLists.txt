# The HAL module under LinuxCNC's halrun (halrun_test.py says what it checks). Registered
# where the module is built (AUTOSHAPER_LINUXCNC: not in the sanitizer builds, whose
# instrumented module and plugin rtapi_app cannot load). It installs the module into
# /usr/lib/linuxcnc/modules (the only place loadrt looks), so it needs root, as CI has; it
# fails, not skips, without. RUN_SERIAL: one shared HAL and one installed autoshaper.so.
if(TARGET autoshaper_hal)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_test(NAME linuxcnc.halrun
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/halrun_test.py
                   $<TARGET_FILE:autoshaper_hal> $<TARGET_FILE:autoshaper_plugin>)
  set_tests_properties(linuxcnc.halrun PROPERTIES LABELS linuxcnc RUN_SERIAL ON
                       TIMEOUT 300)
endif()
