# Project-wide target settings: warnings, sanitizers.

set(AUTOSHAPER_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
    -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual)

if(AUTOSHAPER_FUZZ)
  # Everything instrumented for coverage and checked by ASan+UBSan; the fuzz targets add
  # -fsanitize=fuzzer themselves (it brings libFuzzer's main).
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
elseif(AUTOSHAPER_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer
                      -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# autoshaper_defaults(target): warnings on project code only (third-party headers are
# included as SYSTEM by their imported targets).
function(autoshaper_defaults target)
  target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${AUTOSHAPER_WARNINGS}>)
  if(AUTOSHAPER_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# autoshaper_module(name SOURCES ... DEPS ...): a module library autoshaper_<name> with
# alias autoshaper::<name> and public headers in <module>/include.
function(autoshaper_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(autoshaper_${name} STATIC ${ARG_SOURCES})
  add_library(autoshaper::${name} ALIAS autoshaper_${name})
  target_include_directories(autoshaper_${name} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>)
  target_link_libraries(autoshaper_${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  autoshaper_defaults(autoshaper_${name})
endfunction()
