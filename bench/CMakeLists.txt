# Benchmarks (Google Benchmark). Run them with `make bench` (bench/run.sh).
find_package(benchmark REQUIRED)
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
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
