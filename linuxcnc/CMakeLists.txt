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
