# Benchmarks (Google Benchmark). Run them with `make bench` (bench/run.sh).
find_package(benchmark REQUIRED)
file(GLOB BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
# bench_peers is optional (below): built only where its libraries are installed.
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

# bench_peers measures CGAL's and OpenMesh's simplifiers with our compare. Optional: built with
# the peers whose library is installed (libcgal-dev, libopenmesh-dev), not at all if neither is
# (CI does not install them). CGAL's flags (-frounding-math...) stay on this target.
find_package(CGAL QUIET)
# CONFIG: not CGAL's FindOpenMesh.cmake, which find_package(CGAL) puts on the module path
find_package(OpenMesh CONFIG QUIET)
set(MESHPIPE_OPENMESH_LIBS "")
if(OpenMesh_FOUND)
  set(MESHPIPE_OPENMESH_LIBS OpenMeshCore OpenMeshTools)
else()
  find_path(MESHPIPE_OPENMESH_INCLUDE OpenMesh/Tools/Decimater/DecimaterT.hh)
  find_library(MESHPIPE_OPENMESH_CORE OpenMeshCore)
  find_library(MESHPIPE_OPENMESH_TOOLS OpenMeshTools)
  if(MESHPIPE_OPENMESH_INCLUDE AND MESHPIPE_OPENMESH_CORE AND MESHPIPE_OPENMESH_TOOLS)
    set(MESHPIPE_OPENMESH_LIBS ${MESHPIPE_OPENMESH_TOOLS} ${MESHPIPE_OPENMESH_CORE})
  endif()
endif()
if(CGAL_FOUND OR MESHPIPE_OPENMESH_LIBS)
  add_executable(bench_peers ${CMAKE_CURRENT_SOURCE_DIR}/bench_peers.cpp)
  target_link_libraries(bench_peers PRIVATE meshpipe_tools)
  target_compile_definitions(bench_peers PRIVATE MESHPIPE_SHARED_DATA_DIR="${MESHPIPE_BENCH_SHARED}")
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    # GCC 12 at -O3 reports false maybe-uninitialized reads in Eigen 4x4 matrices (CGAL's
    # quadrics) and OpenMesh's property vectors, once inlined here: system headers or not.
    target_compile_options(bench_peers PRIVATE -Wno-maybe-uninitialized)
  endif()
  if(CGAL_FOUND)
    # the Garland-Heckbert policies need Eigen (what CGAL::Eigen3_support sets up)
    target_link_libraries(bench_peers PRIVATE CGAL::CGAL Eigen3::Eigen)
    target_compile_definitions(bench_peers PRIVATE MESHPIPE_HAVE_CGAL CGAL_EIGEN3_ENABLED)
  endif()
  if(MESHPIPE_OPENMESH_LIBS)
    if(NOT OpenMesh_FOUND)
      target_include_directories(bench_peers SYSTEM PRIVATE ${MESHPIPE_OPENMESH_INCLUDE})
    endif()
    target_link_libraries(bench_peers PRIVATE ${MESHPIPE_OPENMESH_LIBS})
    target_compile_definitions(bench_peers PRIVATE MESHPIPE_HAVE_OPENMESH)
  endif()
  message(STATUS "bench_peers: with CGAL ${CGAL_FOUND}, with OpenMesh ${MESHPIPE_OPENMESH_LIBS}")
else()
  message(STATUS "bench_peers: not built (neither CGAL nor OpenMesh found)")
endif()
