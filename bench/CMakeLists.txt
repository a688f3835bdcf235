# Benchmarks (Google Benchmark). Run them with `make bench` (bench/run.sh).
find_package(benchmark REQUIRED)
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
# bench_peers is set up below (CGAL).
list(FILTER BENCH_SOURCES EXCLUDE REGEX ".*/bench_peers\\.cpp$")
foreach(src ${BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE meshpipe_tools benchmark::benchmark)
endforeach()

# bench_simplify compares with meshoptimizer (libmeshoptimizer-dev) and reads the shared bunny.
find_package(meshoptimizer CONFIG REQUIRED)
target_link_libraries(bench_simplify PRIVATE meshoptimizer::meshoptimizer)
get_filename_component(MESHPIPE_BENCH_SHARED "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
target_compile_definitions(bench_simplify PRIVATE MESHPIPE_SHARED_DATA_DIR="${MESHPIPE_BENCH_SHARED}")
# bench_meshopt_file: meshoptimizer on a file, the reference of bench_simplify_large.sh
target_link_libraries(bench_meshopt_file PRIVATE meshoptimizer::meshoptimizer)
target_compile_definitions(bench_meshopt_file PRIVATE MESHPIPE_SHARED_DATA_DIR="${MESHPIPE_BENCH_SHARED}")

# bench_peers measures CGAL's simplifier with our compare (CGAL is header-only: libcgal-dev,
# installed by tools/setup.sh). CGAL's flags (-frounding-math...) stay on this target.
find_package(CGAL REQUIRED)
add_executable(bench_peers ${CMAKE_CURRENT_SOURCE_DIR}/bench_peers.cpp)
target_link_libraries(bench_peers PRIVATE meshpipe_tools CGAL::CGAL Eigen3::Eigen)
# the Garland-Heckbert policies need Eigen (what CGAL::Eigen3_support sets up)
target_compile_definitions(bench_peers PRIVATE MESHPIPE_SHARED_DATA_DIR="${MESHPIPE_BENCH_SHARED}"
                                               CGAL_EIGEN3_ENABLED)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 at -O3 reports false maybe-uninitialized reads in Eigen 4x4 matrices (CGAL's
  # quadrics), once inlined here: system headers or not.
  target_compile_options(bench_peers PRIVATE -Wno-maybe-uninitialized)
endif()
