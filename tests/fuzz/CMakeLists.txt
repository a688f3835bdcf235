# libFuzzer harnesses of the parsers (built with -DMESHPIPE_FUZZ=ON and clang; see the top-level
# CMakeLists.txt and `make fuzz`). One program per parser, and fuzz_seeds, which writes the seed
# corpora into ${CMAKE_BINARY_DIR}/seeds/<name>/ (the target fuzz_seed_corpus, built by default).
set(MESHPIPE_FUZZ_TARGETS ply obj stl chunk manifest selection)
foreach(name ${MESHPIPE_FUZZ_TARGETS})
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE meshpipe_ooc)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
# selection_from_bytes lives in ops/, whose library needs Embree: the harness compiles the one
# source it needs.
target_sources(fuzz_selection PRIVATE ${PROJECT_SOURCE_DIR}/ops/select.cpp)

add_executable(fuzz_seeds make_seeds.cpp)
target_link_libraries(fuzz_seeds PRIVATE meshpipe_ooc)
set(MESHPIPE_FUZZ_DATA "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder whose *.obj files also seed the OBJ harness (skipped when absent)")
add_custom_command(
  OUTPUT ${CMAKE_BINARY_DIR}/seeds/stamp
  COMMAND ${CMAKE_COMMAND} -E env ASAN_OPTIONS=detect_leaks=0
          $<TARGET_FILE:fuzz_seeds> ${CMAKE_BINARY_DIR}/seeds ${MESHPIPE_FUZZ_DATA}
  COMMAND ${CMAKE_COMMAND} -E touch ${CMAKE_BINARY_DIR}/seeds/stamp
  DEPENDS fuzz_seeds
  COMMENT "Writing the fuzz seed corpora into ${CMAKE_BINARY_DIR}/seeds")
add_custom_target(fuzz_seed_corpus ALL DEPENDS ${CMAKE_BINARY_DIR}/seeds/stamp)
