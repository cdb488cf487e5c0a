# libFuzzer targets (clang only; configured by the top-level option LBMDEM_FUZZ, built and run by
# scripts/fuzz.sh, documented in tests/fuzz/README.md). The project libraries they link are
# instrumented when the configure line passes the sanitizer flags in CMAKE_CXX_FLAGS, as
# scripts/fuzz.sh does (-fsanitize=address,undefined,fuzzer-no-link).
set(LBMDEM_FUZZ_SANITIZERS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined)

function(lbmdem_fuzz_target name)
  add_executable(${name} ${name}.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${LBMDEM_FUZZ_SANITIZERS})
  target_link_options(${name} PRIVATE ${LBMDEM_FUZZ_SANITIZERS})
  target_link_libraries(${name} PRIVATE ${ARGN})
endfunction()

lbmdem_fuzz_target(fuzz_scene coordinator_lib)
lbmdem_fuzz_target(fuzz_fluid_service fluid_service)
lbmdem_fuzz_target(fuzz_dem_service dem_service)
lbmdem_fuzz_target(fuzz_client_reply lbmdem_transport)
lbmdem_fuzz_target(fuzz_checkpoint coordinator_lib)
lbmdem_fuzz_target(fuzz_command_line coordinator_lib)
lbmdem_fuzz_target(fuzz_stl lbmdem_geometry)

# Writes the seed envelopes (tests/fuzz/corpus/) from C++: fuzz_make_corpus DIR.
add_executable(fuzz_make_corpus make_corpus.cpp)
target_include_directories(fuzz_make_corpus PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(fuzz_make_corpus PRIVATE coordinator_lib)

add_custom_target(fuzz_targets DEPENDS fuzz_scene fuzz_fluid_service fuzz_dem_service fuzz_client_reply fuzz_checkpoint
                                        fuzz_command_line fuzz_stl)
