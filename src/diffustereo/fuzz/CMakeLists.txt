# Above io and the model file format; nothing depends on it.
add_library(ds_fuzz_targets fuzz_targets.cc)
target_link_libraries(ds_fuzz_targets PUBLIC ds_io ds_model_file)

if(DIFFUSTEREO_FUZZ)
  set(targets cameras_json:FuzzCamerasJson colmap_text:FuzzColmapText
      npy:FuzzNpy ply:FuzzPly obj:FuzzObj model_file:FuzzModelFile)
  foreach(entry ${targets})
    string(REPLACE ":" ";" pair ${entry})
    list(GET pair 0 name)
    list(GET pair 1 function)
    add_executable(fuzz_${name} fuzz_main.cc)
    target_compile_definitions(fuzz_${name} PRIVATE DS_FUZZ_TARGET=${function})
    target_link_libraries(fuzz_${name} PRIVATE ds_fuzz_targets)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  endforeach()
else()
  ds_add_test(fuzz_test SOURCES fuzz_targets_test.cc LIBS ds_fuzz_targets)
  target_compile_definitions(fuzz_test PRIVATE
    DIFFUSTEREO_FUZZ_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
endif()
