include(GoogleTest)

# lbmdem_test(NAME LABEL SOURCES... LIBS ...)
function(lbmdem_test name label)
  cmake_parse_arguments(T "" "TIMEOUT" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE LBMDEM_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                             LBMDEM_BINARY_DIR="${CMAKE_BINARY_DIR}")
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} TIMEOUT ${T_TIMEOUT}
                       DISCOVERY_TIMEOUT 60)
endfunction()

lbmdem_test(test_fluid unit SOURCES unit/test_fluid.cpp LIBS fluid_core)
target_include_directories(test_fluid PRIVATE ${CMAKE_SOURCE_DIR}/fluid_server/src)
lbmdem_test(test_imb unit SOURCES unit/test_imb.cpp LIBS fluid_core)
target_include_directories(test_imb PRIVATE ${CMAKE_SOURCE_DIR}/fluid_server/src)
lbmdem_test(test_fluid_limits unit SOURCES unit/test_fluid_limits.cpp LIBS fluid_core)
lbmdem_test(test_dem unit SOURCES unit/test_dem.cpp LIBS dem_core)
target_include_directories(test_dem PRIVATE ${CMAKE_SOURCE_DIR}/dem_server/src)
lbmdem_test(test_jkr unit SOURCES unit/test_jkr.cpp LIBS dem_core)
target_include_directories(test_jkr PRIVATE ${CMAKE_SOURCE_DIR}/dem_server/src)
# Replaces the global operator new (counts allocations in the sub-step loop): its own binary.
lbmdem_test(test_contact_models unit SOURCES unit/test_contact_models.cpp LIBS dem_core)
target_include_directories(test_contact_models PRIVATE ${CMAKE_SOURCE_DIR}/dem_server/src)
lbmdem_test(test_output unit SOURCES unit/test_output.cpp LIBS coordinator_lib)
lbmdem_test(test_scene unit SOURCES unit/test_scene.cpp LIBS coordinator_lib)
lbmdem_test(test_protocol unit SOURCES unit/test_protocol.cpp LIBS coordinator_lib)
lbmdem_test(test_bad_scenes unit SOURCES unit/test_bad_scenes.cpp LIBS)
add_dependencies(test_bad_scenes coordinator)

lbmdem_test(test_fluid_verify verify SOURCES verify/test_fluid_verify.cpp LIBS fluid_core lbmdem_analysis)
target_include_directories(test_fluid_verify PRIVATE ${CMAKE_SOURCE_DIR}/fluid_server/src)
lbmdem_test(test_imb_verify verify SOURCES verify/test_imb_verify.cpp LIBS fluid_core)
target_include_directories(test_imb_verify PRIVATE ${CMAKE_SOURCE_DIR}/fluid_server/src)
lbmdem_test(test_duct_flow verify SOURCES verify/test_duct_flow.cpp LIBS coordinator_lib)
lbmdem_test(test_coupled integration SOURCES verify/test_coupled.cpp LIBS coordinator_lib)

lbmdem_test(test_integration integration SOURCES integration/test_integration.cpp LIBS coordinator_lib)
add_dependencies(test_integration fluid_server dem_server coordinator)
lbmdem_test(test_checkpoint integration SOURCES integration/test_checkpoint.cpp LIBS coordinator_lib)
add_dependencies(test_checkpoint fluid_server dem_server coordinator)

# Full validation cases: label `long`, outside CI (scripts/test.sh --long -L long).
lbmdem_test(test_validation_long long SOURCES long/test_validation_long.cpp LIBS coordinator_lib TIMEOUT 3600)
add_subdirectory(conformance)
