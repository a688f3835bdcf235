# core: geometry types, the per-chunk halfedge mesh, properties, stream interface.
file(GLOB CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(meshpipe_core STATIC ${CORE_SOURCES})
target_include_directories(meshpipe_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(meshpipe_core PUBLIC Eigen3::Eigen TBB::tbb Threads::Threads)
