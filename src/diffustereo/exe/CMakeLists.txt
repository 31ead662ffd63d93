add_executable(diffustereo main.cc capture_commands.cc demo_command.cc
               synth_command.cc coarse_commands.cc body_commands.cc
               stereo_command.cc train_command.cc
               fuse_command.cc texture_command.cc reconstruct_command.cc
               batch_command.cc)
target_link_libraries(diffustereo PRIVATE ds_io ds_segment ds_render ds_synth ds_body ds_coarse ds_eval ds_stereo ds_fusion ds_texture ds_pipeline
                      CLI11::CLI11)

ds_add_test(cli_test SOURCES cli_test.cc LIBS ds_io opencv_imgcodecs opencv_imgproc)
target_compile_definitions(cli_test PRIVATE
  DIFFUSTEREO_CLI="$<TARGET_FILE:diffustereo>")
add_dependencies(cli_test diffustereo)

ds_add_test(faults_test SOURCES faults_test.cc LIBS ds_util opencv_imgcodecs)
target_compile_definitions(faults_test PRIVATE
  DIFFUSTEREO_CLI="$<TARGET_FILE:diffustereo>"
  DIFFUSTEREO_TEST_MODELS_DIR="${CMAKE_SOURCE_DIR}/models")
add_dependencies(faults_test diffustereo)

ds_add_test(slurm_test SOURCES slurm_test.cc LIBS ds_util nlohmann_json::nlohmann_json
            LOCK slurm_local_cluster)  # one cluster on ports 6917/6918
target_compile_definitions(slurm_test PRIVATE
  DIFFUSTEREO_CLI="$<TARGET_FILE:diffustereo>"
  DIFFUSTEREO_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
add_dependencies(slurm_test diffustereo)
