# ooc: file formats (streaming readers and writers), later the chunk store and cache.
file(GLOB OOC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT OOC_SOURCES)
  # Nothing here yet: keep the target so that dependents link.
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp "")
  set(OOC_SOURCES ${CMAKE_CURRENT_BINARY_DIR}/empty.cpp)
endif()
add_library(meshpipe_ooc STATIC ${OOC_SOURCES})
target_link_libraries(meshpipe_ooc PUBLIC meshpipe_core PkgConfig::LZ4)
