# ops: algorithms over meshes (analysis, selection, simplification, ...).
file(GLOB OPS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT OPS_SOURCES)
  # Nothing here yet: keep the target so that dependents link.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp "")
  set(OPS_SOURCES ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp)
endif()
add_library(meshpipe_ops STATIC ${OPS_SOURCES})
target_link_libraries(meshpipe_ops PUBLIC meshpipe_ooc)
# Embree (closest-point queries of `compare`) stays private to ops/compare.cpp.
find_package(embree 3 REQUIRED)
target_link_libraries(meshpipe_ops PRIVATE embree)
