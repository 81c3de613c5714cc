# The HAL module under LinuxCNC's halrun (halrun_test.py says what each checks). Registered
# where the module is built (AUTOSHAPER_LINUXCNC: not in the sanitizer builds, whose
# instrumented module and plugin rtapi_app cannot load). They install the module into
# /usr/lib/linuxcnc/modules (the only place loadrt looks), so they need root, as CI has; they
# fail, not skip, without. RUN_SERIAL: one shared HAL and one installed autoshaper.so.
if(TARGET autoshaper_hal)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  foreach(check shaping adaptation)
    add_test(NAME linuxcnc.halrun_${check}
             COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/halrun_test.py ${check}
                     $<TARGET_FILE:autoshaper_hal> $<TARGET_FILE:autoshaper_plugin>)
    set_tests_properties(linuxcnc.halrun_${check} PROPERTIES LABELS linuxcnc RUN_SERIAL ON
                         TIMEOUT 300)
  endforeach()
endif()

# The CiA 402 driver autoshaper_cia402 (cia402_vcan_test.py says what it checks): installed on
# the host, then under halrun in the VM of tests/vcan/run-in-vm against `autoshaper
# virtual-axis` on vcan0. RUN_SERIAL: one installed module, and the VM takes both cores.
if(TARGET autoshaper_cia402_hal AND TARGET autoshaper)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_test(NAME linuxcnc.cia402_vcan
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cia402_vcan_test.py
                   $<TARGET_FILE:autoshaper_cia402_hal> $<TARGET_FILE:autoshaper>
                   ${PROJECT_SOURCE_DIR}/tests/vcan/run-in-vm)
  set_tests_properties(linuxcnc.cia402_vcan PROPERTIES LABELS linuxcnc RUN_SERIAL ON
                       TIMEOUT 900 PROCESSORS 2)
endif()

# The sample machine linuxcnc/config/xyz-cia402 under a headless `linuxcnc` in the vcan VM
# (machine_vcan_test.py says what it checks): motion, autoshaper and autoshaper_cia402 against
# three `autoshaper virtual-axis` drives. RUN_SERIAL and PROCESSORS 2: as cia402_vcan.
if(TARGET autoshaper_hal AND TARGET autoshaper_cia402_hal AND TARGET autoshaper)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  add_test(NAME linuxcnc.machine_vcan
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/machine_vcan_test.py
                   $<TARGET_FILE:autoshaper_hal> $<TARGET_FILE:autoshaper_cia402_hal>
                   $<TARGET_FILE:autoshaper_plugin> $<TARGET_FILE:autoshaper>
                   ${PROJECT_SOURCE_DIR}/tests/vcan/run-in-vm
                   ${PROJECT_SOURCE_DIR}/linuxcnc/config/xyz-cia402)
  set_tests_properties(linuxcnc.machine_vcan PROPERTIES LABELS linuxcnc RUN_SERIAL ON
                       TIMEOUT 900 PROCESSORS 2)
endif()
