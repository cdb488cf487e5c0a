# Conformance kit for DEM processes: see README.md in this folder.

# ---- Python messages: coupling_pb2.py generated from the same proto/ as the C++ code ----------------
set(LBMDEM_PYTHON_PROTO_DIR ${CMAKE_BINARY_DIR}/python)
add_custom_command(
  OUTPUT ${LBMDEM_PYTHON_PROTO_DIR}/coupling_pb2.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${LBMDEM_PYTHON_PROTO_DIR}
  COMMAND protobuf::protoc --python_out=${LBMDEM_PYTHON_PROTO_DIR} -I${CMAKE_SOURCE_DIR}/proto
          ${CMAKE_SOURCE_DIR}/proto/coupling.proto
  DEPENDS ${CMAKE_SOURCE_DIR}/proto/coupling.proto
  COMMENT "protoc --python_out coupling.proto")
add_custom_target(lbmdem_python_proto ALL DEPENDS ${LBMDEM_PYTHON_PROTO_DIR}/coupling_pb2.py)

# ---- a Python 3 that has pyzmq and protobuf (the Python DEM server's needs) ---------------------------
set(LBMDEM_PYTHON "" CACHE FILEPATH
    "Python 3 with pyzmq and protobuf for examples/python_dem (empty: the first of /usr/bin/python3, python3 that has them)")
set(_lbmdem_python "${LBMDEM_PYTHON}")
if(NOT _lbmdem_python)
  find_program(_lbmdem_python3_on_path NAMES python3)
  foreach(candidate /usr/bin/python3 ${_lbmdem_python3_on_path})
    if(EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import zmq, google.protobuf"
                      RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET)
      if(_rc EQUAL 0)
        set(_lbmdem_python "${candidate}")
        break()
      endif()
    endif()
  endforeach()
  if(_lbmdem_python)
    message(STATUS "DEM conformance: Python DEM server runs with ${_lbmdem_python}")
  else()
    message(STATUS "DEM conformance: no python3 with pyzmq and protobuf; the Python DEM tests will be skipped")
  endif()
endif()

# lbmdem_conformance_test(NAME SOURCES ... [LIBS ...] [TIMEOUT S]): GoogleTest driving DEM processes.
function(lbmdem_conformance_test name)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE lbmdem_transport ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE LBMDEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                             LBMDEM_BINARY_DIR="${CMAKE_BINARY_DIR}"
                                             LBMDEM_PYTHON="${_lbmdem_python}")
  add_dependencies(${name} dem_server lbmdem_python_proto)
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 120)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS integration TIMEOUT ${T_TIMEOUT}
                       DISCOVERY_TIMEOUT 60)
endfunction()

lbmdem_conformance_test(test_dem_conformance SOURCES test_dem_conformance.cpp)
lbmdem_conformance_test(test_python_dem_match SOURCES test_python_dem_match.cpp TIMEOUT 300)
# The Python DEM coupled to fluid_server through the coordinator, on both coupling paths.
lbmdem_conformance_test(test_python_dem_coupled SOURCES test_python_dem_coupled.cpp LIBS coordinator_lib TIMEOUT 300)
target_include_directories(test_python_dem_coupled PRIVATE ${CMAKE_SOURCE_DIR}/tests/integration)
add_dependencies(test_python_dem_coupled fluid_server)
