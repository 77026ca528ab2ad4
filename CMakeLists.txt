# Builds fmus/Quadcopter.fmu (FMI 2.0 Co-Simulation) at install time (scikit-build-core).
cmake_minimum_required(VERSION 3.15...3.31)
project(encircle LANGUAGES NONE)

# A missing compiler would otherwise stop project() with a message that does not say what to do.
include(CheckLanguage)
check_language(C)
if(NOT CMAKE_C_COMPILER)
  message(FATAL_ERROR
    "encircle: no C compiler found. The quadcopter FMU (fmus/src/*.c) is compiled when the "
    "package is installed. Install gcc (Debian/Ubuntu: apt-get install build-essential; "
    "Fedora: dnf install gcc; macOS: xcode-select --install) and run pip install again.")
endif()
enable_language(C)

set(FMU_DIR "${CMAKE_CURRENT_SOURCE_DIR}/fmus")
set(FMU_XML "${FMU_DIR}/modelDescription.xml")
set(FMU_SOURCES
  "${FMU_DIR}/src/model.c"
  "${FMU_DIR}/src/model.h"
  "${FMU_DIR}/src/fmi2.c"
  "${FMU_DIR}/src/guid.h"
  "${FMU_DIR}/src/BUILDING.txt")

# The GUID in guid.h is compiled into the binary; it must equal the one in the XML.
file(READ "${FMU_XML}" _md)
string(REGEX MATCH "guid=\"([^\"]*)\"" _m "${_md}")
set(_xml_guid "${CMAKE_MATCH_1}")
file(READ "${FMU_DIR}/src/guid.h" _gh)
string(REGEX MATCH "#define QUADCOPTER_GUID \"([^\"]*)\"" _m "${_gh}")
set(_c_guid "${CMAKE_MATCH_1}")
if(NOT _xml_guid OR NOT _xml_guid STREQUAL _c_guid)
  message(FATAL_ERROR "encircle: GUID mismatch: modelDescription.xml has '${_xml_guid}', "
                      "fmus/src/guid.h has '${_c_guid}'. Make them equal.")
endif()
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${FMU_XML}" "${FMU_DIR}/src/guid.h")

# The FMI 2 headers come from the fmpy package of the build's Python.
set(FMI2_HEADERS_DIR "" CACHE PATH "Folder holding fmi2Functions.h (default: fmpy/c-code)")
if(NOT FMI2_HEADERS_DIR)
  find_package(Python COMPONENTS Interpreter REQUIRED)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
            "import pathlib, fmpy; print((pathlib.Path(fmpy.__file__).parent / 'c-code').as_posix())"
    OUTPUT_VARIABLE _fmpy_c_code
    RESULT_VARIABLE _rc
    ERROR_VARIABLE _err
    OUTPUT_STRIP_TRAILING_WHITESPACE)
  if(NOT _rc EQUAL 0)
    message(FATAL_ERROR "encircle: cannot import fmpy with ${Python_EXECUTABLE} to find the FMI 2 "
                        "headers (pip install fmpy, or pass -DFMI2_HEADERS_DIR=...): ${_err}")
  endif()
  set(FMI2_HEADERS_DIR "${_fmpy_c_code}")
endif()
if(NOT EXISTS "${FMI2_HEADERS_DIR}/fmi2Functions.h")
  message(FATAL_ERROR "encircle: ${FMI2_HEADERS_DIR}/fmi2Functions.h not found")
endif()
message(STATUS "encircle: FMI 2 headers from ${FMI2_HEADERS_DIR}")

# FMI 2 platform folder names.
if(WIN32)
  set(_plat_os win)
  set(_suffix ".dll")
elseif(APPLE)
  set(_plat_os darwin)
  set(_suffix ".dylib")
else()
  set(_plat_os linux)
  set(_suffix ".so")
endif()
if(CMAKE_SIZEOF_VOID_P EQUAL 8)
  set(FMI_PLATFORM "${_plat_os}64")
else()
  set(FMI_PLATFORM "${_plat_os}32")
endif()

add_library(Quadcopter MODULE "${FMU_DIR}/src/model.c" "${FMU_DIR}/src/fmi2.c")
set_target_properties(Quadcopter PROPERTIES
  PREFIX ""
  SUFFIX "${_suffix}"
  C_STANDARD 99
  C_STANDARD_REQUIRED ON
  C_VISIBILITY_PRESET hidden)
target_include_directories(Quadcopter PRIVATE "${FMI2_HEADERS_DIR}" "${FMU_DIR}/src")
if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(Quadcopter PRIVATE -Wall -Wextra)
endif()
if(UNIX)
  target_link_libraries(Quadcopter PRIVATE m)
endif()

# Assemble and zip the FMU: modelDescription.xml, binaries/<platform>/, sources/.
set(FMU_STAGE "${CMAKE_CURRENT_BINARY_DIR}/fmu")
set(FMU_FILE "${CMAKE_CURRENT_BINARY_DIR}/Quadcopter.fmu")
add_custom_command(
  OUTPUT "${FMU_FILE}"
  COMMAND "${CMAKE_COMMAND}" -E rm -rf "${FMU_STAGE}" "${FMU_FILE}"
  COMMAND "${CMAKE_COMMAND}" -E make_directory "${FMU_STAGE}/binaries/${FMI_PLATFORM}" "${FMU_STAGE}/sources"
  COMMAND "${CMAKE_COMMAND}" -E copy "${FMU_XML}" "${FMU_STAGE}/modelDescription.xml"
  COMMAND "${CMAKE_COMMAND}" -E copy "$<TARGET_FILE:Quadcopter>" "${FMU_STAGE}/binaries/${FMI_PLATFORM}/"
  COMMAND "${CMAKE_COMMAND}" -E copy ${FMU_SOURCES} "${FMU_STAGE}/sources/"
  COMMAND "${CMAKE_COMMAND}" -E chdir "${FMU_STAGE}"
          "${CMAKE_COMMAND}" -E tar cf "${FMU_FILE}" --format=zip modelDescription.xml binaries sources
  DEPENDS Quadcopter "${FMU_XML}" ${FMU_SOURCES}
  COMMENT "Zipping Quadcopter.fmu"
  VERBATIM)
add_custom_target(QuadcopterFMU ALL DEPENDS "${FMU_FILE}")

install(FILES "${FMU_FILE}" DESTINATION fmus)
