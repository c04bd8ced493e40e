# braccio_build_paths (twin/include/braccio/common/build_paths.hpp): where this build keeps the
# files and programs that code finds without being told, in one generated source, so that no
# compile flag carries a path of this checkout (ccache then hits in any other checkout).
configure_file(${PROJECT_SOURCE_DIR}/twin/src/common/build_paths.cpp.in
               ${PROJECT_BINARY_DIR}/build_paths.cpp.in @ONLY)
file(GENERATE OUTPUT ${PROJECT_BINARY_DIR}/build_paths.cpp
     INPUT ${PROJECT_BINARY_DIR}/build_paths.cpp.in)
add_library(braccio_build_paths ${PROJECT_BINARY_DIR}/build_paths.cpp)
add_library(braccio::build_paths ALIAS braccio_build_paths)
target_include_directories(braccio_build_paths PUBLIC ${PROJECT_SOURCE_DIR}/twin/include)
braccio_warnings(braccio_build_paths)
