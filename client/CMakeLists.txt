# client/: the gaga CLI. Links the compiled proto and gRPC only.
# gaga_summary: the result summary text, shared with `gaga-server run --summary`.
add_library(gaga_summary summary.cc)
target_include_directories(gaga_summary PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(gaga_summary PUBLIC gaga_proto PRIVATE gaga_warnings)

add_executable(gaga main.cc)
target_link_libraries(gaga PRIVATE gaga_summary gaga_proto gRPC::grpc++ CLI11::CLI11 gaga_warnings)
