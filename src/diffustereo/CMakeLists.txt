# Modules, low to high: util -> geometry -> io -> segment -> render -> body -> synth -> eval
# (mesh metrics) -> fusion -> coarse -> stereo -> eval (stereo table) ->
# pipeline -> exe.
include_directories(${CMAKE_SOURCE_DIR}/src)
add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(io)
if(DIFFUSTEREO_FUZZ)
  # Parsers only: the model file format comes without torch.
  add_subdirectory(stereo)
  add_subdirectory(fuzz)
  return()
endif()
add_subdirectory(segment)
add_subdirectory(render)
add_subdirectory(body)
add_subdirectory(synth)
add_subdirectory(coarse)
add_subdirectory(stereo)
add_subdirectory(eval)
add_subdirectory(fusion)
add_subdirectory(pipeline)
add_subdirectory(exe)
add_subdirectory(fuzz)
