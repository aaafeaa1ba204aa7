# Builds the shared library of the Lorenz FMU for one FMI version.
#
#   cmake -S fmus/lorenz -B <dir> -DFMI_VERSION=2 -DFMI_HEADERS_DIR=<dir with fmi2Functions.h>
#   cmake --build <dir> --config Release
#
# crm_cosim.builtin uses this when no C compiler can be called directly (e.g. MSVC on
# Windows) or when CRM_COSIM_FMU_BUILD_TOOL=cmake; it then packs the library into the FMU.
cmake_minimum_required(VERSION 3.15)
project(lorenz C)

set(FMI_VERSION "2" CACHE STRING "FMI major version to build for (2 or 3)")
set(FMI_HEADERS_DIR "" CACHE PATH "Directory holding the FMI headers (FMPy's c-code)")

if(NOT FMI_VERSION STREQUAL "2" AND NOT FMI_VERSION STREQUAL "3")
  message(FATAL_ERROR "FMI_VERSION must be 2 or 3, got '${FMI_VERSION}'")
endif()
if(NOT EXISTS "${FMI_HEADERS_DIR}/fmi${FMI_VERSION}Functions.h")
  message(FATAL_ERROR "fmi${FMI_VERSION}Functions.h not found in FMI_HEADERS_DIR='${FMI_HEADERS_DIR}'")
endif()

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_VISIBILITY_PRESET hidden)
add_library(lorenz SHARED src/lorenz.c src/fmi${FMI_VERSION}_lorenz.c)
set_target_properties(lorenz PROPERTIES PREFIX "")
target_include_directories(lorenz PRIVATE src "${FMI_HEADERS_DIR}")
if(WIN32)
  target_compile_definitions(lorenz PRIVATE
    "FMI2_Export=__declspec(dllexport)" "FMI3_Export=__declspec(dllexport)")
else()
  target_link_libraries(lorenz PRIVATE m)
endif()
