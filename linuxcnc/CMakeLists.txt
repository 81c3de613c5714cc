# The LinuxCNC 2.9 (uspace) HAL module `autoshaper` (docs/linuxcnc.md): autoshaper.so, which
# `loadrt autoshaper` loads from /usr/lib/linuxcnc/modules. Compiled with the flags that
# LinuxCNC's Makefile.modinc (`halcompile --print-modinc`) gives uspace realtime modules, and
# linked as it links them: -shared -Bsymbolic, exporting only the rtapi entry points and the
# module parameters (rtapi_app finds them with dlsym).
add_library(autoshaper_hal MODULE src/autoshaper_hal.cpp)
set_target_properties(autoshaper_hal PROPERTIES
  OUTPUT_NAME autoshaper PREFIX ""
  # rtapi_app looks the rtapi_info_* parameters and rtapi_app_main up by name; the version
  # script hides everything else, as Makefile.modinc's does.
  CXX_VISIBILITY_PRESET default VISIBILITY_INLINES_HIDDEN OFF
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/exports.map)
target_include_directories(autoshaper_hal PRIVATE ${PROJECT_SOURCE_DIR}/plugin/include)
target_include_directories(autoshaper_hal SYSTEM PRIVATE ${AUTOSHAPER_LINUXCNC_INCLUDE_DIR})
# Makefile.modinc's uspace flags (LinuxCNC 2.9.0~pre1): -Os -DUSPACE -fno-fast-math -mieee-fp
# -fno-unsafe-math-optimizations -DRTAPI -D_GNU_SOURCE -Drealtime -D__MODULE__ -DSIM -fPIC
# -Wframe-larger-than=2560 (-fPIC comes with MODULE, _GNU_SOURCE from the C++ compiler).
target_compile_definitions(autoshaper_hal PRIVATE USPACE RTAPI _GNU_SOURCE realtime __MODULE__ SIM)
target_compile_options(autoshaper_hal PRIVATE -Os -fno-fast-math -fno-unsafe-math-optimizations
  -Wframe-larger-than=2560)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-mieee-fp AUTOSHAPER_HAVE_MIEEE_FP)
if(AUTOSHAPER_HAVE_MIEEE_FP)
  target_compile_options(autoshaper_hal PRIVATE -mieee-fp)
endif()
# hal_* and rtapi_* are resolved by rtapi_app when it loads the module: no --no-undefined.
target_link_options(autoshaper_hal PRIVATE -Bsymbolic
  "LINKER:--version-script=${CMAKE_CURRENT_SOURCE_DIR}/src/exports.map")
target_link_libraries(autoshaper_hal PRIVATE nlohmann_json::nlohmann_json Threads::Threads
  ${CMAKE_DL_LIBS})
autoshaper_defaults(autoshaper_hal)

# The HAL driver `autoshaper_cia402` (docs/linuxcnc.md): CiA 402 CSP drives over SocketCAN on
# can_io's Cia402Master, autoshaper_cia402.so, built and linked as autoshaper.so above. The
# static can_io it links is position independent (CMAKE_POSITION_INDEPENDENT_CODE, top level),
# as code in a MODULE must be.
add_library(autoshaper_cia402_hal MODULE src/autoshaper_cia402.cpp)
set_target_properties(autoshaper_cia402_hal PROPERTIES
  OUTPUT_NAME autoshaper_cia402 PREFIX ""
  CXX_VISIBILITY_PRESET default VISIBILITY_INLINES_HIDDEN OFF
  LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/exports.map)
target_include_directories(autoshaper_cia402_hal SYSTEM PRIVATE ${AUTOSHAPER_LINUXCNC_INCLUDE_DIR})
target_compile_definitions(autoshaper_cia402_hal PRIVATE USPACE RTAPI _GNU_SOURCE realtime __MODULE__ SIM)
target_compile_options(autoshaper_cia402_hal PRIVATE -Os -fno-fast-math -fno-unsafe-math-optimizations
  -Wframe-larger-than=2560)
if(AUTOSHAPER_HAVE_MIEEE_FP)
  target_compile_options(autoshaper_cia402_hal PRIVATE -mieee-fp)
endif()
target_link_options(autoshaper_cia402_hal PRIVATE -Bsymbolic
  "LINKER:--version-script=${CMAKE_CURRENT_SOURCE_DIR}/src/exports.map")
target_link_libraries(autoshaper_cia402_hal PRIVATE autoshaper::can_io Threads::Threads)
autoshaper_defaults(autoshaper_cia402_hal)
