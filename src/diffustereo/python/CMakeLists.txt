# The Python module `diffustereo` (pybind11): build/python/diffustereo/ holds
# the package (the compiled _core and the pure-Python layer over it), so
# PYTHONPATH=build/python makes it importable. Not in the sanitizer or fuzz
# builds (an ASan-built extension cannot load into a plain interpreter).
if(DIFFUSTEREO_SANITIZE OR DIFFUSTEREO_FUZZ)
  return()
endif()
# The interpreter is the top-level CMakeLists' (Debian's python3).
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module)
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG REQUIRED)

set(package_dir ${CMAKE_BINARY_DIR}/python/diffustereo)
# NO_EXTRAS: no LTO (it doubles the link on 2 cores for nothing measurable).
pybind11_add_module(ds_python MODULE NO_EXTRAS module.cc arrays.cc work.cc
                    bind_geometry.cc bind_options.cc bind_capture.cc
                    bind_stages.cc)
set_target_properties(ds_python PROPERTIES
  OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${package_dir})
target_link_libraries(ds_python PRIVATE ds_pipeline ds_synth ds_body ds_coarse
                      ds_eval ds_stereo ds_fusion ds_io ds_render ds_util
                      opencv_imgproc)

# The pure-Python part and the type stubs, copied on every configure (a
# change re-runs it).
foreach(file __init__.py __init__.pyi py.typed)
  configure_file(package/${file} ${package_dir}/${file} COPYONLY)
endforeach()

# One ctest test per pytest file, so that ctest -j runs them side by side.
file(GLOB python_test_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.py)
foreach(test_file ${python_test_files})
  get_filename_component(test_name ${test_file} NAME_WE)
  add_test(NAME python.${test_name}
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${test_file}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(python.${test_name} PROPERTIES
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;OMP_NUM_THREADS=1;OMP_WAIT_POLICY=PASSIVE;PYTHONDONTWRITEBYTECODE=1;DIFFUSTEREO_CLI=$<TARGET_FILE:diffustereo>"
    TIMEOUT 900)
endforeach()
