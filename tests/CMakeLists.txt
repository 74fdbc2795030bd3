add_executable(scratch /tmp/scratch/main.cc)
target_link_libraries(scratch rendernode::renderer)
